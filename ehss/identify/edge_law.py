"""The laws one metering edge is fitted with, and their derivatives (docs/identify.md).

The plant's two parametric laminar-turbulent orifices (docs/plant.md, "Laws") at the edge's
opening, plus a laminar leakage:

    paper:  q = orifice_flow(Orifice(C_dt, R_c, nu, rho, w, L), L e(s, U), dp) + C_l dp
    pcr:    q = C_dt w L e(s, U) sqrt(2 / rho) dp / (dp^2 + p_cr^2)^(1/4)      + C_l dp

with e the edge opening (:func:`ehss.codegen.model.edge_opening`) for the spool position s
signed so that the edge opens as s grows, the shape of its underlap (sharp or rounded), U the
underlap (fraction of L, negative for an overlap) and nu the oil's viscosity at each point.
The flow is signed with dp (a negative drop reverses it). The fit works on the parameter
vector ``z = (C_dt, ln K, U, C_l / LEAK_UNIT)`` with K the law's laminar parameter (R_c or
p_cr): it spans decades (its confidence interval is a factor either way), and the leakage is
a number of order 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ehss.codegen.model import Orifice, edge_opening, orifice_flow

Array = NDArray[np.float64]

LAWS = ("paper", "pcr")
SHAPES = ("rounded", "sharp")
LAMINAR = {"paper": "R_c", "pcr": "p_cr"}      # the laminar parameter of each law
LEAK_UNIT = 1e-12      # m^3/(s Pa) per unit of z[3]
# the spool position signed so that the edge opens as it grows (the flow test's spool: P->A)
SPOOL_SIGN = {"PA": 1.0, "BT": 1.0, "AT": -1.0, "PB": -1.0}


def params(law: str) -> tuple[str, str, str, str]:
    """The names of z's entries for ``law``."""
    return ("C_dt", LAMINAR[law], "underlap", "leakage")


@dataclass(frozen=True)
class EdgeData:
    """What a law needs of one edge's points besides the parameters."""

    s: Array          # spool position signed for this edge, fraction of L
    dp: Array         # drop across the edge in its flow direction, Pa (signed)
    nu: Array         # viscosity at each point, m^2/s
    w: float
    L: float
    rho: float
    sharp: bool       # the underlap's edge shape
    law: str = "paper"

    @property
    def model(self) -> str:
        """The law and the edge shape, as the tables name them."""
        return f"{self.law}, {'sharp' if self.sharp else 'rounded'}"


def to_params(z: Array, law: str) -> dict[str, float]:
    """The parameters in their units from the fit's vector z."""
    return {"C_dt": float(z[0]), LAMINAR[law]: float(np.exp(z[1])), "underlap": float(z[2]),
            "leakage": float(z[3] * LEAK_UNIT)}


def to_z(C_dt: float, laminar: float, underlap: float, leakage: float) -> Array:
    return np.array([C_dt, np.log(laminar), underlap, leakage / LEAK_UNIT])


def z_entry(k: int, value: float) -> float:
    """Entry k of z for the parameter's value in its units."""
    return float(np.log(value)) if k == 1 else value / LEAK_UNIT if k == 3 else float(value)


def opening(d: EdgeData, U: float) -> Array:
    """The edge's opening as a fraction of L."""
    return edge_opening(d.s, U, d.sharp)


def flow(d: EdgeData, z: Array) -> Array:
    """Flow (m^3/s) through the edge at each point, signed with its drop."""
    C, K = float(z[0]), float(np.exp(z[1]))
    x = opening(d, float(z[2])) * d.L
    a = np.abs(d.dp)
    if d.law == "paper":
        # orifice_flow takes one viscosity, the points have one each: b scales with nu and k
        # with dp, so q(nu, dp) = nu q(1, dp / nu^2) (the same root, exactly)
        unit_nu = Orifice(C_dt=C, R_c=K, nu=1.0, rho=d.rho, w=d.w, L=d.L)
        q = d.nu * orifice_flow(unit_nu, x, a / (d.nu * d.nu))
    else:
        q = C * d.w * x * np.sqrt(2.0 / d.rho) * a / (a * a + K * K) ** 0.25
    return np.sign(d.dp) * q + z[3] * LEAK_UNIT * d.dp


def _de_dU(d: EdgeData, U: float) -> Array:
    """d opening / d U (fraction of L per fraction of L)."""
    if d.sharp or U < 0.0:
        return (d.s + U > 0.0).astype(np.float64)
    h = np.sqrt(d.s * d.s + U * U)
    return np.divide(0.5 * U, h, out=np.full_like(h, 0.5), where=h > 0.0)


def jacobian(d: EdgeData, z: Array) -> Array:
    """d flow / d z at each point (n x 4), analytic.

    paper: with b = R_c (w + x) nu, k = 32 (C_dt w x)^2 |dp| / rho and r = sqrt(b^2 + k), the
    orifice flow is q_o = (r - b) / 4, so dq_o/db = -q_o / r and dq_o/dk = 1 / (8 r).
    pcr: q_o = C_dt w x sqrt(2/rho) |dp| / g, g = (dp^2 + p_cr^2)^(1/4), so dq_o/d ln C_dt =
    q_o, dq_o/d ln p_cr = -q_o p_cr^2 / (2 (dp^2 + p_cr^2)) and dq_o/dx = q_o / x."""
    C, K, U = float(z[0]), float(np.exp(z[1])), float(z[2])
    sg = np.sign(d.dp)
    a = np.abs(d.dp)
    x = opening(d, U) * d.L
    dx_dU = d.L * _de_dU(d, U)
    if d.law == "paper":
        b = K * (d.w + x) * d.nu
        k = 32.0 * (C * d.w * x) ** 2 * a / d.rho
        r = np.sqrt(b * b + k)
        qo = k / (4.0 * (r + b))
        dq_db = -qo / np.where(r > 0.0, r, 1.0)
        dq_dk = 1.0 / (8.0 * np.where(r > 0.0, r, np.inf))
        dk_dx = 64.0 * (C * d.w) ** 2 * x * a / d.rho
        cols = (dq_dk * 2.0 * k / C, dq_db * b, (dq_db * K * d.nu + dq_dk * dk_dx) * dx_dU)
    else:
        g2 = a * a + K * K
        per_x = C * d.w * np.sqrt(2.0 / d.rho) * a / g2 ** 0.25
        qo = per_x * x
        cols = (qo / C, -qo * K * K / (2.0 * g2), per_x * dx_dU)
    return np.column_stack((sg * cols[0], sg * cols[1], sg * cols[2], LEAK_UNIT * d.dp))
