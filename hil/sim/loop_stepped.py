"""The rig without CAN: controller and plant in lockstep at the control period.

Every control period T (``controller.sample_period_s``) the plant's sensors are read and
quantised (:func:`ehss.hil.sim.sensors.sense`), the controller (:mod:`ehss.hil.sim.controllers`)
computes the valve command, and the plant integrates T with that command held. Both kinds of
controller see the same quantised sensors.

:func:`simulate` runs one scenario with one compensator setting and returns its
:class:`~ehss.hil.sim.records.Record`; nothing is written. A ``sine`` scenario is the P position
loop (:func:`simulate_sine`); a ``steady`` one the paper's valve test (:func:`simulate_steady`).
"""

from __future__ import annotations

import math

import numpy as np

from ehss.config import Config
from ehss.codegen.model import (compensate, compensator_from_config, discharge_coefficient,
                                expected_flow, orifice_flow, orifice_from_config,
                                plant_orifice)

from .controllers import Controller, make_controller
from .plant import Y, Plant
from .records import SINE_COLUMNS, STEADY_COLUMNS, Record, sine_summary, steady_summary
from .scenarios import Scenario
from .sensors import quantise, sense


def simulate_sine(cfg: Config, sc: Scenario, ctrl: Controller, comp: bool, *,
                  backend: str | None = None, step_s: float | None = None) -> Record:
    """Lockstep P loop against the plant for a sine scenario."""
    T = cfg.controller.sample_period_s
    plant = Plant(cfg, sc, backend=backend, step_s=step_s)
    ctrl.set_compensator(comp)
    lsb = cfg.sensors.position.lsb_m
    xmax = cfg.sensors.position.max_counts
    n_settle = int(round(sc.settle_s / T))
    n = int(round(sc.duration_s / T))
    cols = {k: np.empty(n + 1) for k in SINE_COLUMNS}
    for k in range(-n_settle, n + 1):
        t = k * T
        ref = sc.reference(t)
        m = plant.measure()
        c = sense(cfg, m.p1, m.p2, m.ps, m.pr, m.position)
        ctrl.set_oil_temp(m.temp_c)   # followed only where controller.oil_temp_schedule
        u, u_cmd = ctrl.step(quantise(ref, lsb, xmax), c)
        if k >= 0:
            row = (t, ref, m.position, ref - m.position, u, u_cmd, m.p1, m.p2, m.ps, m.pr,
                   (m.ps - m.p1) if u_cmd >= 0 else (m.p1 - m.pr), m.velocity, m.temp_c)
            for name, val in zip(SINE_COLUMNS, row):
                cols[name][k] = val
        if k < n:
            plant.step(u_cmd, T)
    summ = sine_summary(sc, comp, ctrl.name, cols)
    return Record(sc, comp, ctrl.name, cols, summ)


def _dp_for_flow(cfg: Config, x: float, q: float) -> float:
    """Inverse of the orifice flow in dp (Pa) for opening x and flow q >= 0 (plant's edge)."""
    o = plant_orifice(cfg, "pa")
    if x <= 0.0:
        return 0.0
    b = o.R_c * (o.w + x) * o.nu
    return o.rho * (2.0 * q * q + b * q) / (4.0 * (o.C_dt * o.w * x) ** 2)


def _steady_guess(cfg: Config, u_cmd: float, dp: float) -> tuple[float, float, float, float]:
    """Quasi-static estimate (p1, p2, v, F_ext) for the valve at u_cmd with drop dp across the
    active edge; a starting point that the bench's load trim then corrects."""
    o = plant_orifice(cfg, "pa")
    pl, cyl = cfg.plant, cfg.cylinder
    ps = pl.supply_pa or cfg.supply.P_S
    pr = cfg.supply.P_R
    x = (abs(u_cmd) + pl.underlap) * o.L
    q = float(orifice_flow(o, x, dp))
    if u_cmd >= 0:
        p1 = ps - dp
        v = q / cyl.area_a
        p2 = pr + _dp_for_flow(cfg, x, cyl.area_b * v)
    else:
        p1 = pr + dp
        v = -q / cyl.area_a
        p2 = ps - _dp_for_flow(cfg, x, cyl.area_b * abs(v))
    p2 = min(max(p2, 0.0), ps)
    f = cyl.area_a * p1 - cyl.area_b * p2 - pl.viscous_n_s_m * v - pl.coulomb_n * math.tanh(
        v / pl.coulomb_velocity_m_s)
    return p1, p2, v, f


