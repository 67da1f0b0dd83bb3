"""Real-time benchmarks of the plant (not tests: nothing is asserted).

:func:`bench` returns two tables:

* compute per period: the work of one control period (advance the plant one period, measure,
  quantise, pack the sensor pair) at 1 kHz and 10 kHz, as a fraction of the period. The native
  plant's is its own loop body run back to back (``ehss-plant --compute-bench``, SCHED_OTHER);
  the Python plant's is ``Plant.step`` + ``measure`` + ``sense`` + two ``Codec.encode_raw``,
  the body of :meth:`ehss.hil.rig.plant_on_bus.PlantNode.run_realtime`.
* wake-up lateness without CAN: the native loop (``--no-bus``: frames packed, sent nowhere)
  with SCHED_FIFO and with SCHED_OTHER, and the Python plant's real-time loop (on a virtual bus
  nobody else is on), all three at once for the same seconds on the same machine, so they see
  the same load. Lateness is wake-up time minus the period's start on the schedule; "late
  periods" are wake-ups a whole period or more late (the native loop skips and counts them as
  overruns; the Python loop catches them up).

Run alone: ``python -m ehss.bench.realtime [--config CONFIG] [--seconds S]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from typing import Any

from rich.console import Group, RenderableType
from rich.text import Text

from ehss.config import Config, load
from ehss.codegen.protocol import Codec
from ehss.config.resources import example_config
from ehss.config.tables import table

from ehss.hil.native import standalone
from ehss.hil.rig.can_bus import parse_bus
from ehss.hil.sim.plant import Plant
from ehss.hil.rig.plant_on_bus import PlantNode
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.hil.sim.sensors import sense

from .result import Result


def _python_compute(cfg: Config, period_s: float, periods: int) -> dict[str, float]:
    plant = Plant(cfg, load_scenario("sine-heavy-load", cfg.cylinder.stroke))
    codec = Codec(cfg)
    per: list[float] = []
    for k in range(periods):
        t0 = time.perf_counter()
        plant.step(0.02 * ((k % 200) / 100.0 - 1.0), period_s)
        m = plant.measure()
        c = sense(cfg, m.p1, m.p2, m.ps, m.pr, m.position)
        pressures = {"P_1": c.p1, "P_2": c.p2, "P_S": c.ps}
        rest = {"Position": c.position, "P_R": c.pr}
        if codec.fd:            # the whole input in one CAN FD frame
            codec.encode_raw("sensor", {**pressures, **rest}, alive=k % 15)
        else:
            codec.encode_raw("sensor", pressures, alive=k % 15)
            codec.encode_raw("position", rest, alive=k % 15)
        per.append((time.perf_counter() - t0) * 1e6)
    per.sort()
    return {"mean": sum(per) / len(per), "p99": per[int(0.99 * (len(per) - 1))],
            "max": per[-1]}


def compute_rows(cfg: Config, periods: int = 20000) -> list[dict[str, Any]]:
    rows = []
    for hz in (1000.0, 10000.0):
        T = 1.0 / hz
        n = Plant(cfg).substeps(T)
        nat = standalone.compute_bench(cfg, T, periods)
        rows.append({"plant": "native", "hz": hz, "substeps": n, "periods": periods,
                     "mean": nat["compute_us_mean"], "p99": nat["compute_us_p99"],
                     "max": nat["compute_us_max"], "period_us": T * 1e6})
        py = _python_compute(cfg, T, max(1000, periods // 10))
        rows.append({"plant": "python", "hz": hz, "substeps": n,
                     "periods": max(1000, periods // 10), **py, "period_us": T * 1e6})
    return rows


def compute_table(rows: list[dict[str, Any]]) -> RenderableType:
    return Group(
        table(("plant", "rate", "RK4 steps", "periods", "mean us", "p99 us", "max us", "mean/T",
               "p99/T", "max/T"),
              [(r["plant"], f"{r['hz'] / 1e3:g} kHz", r["substeps"], r["periods"],
                f"{r['mean']:.1f}", f"{r['p99']:.1f}", f"{r['max']:.1f}",
                f"{r['mean'] / r['period_us']:.1%}", f"{r['p99'] / r['period_us']:.1%}",
                f"{r['max'] / r['period_us']:.1%}") for r in rows],
              title=f"plant compute per control period (advance one period, measure, quantise, "
                    f"pack the sensor pair), RK4 step <= plant.step_s; this machine "
                    f"({os.cpu_count()} cores, shared)"),
        Text("native: ehss-plant --compute-bench (its loop body back to back, SCHED_OTHER; p99 "
             "from 1 us bins); python: PlantNode's loop body"))


def _python_loop(cfg: Config, seconds: float) -> dict[str, Any]:
    """The Python plant's real-time loop with no peer (its own virtual bus)."""
    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    node = PlantNode(cfg, sc, parse_bus("virtual:ehss-bench-loop"), peer_timeout_s=1e9)
    try:
        node.run_realtime(seconds)
    finally:
        node.close()
    T = cfg.controller.sample_period_s
    res = node.result()
    res["late_periods"] = sum(1 for w in node.wake_us if w >= T * 1e6)
    res["periods"] = len(node.wake_us)
    return res


