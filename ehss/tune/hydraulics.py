"""The axis's hydraulics as a tuning rule needs them (docs/tune.md).

* The hydraulic natural frequency at piston position y, valve closed (Merritt's oil-column
  stiffness of both chambers against the moving mass; :meth:`PlantParams.natural_frequency`)::

      w_h(y)^2 = beta / M (A_1^2 / V_1(y) + A_2^2 / V_2(y))

  over the stroke on a grid of :data:`GRID` positions; its lowest value is the worst position.
* Its damping ratio zeta_h there: the eigenvalues of the plant linearised about rest with the
  spool at null (its chambers at the pressures where the null valve passes no flow into A and
  the piston forces balance), from the plant's own valve law (the edges' underlap and leakage
  give the flow-pressure coefficient), the cylinder's internal leakage and its viscous friction.
  The plant's Coulomb friction is left out: it damps small motions strongly in the model
  (its tanh is steep) but less and less as the motion grows, so no rule should lean on it.
* The valve's natural frequency w_v = 2 pi ``plant.spool_freq_hz``.
* The loop's velocity gain: with the compensator the valve passes the expected flow
  Q = K_e u x_max whatever the drop (docs/math.md), so the piston runs at
  v = K_e x_max u / A_1 and the P loop u = K_p e closes with::

      K_v = K_p K_e x_max / A_1      (1/s)

  (without the compensator the same at the design drop, (P_S - P_R) / 2 across each edge).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehss.codegen.model import compensator_from_config, expected_flow
from ehss.config import Config
from ehss.hil.sim.plant import PlantParams, valve_flows

GRID = 401          # positions over the stroke, ends included


@dataclass(frozen=True)
class Hydraulics:
    """What the rule uses: w_h at its lowest over the stroke and where, zeta_h there, w_v, and
    the flow gain K_q = K_e x_max (m^3/s per unit command) with the area A_1."""

    w_h: float          # rad/s, the lowest over the stroke
    y_worst_m: float    # where
    w_h_max: float      # rad/s, the highest over the stroke
    zeta_h: float       # damping ratio at y_worst (no Coulomb friction)
    w_v: float          # rad/s, the valve
    k_q: float          # m^3/s per unit command
    area_a: float       # m^2

    def k_v(self, k_p: float) -> float:
        """The velocity gain (1/s) of the loop with position gain k_p (1/m)."""
        return k_p * self.k_q / self.area_a

    def k_p(self, k_v: float) -> float:
        """The position gain (1/m) that gives the velocity gain k_v (1/s)."""
        return k_v * self.area_a / self.k_q


def _rest_pressures(pp: PlantParams) -> tuple[float, float]:
    """P_1, P_2 at rest with the spool at null: the forces balance (A_1 P_1 = A_2 P_2) and the
    null valve passes no flow into A (bisection: that flow falls as P_1 rises)."""
    ratio = pp.A1 / pp.A2
    lo, hi = pp.P_R, min(pp.P_S, pp.P_S / ratio)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        qa, _ = valve_flows(pp, 0.0, mid, mid * ratio)
        if float(qa) > 0.0:
            lo = mid
        else:
            hi = mid
    return lo, lo * ratio


def damping(pp: PlantParams, y: float) -> float:
    """zeta_h at position y: of the complex pair of the plant linearised about rest (see the
    module docstring); 1 where the linearisation has no complex pair (overdamped)."""
    v1, v2, _, _ = pp.volumes(y)
    p1, p2 = _rest_pressures(pp)

    def f(x: np.ndarray) -> np.ndarray:
        v, a, b = x
        qa, qb = valve_flows(pp, 0.0, a, b)
        return np.array([(pp.A1 * a - pp.A2 * b - pp.b * v) / pp.M,
                         pp.beta / v1 * (float(qa) - pp.A1 * v),
                         pp.beta / v2 * (float(qb) + pp.A2 * v)])

    x0 = np.array([0.0, p1, p2])
    h = np.array([1e-7, 1e-6 * pp.P_S, 1e-6 * pp.P_S])
    jac = np.empty((3, 3))
    for j in range(3):
        d = np.zeros(3)
        d[j] = h[j]
        jac[:, j] = (f(x0 + d) - f(x0 - d)) / (2.0 * h[j])
    pair = [e for e in np.linalg.eigvals(jac) if abs(e.imag) > 0.0]
    if not pair:
        return 1.0
    e = pair[0]
    return float(-e.real / abs(e))


def hydraulics(cfg: Config) -> Hydraulics:
    """The axis's hydraulics (see the module docstring)."""
    pp = PlantParams.from_config(cfg)
    ys = np.linspace(0.0, pp.stroke, GRID)
    wh = np.array([pp.natural_frequency(float(y)) for y in ys])
    i = int(np.argmin(wh))
    y = float(ys[i])
    k_q = float(expected_flow(compensator_from_config(cfg), 1.0))
    return Hydraulics(w_h=float(wh[i]), y_worst_m=y, w_h_max=float(wh.max()),
                      zeta_h=damping(pp, y), w_v=2.0 * math.pi * cfg.plant.spool_freq_hz,
                      k_q=k_q, area_a=pp.A1)
