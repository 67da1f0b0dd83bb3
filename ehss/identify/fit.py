"""The robust least-squares fit of each edge of a flow test, its confidence intervals and
whether the data identify each parameter (docs/identify.md).

Per edge, :mod:`.edge_law` with the parameters C_dt, R_c, the underlap U and the leakage C_l is
fitted by ``scipy.optimize.least_squares`` (trf, within the limits the config allows those
fields, :func:`bounds`) to the relative residuals

    f_i = (q_model_i - q_i) / max(q_i, Q_FLOOR q_max),

in three passes from the config's values: Huber's loss with f_scale = F_SCALE_FIRST (from
several underlaps, the best kept), which gives a robust estimate of the noise sigma (1.4826
times the median absolute residual); Huber's loss again with f_scale = 1.345 sigma; and from
there Cauchy's loss with f_scale = 2.385 sigma. Both constants give 95 % of least squares'
efficiency under normal noise. Huber's loss is convex (one minimum, found from anywhere) but an
outlier still pulls with a bounded force; Cauchy's redescends (a point far out pulls hardly at
all), so the last pass, started at Huber's minimum, leaves a few outliers out almost entirely.
A point beyond OUTLIER_SIGMAS sigma of the final fit is flagged as an outlier.

Confidence intervals (95 %, Student t with n - p degrees of freedom) come from the Jacobian J
of the residuals at the solution, with Huber's covariance of an M-estimate:

    cov = s^2 (J^T J)^-1,  s^2 = sum(psi(f_i)^2) / (n - p) / mean(psi'(f_i))^2,

psi(f) = f rho'(f^2 / c^2) the final loss's influence function (c = f_scale): an outlier adds
little to s^2 and nothing to the mean slope.

Identifiability, per parameter: its interval (clipped to the range) is narrow: the upper end
at most MAX_CI_RATIO times the lower end for C_dt, MAX_CI_RATIO_R_C times for R_c, for the
underlap a half-width of at most UNDERLAP_HALF_WIDTH_MAX (fraction of x_max) and at least
MIN_NEAR_NULL points within NEAR_NULL of null (away from null the rounded edge's opening
hardly depends on the underlap, and the interval linearised at the kink of zero lap would
claim more than those points hold).
Too few points (MIN_POINTS) is an error too. An estimate at a limit of its range with a narrow
interval is not an error but a warning (:func:`misfits`): the data ask for a value beyond the
range, a law that does not describe the edge. Anything else is an
:class:`~ehss.config.errors.EhssError` naming the edge, the parameter and the points that
would identify it. The leakage is the exception: one the data cannot tell from 0 (its
interval reaches 0) is set to 0 and the others fitted again with it so; its interval is
still reported.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import optimize, stats

from ehss import config as config_mod
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.flowtest import EdgePoints, FlowTest
from ehss.codegen.model import plant_edges
from ehss.codegen.oil import design_nu, nu_at

from . import edge_law
from .edge_law import LEAK_UNIT, PARAMS, EdgeData
from .fitted import fitted_config
from .results import EdgeFit, Estimate, Identification

Loss = Literal["huber", "cauchy"]   # the robust losses of the fit's passes

__all__ = ["EdgeFit", "Estimate", "Identification", "identify", "fit_edge", "bounds",
           "misfits"]

Array = NDArray[np.float64]

Q_FLOOR = 1e-4                # relative residuals below this fraction of the edge's max flow
F_SCALE_FIRST = 0.05          # the first pass's f_scale: 5 % of the flow
HUBER_K = 1.345               # f_scale / sigma of the Huber and Cauchy passes
CAUCHY_K = 2.385
MAD_TO_SIGMA = 1.4826         # the median absolute deviation of normal noise is 0.6745 sigma
OUTLIER_SIGMAS = 3.0          # a point is flagged beyond this many sigma
# normal noise puts 0.27 % of the points beyond 3 sigma: flagging more than this fraction
# says the law does not describe the edge (a systematic misfit), not a few bad readings
MISFIT_OUTLIER_FRACTION = 0.05
CONFIDENCE = 0.95
MAX_CI_RATIO = 3.0            # C_dt: upper end of the interval / lower end (its range: 10)
MAX_CI_RATIO_R_C = 10.0       # R_c: the same (its range: 1e5, one decade of five)
UNDERLAP_HALF_WIDTH_MAX = 0.02
MIN_POINTS = 10               # per edge: 4 parameters and at least 6 degrees of freedom
NEAR_NULL = 0.05              # the underlap needs MIN_NEAR_NULL points within +-this of null
MIN_NEAR_NULL = 3
UNDERLAP_STARTS = (-0.02, 0.0, 0.05)   # besides the config's: the fit starts from each

UNITS = {"C_dt": "", "R_c": "", "underlap": "fraction of x_max", "leakage": "m^3/(s Pa)"}
HINTS = {
    "C_dt": "points at large openings and high drops, where the flow is turbulent",
    "R_c": "points at small openings and low drops, where the flow is laminar (as well as "
           "turbulent ones at the same openings)",
    "underlap": "points near null, on both sides of it (|spool| up to a few times the "
                "underlap), at more than one drop",
}


def bounds() -> dict[str, tuple[float, float]]:
    """Each parameter's range: the limits of its config field (PlantEdge, and ValveEdge where
    the compensator takes it too)."""
    def lim(cls: type, name: str) -> tuple[float, float]:
        m = next(f for f in dataclasses.fields(cls) if f.name == name).metadata
        return float(m["ge"]), float(m["le"])

    out = {}
    for name, field in (("C_dt", "C_dt"), ("R_c", "R_c")):
        (a, b), (c, d) = lim(config_mod.PlantEdge, field), lim(config_mod.ValveEdge, field)
        out[name] = (max(a, c), min(b, d))
    out["underlap"] = lim(config_mod.PlantEdge, "underlap")
    out["leakage"] = lim(config_mod.PlantEdge, "leakage_m3_s_pa")
    return out


def _z_bounds() -> tuple[Array, Array]:
    b = bounds()
    lo = edge_law.to_z(b["C_dt"][0], b["R_c"][0], b["underlap"][0], b["leakage"][0])
    hi = edge_law.to_z(b["C_dt"][1], b["R_c"][1], b["underlap"][1], b["leakage"][1])
    return lo, hi


def edge_data(cfg: Config, edge: str, pts: EdgePoints) -> EdgeData:
    """The points of one edge as the law takes them: the spool signed so that the edge opens
    as it grows (PA, BT: spool; AT, PB: -spool), the viscosity at each point's temperature."""
    sign = edge_law.SPOOL_SIGN[edge]
    if pts.temp_c is None:
        nu = np.full(pts.spool.shape, design_nu(cfg.oil))
    else:
        nu = np.asarray(nu_at(cfg.oil, pts.temp_c), dtype=np.float64)
    return EdgeData(s=sign * pts.spool, dp=pts.dp_pa, nu=nu, w=cfg.valve.w, L=cfg.valve.L,
                    rho=cfg.oil.rho, sharp=cfg.plant.underlap_edges == "sharp")


