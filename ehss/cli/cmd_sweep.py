"""ehss sweep SCENARIO [--config C] --vary KEY=DIST [--vary ...] [-n N] [-o DIR] [--seed S]
[--scheduler ADDRESS] [--workers K] [--resume]: the closed loop over many plants and scenarios.

Each case draws the varied plant, oil or scenario keys (:mod:`ehss.sweep.spec`) and runs the
sine scenario with the compensator off and on against the fixed-point controller generated once
from the config, as Dask tasks on a local cluster (or on --scheduler). DIR (default
build/sweep/SCENARIO) gets sweep.json, the finished batches in parts/, then cases.parquet,
cases.csv, summary.json and the plots. Nothing is written before the cluster is reached, nor
when the command is refused: a DIR that holds a sweep is refused without --resume, one that
holds files of those names ehss did not write (no provenance.json) without --force.
docs/sweep.md explains keys, distributions and outputs.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn,
                           SpinnerColumn, Task, TextColumn, TimeElapsedColumn,
                           TimeRemainingColumn)
from rich.text import Text

from ehss.config.tables import sig, table

from .console import UI, log, ui_of
from ehss.config.errors import EhssError

from .options import (add_config_option, add_force_option, bounded_int, check_plant_inputs,
                      load_config, writable_out)


class _Rate(ProgressColumn):
    """Cases per second of a running bar."""

    def render(self, task: Task) -> Text:
        return Text(f"{task.speed:.2f} cases/s" if task.speed else "- cases/s")


def add_parser(subparsers: Any) -> None:
    from ehss.hil.sim.scenarios import available
    from ehss.sweep.spec import CASES_MAX
    p = subparsers.add_parser(
        "sweep", help="Monte Carlo / grid sweep of the closed loop, compensator off and on",
        description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("scenario", metavar="SCENARIO",
                   help=f"a sine scenario ({', '.join(available('sine'))}) or a sine "
                        "scenario .toml file")
    add_config_option(p)
    p.add_argument("--vary", action="append", default=[], metavar="KEY=DIST", required=True,
                   help="a plant./oil./scenario. key and normal(mu,sigma), uniform(a,b), "
                        "pct(p), grid(a,b,n) or choice(x,y,...); repeat for more keys")
    p.add_argument("-n", type=bounded_int(1, CASES_MAX, "a number of cases"), default=1,
                   metavar="N", help="random draws per grid point (default 1)")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default build/sweep/SCENARIO)")
    p.add_argument("--seed", type=bounded_int(0, 2 ** 63 - 1, "a seed"), default=1,
                   help="seed of the random draws (default 1)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the Dask cluster at ADDRESS (tcp://host:8786) instead of a "
                        "local one")
    p.add_argument("--workers", type=bounded_int(1, 1024, "a number of workers"),
                   default=os.cpu_count() or 1,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--resume", action="store_true",
                   help="finish the sweep in DIR: run only the cases with no result yet")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    add_force_option(p)
    p.set_defaults(run=run)


def _progress(ui: UI) -> Progress:
    return Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                    MofNCompleteColumn(), _Rate(), TimeElapsedColumn(), TextColumn("left"),
                    TimeRemainingColumn(), console=ui.err, transient=True,
                    disable=not ui.live, redirect_stdout=False, redirect_stderr=False)


def summary_table(summ: dict[str, Any], title: str) -> Any:
    rows = []
    for name, f in summ["figures"].items():
        for mode in ("off", "on"):
            s = f[mode]
            rows.append((f"{name} ({f['unit']})" if f["unit"] else name, mode, s["cases"],
                         *(sig(s[k]) for k in ("p5", "p50", "p95", "worst"))))
    return table(("figure", "comp.", "cases", "p5", "p50", "p95", "worst"), rows, title=title)


def _status_lines(summ: dict[str, Any]) -> list[str]:
    helped = summ["compensator_helped_share"]
    lines = [f"compensator helped (max error after the start-up "
             f"lower with it) in {summ['compensator_helped_cases']} of "
             f"{summ['compared_cases']} cases"
             + (f" ({helped * 100:.1f} %)" if helped is not None else "")]
    for status, idx in summ["indices"].items():
        shown = ", ".join(map(str, idx[:20])) + (", ..." if len(idx) > 20 else "")
        lines.append(f"{status}: {len(idx)}" + (f" (cases {shown})" if idx else ""))
    return lines


def run(args: argparse.Namespace) -> int:
    from ehss.hil.sim.scenarios import load as load_scenario
    from ehss.sweep.engine import close, connect
    from ehss.sweep.runner import Sweep

    ui = ui_of(args)
    if args.force and args.resume:
        raise EhssError("--force: given with --resume; allowed: one of them (--resume finishes "
                        "the sweep in DIR, --force starts one over files of its names)")
    cfg = load_config(args)
    sc = load_scenario(args.scenario, cfg.cylinder.stroke)
    check_plant_inputs(cfg)
    sweep = Sweep.plan(cfg, sc, args.vary, args.n, args.seed)
    out = Path(args.out) if args.out else Path("build") / "sweep" / sc.name
    # reads only: nothing is written before the cluster is up
    sweep.check(out, resume=args.resume, force=args.force)
    client = connect(args.scheduler, args.workers) if sweep.todo else None
    try:
        writable_out(out)
        sweep.start(out, getattr(args, "argv", None) or ["ehss", "sweep"], resume=args.resume,
                    force=args.force)
        rows = _run(ui, sweep, sc.name, out, client, args)
    finally:
        if client is not None:
            close(client, own_cluster=not args.scheduler)
    with ui.progress("writing the tables and plots"):
        summ, written = sweep.finish(out, plots=not args.no_plots)
    total = len(sweep.cases)
    title = (f"ehss sweep {sc.name}: {total} cases ({len(rows)} run now), compensator off/on; "
             f"errors after the first {summ['startup_periods_left_out']:g} period")
    ui.show(summary_table(summ, title), *_status_lines(summ))
    written.append(out / "sweep.json")
    ui.files(written)
    ui.emit({"command": "sweep", "scenario": sc.name, "out": str(out), "cases": total,
             "ran": [int(r["index"]) for r in rows], "summary": summ,
             "files": [str(p) for p in written]})
    return 0


def _run(ui: UI, sweep: Any, name: str, out: Path, client: Any, args: argparse.Namespace
         ) -> list[dict[str, Any]]:
    """The cases left, run on the cluster with a progress bar."""
    total, todo = len(sweep.cases), len(sweep.todo)
    log.info("%d cases, %d to run", total, todo)
    bar = _progress(ui)
    task = bar.add_task(f"sweep {name}", total=total, completed=total - todo)

    def started(workers: int, batch: int) -> None:
        log.info("%d workers, %d cases per batch", workers, batch)
        bar.update(task, description=f"sweep {name} ({workers} worker{'s' * (workers > 1)})")

    with bar:
        rows: list[dict[str, Any]] = sweep.run(out, client=client, workers=args.workers,
                                               on_start=started,
                                               on_batch=lambda n: bar.advance(task, n))
    return rows
