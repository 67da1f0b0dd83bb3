"""ehss init DIR: start a new bench from the bundled example.

Writes DIR/bench.toml: every section a bench has, the paper's values in the ones a new bench
needs (the oil, valve, supply, cylinder, sensors, controller, and the simulated plant with its
default load cylinder), the optional ones commented out with their defaults, and above every
key what it is, its unit and its limits (from the config's own metadata, as docs/config.md);
its header points at docs/scenarios.md for what a run applies to the axis. To edit for the
user's own valve, cylinder, sensors and bus. An existing file is never overwritten; the file is
written whole or not at all (a failed write is one line naming it, exit code 1).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from ehss.config.errors import EhssError, IOFailure
from ehss.config.files import write_text

from .console import ui_of

FILES = ("bench.toml",)   # what init writes


def add_parser(sub: Any) -> None:
    p = sub.add_parser("init", help="write a commented example config for a new bench",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("dir", metavar="DIR", help="folder to write into (created if missing)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.dir)
    if out.exists() and not out.is_dir():
        raise EhssError(f"DIR {out}: exists and is not a folder")
    taken = [n for n in FILES if (out / n).exists()]
    if taken:
        raise EhssError(f"DIR {out}: {', '.join(taken)} already there; init never overwrites "
                        "(choose another folder or remove the file)")
    from ehss.codegen.reference import starter
    from ehss.config import load
    from ehss.config.resources import example_config

    text = starter(load(example_config()), FILES[0])
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise IOFailure(f"DIR {out}: cannot create it: {e.strerror or e}") from None
    try:
        write_text(out / FILES[0], text)
    except IOFailure:
        if made:
            shutil.rmtree(out, ignore_errors=True)
        raise
    ui = ui_of(args)
    written = [out / n for n in FILES]
    nxt = f"ehss generate {out / FILES[0]} -o {out / 'gen'}"
    ui.files(written)
    ui.show(f"next: {nxt}")
    ui.emit({"command": "init", "files": [str(p) for p in written], "next": nxt})
    return 0
