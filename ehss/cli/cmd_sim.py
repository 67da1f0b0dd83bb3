"""ehss sim SCENARIO [--config CONFIG] [--compensator on|off|both] [-o DIR]: closed loop, no CAN.

Runs a scenario of hil/sim/scenarios (or a scenario TOML file) against the simulated plant and
writes run.csv, summary.json and the PNG plots into DIR (default build/sim/SCENARIO); with
both, each run goes into comp-on/ and comp-off/ and the plots overlay them. Every folder also
gets config.toml and provenance.json. A sine run's table gives the max error after the
start-up (the first quarter period, ehss.hil.sim.records.startup_s) beside the max; a step's
its overshoot, rise, settling and steady-state error, a move's its errors while moving and at
the end of the moves (docs/scenarios.md).

Exit status: 0; 1 when the controller faulted in a run (the fault latches as in the control
task: the command is 0 from then on; one line on stderr names the fault and its first period,
the outputs are written all the same); 2 for bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from .console import ui_of
from ehss.config.files import check_out_folder, removed_if_left_empty

from .options import (RUN_FILES, RUN_FOLDERS, add_compensator_option, add_config_option,
                      add_force_option, check_plant_inputs, compensator_runs, load_config,
                      writable_out)
from .runs import fault_lines, runs_table, write_run_provenance


def add_parser(subparsers: Any) -> None:
    from ehss.hil.sim.controllers import KINDS
    from ehss.hil.sim.scenarios import available
    p = subparsers.add_parser(
        "sim", help="closed-loop simulation without CAN",
        description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("scenario", metavar="SCENARIO",
                   help=f"one of {', '.join(available())}, or a scenario .toml file")
    add_config_option(p)
    add_compensator_option(p)
    p.add_argument("--controller", default="fixed", choices=KINDS,
                   help="fixed (the generated C, default) or double (the model)")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default build/sim/SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    add_force_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ehss.hil.sim.records import startup_s
    from ehss.hil.sim.scenarios import load as load_scenario
    from ehss.hil.sim.run_scenario import run_many

    ui = ui_of(args)
    cfg = load_config(args)
    sc = load_scenario(args.scenario, cfg.cylinder.stroke)
    check_plant_inputs(cfg)
    out = check_out_folder(Path(args.out) if args.out else Path("build") / "sim" / sc.name,
                           RUN_FILES, force=args.force)
    runs = compensator_runs(args)
    with removed_if_left_empty(out, RUN_FOLDERS):    # a full disk leaves no empty folder
        writable_out(out)
        with ui.progress(f"simulating {sc.name} ({len(runs)} run{'s' * (len(runs) > 1)}, "
                         f"{args.controller} controller)"):
            _, info = run_many(cfg, sc, runs, controller=args.controller, out_dir=out,
                               plots=not args.no_plots)
        written = write_run_provenance(args, out, cfg, runs, plots=info["plots"])
    title = f"ehss sim {sc.name}: {sc.description}"
    if sc.kind == "sine":
        title += f"; start-up: the first {startup_s(sc):g} s"
    ui.show(runs_table(info["summaries"], title=title))
    ui.files(written)
    ui.emit({"command": "sim", "scenario": sc.name, "out": str(out),
             "runs": info["summaries"], "files": [str(p) for p in written]})
    lines = fault_lines(info["summaries"])
    for line in lines:
        print(f"ehss: {line}", file=sys.stderr)
    return 1 if lines else 0