def simulate_steady(cfg: Config, sc: Scenario, ctrl: Controller, comp: bool, *,
                    backend: str | None = None, step_s: float | None = None) -> Record:
    """The valve test: for each (input, drop), hold the (compensated) command while the bench
    trims the load force until the active edge sees the drop; flow = A_1 x mean velocity."""
    T = cfg.controller.sample_period_s
    cyl = cfg.cylinder
    cp = compensator_from_config(cfg)
    o = orifice_from_config(cfg)
    n_hold = int(round(sc.hold_s / T))
    n_meas = max(1, int(round(sc.measure_s / T)))
    ctrl.set_compensator(comp)
    rows: list[tuple[float, ...]] = []
    for dp_t in sc.dps_pa:
        for u in sc.inputs:
            plant = Plant(cfg, sc, backend=backend, step_s=step_s)
            plant.set_load(relief_extend_pa=0.0, relief_retract_pa=0.0)
            ucmd0 = float(compensate(cp, u, dp_t)) if comp else u
            p1, p2, v, f = _steady_guess(cfg, ucmd0, dp_t)
            # the guess ignores the load cylinder's charge pressure, which pushes too
            al1 = plant.params.AL1 - plant.params.AL2
            f -= al1 * plant.params.Pc
            plant.reset(y=sc.center_m, v=v, p1=p1, p2=p2, xv=ucmd0 * plant.params.L)
            plant.set_load(force_n=f)
            sgn = 1.0 if u >= 0 else -1.0
            # integral trim of the load: dF/dt = k (dp - dp_target), sign by direction;
            # dp_1/dF is about 1/A_1, so k A_1^-1 = 1/tau sets a tau of 0.05 s
            k_i = cyl.area_a / 0.05
            acc = np.zeros(4)
            for k in range(n_hold):
                m = plant.measure()
                c = sense(cfg, m.p1, m.p2, m.ps, m.pr, m.position)
                ctrl.set_oil_temp(m.temp_c)   # as in the sine: a reused controller follows
                u_cmd = ctrl.compensate(u, c)
                dp = (m.ps - m.p1) if u >= 0 else (m.p1 - m.pr)
                f += sgn * k_i * (dp - dp_t) * T
                plant.set_load(force_n=f)
                y0 = m.position
                plant.step(u_cmd, T)
                if k >= n_hold - n_meas:
                    acc += (plant.state[Y] - y0, dp, u_cmd, 1.0)
            v_mean = acc[0] / (acc[3] * T)
            q = cyl.area_a * v_mean
            dp_m = acc[1] / acc[3]
            ucmd_m = acc[2] / acc[3]
            q_exp = float(expected_flow(cp, u))
            # the valve's C_d at the opening it was commanded to (with the compensator on
            # that is larger than the demand), from the flow measured and from the model
            x = abs(ucmd_m) * o.L
            q_model = float(orifice_flow(o, x, dp_m)) * sgn
            cd = abs(q) / (o.w * x * math.sqrt(2.0 * dp_m / o.rho)) if dp_m > 0 else 0.0
            err = (q - q_exp) / q_exp * 100.0 if q_exp != 0 else 0.0
            rows.append((u, dp_t, dp_m, ucmd_m, q, q_exp, q_model, cd,
                         float(discharge_coefficient(o, x, dp_m)), err))
    arr = np.array(rows, dtype=np.float64)
    cols = {n: arr[:, i] for i, n in enumerate(STEADY_COLUMNS)}
    return Record(sc, comp, ctrl.name, cols, steady_summary(sc, comp, ctrl.name, cols))


def simulate(cfg: Config, sc: Scenario, *, controller: str = "fixed", compensator: bool,
             backend: str | None = None, step_s: float | None = None,
             ctrl: Controller | None = None) -> Record:
    """Run one scenario with one compensator setting; nothing is written. ``ctrl`` reuses a
    controller made by :func:`~ehss.hil.sim.controllers.make_controller` (``controller`` is then
    ignored)."""
    ctrl = ctrl or make_controller(cfg, controller)
    if sc.kind == "sine":
        return simulate_sine(cfg, sc, ctrl, compensator, backend=backend, step_s=step_s)
    return simulate_steady(cfg, sc, ctrl, compensator, backend=backend, step_s=step_s)
