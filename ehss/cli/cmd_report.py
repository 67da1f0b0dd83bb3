"""ehss report CONFIG|RUN_DIR [-o FILE]: one self-contained HTML page of a config or a run.

For a CONFIG (TOML) everything is run now: the generated files with their sizes and hashes, the
Q format and proven range of every quantity, ``verify``, the paper's sine-heavy-load in closed
loop with the compensator off and on (plots embedded), the CAN message set, and the firmware
size, stack and cost tables (``--firmware-target``, default cortex-m3; ``--no-firmware`` skips
them; without the ARM cross toolchain on PATH the page says so there and a warning line on
stderr names what to install, the rest of the page is made). ``--runs DIR`` shows the
closed-loop runs already in DIR (e.g. ``ehss demo``'s, over CAN too) instead of a simulation
run now. The page opens with the verdict, the bench's figures, what the compensator does on
this bench and the plots; the paper's numbers are beside the runs only on the paper's bench
and scenario. For a RUN_DIR (an output folder of ``ehss demo``,
``generate``, ``sim``, ``hil`` or ``firmware``) the page shows what the folder holds; what it
lacks says "not run". An existing FILE is replaced only with ``--force``; nothing is written
(no folder made) when the command is refused.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from ehss.config.errors import EhssError

from .console import ui_of

DEFAULT_OUT = "build/report.html"
DEFAULT_TARGET = "cortex-m3"


def add_parser(sub: Any) -> None:
    from ehss.firmware.targets import TARGETS

    p = sub.add_parser("report", help="one self-contained HTML page of a config or a run folder",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("source", metavar="CONFIG|RUN_DIR",
                   help="a bench config (TOML): run everything; or an output folder of ehss "
                        "demo/generate/sim/hil/firmware: show what it holds")
    p.add_argument("-o", "--out", metavar="FILE", default=DEFAULT_OUT,
                   help=f"the HTML file to write (default {DEFAULT_OUT})")
    p.add_argument("--firmware-target", default=DEFAULT_TARGET, choices=[*TARGETS, "all"],
                   help=f"firmware target to build and measure for a CONFIG (default "
                        f"{DEFAULT_TARGET}; all: every target)")
    p.add_argument("--no-firmware", action="store_true",
                   help="leave out the firmware build and its tables")
    p.add_argument("--force", action="store_true",
                   help="replace FILE if it exists (without it an existing FILE is refused)")
    p.add_argument("--runs", metavar="RUN_DIR", default=None,
                   help="with a CONFIG: show the closed-loop runs of this folder (e.g. ehss "
                        "demo's, over CAN too) instead of running the simulation now")
    p.set_defaults(run=run)


def _command(args: argparse.Namespace) -> str:
    words = ["ehss", "report", args.source, "-o", args.out]
    if args.runs is not None:
        words += ["--runs", args.runs]
    if args.force:
        words.append("--force")
    if args.no_firmware:
        words.append("--no-firmware")
    elif args.firmware_target != DEFAULT_TARGET:
        words += ["--firmware-target", args.firmware_target]
    return shlex.join(words)


def run(args: argparse.Namespace) -> int:
    from ehss.config import load
    from ehss.firmware.targets import TARGETS
    from ehss.report.from_config import report_for_config
    from ehss.report.from_run_dir import report_for_run_dir
    from ehss.config.files import check_new_file
    from ehss.report.page import render_page, write_page

    source = Path(args.source)
    if not (source.is_dir() or source.is_file()):
        raise EhssError(f"{args.source}: neither a config file nor a run folder")
    runs = None if args.runs is None else Path(args.runs)
    if runs is not None and not (runs.is_dir() and source.is_file()):
        raise EhssError(f"--runs {args.runs}: give a run folder, and a CONFIG to report "
                        "(a RUN_DIR is shown as it is)")
    out = check_new_file(Path(args.out), force=args.force)
    date = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S")
    if source.is_dir():
        report = report_for_run_dir(source, command=_command(args), date=date)
    else:
        cfg = load(source)
        targets = ([] if args.no_firmware else
                   list(TARGETS) if args.firmware_target == "all" else [args.firmware_target])
        # generate, verify, the closed loop and the firmware: some 15-40 s
        with ui_of(args).progress(f"report of {source}: generate, verify, simulate, firmware"):
            report = report_for_config(str(source), cfg, command=_command(args), date=date,
                                       firmware_targets=targets, runs=runs)
    write_page(render_page(report), out)
    not_run = [s.title for s in report.sections if s.not_run]
    ui = ui_of(args)
    for line in report.lacking:     # what this machine lacks for the rest of the page
        if not ui.quiet:
            print(f"ehss: warning: {line}", file=sys.stderr)
    if ui.people:     # one line, unwrapped: the path to open and what the page lacks
        print(f"wrote {out}" + (f" (not run: {'; '.join(not_run)})" if not_run else ""))
    ui.emit({"command": "report", "out": str(out), "not_run": not_run})
    return 0
