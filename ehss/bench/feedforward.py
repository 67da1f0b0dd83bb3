"""The velocity feedforward: what it does in closed loop and what it costs on the cores.

:func:`bench` runs the paper's sine (``sine-heavy-load``) through the generated C loop
(:func:`ehss.hil.sim.loop_in_c.simulate_sine_c`) with the compensator off and on and
``controller.feedforward`` off and on, the config's plant for all four, and prints the errors
after the start-up side by side; then it builds the loop with the feedforward off and on for
Cortex-M0+, M3 and M4F and counts the instructions of ``ehss_loop_step`` in Unicorn over the
same loop-step sequence (:func:`ehss.firmware.vectors.step_vectors` with a moving reference),
with the longest path through each build's machine code. Printed, never asserted.

Run alone: ``python -m ehss.bench.feedforward [--config CONFIG]``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np
from rich.text import Text

from ehss.codegen.cache import cache_dir
from ehss.codegen.design import design
from ehss.codegen.host import HostController
from ehss.config import Config, from_dict, to_dict
from ehss.config.resources import example_config
from ehss.config.tables import table
from ehss.firmware.armrun import ArmRunner, loop_layout, summarize
from ehss.firmware.image import build
from ehss.firmware.targets import TARGETS
from ehss.firmware.toolchain import FirmwareError, check_toolchain
from ehss.firmware.vectors import step_vectors
from ehss.firmware.wcet import static_worst_case
from ehss.hil.sim.loop_in_c import simulate_sine_c
from ehss.hil.sim.scenarios import load as load_scenario

from .result import Result

SCENARIO = "sine-heavy-load"
CORES = ("cortex-m0plus", "cortex-m3", "cortex-m4f")
N_STEPS = 4000
OUT = cache_dir("bench") / "feedforward"


def with_feedforward(cfg: Config, on: bool) -> Config:
    """cfg with controller.feedforward on or off (everything else the same)."""
    doc = to_dict(cfg)
    doc["controller"]["feedforward"] = on
    return from_dict(doc)


def closed_loop(cfg: Config, scenario: str = SCENARIO) -> list[dict[str, Any]]:
    """The sine with the compensator off/on and the feedforward off/on: one row each."""
    sc = load_scenario(scenario, cfg.cylinder.stroke)
    rows = []
    for ff in (False, True):
        c = with_feedforward(cfg, ff)
        for comp in (False, True):
            run = simulate_sine_c(c, c, sc, comp)
            s = run.record.summary
            rows.append({"compensator": comp, "feedforward": ff,
                         "max_abs_error_after_startup_mm": s["max_abs_error_after_startup_mm"],
                         "rms_error_after_startup_mm": s["rms_error_after_startup_mm"],
                         "max_abs_error_mm": s["max_abs_error_mm"],
                         "faulted_periods": int(np.count_nonzero(run.faults))})
    return rows


def loop_steps(cfg: Config) -> np.ndarray:
    """The firmware bench's loop-step sequence, its first third a reference moving as the
    paper's sine does at the control period (so the feedforward acts)."""
    steps = step_vectors(cfg, N_STEPS)
    k = N_STEPS // 3
    T = cfg.controller.sample_period_s
    x = cfg.sensors.position
    mid = x.max_counts // 2
    amp = min(mid, round(5e-3 / x.lsb_m))
    steps["ref"][:k] = mid + np.round(amp * np.sin(2 * np.pi * 0.5 * T * np.arange(k)))
    return steps


def cost(cfg: Config, target: str) -> dict[str, Any]:
    """Instructions per ehss_loop_step on one core, the feedforward off and on."""
    out: dict[str, Any] = {"target": target}
    for ff in (False, True):
        c = with_feedforward(cfg, ff)
        res = build(c, target, OUT / f"{target}-{'on' if ff else 'off'}")
        layout, size = loop_layout(HostController(c).ffi)
        run = ArmRunner(res.test.elf, res.target)
        _o, counts, _f = run.loop_run(loop_steps(c), layout, size,
                                      np.ones(N_STEPS, dtype=np.uint8))
        out["on" if ff else "off"] = {"step": summarize(counts[1:]),
                                      "worst": static_worst_case(res.test.elf,
                                                                 "ehss_loop_step"),
                                      "core_flash": res.sizes["controller_core"]["flash"]}
    return out


def _fmt(s: tuple[int, float, int]) -> str:
    return f"{s[0]} / {s[1]:.1f} / {s[2]}"


def bench(cfg: Config) -> Result:
    """The closed-loop table and the cost table for ``cfg``."""
    rows = closed_loop(cfg)
    d = design(with_feedforward(cfg, True)).feedforward
    tables: list[Any] = [
        table(("compensator", "feedforward", "max err after start-up mm",
               "rms err after start-up mm", "max err mm", "faulted periods"),
              [("on" if r["compensator"] else "off", "on" if r["feedforward"] else "off",
                f"{r['max_abs_error_after_startup_mm']:.3f}",
                f"{r['rms_error_after_startup_mm']:.3f}", f"{r['max_abs_error_mm']:.3f}",
                r["faulted_periods"]) for r in rows],
              title=f"{SCENARIO} on {cfg.name}: the compensator and the velocity feedforward "
                    "(generated C loop, the config's plant)"),
        Text(f"feedforward gain: {d.gain_ext:.4g} Q15 LSB per position count of reference "
             f"change in one period extending, {d.gain_ret:.4g} retracting")]
    costs: list[dict[str, Any]] = []
    try:
        check_toolchain()
    except FirmwareError as e:     # the closed-loop table stands without the cores
        tables.append(Text(f"cost on the cores not measured: {e}"))
    else:
        costs = [cost(cfg, t) for t in CORES if t in TARGETS]
        tables += [Text(""), table(
            ("target", "loop step, off", "worst, off", "loop step, on", "worst, on",
             "mean +", "core flash off / on B"),
            [(c["target"], _fmt(c["off"]["step"]), c["off"]["worst"] or "-",
              _fmt(c["on"]["step"]), c["on"]["worst"] or "-",
              f"{c['on']['step'][1] - c['off']['step'][1]:.1f}",
              f"{c['off']['core_flash']} / {c['on']['core_flash']}") for c in costs],
            title=f"ehss_loop_step instructions (Unicorn, min / mean / max over {N_STEPS - 1:,} "
                  "steps; worst = the longest path through the machine code), controller."
                  "feedforward off and on")]
    return Result({"closed_loop": rows, "cost": costs}, tables)


def main(argv: list[str] | None = None) -> int:
    from ehss.config import load
    from ehss.config.errors import EhssError

    p = argparse.ArgumentParser(prog="python -m ehss.bench.feedforward",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--config", default=str(example_config()))
    a = p.parse_args(argv)
    try:
        print(bench(load(a.config)).text(), end="")
    except EhssError as e:
        print(f"ehss: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
