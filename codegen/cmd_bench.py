"""`ehss bench [--config CONFIG] [--only NAME ...]`: print the benchmark tables.

Benchmarks measure; they are never asserted in tests. Each area contributes a
``bench(cfg) -> str`` function; this command runs them in turn and prints their tables.
"""

from __future__ import annotations

import argparse
import importlib
import time

from .config import load
from .errors import EhssError

BENCHES: tuple[tuple[str, str], ...] = (
    ("ctrl", "codegen.bench_ctrl"),
    ("plant", "hil.bench_plant"),
    ("can", "hil.bench_can"),
    ("firmware", "codegen.bench_firmware"),
)


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="print the benchmark tables", description=__doc__)
    p.add_argument("--config", default="examples/bench.toml", help="bench config (TOML)")
    p.add_argument("--only", nargs="+", metavar="NAME", choices=[n for n, _ in BENCHES],
                   help="run only these benchmarks")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    cfg = load(args.config)
    names = args.only or [n for n, _ in BENCHES]
    for name, modname in BENCHES:
        if name not in names:
            continue
        mod = importlib.import_module(modname)
        t0 = time.perf_counter()
        try:
            text = mod.bench(cfg)
        except EhssError as e:
            raise EhssError(f"bench {name}: {e}") from e
        print(text)
        print(f"({name}: {time.perf_counter() - t0:.1f} s)\n", flush=True)
    return 0
