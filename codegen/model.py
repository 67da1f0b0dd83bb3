"""Double-precision physics: the project's single source of the orifice model and the compensator.

Everything is vectorised numpy (scalars work too) and in SI units. See
docs/math.md ("The orifice law", "The compensator in real numbers") for the derivation; the
symbols follow it.

Orifice flow with the laminar-turbulent transition (paper Eqs. 1-8): eliminating
C_d = C_dt sqrt(Re/(Re + R_c)) and Re = 2Q/(nu (w + x)) from Q = C_d w x sqrt(2 dp/rho) gives

    2 Q^2 + R_c (w + x) nu Q - 4 (C_dt w x)^2 dp / rho = 0,

whose positive root is taken in the cancellation-free form

    Q = 8 (C_dt w x)^2 |dp| / rho / (b + sqrt(b^2 + 32 (C_dt w x)^2 |dp| / rho)),  b = R_c (w+x) nu,

signed with dp (flow reverses with the drop). The expected flow (Eq. 9) is Q_exp = K_e x with
K_e = C_dt w sqrt((P_S - P_R)/rho). The compensator inverts Q(x', dp) = Q_exp(x) for x'; in the
dimensionless stable form (no 1/u term)

    u'' = ( a + sqrt( a^2 (1 + lambda^2 delta / 2) + 2 lambda mu delta a ) ) / (lambda delta),
    u'  = sign(u) min(u'', 1),

with a = |u|, delta = max(dp / (P_S - P_R), delta_min), lambda = 8 C_dt w sqrt((P_S-P_R)/rho)
/ (R_c nu) and mu = w / L. The paper's Eq. 14 (:func:`compensate_eq14`) is kept as a check.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ehss.config import PLANT_EDGES, Config
from .oil import design_nu, nu_at

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Orifice:
    """Parameters of one metering edge (and of the oil through it)."""

    C_dt: float
    R_c: float
    nu: float
    rho: float
    w: float
    L: float


@dataclass(frozen=True)
class CompensatorParams:
    """What the compensator needs: the edge, the nominal drop and the delta clamp."""

    orifice: Orifice
    dp_nominal: float  # P_S - P_R, Pa
    delta_min: float

    @property
    def lam(self) -> float:
        o = self.orifice
        return 8.0 * o.C_dt * o.w * np.sqrt(self.dp_nominal / o.rho) / (o.R_c * o.nu)

    @property
    def mu(self) -> float:
        return self.orifice.w / self.orifice.L

    @property
    def K_e(self) -> float:
        o = self.orifice
        return o.C_dt * o.w * float(np.sqrt(self.dp_nominal / o.rho))


COMPENSATED_EDGES = ("pa", "at")   # the edge inverted for u >= 0 (P->A) and for u < 0 (A->T)


def orifice_from_config(cfg: Config, *, edge: str = "pa", temp_c: float | None = None
                        ) -> Orifice:
    """The controller's model of one compensated edge (``"pa"`` or ``"at"``) with the oil at
    ``temp_c`` (default: ``oil.temperature_c``, the fixed design's)."""
    v, oil = cfg.valve, cfg.oil
    e = getattr(v, edge)
    nu = design_nu(oil) if temp_c is None else float(nu_at(oil, temp_c))
    return Orifice(C_dt=e.C_dt or v.C_dt, R_c=e.R_c or v.R_c, nu=nu, rho=oil.rho, w=v.w,
                   L=v.L)


@dataclass(frozen=True)
class PlantEdgeParams:
    """One metering edge of the simulated valve, every "as the plant's" resolved."""

    law: str          # "paper", "pcr" or "table"
    C_dt: float
    R_c: float
    p_cr: float       # Pa, law pcr
    underlap: float   # fraction of L, negative for an overlap
    leakage: float    # m^3/(s Pa)


def plant_edges(cfg: Config) -> dict[str, PlantEdgeParams]:
    """The plant's four edges ("pa", "at", "pb", "bt") with their effective parameters."""
    p, v = cfg.plant, cfg.valve
    out = {}
    for name in PLANT_EDGES:
        e = getattr(p, name)
        out[name] = PlantEdgeParams(law=e.law or p.law, C_dt=e.C_dt or p.C_dt or v.C_dt,
                                    R_c=e.R_c or p.R_c or v.R_c, p_cr=e.p_cr_pa or p.p_cr_pa,
                                    underlap=e.underlap or p.underlap,
                                    leakage=e.leakage_m3_s_pa)
    return out


def plant_orifice(cfg: Config, edge: str, temp_c: float | None = None) -> Orifice:
    """The plant's orifice of one edge (law paper; pcr uses its C_dt, w, rho too) with the
    plant's oil at ``temp_c`` (default ``oil.temperature_c``; ``plant.nu_m2_s`` overrides
    the law)."""
    p, v, oil = cfg.plant, cfg.valve, cfg.oil
    e = plant_edges(cfg)[edge]
    nu = p.nu or (design_nu(oil) if temp_c is None else float(nu_at(oil, temp_c)))
    return Orifice(C_dt=e.C_dt, R_c=e.R_c, nu=nu, rho=p.rho or oil.rho, w=p.w or v.w,
                   L=p.L or v.L)


def compensator_from_config(cfg: Config, delta_min: float | None = None, *, edge: str = "pa",
                            temp_c: float | None = None) -> CompensatorParams:
    """The compensator of one edge (each edge with its own K_e: the flow it passes is linear
    in u with that edge's turbulent gain) with the oil at ``temp_c``."""
    return CompensatorParams(orifice=orifice_from_config(cfg, edge=edge, temp_c=temp_c),
                             dp_nominal=cfg.supply.P_S - cfg.supply.P_R,
                             delta_min=cfg.controller.delta_min if delta_min is None
                             else delta_min)


def edge_opening(s: ArrayLike, underlap: float, sharp: bool) -> Array:
    """Opening of one edge as a fraction of L, for s the spool position (fraction of L)
    signed so that the edge opens as s grows (s for P->A and B->T, -s for A->T and P->B).

    An underlapped edge (underlap U > 0) is open by U at null when ``sharp`` and by U/2 when
    rounded (the hyperbola asymptotic to max(s, 0), see hil/sim/plant.py); an overlapped one
    (U < 0) opens only once s passes |U|, the same for both shapes."""
    s = np.asarray(s, dtype=np.float64)
    if sharp or underlap < 0.0:
        return np.maximum(s + underlap, 0.0)
    return 0.5 * (np.sqrt(s * s + underlap * underlap) + s)


def orifice_flow(o: Orifice, x: ArrayLike, dp: ArrayLike) -> Array:
    """Signed flow (m^3/s) through an edge opened by x >= 0 (m) under the drop dp (Pa)."""
    x = np.asarray(x, dtype=np.float64)
    dp = np.asarray(dp, dtype=np.float64)
    if np.any(x < 0):
        raise ValueError("orifice_flow: opening x must be >= 0")
    b = o.R_c * (o.w + x) * o.nu
    k = 32.0 * (o.C_dt * o.w * x) ** 2 * np.abs(dp) / o.rho
    q = k / (4.0 * (b + np.sqrt(b * b + k)))  # = (sqrt(b^2 + k) - b) / 4, no cancellation
    return np.sign(dp) * q


def orifice_flow_pcr(o: Orifice, p_cr: float, x: ArrayLike, dp: ArrayLike) -> Array:
    """Signed flow (m^3/s) of the critical-pressure form of the laminar-turbulent orifice,
    q = C_dt w x sqrt(2 / rho) dp / (dp^2 + p_cr^2)^(1/4): laminar (linear in dp) well below
    p_cr, turbulent (sqrt) well above it."""
    x = np.asarray(x, dtype=np.float64)
    dp = np.asarray(dp, dtype=np.float64)
    if np.any(x < 0):
        raise ValueError("orifice_flow_pcr: opening x must be >= 0")
    return o.C_dt * o.w * x * np.sqrt(2.0 / o.rho) * dp / (dp * dp + p_cr * p_cr) ** 0.25


def discharge_coefficient(o: Orifice, x: ArrayLike, dp: ArrayLike) -> Array:
    """C_d = Q / (w x sqrt(2 |dp| / rho)) of the laminar-turbulent model (paper Eq. 15).

    Where x or dp is 0 the limit is 0 (fully laminar)."""
    x = np.asarray(x, dtype=np.float64)
    dp = np.abs(np.asarray(dp, dtype=np.float64))
    q = np.abs(orifice_flow(o, x, dp))
    den = o.w * x * np.sqrt(2.0 * dp / o.rho)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, q / np.where(den > 0, den, 1.0), 0.0)


