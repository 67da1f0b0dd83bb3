"""ehss firmware --target TARGET [--config CONFIG] [-o DIR]: flash-ready Cortex-M images.

Generates the C for the config, cross-compiles it with the firmware core and the Cortex-M port
under the strict warning flags, links .elf (and .hex, .bin, .map) and prints the size report
(text, data and bss per object, the controller core alone) and the worst-case stack of the
control task. With --target all every target is built into DIR/TARGET. Each output folder also
gets config.toml and provenance.json; the objects are in DIR/obj.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ehss.config.files import check_out_folder

from .console import ui_of
from .options import (PROVENANCE_FILES, add_config_option, add_force_option, load_config,
                      provenance, writable_out)

DEFAULT_OUT = "build/firmware"
REPORTS = ("size.json", "size.txt", "stack.txt")   # beside the images (ehss.firmware.image)
# a file whose time stamp is this much before the build started is still the build's (file
# systems with coarse time stamps round down)
MTIME_SLACK_NS = 2_000_000_000


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from ehss.firmware.targets import TARGETS

    p = sub.add_parser("firmware", help="build Cortex-M images (.elf/.hex/.bin/.map, sizes)",
                       description=__doc__)
    p.add_argument("--target", required=True, metavar="TARGET", choices=[*TARGETS, "all"],
                   help=f"one of {', '.join(TARGETS)}, or all")
    add_config_option(p)
    p.add_argument("-o", "--out", metavar="DIR", default=None,
                   help=f"output folder (default {DEFAULT_OUT}/TARGET)")
    add_force_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ehss.firmware.image import build
    from ehss.firmware.size import size_tables
    from ehss.firmware.stack import stack_tables
    from ehss.firmware.targets import TARGETS, check_config, target

    ui = ui_of(args)
    names = list(TARGETS) if args.target == "all" else [args.target]
    cfg = load_config(args)
    for n in names:                   # a config a target cannot carry, before anything is made
        check_config(cfg, target(n))
    if args.out is None:
        outs = [Path(DEFAULT_OUT) / n for n in names]
    else:
        outs = [Path(args.out) / n for n in names] if len(names) > 1 else [Path(args.out)]
    for out in outs:                  # every folder checked before anything is built
        check_out_folder(out, (*PROVENANCE_FILES, *REPORTS), force=args.force)
    for out in outs:
        writable_out(out)
    built = []
    with ui.progress("building firmware", total=len(names)) as advance:
        for n, out in zip(names, outs):
            advance(0, description=f"building firmware for {n}")
            since = time.time_ns() - MTIME_SLACK_NS
            res = build(cfg, n, out)
            # the images, linker scripts, maps and reports (the objects stay in obj/)
            files = sorted(p for p in out.iterdir()
                           if p.is_file() and p.stat().st_mtime_ns >= since)
            files += provenance(args, out, cfg, files)
            built.append((res, files))
            advance()
    for res, files in built:
        ui.show(*size_tables(res.sizes, res.target, res.settings), "",
                *stack_tables(res.stack, res.target, res.settings))
        ui.files(files)
    ui.emit({"command": "firmware", "targets": [
        {"target": res.target.name, "out": str(res.out_dir), "size": res.sizes,
         "stack": res.stack, "files": [str(p) for p in files]} for res, files in built]})
    return 0
