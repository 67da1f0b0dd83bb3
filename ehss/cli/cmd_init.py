"""ehss init DIR: start a new bench from the bundled example.

Writes DIR/bench.toml, the paper's bench with a comment on every value, to edit for the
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
from ehss.config.resources import example_config

from .console import ui_of

FILES = ("bench.toml",)   # what init writes, from the bundled examples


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
    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise IOFailure(f"DIR {out}: cannot create it: {e.strerror or e}") from None
    try:
        for n in FILES:
            write_text(out / n, example_config(n).read_text(encoding="utf-8"))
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
