"""The report of a config, everything run now with the project's own functions: the generated
files (:func:`ehss.codegen.generate.generate`), ``verify`` over the whole envelope, the paper's
sine-heavy-load in closed loop without CAN with the compensator off and on
(:func:`ehss.hil.sim.run_scenario.run_many`, its plots embedded), the CAN set from the generated
DBC, and for each firmware target the size and stack reports and the cost tables of the firmware
benchmark (:func:`ehss.bench.firmware.measure`). With a folder of runs already made (``--runs``,
e.g. ``ehss demo``'s output with its runs over CAN) the closed-loop section shows those instead."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any, Sequence

from ehss import __version__
from ehss.bench.firmware import goals, measure
from ehss.codegen.cache import cache_dir
from ehss.config import Config, config_sha256
from ehss.codegen.dbc import load_dbc
from ehss.config.errors import EhssError
from ehss.codegen.design import design
from ehss.codegen.generate import generate
from ehss.codegen.host import HostController
from ehss.codegen.verify import envelope
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.hil.sim.run_scenario import run_many

from .content import (SECTIONS, Report, Section, Table, assemble, can_section,
                      closed_loop_section, files_section, firmware_size_tables, overview,
                      quantities_section, read_json, verify_section)
from .from_run_dir import found_files, run_groups

SCENARIO = "sine-heavy-load"     # the paper's closed-loop comparison
FIRMWARE_VECTORS = 5000          # compensator vectors (edge table + random) per target


def _mmm(s: Sequence[float]) -> str:
    """(min, mean, max) of instructions."""
    return f"{s[0]} / {s[1]:.1f} / {s[2]}"


def _cycles(c: dict[str, tuple[float, float]]) -> str:
    """min / mean / max of a cycle estimate, each lo-hi where its timing is a range."""
    def one(lo: float, hi: float) -> str:
        return f"{lo:.0f}" if round(lo) == round(hi) else f"{lo:.0f}-{hi:.0f}"
    return " / ".join(one(*c[k]) for k in ("min", "mean", "max"))


def cost_tables(rows: Sequence[dict[str, Any]]) -> list[Table]:
    """The firmware benchmark's cost figures of every target measured."""
    cols = ("target", "ehss_compensate", "float anchor", "ehss_loop_step", "float loop step")
    n = rows[0]["n"]
    static = [(r["target"], *("-" if r["static"][f] is None else str(r["static"][f])
                              for f in ("ehss_compensate", "ehss_compensate_f32",
                                        "ehss_loop_step", "ehss_loop_step_f32")))
              for r in rows]
    return [
        Table(f"Instructions per call (Unicorn, the target's machine code; {n:,} compensator "
              f"vectors, {rows[0]['n_steps']:,} loop steps; min / mean / max)", cols,
              [(r["target"], _mmm(r["comp"]), _mmm(r["comp_f32"]), _mmm(r["step"]),
                _mmm(r["step_f32"])) for r in rows],
              "float anchor: the same formula in single-precision float, the same flags"),
        Table("Cycles per call, estimated from the executed instruction mix with the core's "
              "published timings (zero-wait-state memory; min / mean / max)", cols,
              [(r["target"], _cycles(r["cycles"]["comp"]), _cycles(r["cycles"]["comp_f32"]),
                _cycles(r["cycles"]["step"]), _cycles(r["cycles"]["step_f32"])) for r in rows]),
        Table("Worst case from the code: instructions on the longest path ('-': unbounded, "
              "e.g. a loop in a library helper)", cols, static),
        Table("Full control period through the control task (ehss_task_poll: unpack, E2E, loop "
              "step, command packed; instructions min / mean / max)", ("target", "period"),
              [(r["target"], _mmm(r["task_step"])) for r in rows]),
        Table("The firmware aims of the issues (ehss bench's verdicts)", ("aim",),
              [(line,) for line in goals(list(rows))]),
    ]


def firmware_section(cfg: Config, targets: Sequence[str]) -> Section:
    out_root = cache_dir("report") / "firmware"
    rows = [measure(cfg, t, FIRMWARE_VECTORS, out_root) for t in targets]
    tables = [t for name in targets
              for t in firmware_size_tables(read_json(out_root / name / "size.json"))]
    return Section("firmware", SECTIONS["firmware"], tables=[*tables, *cost_tables(rows)])


def closed_loop_of_runs(cfg: Config, runs: Path) -> Section:
    """The closed-loop runs already in ``runs`` (e.g. ``ehss demo``'s sim/ and hil/), once the
    generated C there, if any, is seen to be from ``cfg``."""
    sha = config_sha256(cfg)
    for m in found_files(runs, "manifest.json"):
        data = read_json(m)
        made_from = data.get("config_sha256") if isinstance(data, dict) else None
        if made_from != sha:
            raise EhssError(f"--runs {runs}: {m} is from another config (sha256 {made_from}), "
                            f"not this one ({sha})")
    groups = run_groups(runs)
    if not groups:
        raise EhssError(f"--runs {runs}: no summary.json of ehss sim or hil there")
    return closed_loop_section(groups)


def own_sim(cfg: Config) -> Section:
    """The paper's closed-loop comparison run now, its plots embedded."""
    sc = load_scenario(SCENARIO, cfg.cylinder.stroke)
    with tempfile.TemporaryDirectory(prefix="ehss-report-") as tmp:
        _recs, info = run_many(cfg, sc, (False, True), controller="fixed", out_dir=tmp)
        return closed_loop_section([(
            f"ehss sim {SCENARIO}: {sc.description}, controller fixed (the generated C), "
            "no CAN", info["summaries"], [Path(p) for p in info["plots"]])])


def report_for_config(path: str, cfg: Config, *, command: str, date: str,
                      firmware_targets: Sequence[str], runs: Path | None = None) -> Report:
    """Run what the page needs for ``cfg`` (loaded from ``path``) and return the page; with
    ``runs``, the closed-loop results are those in that folder instead of a run made now."""
    closed_loop = None if runs is None else closed_loop_of_runs(cfg, runs)  # checked first
    files = generate(cfg)
    manifest = json.loads(files["manifest.json"])
    found = {
        "overview": overview("The config and this report", [
            ("bench", cfg.name), ("config", path), ("config sha256", config_sha256(cfg)),
            ("generator", f"ehss {__version__}"), ("date (UTC)", date),
            ("command", command)]),
        "files": files_section({n: t.encode("utf-8") for n, t in files.items()},
                               "as ehss generate writes them"),
        "quantities": quantities_section(manifest),
    }
    result = envelope(design(cfg), HostController(cfg).compensate)
    found["verify"] = verify_section(result.rows(), result.ok,
                                     "the generated C (gcc -O2, strict warnings) against the "
                                     "double model and the golden integer model")
    found["closed-loop"] = own_sim(cfg) if closed_loop is None else closed_loop
    found["can"] = can_section(load_dbc(files["ehss.dbc"]), manifest.get("can", {}),
                               "the generated ehss.dbc")
    missing = {}
    if firmware_targets:
        found["firmware"] = firmware_section(cfg, firmware_targets)
    else:
        missing["firmware"] = "not run: --no-firmware"
    return assemble(f"ehss report: {cfg.name}", found, missing)
