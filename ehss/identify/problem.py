"""One robust least-squares problem over the laws of one or more edges, its confidence
intervals and its information criterion (docs/identify.md, "The fit").

The measured quantity y (a flow test's flows, or a chamber's flows averaged over windows of a
run) is modelled as

    y_model = A (sum over the edges e of sign_e q_e(z_e)) + offset

with q_e the law of edge e (:mod:`.edge_law`) at its points, A a linear map from the points to
the measured quantity (None: y is measured at the points themselves; a window average for a
run) and the residuals ``f = (y_model - y) / scale``. The free entries of the stacked z's are
fitted by ``scipy.optimize.least_squares`` (trf, within the ranges :func:`z_bounds`) in three
passes: Huber's loss with f_scale = F_SCALE_FIRST from each start (the best kept), which gives
a robust estimate of the noise sigma (1.4826 times the median absolute residual); Huber's loss
again with f_scale = 1.345 sigma; and from there Cauchy's loss with f_scale = 2.385 sigma.
Both constants give 95 % of least squares' efficiency under normal noise. Huber's loss is
convex (one minimum, found from anywhere) but an outlier still pulls with a bounded force;
Cauchy's redescends (a point far out pulls hardly at all), so the last pass, started at
Huber's minimum, leaves a few outliers out almost entirely.

Confidence intervals (95 %, Student t with n - p degrees of freedom, p the free parameters)
come from the Jacobian J of the residuals at the solution, with Huber's covariance of an
M-estimate:

    cov = s^2 (J^T J)^-1,  s^2 = sum(psi(f_i)^2) / (n - p) / mean(psi'(f_i))^2,

psi(f) = f / (1 + (f/c)^2), the Cauchy loss's influence function (c its f_scale): an outlier
adds little to s^2 and nothing to the mean slope. A held parameter is a constant of the fit:
the intervals are those of the free parameters given the held values.

The information criterion is Schwarz's (BIC) of the Cauchy likelihood of the residuals, its
scale c at its maximum-likelihood value:

    BIC = 2 min_c [ sum ln(1 + (f_i / c)^2) + n ln(pi c) ] + (p + 1) ln n.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, sparse, stats

from ehss import config as config_mod

from . import edge_law
from .edge_law import EdgeData

Array = NDArray[np.float64]
Loss = Literal["huber", "cauchy"]   # the robust losses of the fit's passes

F_SCALE_FIRST = 0.05          # the first pass's f_scale: 5 % of the flow
HUBER_K = 1.345               # f_scale / sigma of the Huber and Cauchy passes
CAUCHY_K = 2.385
MAD_TO_SIGMA = 1.4826         # the median absolute deviation of normal noise is 0.6745 sigma
CONFIDENCE = 0.95
MAX_NFEV = 100                # per pass: a law that does not fit creeps, one that does takes ~35
NZ = 4                        # entries of z per edge


def bounds(law: str) -> dict[str, tuple[float, float]]:
    """Each parameter's range for ``law``: the limits of its config field (PlantEdge, and
    ValveEdge where the compensator takes it too)."""
    def lim(cls: type, name: str) -> tuple[float, float]:
        m = next(f for f in dataclasses.fields(cls) if f.name == name).metadata
        return float(m["ge"]), float(m["le"])

    out = {}
    (a, b), (c, d) = lim(config_mod.PlantEdge, "C_dt"), lim(config_mod.ValveEdge, "C_dt")
    out["C_dt"] = (max(a, c), min(b, d))
    if law == "paper":
        (a, b), (c, d) = lim(config_mod.PlantEdge, "R_c"), lim(config_mod.ValveEdge, "R_c")
        out["R_c"] = (max(a, c), min(b, d))
    else:
        out["p_cr"] = lim(config_mod.PlantEdge, "p_cr_pa")
    out["underlap"] = lim(config_mod.PlantEdge, "underlap")
    out["leakage"] = lim(config_mod.PlantEdge, "leakage_m3_s_pa")
    return out


def z_bounds(law: str) -> tuple[Array, Array]:
    b = bounds(law)
    names = edge_law.params(law)
    return (edge_law.to_z(*(b[n][0] for n in names)), edge_law.to_z(*(b[n][1] for n in names)))


@dataclass(frozen=True)
class Term:
    """One edge in a problem: its points and how its flow enters the measured quantity."""

    edge: str                  # "PA", "AT", "PB", "BT"
    data: EdgeData
    sign: float = 1.0


class Problem:
    """The residuals and Jacobian of the module docstring over the free entries of z (the
    edges' vectors stacked, NZ entries each)."""

    def __init__(self, terms: Sequence[Term], y: Array, scale: Array, *,
                 A: sparse.csr_matrix | None = None, offset: Array | None = None,
                 relative: NDArray[np.bool_] | None = None) -> None:
        self.terms, self.y, self.scale, self.A = list(terms), y, scale, A
        self.offset = np.zeros_like(y) if offset is None else offset
        # the residuals the noise estimate uses (a flow test: the flows above its floor)
        self.relative = np.ones(len(y), dtype=bool) if relative is None else relative
        lo, hi = zip(*(z_bounds(t.data.law) for t in self.terms))
        self.lo, self.hi = np.concatenate(lo), np.concatenate(hi)

    @property
    def n(self) -> int:
        return len(self.y)

    def _map(self, v: Array) -> Array:
        return v if self.A is None else self.A @ v

    def predict(self, z: Array) -> Array:
        """The model of y at the full vector z."""
        q = sum(t.sign * edge_law.flow(t.data, z[NZ * i:NZ * i + NZ])
                for i, t in enumerate(self.terms))
        return self._map(np.asarray(q)) + self.offset

    def residuals(self, z: Array) -> Array:
        return (self.predict(z) - self.y) / self.scale

    def jac(self, z: Array) -> Array:
        """d residuals / d z (n x NZ per edge)."""
        cols = [t.sign * edge_law.jacobian(t.data, z[NZ * i:NZ * i + NZ])
                for i, t in enumerate(self.terms)]
        J = np.hstack(cols)
        return self._map(J) / self.scale[:, None]

    def solve(self, z0: Array, free: NDArray[np.bool_], loss: Loss, f_scale: float) -> Array:
        """The full z at the minimum of ``loss`` over the free entries, from z0."""
        z = z0.copy()

        def res(zf: Array) -> Array:
            z[free] = zf
            return self.residuals(z)

        def jac(zf: Array) -> Array:
            z[free] = zf
            return self.jac(z)[:, free]

        lo, hi = self.lo[free], self.hi[free]
        x0 = np.clip(z0[free], lo, hi)
        x = optimize.least_squares(res, x0, jac=jac, bounds=(lo, hi), method="trf", loss=loss,
                                   f_scale=f_scale, x_scale="jac", max_nfev=MAX_NFEV).x
        out = z0.copy()
        out[free] = x
        return out

    def huber_cost(self, z: Array, f_scale: float) -> float:
        """Huber's cost at z (to pick the best start)."""
        a = np.abs(self.residuals(z))
        return float(np.sum(np.where(a <= f_scale, 0.5 * a * a, f_scale * (a - 0.5 * f_scale))))

    def sigma(self, z: Array) -> float:
        """The robust noise estimate from the residuals the noise shows in."""
        f = self.residuals(z)
        return max(MAD_TO_SIGMA * float(np.median(np.abs(f[self.relative]))), 1e-9)


def robust_fit(prob: Problem, starts: Sequence[Array], free: NDArray[np.bool_]
               ) -> tuple[Array, float]:
    """The three passes of the module docstring: the full z and Cauchy's f_scale."""
    firsts = [prob.solve(z0, free, "huber", F_SCALE_FIRST) for z0 in starts]
    z = min(firsts, key=lambda x: prob.huber_cost(x, F_SCALE_FIRST))
    z = prob.solve(z, free, "huber", HUBER_K * prob.sigma(z))
    f_scale = CAUCHY_K * prob.sigma(z)
    return prob.solve(z, free, "cauchy", f_scale), f_scale


def _cauchy_psi(f: Array, c: float) -> tuple[Array, Array]:
    """Cauchy's influence psi(f) = f / (1 + (f/c)^2) and its slope psi'(f)."""
    u = (f / c) ** 2
    return f / (1.0 + u), (1.0 - u) / (1.0 + u) ** 2


def half_widths(prob: Problem, z: Array, free: NDArray[np.bool_], f_scale: float) -> Array:
    """Half-widths of the 95 % intervals of z's entries: inf where the data do not see a
    direction of z, 0 for a held entry."""
    out = np.zeros(len(z))
    p = int(free.sum())
    n = prob.n
    if p == 0:
        return out
    f = prob.residuals(z)
    J = prob.jac(z)[:, free]
    psi, dpsi = _cauchy_psi(f, f_scale)
    slope = float(np.mean(dpsi))
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    if not (slope > 0.0 and sv[0] > 0.0 and n > p):
        out[free] = np.inf
        return out
    s2 = float(np.sum(psi * psi)) / (n - p) / slope ** 2
    # (J^T J)^-1 = V diag(1/sv^2) V^T; a direction the data do not see (sv ~ 0) makes the
    # variance of every parameter in it huge rather than a division by zero
    var = np.sum((vt / np.maximum(sv, sv[0] * 1e-13)[:, None]) ** 2, axis=0)
    out[free] = stats.t.ppf(0.5 + CONFIDENCE / 2, n - p) * np.sqrt(s2 * var)
    return out


def bic(f: Array, p: int) -> float:
    """Schwarz's criterion of the residuals f under a Cauchy likelihood (module docstring)
    for a model of p free parameters (the scale is one more)."""
    n = len(f)
    a = np.abs(f)
    med = max(float(np.median(a)), 1e-12)

    def nll(log_c: float) -> float:
        c = float(np.exp(log_c))
        return float(np.sum(np.log1p((a / c) ** 2)) + n * np.log(np.pi * c))

    r = optimize.minimize_scalar(nll, bounds=(np.log(med) - 8.0, np.log(med) + 8.0),
                                 method="bounded", options={"xatol": 1e-6})
    return 2.0 * float(r.fun) + (p + 1) * float(np.log(n))
