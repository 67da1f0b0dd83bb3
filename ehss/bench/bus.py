"""Bus benchmark (not a test): the bus load and worst-case response times of every bundled
example config's CAN set (``ehss generate``'s table, one per config), and what packing and
unpacking its frames costs in the generated C (ns per call on this host, through cffi).

Run alone: ``python -m ehss.bench.bus``.
"""

from __future__ import annotations

import random
import sys
import time
from typing import Any

from rich.console import RenderableType

from ehss import config
from ehss.codegen import bus_check, bus_load, dbc
from ehss.codegen.build import Flavor, build
from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.config.resources import package_dir
from ehss.config.tables import plain, table

from .result import Result

CALLS = 20_000      # pack/unpack calls timed per message


def example_configs() -> list[tuple[str, Config]]:
    """(file name, config) of every bundled example."""
    return [(p.name, config.load(p))
            for p in sorted(package_dir("ehss.examples").glob("*.toml"))]


def load_table(name: str, cfg: Config) -> tuple[dict[str, Any], RenderableType]:
    entry = bus_load.manifest_entry(bus_check.check(cfg), cfg.can.max_bus_load)
    return entry, table(bus_load.TABLE_COLUMNS, bus_load.table_rows(entry),
                        title=f"{name}: {bus_load.title(entry)}", numeric_from=2)


def codec_cost(cfg: Config, calls: int = CALLS) -> list[dict[str, Any]]:
    """ns per pack and per unpack call of each message of ``cfg``'s generated ehss_can.c,
    called through cffi in a loop (the loop's own cost included: an upper bound)."""
    gen = generated_dir(cfg)
    mod = build([gen / "ehss_can.c"], [gen / "ehss_can.h"], Flavor())
    ffi, lib = mod.ffi, mod.lib
    rng = random.Random(5)
    rows = []
    for m in dbc.c_view(dbc.load_dbc(dbc.render_dbc(cfg))):
        src = ffi.new(f"ehss_can_{m.lname}_t *")
        for s in m.signals:
            lo, hi = int(s.lo_lit.strip("()u")), int(s.hi_lit.strip("()u"))
            setattr(src, s.member, rng.randint(lo, hi))
        n = m.length
        buf, alive = ffi.new(f"uint8_t[{n}]"), ffi.new("uint8_t *")
        pack, unpack = getattr(lib, f"ehss_can_{m.lname}_pack"), \
            getattr(lib, f"ehss_can_{m.lname}_unpack")
        t0 = time.perf_counter_ns()
        for k in range(calls):
            pack(buf, src, k % 15)
        t1 = time.perf_counter_ns()
        for _ in range(calls):
            unpack(src, alive, buf, n)
        t2 = time.perf_counter_ns()
        rows.append({"message": m.name, "bytes": n, "pack_ns": (t1 - t0) / calls,
                     "unpack_ns": (t2 - t1) / calls})
    return rows


def bench(cfg: Config) -> Result:
    """The load table of every example config, then the codec cost of ``cfg``'s frames."""
    data: dict[str, Any] = {"load": {}, "codec": {}}
    tables: list[RenderableType] = []
    for name, c in example_configs():
        entry, t = load_table(name, c)
        data["load"][name] = entry
        tables.append(t)
    rows = codec_cost(cfg)
    data["codec"][cfg.name] = rows
    tables.append(table(("message", "bytes", "pack ns", "unpack ns"),
                        [(r["message"], r["bytes"], f"{r['pack_ns']:.0f}",
                          f"{r['unpack_ns']:.0f}") for r in rows],
                        title=f"Generated pack/unpack of {cfg.name} ({CALLS} calls each, gcc "
                              "-O2 through cffi, the call's own cost included)"))
    return Result(data, tables)


if __name__ == "__main__":
    print(plain(*bench(config.load(package_dir("ehss.examples") / "bench.toml")).tables))
    sys.exit(0)