class _Problem:
    """One edge's residuals and Jacobian over the free entries of z."""

    def __init__(self, d: EdgeData, q: Array, z_fixed: Array, free: NDArray[np.bool_]):
        self.d, self.q, self.z, self.free = d, q, z_fixed.copy(), free
        self.scale = np.maximum(q, Q_FLOOR * float(np.max(q)))
        self.relative = q >= self.scale

    def full(self, zf: Array) -> Array:
        z = self.z.copy()
        z[self.free] = zf
        return z

    def residuals(self, zf: Array) -> Array:
        return (edge_law.flow(self.d, self.full(zf)) - self.q) / self.scale

    def jac(self, zf: Array) -> Array:
        return edge_law.jacobian(self.d, self.full(zf))[:, self.free] / self.scale[:, None]

    def solve(self, z0: Array, loss: Loss, f_scale: float) -> Array:
        """The free entries of z at the minimum of ``loss`` from z0."""
        lo, hi = _z_bounds()
        x0 = np.clip(z0[self.free], lo[self.free], hi[self.free])
        return optimize.least_squares(self.residuals, x0, jac=self.jac,
                                      bounds=(lo[self.free], hi[self.free]), method="trf",
                                      loss=loss, f_scale=f_scale, x_scale="jac",
                                      max_nfev=2000).x

    def cost(self, zf: Array, f_scale: float) -> float:
        """Huber's cost at zf (to pick the best start)."""
        a = np.abs(self.residuals(zf))
        return float(np.sum(np.where(a <= f_scale, 0.5 * a * a, f_scale * (a - 0.5 * f_scale))))


def _robust_sigma(f: Array, relative: NDArray[np.bool_]) -> float:
    """The relative noise from the points whose residual is relative (flow above the floor;
    below it the residual is a fraction of the floor, smaller than the noise)."""
    return max(MAD_TO_SIGMA * float(np.median(np.abs(f[relative]))), 1e-9)


