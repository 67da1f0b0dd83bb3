"""The closed loop of a sine run in C end to end: the generated fixed-point controller and the
plant's C inner loop stepping together, one C call per run (hil/sim/loop_in_c.c).

It is :func:`ehss.hil.sim.loop_stepped.simulate_sine` with the ``"fixed"`` controller, step for
step and bit for bit (tests/test_closed_loop_c.py holds the two equal), without a Python call
per control period: what ``ehss sweep`` runs for each case. The controller is generated from
one config (``ctrl_cfg``), the plant, the sensors and the timing come from the run's config
(``cfg``); for a sweep the two differ in the plant only.

The controller's C, the plant's C and the loop are built into one cffi module per controller
config, once per process (:func:`loop_module`; the build on disk by :mod:`ehss.codegen.build`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ehss.codegen.build import Flavor, build
from ehss.codegen.cache import generated_dir
from ehss.config import Config, config_sha256
from ehss.config.resources import package_dir

from .plant import Plant
from .records import SINE_COLUMNS, Record, sine_summary
from .scenarios import Scenario

CONTROLLER = "fixed"    # the controller kind this loop is (ehss.hil.sim.controllers.KINDS)

_MODULES: dict[str, Any] = {}


def loop_module(ctrl_cfg: Config, flavor: Flavor = Flavor()) -> Any:
    """The cffi module of the generated controller for ``ctrl_cfg``, the plant and the loop
    (cached per process by the config's hash; ``flavor`` as :func:`ehss.codegen.build.build`)."""
    key = f"{config_sha256(ctrl_cfg)} {flavor!r}"
    if key not in _MODULES:
        gen, here = generated_dir(ctrl_cfg), package_dir("ehss.hil.sim")
        _MODULES[key] = build(
            [gen / "ehss_ctrl.c", here / "plant_core.c", here / "loop_in_c.c"],
            [gen / "ehss_ctrl.h", here / "plant_core.h", here / "plant_layout.h",
             here / "loop_in_c.h"], flavor)
    return _MODULES[key]


@dataclass(frozen=True)
class SineRun:
    """A run's record, and the controller's EHSS_FLAG_* and EHSS_FAULT_* of each recorded step
    (one per row of the record)."""

    record: Record
    flags: NDArray[np.uint8]
    faults: NDArray[np.uint8]


def simulate_sine_c(ctrl_cfg: Config, cfg: Config, sc: Scenario, comp: bool, *,
                    step_s: float | None = None, flavor: Flavor = Flavor()) -> SineRun:
    """The sine scenario's closed loop with the compensator on or off. A plant state that is
    not finite raises FloatingPointError naming the time."""
    mod = loop_module(ctrl_cfg, flavor)
    ffi, lib = mod.ffi, mod.lib
    T = cfg.controller.sample_period_s
    plant = Plant(cfg, sc, backend="c", step_s=step_s)
    params, table, state = plant.c_arrays()
    n = int(round(sc.duration_s / T))
    substeps = plant.substeps(T)
    pz, xz = cfg.sensors.pressure, cfg.sensors.position
    run = ffi.new("ehss_sine_run_t *", {
        "period_s": T, "step_s": T / substeps, "substeps": substeps,
        "n_settle": int(round(sc.settle_s / T)), "n_steps": n,
        "center_m": sc.center_m, "amplitude_m": sc.amplitude_m,
        "frequency_hz": sc.frequency_hz, "pos_lsb_m": xz.lsb_m,
        "pos_max_counts": float(xz.max_counts), "p_lsb_pa": pz.lsb_pa,
        "p_max_counts": float(pz.max_counts), "compensator_on": 1 if comp else 0,
        "follow_oil_temp": 1 if ctrl_cfg.controller.oil_temp_schedule else 0})
    rows = n + 1
    cols = np.empty((len(SINE_COLUMNS), rows))
    flags = np.zeros(rows, dtype=np.uint8)
    faults = np.zeros(rows, dtype=np.uint8)
    t_fail = ffi.new("double *")
    if lib.ehss_sine_run(run, params, table, state, ffi.from_buffer("double[]", cols),
                         ffi.from_buffer("unsigned char[]", flags),
                         ffi.from_buffer("unsigned char[]", faults), t_fail):
        raise FloatingPointError(f"non-finite plant state at t = {t_fail[0]:.4g} s")
    columns = dict(zip(SINE_COLUMNS, cols))
    rec = Record(sc, comp, CONTROLLER, columns, sine_summary(sc, comp, CONTROLLER, columns))
    return SineRun(rec, flags, faults)