def expected_flow(p: CompensatorParams, u: ArrayLike) -> Array:
    """Q_exp = K_e u L (m^3/s) for the demanded opening u (fraction of L, signed)."""
    return p.K_e * np.asarray(u, dtype=np.float64) * p.orifice.L


def active_drop(u: ArrayLike, p1: ArrayLike, ps: ArrayLike, pr: ArrayLike) -> Array:
    """Drop across the active edge (Pa): P_S - P_1 for u >= 0 (P->A), P_1 - P_R for u < 0."""
    u = np.asarray(u, dtype=np.float64)
    return np.where(u >= 0, np.asarray(ps, dtype=np.float64) - np.asarray(p1, dtype=np.float64),
                    np.asarray(p1, dtype=np.float64) - np.asarray(pr, dtype=np.float64))


def compensate_unsat(p: CompensatorParams, a: ArrayLike, delta: ArrayLike) -> Array:
    """u'' of the stable form for a = |u| >= 0 and a clamped delta > 0 (not saturated)."""
    a = np.asarray(a, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    lam, mu = p.lam, p.mu
    return (a + np.sqrt(a * a * (1.0 + lam * lam * delta / 2.0) + 2.0 * lam * mu * delta * a)) / (
        lam * delta)


def clamp_delta(p: CompensatorParams, dp: ArrayLike) -> Array:
    return np.maximum(np.asarray(dp, dtype=np.float64) / p.dp_nominal, p.delta_min)


def compensate(p: CompensatorParams, u: ArrayLike, dp: ArrayLike) -> Array:
    """Commanded opening u' = sign(u) min(u'', 1) for demand u in [-1, 1] and the active drop dp."""
    u = np.clip(np.asarray(u, dtype=np.float64), -1.0, 1.0)
    upp = compensate_unsat(p, np.abs(u), clamp_delta(p, dp))
    return np.sign(u) * np.minimum(upp, 1.0)


def compensate_pressures(p: CompensatorParams, u: ArrayLike, p1: ArrayLike, ps: ArrayLike,
                         pr: ArrayLike) -> Array:
    """The compensator fed with pressures (Pa), choosing the active edge from the sign of u."""
    return compensate(p, u, active_drop(u, p1, ps, pr))


def compensate_eq14(p: CompensatorParams, u: ArrayLike, delta: ArrayLike) -> Array:
    """The paper's Eq. 14 as printed (with its 1/u term), unsaturated, for 0 < u <= 1.

    u' = beta gamma / (8 alpha) (1 + sqrt(1 + 32 alpha^2/gamma^2 + 16 alpha/(gamma beta)
    w/x_vmax / u)) u, alpha = C_dt w sqrt(dp/rho), beta = sqrt((P_S - P_R)/dp), gamma = R_c nu.
    Used only to check the stable form.
    """
    o = p.orifice
    u = np.asarray(u, dtype=np.float64)
    dp = np.asarray(delta, dtype=np.float64) * p.dp_nominal
    alpha = o.C_dt * o.w * np.sqrt(dp / o.rho)
    beta = np.sqrt(p.dp_nominal / dp)
    gamma = o.R_c * o.nu
    root = np.sqrt(1.0 + 32.0 * alpha ** 2 / gamma ** 2
                   + 16.0 * alpha / (gamma * beta) * (o.w / o.L) / u)
    return beta * gamma / (8.0 * alpha) * (1.0 + root) * u