def lateness_rows(cfg: Config, seconds: float = 10.0) -> list[dict[str, Any]]:
    """The three loops at once for ``seconds``; their wake-up lateness."""
    out: dict[str, dict[str, Any]] = {}

    def native(rt: bool) -> None:
        out["native-fifo" if rt else "native-other"] = standalone.free_run(cfg, seconds,
                                                                             rt=rt)

    ths = [threading.Thread(target=native, args=(rt,), daemon=True) for rt in (True, False)]
    for th in ths:
        th.start()
    out["python"] = _python_loop(cfg, seconds)
    for th in ths:
        th.join(timeout=seconds + 60.0)
    rows = []
    for name, label in (("native-fifo", "native, SCHED_FIFO + mlockall"),
                        ("native-other", "native, SCHED_OTHER (--no-rt)"),
                        ("python", "python (time.sleep)")):
        r = out.get(name)
        if r is None:
            continue
        if name == "python":
            periods, late = r["periods"], r["late_periods"]
        else:
            periods, late = r["steps"] + (r["overruns"] or 0), r["overruns"]
            if name == "native-fifo" and r["rt"] and r["rt"]["sched"] != "fifo":
                label = "native, SCHED_FIFO refused: SCHED_OTHER"
        rows.append({"loop": label, "periods": periods, "p50": r["wakeup_late_us_p50"],
                     "p99": r["wakeup_late_us_p99"], "p99_9": r["wakeup_late_us_p99_9"],
                     "max": r["wakeup_late_us_max"], "late": late})
    return rows


def lateness_table(rows: list[dict[str, Any]], seconds: float, hz: float) -> RenderableType:
    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.0f}"

    return Group(
        table(("loop", "periods", "p50 us", "p99 us", "p99.9 us", "max us", "late periods"),
              [(r["loop"], r["periods"], f(r["p50"]), f(r["p99"]), f(r["p99_9"]), f(r["max"]),
                r["late"]) for r in rows],
              title=f"wake-up lateness without CAN, {hz:g} Hz for {seconds:g} s, the three "
                    f"loops at once on this machine ({os.cpu_count()} cores, shared, load "
                    f"average {os.getloadavg()[0]:.1f})"),
        Text("lateness: wake-up minus the period's start on the schedule; late periods: woke a "
             "period or more late (native: skipped and counted, as ros2_control; python: "
             "caught up)"))


def bench(cfg: Config, *, seconds: float = 10.0, compute_periods: int = 20000) -> Result:
    """Both tables, and their rows."""
    hz = 1.0 / cfg.controller.sample_period_s
    compute, late = compute_rows(cfg, compute_periods), lateness_rows(cfg, seconds)
    return Result({"compute": compute, "lateness": late},
                  [compute_table(compute), Text(""), lateness_table(late, seconds, hz)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ehss.bench.realtime")
    ap.add_argument("--config", default=str(example_config()))
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args(argv)
    print(bench(load(a.config), seconds=a.seconds).text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
