"""ehss demo [--config CONFIG] [-o DIR]: the main job end to end, with its tables.

1. generate the controller, CAN database and pack/unpack into DIR/gen;
2. verify the C against the double model over the whole envelope (the accuracy table);
3. run the paper's heavy-load sine in closed loop without CAN, compensator off and on;
4. run the same over the CAN bus (the default bus) with the plant as its own node.

DIR defaults to build/demo; without --config the bundled paper bench is used, and its tables
set the paper's numbers beside the runs (another bench is shown with its own figures alone).
Every folder written holds config.toml and provenance.json. The config and DIR are checked
before anything is written: a DIR that holds gen, sim, hil or provenance files ehss did not
write (no provenance.json) is refused unless --force.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from ehss.config import Config
from ehss.config.files import check_out_folder

from .cmd_verify import prove
from .console import ui_of
from .options import (PROVENANCE_FILES, add_config_option, add_force_option,
                      check_plant_inputs, config_path, load_config, provenance, writable_out)
from .runs import plots_written, runs_table, write_run_provenance

if TYPE_CHECKING:
    from rich.console import RenderableType

    from ehss.hil.rig.hil_run import HilResult

DEFAULT_OUT = "build/demo"
SCENARIO = "sine-heavy-load"
RUNS = (False, True)    # compensator off, then on: the paper's comparison
FOLDERS = ("gen", "sim", "hil")     # the steps' folders in DIR
PAPER = ("ratio on/off {ratio:.2f} (paper {on:g}/{off:g} = {paper:.2f}); paper P_1 "
         "{p1[0]}-{p1[1]} MPa, valve drop {dp[0]}-{dp[1]} MPa")
OWN = "ratio on/off {ratio:.2f} (this bench; the paper's numbers are for its own bench only)"

Column = tuple[str, Callable[[dict[str, Any]], str]]


def paper_columns(cfg: Config) -> Sequence[Column]:
    """The paper's number beside each run, on the paper's bench; nothing on another."""
    from ehss.hil.sim.paper import PAPER_MAX_ERROR_MM, is_papers_bench

    if not is_papers_bench(cfg):
        return ()
    return (("paper max err mm", lambda s: f"{PAPER_MAX_ERROR_MM[s['compensator']]:.1f}"),)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("demo", help="generate, verify, simulate and run over CAN, with tables",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    add_config_option(p)
    p.add_argument("-o", "--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT})")
    add_force_option(p)
    p.set_defaults(run=run)


def sim_step(cfg: Config, out_dir: str | Path) -> tuple[RenderableType, list[dict[str, Any]],
                                                         list[str]]:
    """sine-heavy-load with and without the compensator, no CAN: the table (beside the paper
    on the paper's bench), the summaries and the plots."""
    from rich.console import Group
    from rich.text import Text

    from ehss.hil.sim.paper import PAPER_DP_MPA, PAPER_MAX_ERROR_MM, PAPER_P1_MPA
    from ehss.hil.sim.run_scenario import run_many
    from ehss.hil.sim.scenarios import load as load_scenario

    sc = load_scenario(SCENARIO, cfg.cylinder.stroke)
    t0 = time.perf_counter()
    recs, info = run_many(cfg, sc, RUNS, controller="fixed", out_dir=out_dir)
    wall = time.perf_counter() - t0
    err = {r.compensator: r.summary["max_abs_error_mm"] for r in recs}
    on, off = PAPER_MAX_ERROR_MM[True], PAPER_MAX_ERROR_MM[False]
    paper = paper_columns(cfg)
    ratio = err[True] / err[False]
    view = Group(
        runs_table(info["summaries"], extra=paper,
                   title=f"{sc.name}: {sc.description}; {sc.periods:g} periods, "
                         f"{wall:.1f} s wall"),
        Text(PAPER.format(ratio=ratio, on=on, off=off, paper=on / off, p1=PAPER_P1_MPA,
                          dp=PAPER_DP_MPA) if paper else OWN.format(ratio=ratio)),
        Text("plots: " + ", ".join(info["plots"])))
    return view, info["summaries"], info["plots"]


def hil_step(cfg: Config, out_dir: str | Path, bus: str | None = None,
             node: str = "python") -> tuple[RenderableType, list[HilResult]]:
    """sine-heavy-load with and without the compensator over the default bus: the table and
    the runs."""
    from ehss.hil.rig import hil_run as hil
    from ehss.hil.rig.can_bus import default_bus
    from ehss.hil.sim.scenarios import load as load_scenario

    sc = load_scenario(SCENARIO, cfg.cylinder.stroke)
    bus = bus or default_bus()
    results = hil.run_many(cfg, sc, RUNS, bus=bus, node=node, out_dir=out_dir)
    view = runs_table([r.record.summary for r in results], extra=paper_columns(cfg),
                      title=f"HIL {sc.name}, lockstep: {sc.description}")
    return view, results


def _step(title: str) -> Any:
    from rich.text import Text

    return Text(f"\n=== {title} ===", style="bold")


def run(args: argparse.Namespace) -> int:
    from ehss.codegen.generate import generate
    from ehss.codegen.writer import write_files

    ui = ui_of(args)
    t0 = time.perf_counter()
    path = config_path(args)
    cfg = load_config(args)
    generated = generate(cfg)       # every check of the config runs before a file is written
    check_plant_inputs(cfg)
    out = writable_out(check_out_folder(Path(args.out), (*FOLDERS, *PROVENANCE_FILES),
                                        force=args.force))
    written: list[Path] = []

    ui.show(_step(f"1. ehss generate {path} -o {out / 'gen'}"))
    gen = write_files(generated, out / "gen")
    files = sorted(p for p in gen.iterdir() if p.is_file() and p.name != "provenance.json")
    files += provenance(args, gen, cfg, files, can=True)
    ui.files(files, title=f"the generated files in {gen}")
    written += files

    ui.show(_step(f"2. ehss verify {path}: generated C (gcc, strict) against the double model"))
    report = prove(ui, cfg)
    ui.show(report.rich_table())

    ui.show(_step(f"3. ehss sim {SCENARIO} --compensator both (closed loop, no CAN)"))
    with ui.progress(f"simulating {SCENARIO}, compensator off and on"):
        view, sim_summaries, plots = sim_step(cfg, out / "sim")
    written += write_run_provenance(args, out / "sim", cfg, RUNS, plots=plots)
    ui.show(view, f"summary: {out / 'sim' / 'summary.json'}")

    ui.show(_step(f"4. ehss hil {SCENARIO} --compensator both (over CAN, default bus)"))
    with ui.progress(f"running {SCENARIO} over CAN, compensator off and on"):
        view, results = hil_step(cfg, out / "hil")
    written += write_run_provenance(args, out / "hil", cfg, RUNS,
                                    logs=[r.log_path for r in results],
                                    plots=plots_written(out / "hil", RUNS), can=True)
    ui.show(view, f"logs, CSV, plots and summary.json in {out / 'hil'}")

    written += provenance(args, out, cfg, written, can=True)
    ui.show(f"\ndemo done in {time.perf_counter() - t0:.0f} s "
            f"({'PASS' if report.ok else 'FAIL: error bound broken'})")
    ui.emit({"command": "demo", "ok": report.ok, "verify": dataclasses.asdict(report),
             "sim": sim_summaries, "hil": [r.record.summary for r in results],
             "files": [str(p) for p in written]})
    return 0 if report.ok else 1
