"""ehss bench [--config CONFIG] [--only NAME ...] [-o DIR]: print the benchmark tables.

Benchmarks measure; they are never asserted in tests. Each area (ctrl, plant, realtime, can, bus:
the load of every example config and the cost of its frames, firmware, compare: the compensator
against plants that are not its model, and sweep)
contributes a bench function returning its numbers and its tables; this command runs
them in turn, prints the tables and writes bench.txt (the tables), bench.json (the numbers),
config.toml and provenance.json into DIR (default build/bench).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any, Callable

from rich.text import Text

from ehss.bench import bus, can, compare, ctrl, firmware, plant, realtime, sweep
from ehss.bench.result import Result
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.tables import plain

from .console import jsonable, ui_of
from .options import add_config_option, config_path, load_config, provenance, writable_out

DEFAULT_OUT = "build/bench"

# name -> the benchmark, called with the config and the path it came from (the CAN benchmark
# hands the path to a run in the VM)
BENCHES: dict[str, Callable[[Config, str], Result]] = {
    "ctrl": lambda cfg, _path: ctrl.bench(cfg),
    "plant": lambda cfg, _path: plant.bench(cfg),
    "realtime": lambda cfg, _path: realtime.bench(cfg),
    "can": lambda cfg, path: can.bench(cfg, config_path=path),
    "bus": lambda cfg, _path: bus.bench(cfg),
    "firmware": lambda cfg, _path: firmware.bench(cfg),
    "compare": lambda cfg, _path: compare.bench(cfg),
    "sweep": lambda cfg, _path: sweep.bench(cfg),
}


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="print the benchmark tables", description=__doc__)
    add_config_option(p)
    p.add_argument("--only", nargs="+", metavar="NAME", choices=list(BENCHES),
                   help=f"run only these benchmarks ({', '.join(BENCHES)}; plant is the "
                        "quickest)")
    p.add_argument("-o", "--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT})")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    path = config_path(args)
    cfg = load_config(args)
    out = writable_out(Path(args.out))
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
    try:
        (out / "bench.txt").write_text("".join(text), encoding="utf-8")
        (out / "bench.json").write_text(json.dumps(doc, indent=2, default=jsonable) + "\n",
                                        encoding="utf-8")
    except OSError as e:
        raise EhssError(f"-o {out}: cannot write the tables: {e.strerror or e}") from None
    written = [out / "bench.txt", out / "bench.json"]
    written += provenance(args, out, cfg, written)
    ui.files(written)
    ui.emit({**doc, "files": [str(p) for p in written]})
    return 0