def _cauchy_psi(f: Array, c: float) -> tuple[Array, Array]:
    """Cauchy's influence psi(f) = f / (1 + (f/c)^2) and its slope psi'(f)."""
    z = (f / c) ** 2
    return f / (1.0 + z), (1.0 - z) / (1.0 + z) ** 2


def _half_widths(prob: _Problem, zf: Array, f_scale: float) -> Array:
    """Half-widths of the 95 % intervals of the free entries of z (huge where the data do
    not see a direction of z)."""
    f = prob.residuals(zf)
    J = prob.jac(zf)
    n, p = J.shape
    psi, dpsi = _cauchy_psi(f, f_scale)
    slope = float(np.mean(dpsi))
    _, sv, vt = np.linalg.svd(J, full_matrices=False)
    if not (slope > 0.0 and sv[0] > 0.0):
        return np.full(p, np.inf)
    s2 = float(np.sum(psi * psi)) / (n - p) / slope ** 2
    # (J^T J)^-1 = V diag(1/sv^2) V^T; a direction the data do not see (sv ~ 0) makes the
    # variance of every parameter in it huge rather than a division by zero
    var = np.sum((vt / np.maximum(sv, sv[0] * 1e-13)[:, None]) ** 2, axis=0)
    return stats.t.ppf(0.5 + CONFIDENCE / 2, n - p) * np.sqrt(s2 * var)


def _robust_fit(prob: _Problem, starts: list[Array]) -> tuple[Array, float]:
    """The three passes of the module docstring: the free entries of z and Cauchy's f_scale."""
    firsts = [prob.solve(z0, "huber", F_SCALE_FIRST) for z0 in starts]
    zf = min(firsts, key=lambda x: prob.cost(x, F_SCALE_FIRST))
    sigma = _robust_sigma(prob.residuals(zf), prob.relative)
    zf = prob.solve(prob.full(zf), "huber", HUBER_K * sigma)
    sigma = _robust_sigma(prob.residuals(zf), prob.relative)
    f_scale = CAUCHY_K * sigma
    return prob.solve(prob.full(zf), "cauchy", f_scale), f_scale


def _start(cfg: Config, edge: str) -> list[Array]:
    e = plant_edges(cfg)[edge.lower()]
    starts = sorted({e.underlap, *UNDERLAP_STARTS})
    return [edge_law.to_z(e.C_dt, e.R_c, u, 0.01 * bounds()["leakage"][1]) for u in starts]


def fit_edge(cfg: Config, edge: str, pts: EdgePoints, where: str) -> EdgeFit:
    """Fit one edge; ``where`` names the data in errors."""
    n = len(pts.q_m3s)
    if n < MIN_POINTS:
        raise EhssError(f"{where}: edge {edge}: {n} points; at least {MIN_POINTS} are needed "
                        f"to fit its {len(PARAMS)} parameters with confidence intervals "
                        "(docs/flowtest.md says which points identify each)")
    if not np.max(pts.q_m3s) > 0.0:
        raise EhssError(f"{where}: edge {edge}: every flow is 0; measure the edge open")
    d = edge_data(cfg, edge, pts)
    prob = _Problem(d, pts.q_m3s, np.zeros(len(PARAMS)), np.ones(len(PARAMS), dtype=bool))
    z, f_scale = _robust_fit(prob, _start(cfg, edge))
    half = _half_widths(prob, z, f_scale)
    leak_free = z[3] - half[3] > 0.0
    if not leak_free:        # the leakage cannot be told from 0: fix it there, fit the rest
        fixed = z.copy()
        fixed[3] = 0.0
        prob = _Problem(d, pts.q_m3s, fixed, np.array([True, True, True, False]))
        zf, f_scale = _robust_fit(prob, [fixed])
        half = np.append(_half_widths(prob, zf, f_scale), half[3])
        z = prob.full(zf)
    f = prob.residuals(z[prob.free])
    sigma = _robust_sigma(f, prob.relative)
    est = _estimates(z, half, leak_free)
    near_null = int(np.count_nonzero((np.abs(d.s) <= NEAR_NULL) & (d.dp > 0.0)))
    at_limits = _check_identified(where, edge, est, z, near_null)
    return EdgeFit(edge=edge, estimates=est, points=pts, data=d, q_fit=edge_law.flow(d, z),
                   residuals=f, outliers=np.abs(f) > OUTLIER_SIGMAS * sigma, sigma=sigma,
                   f_scale=f_scale, at_limits=at_limits)


