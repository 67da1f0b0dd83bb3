"""ehss generate CONFIG [-o DIR]: write the generated files for a bench config.

Writes the controller C (ehss_ctrl.c, ehss_ctrl.h), the same controller for a PLC in
Structured Text (ehss_ctrl.st) and as PLCopen XML (ehss_ctrl.xml), the CAN database ehss.dbc
with its C pack and unpack (ehss_can.c, ehss_can.h) and manifest.json into DIR, then the
provenance of the folder: config.toml (the validated config) and provenance.json (its sha256,
the generator version, the command line and every file written). Prints the bus load of the
CAN message set (docs/can.md, "Bus load"); a set that does not fit its bus is refused before
anything is written, one above can.max_bus_load is a warning.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ehss.config import load
from ehss.config.files import check_out_folder

from .console import ui_of
from .options import PROVENANCE_FILES, add_force_option, provenance, writable_out


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("generate", help="write the generated C, ST, PLCopen XML, DBC and manifest",
                       description=__doc__)
    p.add_argument("config", metavar="CONFIG", help="bench config (TOML)")
    p.add_argument("-o", "--out", metavar="DIR", default="build/gen",
                   help="output folder (default: build/gen)")
    add_force_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ehss.codegen import bus_load
    from ehss.codegen.generate import generate
    from ehss.codegen.writer import write_files
    from ehss.config.tables import table

    ui = ui_of(args)
    cfg = load(args.config)
    files = generate(cfg)  # every check runs before anything is written
    out = check_out_folder(Path(args.out), (*files, *PROVENANCE_FILES), force=args.force)
    out = write_files(files, writable_out(out))
    written = [out / name for name in files]
    written += provenance(args, out, cfg, written, can=True)
    load_entry = json.loads(files["manifest.json"])["can"]["bus_load"]
    ui.files(written, title=f"ehss generate {args.config}")
    ui.show(table(bus_load.TABLE_COLUMNS, bus_load.table_rows(load_entry),
                  title=bus_load.title(load_entry), numeric_from=2))
    ui.emit({"command": "generate", "config": str(args.config), "out": str(out),
             "files": [str(p) for p in written], "bus_load": load_entry})
    return 0
