"""``ehss identify --run RUN_DIR ...``: the edges fitted to the axis's own records, and the
fit replayed against the config's plant (docs/identify.md, "From the axis's own logs").

The config: ``--config``, else the first run folder's ``config.toml`` (the config the run was
made with, as ``ehss sim``/``ehss hil`` write it), else the bundled paper bench (a warning
says so). The load of the replay: ``--scenario``, else the scenario the run folder's
``provenance.json`` names (its command line; a relative path from where the run was made, or
from the folder above the run folder), else an error asking for ``--scenario``.
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import Any

from ehss import __version__
from ehss.codegen.generate import generate
from ehss.config import Config, load
from ehss.config.errors import EhssError
from ehss.config.files import read_json
from ehss.config.tables import table
from ehss.hil.sim.scenarios import Scenario
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.identify.fit import misfits
from ehss.identify.fitted import head_lines
from ehss.identify.plots import compare_figure, residual_figure
from ehss.identify.replay import figures, replay
from ehss.identify.run_data import RunData, read_run
from ehss.identify.run_fit import identify_run

from . import cmd_identify as ci
from .console import log, ui_of

RUN_FIGURES = (".residuals.png", ".compare.png")
PROVENANCE = "provenance.json"
CHAMBER_RESIDUAL = "(fit - measured) / largest chamber flow, %"


def _folder(p: Path) -> Path:
    return p if p.is_dir() else p.parent


def _config(args: argparse.Namespace, runs: list[Path]) -> tuple[Config, str]:
    if args.config:
        return load(args.config), str(args.config)
    own = _folder(runs[0]) / "config.toml"
    if own.is_file():
        log.warning("no --config: the run's own config (%s) is the starting point", own)
        return load(own), str(own)
    from ehss.config.resources import example_config
    ci.warn_bundled(args)
    return load(example_config()), str(example_config())


def _scenario(args: argparse.Namespace, run: Path, cfg: Config) -> Scenario:
    if args.scenario:
        return load_scenario(args.scenario, cfg.cylinder.stroke)
    prov = _folder(run) / PROVENANCE
    for p in (prov, prov.parent.parent / PROVENANCE):
        if not p.is_file():
            continue
        try:
            cmd = read_json(p).get("command")     # bounded, a regular file
        except (EhssError, AttributeError):
            continue
        if isinstance(cmd, list) and len(cmd) > 2 and cmd[1] in ("sim", "hil"):
            name = str(cmd[2])
            # a bundled name or a file: as given (from where the run was made), else beside
            # the run folder
            for cand in (name, str(_folder(run).parent / name)):
                try:
                    return load_scenario(cand, cfg.cylinder.stroke)
                except EhssError:
                    continue
            break
    raise EhssError(f"--run {run}: the replay needs the load the axis ran against, and the "
                    "folder names no scenario that can be found; give --scenario (a bundled "
                    "name or a scenario TOML with the load)")


def compare_table(doc: dict[str, Any]) -> Any:
    rows = [(k, *(f"{v[c]:.3g}" for c in ("position_rms_mm", "position_max_mm",
                                          "position_fit_pct", "p1_rms_mpa", "p2_rms_mpa",
                                          "p1_fit_pct", "p2_fit_pct")))
            for k, v in doc.items()]
    return table(("plant", "pos rms mm", "pos max mm", "pos fit %", "P_1 rms MPa",
                  "P_2 rms MPa", "P_1 fit %", "P_2 fit %"), rows,
                 title="the logged command replayed open loop: prediction errors (fit 100 % "
                       "is exact)")


def _sha(records: list[RunData]) -> str:
    if len(records) == 1:
        return records[0].sha256
    return hashlib.sha256("".join(r.sha256 for r in records).encode()).hexdigest()


def run_identify(args: argparse.Namespace, out: Path, opts: dict[str, Any]) -> int:
    ui = ui_of(args)
    paths = [Path(p) for p in args.run_dir]
    cfg, cfg_path = _config(args, paths)
    dbc_text: list[str] = []

    def dbc() -> str:
        if not dbc_text:
            dbc_text.append(generate(cfg)["ehss.dbc"])
        return dbc_text[0]

    per_path = [(p, r) for p in paths for r in read_run(p, cfg, "" if _has_dbc(p) else dbc())]
    records = [r for _, r in per_path]
    scenarios = [_scenario(args, p, cfg) for p in paths]
    with ui.progress(f"fitting the edges to {len(records)} record(s)"):
        ident = identify_run(records, cfg, window=args.window, **opts)
    for line in (*ident.notes, *misfits(ident)):
        log.warning("%s", line)
    sc_of = {str(p): s for p, s in zip(paths, scenarios)}
    with ui.progress("replaying the logged commands"):
        replays = [(str(r.source), r, replay(ident.config, sc_of[str(p)], r),
                    replay(cfg, sc_of[str(p)], r)) for p, r in per_path]
    compare: dict[str, Any] = {}
    for label, r, fitted, unfitted in replays:
        compare[f"fitted: {label}"] = figures(r, fitted)
        compare[f"config: {label}"] = figures(r, unfitted)
    sha = _sha(records)
    head = head_lines("the run " + ", ".join(str(p) for p in paths), sha, "run_sha256",
                      ident.edges, __version__)
    run_doc = {"window_periods": args.window, "records": [str(r.source) for r in records],
               "scenarios": [s.name for s in scenarios], "compare": compare}

    plots = {RUN_FIGURES[0]: lambda: residual_figure(ident, "run", CHAMBER_RESIDUAL),
               RUN_FIGURES[1]: lambda: compare_figure(ident, replays)}
    written, doc = ci.write_outputs(out, ident, head, cfg_path,
                                    {"kind": "run", "path": ", ".join(map(str, paths)),
                                     "sha256": sha}, plots, run=run_doc)
    ui.show(ci.models_table(ident), ci.estimates_table(ident),
            ci.residuals_table(ident, "residuals of the chamber flows (fit - measured) / the "
                                      "largest chamber flow, per window; rms without the "
                                      "flagged windows"), compare_table(compare))
    ui.files(written, title="ehss identify --run " + " ".join(map(str, paths)))
    ui.emit(doc)
    return 0


def _has_dbc(p: Path) -> bool:
    return (_folder(p) / "ehss.dbc").is_file()

