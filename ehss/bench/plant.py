"""Benchmark of the simulated plant: real-time factor (simulated s per wall s, one core).

Measured on ``sine-heavy-load`` at the configured integrator step (``plant.step_s``, the step
the convergence test accepts): the plant alone replaying the valve commands of a recorded
closed-loop run (C inner loop and the numpy reference), and the whole closed loop (controller
+ sensors + plant + recording) with each controller available. Not a test: nothing is asserted.
"""

from __future__ import annotations

import time

from rich.text import Text

from ehss.config import Config
from ehss.config.resources import example_config
from ehss.config.tables import table

from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.controllers import make_controller
from ehss.hil.sim.plant import Plant
from ehss.hil.sim.scenarios import load as load_scenario

from .result import Result


def _plant_rtf(cfg: Config, sc: object, commands: list[float], backend: str) -> float:
    T = cfg.controller.sample_period_s
    plant = Plant(cfg, sc, backend=backend)  # type: ignore[arg-type]
    t0 = time.perf_counter()
    for u in commands:
        plant.step(u, T)
        plant.measure()
    return len(commands) * T / (time.perf_counter() - t0)


def bench(cfg: Config) -> Result:
    """Run the plant benchmark: the real-time factors and their table."""
    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    T = cfg.controller.sample_period_s
    rec = simulate(cfg, sc, controller="double", compensator=True)
    cmds = [float(u) for u in rec.columns["u_cmd"][:-1]]
    n_sub = Plant(cfg).substeps(T)
    rows = [("plant alone, C inner loop", _plant_rtf(cfg, sc, cmds, "c"))]
    short = cmds[: max(1, int(round(0.5 / T)))]
    rows.append(("plant alone, numpy reference", _plant_rtf(cfg, sc, short, "numpy")))
    kinds = ["double", "fixed"]
    for kind in kinds:
        ctrl = make_controller(cfg, kind)
        t0 = time.perf_counter()
        r = simulate(cfg, sc, compensator=True, ctrl=ctrl)
        wall = time.perf_counter() - t0
        sim_s = len(r.columns["t_s"]) * T + sc.settle_s
        rows.append((f"closed loop, {kind} controller", sim_s / wall))
    return Result([{"what": name, "realtime_factor": rtf} for name, rtf in rows], [
        table(("what", "simulated s / wall s"), [(name, f"{rtf:.1f}x") for name, rtf in rows],
              title=f"plant real-time factor, sine-heavy-load, RK4 step {cfg.plant.step_s:g} s "
                    f"({n_sub} per {T * 1e3:g} ms period), one core"),
        Text("target >= 5x, aim 20x (plant alone, C inner loop)")])


if __name__ == "__main__":  # pragma: no cover
    import sys

    from ehss.config import load

    print(bench(load(sys.argv[1] if len(sys.argv) > 1 else str(example_config()))).text(),
          end="")
