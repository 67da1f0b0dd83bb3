"""CAN benchmarks (not tests): lockstep throughput and real-time latency, per bus, plant and node.

:func:`bench` returns the printed tables: on the host's default bus (python-can ``virtual``
unless vcan0 exists), for each plant (python, native) and controller node (python, native),
lockstep sine-heavy-load throughput (control periods per second of wall time) and 10 s of
real-time mode at the control rate (deadline misses, latency sensor pair out -> command in,
p50/p99/p99.9/max, send jitter; the native plant's wake-up lateness and overruns); then on
``socketcan:vcan0`` inside the VM (``hil/rig/vm/run.sh -- python -m ehss.bench.can --json``) when
the VM runner is there and ``EHSS_BENCH_VM`` is not 0: every combination again, the native
plant with the native node among them (raw CAN sockets both). The VM is emulated (qemu TCG):
its timings are not real time and are labelled so.

Run alone: ``python -m ehss.bench.can [--config CONFIG] [--realtime-s S] [--json]
[--only PLANT/NODE ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rich.console import Group, RenderableType
from rich.text import Text

from ehss.config import Config, load
from ehss.config.resources import example_config, package_dir
from ehss.config.tables import table as rows_table

from ehss.hil.rig.can_bus import default_bus
from ehss.hil.rig.prebuild import prebuild

from .result import Result


COMBOS = (("python", "python"), ("python", "native"), ("native", "python"),
          ("native", "native"))      # (plant, node)


def measure(cfg: Config, bus: str, *, realtime_s: float = 10.0, lockstep_s: float = 2.0,
            combos: tuple[tuple[str, str], ...] = COMBOS) -> list[dict[str, Any]]:
    from ehss.hil.rig import hil_run as hil
    from ehss.hil.sim.scenarios import load as load_scenario

    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    rows = []
    for plant, node in combos:
        with tempfile.TemporaryDirectory(prefix="ehss-bench-") as d:
            lock = sc.with_(periods=lockstep_s * sc.frequency_hz, settle_s=0.0)
            hil.run_hil(cfg, lock.with_(periods=0.05), bus=bus, node=node, plant=plant,
                        out_dir=d)  # warm
            t0 = time.perf_counter()
            r = hil.run_hil(cfg, lock, bus=bus, node=node, plant=plant, out_dir=d)
            wall = time.perf_counter() - t0
            steps = r.record.summary["steps"]
            rt = hil.run_hil(cfg, sc.with_(periods=realtime_s * sc.frequency_hz, settle_s=0.0),
                             bus=bus, node=node, plant=plant, mode="realtime", out_dir=d)
            s = rt.record.summary
            rows.append({"bus": bus, "plant": plant, "node": node, "lockstep_steps": steps,
                         "lockstep_periods_per_s": steps / wall,
                         "realtime_s": realtime_s, "realtime_periods": s["steps"],
                         "deadline_misses": s["deadline_misses"],
                         "latency_us_p50": s["latency_us_p50"],
                         "latency_us_p99": s["latency_us_p99"],
                         "latency_us_p99_9": s["latency_us_p99_9"],
                         "latency_us_max": rt.plant.get("latency_us_max"),
                         "jitter_us_p99": rt.plant.get("jitter_us_p99"),
                         "wakeup_late_us_p99": s["wakeup_late_us_p99"],
                         "overruns": s["overruns"], "plant_rt": s["plant_rt"],
                         "frames_lost": s["frames_lost"], "faults": s["faults"]})
    return rows


def table(rows: list[dict[str, Any]], title: str) -> RenderableType:
    def f(v: Any, fmt: str) -> str:
        return "-" if v is None else format(v, fmt)

    def sched(r: dict[str, Any]) -> str:
        rt = r.get("plant_rt")
        return "-" if not rt else str(rt.get("sched"))

    return Group(
        rows_table(("bus", "plant", "node", "lockstep /s", "RT periods", "misses", "lat p50",
                    "lat p99", "p99.9", "lat max", "jit p99", "wake p99", "overruns", "sched",
                    "faults"),
                   [(r["bus"], r.get("plant", "python"), r["node"],
                     f(r["lockstep_periods_per_s"], ".0f"), r["realtime_periods"],
                     r["deadline_misses"], f(r["latency_us_p50"], ".0f"),
                     f(r["latency_us_p99"], ".0f"), f(r.get("latency_us_p99_9"), ".0f"),
                     f(r["latency_us_max"], ".0f"), f(r["jitter_us_p99"], ".0f"),
                     f(r.get("wakeup_late_us_p99"), ".0f"), f(r.get("overruns"), "d"), sched(r),
                     str(r["faults"] or "-")) for r in rows],
                   title=title, numeric_from=3),
        Text("times in us; lockstep /s: control periods per wall second; wake p99, overruns, "
             "sched: the native plant's loop"))


def _vm_rows(config: Path, realtime_s: float) -> tuple[list[dict[str, Any]], str]:
    if os.environ.get("EHSS_BENCH_VM", "1") == "0":
        return [], "VM: skipped (EHSS_BENCH_VM=0)"
    prebuild(str(config))
    run = package_dir("ehss.hil.rig") / "vm" / "run.sh"
    t0 = time.perf_counter()
    r = subprocess.run(["bash", str(run), "--", sys.executable, "-m", "ehss.bench.can",
                        "--json", "--config", str(config), "--realtime-s", str(realtime_s)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    for line in reversed(r.stdout.splitlines()):
        if line.startswith("[{"):
            return json.loads(line), f"VM run: {wall:.0f} s wall including boot"
    return [], (f"VM: failed (exit {r.returncode}): "
                + " | ".join((r.stdout + r.stderr).strip().splitlines()[-5:]))


def bench(cfg: Config, *, config_path: str | Path = example_config(),
          realtime_s: float = 10.0) -> Result:
    """The CAN benchmark (host bus, then vcan0 in the VM): rows and tables."""
    bus = default_bus()
    host = measure(cfg, bus, realtime_s=realtime_s)
    out: list[RenderableType] = [
        table(host, f"CAN HIL on this host ({bus}; sine-heavy-load; real time {realtime_s:g} s "
                    f"at {1 / cfg.controller.sample_period_s:g} Hz)")]
    vm, note = _vm_rows(Path(config_path), realtime_s)
    if vm:
        out.append(table(vm, "CAN HIL in the VM: EMULATED (socketcan:vcan0, qemu TCG, 1 vCPU, "
                             "Python ~17x slower; not real-time numbers)"))
    out.append(Text(note))
    out.append(Text("latency: plant sends EHSS_Sensor/EHSS_Position -> EHSS_Command answering "
                    "them received by the plant; a miss: no command before the next period's "
                    "sensors"))
    return Result({"host": host, "vm": vm, "vm_note": note}, out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ehss.bench.can")
    ap.add_argument("--config", default=str(example_config()))
    ap.add_argument("--realtime-s", type=float, default=10.0)
    ap.add_argument("--json", action="store_true", help="only measure this machine's bus")
    ap.add_argument("--only", nargs="+", metavar="PLANT/NODE",
                    choices=[f"{p}/{n}" for p, n in COMBOS],
                    help="only these plant/node combinations (with --json)")
    a = ap.parse_args(argv)
    cfg = load(a.config)
    combos = tuple(tuple(c.split("/")) for c in a.only) if a.only else COMBOS
    if a.json:
        print(json.dumps(measure(cfg, default_bus(), realtime_s=a.realtime_s,
                                 combos=combos)))  # type: ignore[arg-type]
    else:
        print(bench(cfg, config_path=a.config, realtime_s=a.realtime_s).text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
