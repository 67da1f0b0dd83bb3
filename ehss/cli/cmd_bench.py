"""ehss bench [--config CONFIG] [--only NAME ...] [-o DIR]: print the benchmark tables.

Benchmarks measure; they are never asserted in tests. Each area (startup: the time a command
takes to start, ctrl, plc: the Structured Text's operations per call, plant, realtime, can, bus:
the load of every example config and the cost of its frames, firmware, compare: the
compensator against plants that are not its model, feedforward: the paper's sine with the
compensator and the velocity feedforward off and on and its cost on the cores, and sweep)
contributes a bench function returning its numbers and its tables (its module,
ehss.bench.NAME, is imported when it runs); this command runs them in turn, prints the tables
and writes bench.txt (the tables), bench.json (the numbers), config.toml and provenance.json
into DIR (default build/bench). DIR is checked before the first benchmark runs and made only
once they are done; one that holds files of those names ehss did not write (no
provenance.json) is refused unless --force.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.files import check_out_folder, make_folder, write_text
from ehss.config.tables import plain

from .console import jsonable, ui_of
from .options import (PROVENANCE_FILES, add_config_option, add_force_option, config_path,
                      load_config, provenance)

if TYPE_CHECKING:
    from ehss.bench.result import Result

DEFAULT_OUT = "build/bench"
FILES = ("bench.txt", "bench.json", *PROVENANCE_FILES)     # what it writes into DIR


def _bench(name: str) -> Any:
    """The module of a benchmark, imported now."""
    return importlib.import_module(f"ehss.bench.{name}")


# name -> the benchmark, called with the config and the path it came from (the start-up and
# CAN benchmarks hand the path to the processes they start)
BENCHES: dict[str, Callable[[Config, str], Result]] = {
    "startup": lambda cfg, path: _bench("startup").bench(cfg, config_path=path),
    "ctrl": lambda cfg, _path: _bench("ctrl").bench(cfg),
    "plc": lambda cfg, _path: _bench("plc").bench(cfg),
    "plant": lambda cfg, _path: _bench("plant").bench(cfg),
    "realtime": lambda cfg, _path: _bench("realtime").bench(cfg),
    "can": lambda cfg, path: _bench("can").bench(cfg, config_path=path),
    "bus": lambda cfg, _path: _bench("bus").bench(cfg),
    "canopen": lambda cfg, _path: _bench("canopen").bench(cfg),
    "firmware": lambda cfg, _path: _bench("firmware").bench(cfg),
    "compare": lambda cfg, _path: _bench("compare").bench(cfg),
    "feedforward": lambda cfg, _path: _bench("feedforward").bench(cfg),
    "sweep": lambda cfg, _path: _bench("sweep").bench(cfg),
}


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="print the benchmark tables", description=__doc__)
    add_config_option(p)
    p.add_argument("--only", nargs="+", metavar="NAME", choices=list(BENCHES),
                   help=f"run only these benchmarks ({', '.join(BENCHES)}; plant is the "
                        "quickest)")
    p.add_argument("-o", "--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT})")
    add_force_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from rich.text import Text

    ui = ui_of(args)
    path = config_path(args)
    cfg = load_config(args)
    out = check_out_folder(Path(args.out), FILES, force=args.force)    # made once they ran
    names = [n for n in BENCHES if not args.only or n in args.only]
    results: dict[str, dict[str, Any]] = {}
    text = []
    for i, name in enumerate(names):
        t0 = time.perf_counter()
        try:
            with ui.progress(f"bench {name} ({i + 1}/{len(names)})"):
                res = BENCHES[name](cfg, path)
        except EhssError as e:
            raise EhssError(f"bench {name}: {e}") from e
        seconds = time.perf_counter() - t0
        done = Text(f"({name}: {seconds:.1f} s)\n")
        ui.show(*res.tables, done)
        text.append(plain(*res.tables, done))
        results[name] = {"seconds": seconds, "data": res.data}
    doc = {"command": "bench", "config": path, "benches": results}
    make_folder(out)
    written = [write_text(out / "bench.txt", "".join(text)),
               write_text(out / "bench.json", json.dumps(doc, indent=2, default=jsonable) + "\n")]
    written += provenance(args, out, cfg, written)
    ui.files(written)
    ui.emit({**doc, "files": [str(p) for p in written]})
    return 0
