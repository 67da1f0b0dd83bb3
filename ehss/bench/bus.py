"""Bus benchmark (not a test): the bus load and worst-case response times of every bundled
example config's CAN set (``ehss generate``'s table, one per config), and what packing and
unpacking the frames costs in the generated C (ns per call in a C loop on this host): those of
the config benchmarked and of every CAN FD example (profile 5, up to 16-byte frames).

Run alone: ``python -m ehss.bench.bus``.
"""

from __future__ import annotations

import random
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from rich.console import RenderableType

from ehss import config
from ehss.codegen import bus_check, bus_load, dbc
from ehss.codegen.build import build_executable
from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.config.resources import package_dir
from ehss.config.tables import plain, table

from .result import Result

CALLS = 1_000_000   # pack/unpack calls timed per message


def example_configs() -> list[tuple[str, Config]]:
    """(file name, config) of every bundled example config (the examples' scenario files, with
    their top-level ``kind``, are no configs)."""
    out = []
    for p in sorted(package_dir("ehss.examples").glob("*.toml")):
        with p.open("rb") as f:
            if "kind" in tomllib.load(f):
                continue
        out.append((p.name, config.load(p)))
    return out


def load_table(name: str, cfg: Config) -> tuple[dict[str, Any], RenderableType]:
    entry = bus_load.manifest_entry(bus_check.check(cfg), cfg.can.max_bus_load)
    return entry, table(bus_load.TABLE_COLUMNS, bus_load.table_rows(entry),
                        title=f"{name}: {bus_load.title(entry)}", numeric_from=2)


def _timing_program(msgs: tuple[dbc.CMessage, ...], calls: int) -> str:
    """C that packs and unpacks each message ``calls`` times and prints ns per call."""
    rng = random.Random(5)
    out = ["#define _POSIX_C_SOURCE 199309L", "#include <stdio.h>", "#include <time.h>",
           '#include "ehss_can.h"', "",
           "static double now_ns(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);"
           " return (double)t.tv_sec * 1e9 + (double)t.tv_nsec; }", "",
           "int main(void) {", "    uint8_t buf[EHSS_CAN_FRAME_LEN], alive; uint32_t k;",
           "    volatile unsigned sink = 0u; double t0, t1, t2;"]
    for m in msgs:
        out.append("    {")
        out.append(f"        ehss_can_{m.lname}_t src, dst;")
        for s in m.signals:
            lo, hi = int(s.lo_lit.strip("()u")), int(s.hi_lit.strip("()u"))
            out.append(f"        src.{s.member} = ({s.ctype}){rng.randint(lo, hi)};")
        out += ["        t0 = now_ns();",
                f"        for (k = 0u; k < {calls}u; k++) {{",
                f"            ehss_can_{m.lname}_pack(buf, &src, (uint8_t)(k % 15u));",
                "            sink += buf[0];", "        }", "        t1 = now_ns();",
                f"        for (k = 0u; k < {calls}u; k++) {{",
                f"            sink += (unsigned)ehss_can_{m.lname}_unpack(&dst, &alive, buf, "
                f"(uint8_t)EHSS_CAN_{m.uname}_LEN);",
                "        }", "        t2 = now_ns();",
                f'        printf("{m.name} {m.length} %.1f %.1f\\n", (t1 - t0) / {calls}.0, '
                f"(t2 - t1) / {calls}.0);", "    }"]
    out += ["    return (int)(sink & 0u);", "}"]
    return "\n".join(out) + "\n"


def codec_cost(cfg: Config, calls: int = CALLS) -> list[dict[str, Any]]:
    """ns per pack and per unpack call of each message of ``cfg``'s generated ehss_can.c, in
    a C loop (gcc -O2, this host; the frame packed once is unpacked every time)."""
    gen = generated_dir(cfg)
    msgs = dbc.c_view(dbc.load_dbc(dbc.render_dbc(cfg)))
    with tempfile.TemporaryDirectory(prefix="ehss-bench-bus-") as tmp:
        main = Path(tmp) / "bus_cost.c"
        main.write_text(_timing_program(msgs, calls))
        exe = build_executable("bus_cost", [gen / "ehss_can.c", main], [gen / "ehss_can.h"],
                               ["-std=c99", "-O2"])
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        name, n, pack, unpack = line.split()
        rows.append({"message": name, "bytes": int(n), "pack_ns": float(pack),
                     "unpack_ns": float(unpack)})
    return rows


def bench(cfg: Config) -> Result:
    """The load table of every example config, then the codec cost of ``cfg``'s frames and of
    every CAN FD example's."""
    data: dict[str, Any] = {"load": {}, "codec": {}}
    tables: list[RenderableType] = []
    examples = example_configs()
    for name, c in examples:
        entry, t = load_table(name, c)
        data["load"][name] = entry
        tables.append(t)
    costed = [cfg, *(c for _, c in examples if c.can.fd and c != cfg)]
    for c in costed:
        rows = codec_cost(c)
        data["codec"][c.name] = rows
        kind = "CAN FD, E2E profile 5" if c.can.fd else "classic CAN, E2E profile 1"
        tables.append(table(("message", "bytes", "pack ns", "unpack ns"),
                            [(r["message"], r["bytes"], f"{r['pack_ns']:.0f}",
                              f"{r['unpack_ns']:.0f}") for r in rows],
                            title=f"Generated pack/unpack of {c.name} ({kind}; {CALLS} calls "
                                  "each in a C loop, gcc -O2, ns per call on this host)"))
    return Result(data, tables)


if __name__ == "__main__":
    print(plain(*bench(config.load(package_dir("ehss.examples") / "bench.toml")).tables))
    sys.exit(0)