def _estimates(z: Array, half: Array, leak_free: bool) -> dict[str, Estimate]:
    p, b = edge_law.to_params(z), bounds()
    R, hr = p["R_c"], half[1]
    leak_hi = (z[3] + half[3]) * LEAK_UNIT if leak_free else max(half[3], 0.0) * LEAK_UNIT
    return {
        "C_dt": Estimate("C_dt", p["C_dt"], max(z[0] - half[0], b["C_dt"][0]),
                         min(z[0] + half[0], b["C_dt"][1]), UNITS["C_dt"]),
        "R_c": Estimate("R_c", R, max(R * float(np.exp(-hr)), b["R_c"][0]),
                        min(R * float(np.exp(hr)), b["R_c"][1]), UNITS["R_c"]),
        "underlap": Estimate("underlap", p["underlap"], max(z[2] - half[2], b["underlap"][0]),
                             min(z[2] + half[2], b["underlap"][1]), UNITS["underlap"]),
        "leakage": Estimate("leakage", p["leakage"],
                            max((z[3] - half[3]) * LEAK_UNIT, 0.0), leak_hi, UNITS["leakage"],
                            significant=leak_free),
    }


def _check_identified(where: str, edge: str, est: dict[str, Estimate], z: Array,
                      near_null: int) -> tuple[str, ...]:
    """The criterion of the module docstring; ``near_null``: the points within NEAR_NULL of
    null (the opening's kink at zero lap makes a linearised interval of the underlap claim
    more than points away from null hold). Returns the parameters at a limit of their range
    with a narrow interval: the data ask for a value beyond the range, a law that does not
    describe the edge (a warning, :func:`misfits`), not data that cannot identify."""
    lo, hi = _z_bounds()
    problems, at_limits = [], []
    for i, name in enumerate(PARAMS[:3]):
        e = est[name]
        at_limit = min(z[i] - lo[i], hi[i] - z[i]) <= 1e-6 * (hi[i] - lo[i])
        if name == "underlap" and near_null < MIN_NEAR_NULL:
            narrow = False
            what = (f"{near_null} points within +-{NEAR_NULL:g} of null, at least "
                    f"{MIN_NEAR_NULL} needed")
        elif name == "underlap":
            narrow = (e.high - e.low) / 2.0 <= UNDERLAP_HALF_WIDTH_MAX
            what = (f"95 % interval {e.low:+.3g} to {e.high:+.3g}, wider than "
                    f"+-{UNDERLAP_HALF_WIDTH_MAX:g}")
        else:
            lo_end = e.low if e.low > 0.0 else 0.0
            ratio = MAX_CI_RATIO_R_C if name == "R_c" else MAX_CI_RATIO
            narrow = lo_end > 0.0 and e.high <= ratio * lo_end
            what = (f"95 % interval {e.low:.3g} to {e.high:.3g}, wider than a factor "
                    f"{MAX_CI_RATIO:g}")
        if at_limit and narrow:
            at_limits.append(name)
        elif not narrow:
            problems.append(f"{name} is not identified ({what}); measure {HINTS[name]}")
    if problems:
        raise EhssError(f"{where}: edge {edge}: " + "; ".join(problems))
    return tuple(at_limits)


def misfits(ident: Identification) -> list[str]:
    """One line for each edge with more than MISFIT_OUTLIER_FRACTION of its points flagged,
    and for each parameter the data push to a limit of its range."""
    lines = []
    for edge, f in ident.edges.items():
        if f.outliers.sum() > MISFIT_OUTLIER_FRACTION * f.n:
            lines.append(f"edge {edge}: {int(f.outliers.sum())} of {f.n} points beyond "
                         f"{OUTLIER_SIGMAS:g} sigma ({f.sigma * 100:.2g} %); more than a few "
                         "outliers: the paper's law may not describe this edge (see the "
                         "residual plot)")
        for name in f.at_limits:
            e = f.estimates[name]
            lines.append(f"edge {edge}: {name} ran to the limit {e.value:g} of its range and "
                         "the data ask for a value beyond it: the paper's law may not "
                         "describe this edge (see the residual plot)")
    return lines


def identify(test: FlowTest, cfg: Config) -> Identification:
    """Fit every edge the flow test has points for, and the config with the fitted values
    (:func:`ehss.identify.fitted.fitted_config`)."""
    edges = {e: fit_edge(cfg, e, pts, str(test.path)) for e, pts in test.edges.items()}
    return Identification(config=fitted_config(cfg, edges), edges=edges, source=cfg)
