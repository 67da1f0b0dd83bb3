"""The fit of each edge of a flow test, the choice of its model, and the fitted config
(docs/identify.md).

Per edge, every candidate model (the law ``paper`` or ``pcr`` of :mod:`.edge_law`, the
underlap's edge shape ``rounded`` or ``sharp``; ``laws`` and ``shapes`` narrow them) is fitted
to the relative residuals

    f_i = (q_model_i - q_i) / max(q_i, Q_FLOOR q_max)

by :func:`.solve.solve` (the robust fit of :mod:`.problem`, parameters held by ``--fix`` or
because the data do not identify them). The edge shape is one for the valve in the config
(``plant.underlap_edges``), so it is chosen for the valve: the one whose sum over the edges of
each edge's best criterion (BIC, :func:`.problem.bic`) is lowest; then per edge the law with
the lower criterion under that shape. A choice the data cannot make is not made: where the
underlap is held in every candidate, the config's shape stays, and where an edge's laminar
parameter (R_c, p_cr) is held under both laws, its config's law stays; a note says so.

A point beyond OUTLIER_SIGMAS sigma of the final fit is flagged; an edge with more than
MISFIT_OUTLIER_FRACTION of its points flagged, or with a parameter at a limit of its range,
gets a warning (:func:`misfits`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.flowtest import EdgePoints, FlowTest
from ehss.codegen.model import plant_edges
from ehss.codegen.oil import design_nu, nu_at

from . import edge_law
from .datasheet import edge_points
from .edge_law import LAWS, SHAPES, EdgeData
from .fitted import fitted_config
from .holds import NONE, Holds
from .problem import Problem, Term, bic
from .results import Candidate, EdgeFit, Identification
from .solve import at_limit_names, coverage, estimates, solve

__all__ = ["EdgeFit", "Identification", "identify", "fit_edge", "misfits"]

Q_FLOOR = 1e-4                # relative residuals below this fraction of the edge's max flow
OUTLIER_SIGMAS = 3.0          # a point is flagged beyond this many sigma
# normal noise puts 0.27 % of the points beyond 3 sigma: flagging more than this fraction
# says the law does not describe the edge (a systematic misfit), not a few bad readings
MISFIT_OUTLIER_FRACTION = 0.05
UNDERLAP_STARTS = (-0.02, 0.0, 0.05)   # besides the config's: the fit starts from each
SPOOL_RESOLUTION = 1e-4       # spool positions closer than this are one opening


def edge_data(cfg: Config, edge: str, pts: EdgePoints, law: str = "paper",
              shape: str = "rounded") -> EdgeData:
    """The points of one edge as the law takes them: the spool signed so that the edge opens
    as it grows (PA, BT: spool; AT, PB: -spool), the viscosity at each point's temperature."""
    sign = edge_law.SPOOL_SIGN[edge]
    if pts.temp_c is None:
        nu = np.full(pts.spool.shape, design_nu(cfg.oil))
    else:
        nu = np.asarray(nu_at(cfg.oil, pts.temp_c), dtype=np.float64)
    return EdgeData(s=sign * pts.spool, dp=pts.dp_pa, nu=nu, w=cfg.valve.w, L=cfg.valve.L,
                    rho=cfg.oil.rho, sharp=shape == "sharp", law=law)


def config_values(cfg: Config, edge: str, law: str) -> np.ndarray:
    """The config's values of the edge's parameters (z's entries in their units)."""
    e = plant_edges(cfg)[edge.lower()]
    return np.array([e.C_dt, e.R_c if law == "paper" else e.p_cr, e.underlap, e.leakage])


def starts(cfg: Config, edge: str, law: str, lo: np.ndarray, hi: np.ndarray
           ) -> list[np.ndarray]:
    """The first pass's starts: the config's values from each underlap of UNDERLAP_STARTS and
    the config's, with a small leakage."""
    v = config_values(cfg, edge, law)
    z = edge_law.to_z(v[0], v[1], v[2], 0.01 * hi[3] * edge_law.LEAK_UNIT)
    out = []
    for u in sorted({float(z[2]), *UNDERLAP_STARTS}):
        s = z.copy()
        s[2] = u
        out.append(np.clip(s, lo, hi))
    return out


def fixed_entries(holds: Holds, edge: str, law: str, offset: int = 0) -> dict[int, float]:
    """The values ``--fix`` holds for one edge of a law, by z index (from ``offset``)."""
    out = {}
    for k, name in enumerate(edge_law.params(law)):
        v = holds.get(edge, name)
        if v is not None:
            out[offset + k] = v
    return out


def fit_edge(cfg: Config, edge: str, pts: EdgePoints, where: str, *, law: str = "paper",
             shape: str = "rounded", holds: Holds = NONE) -> EdgeFit:
    """Fit one edge with one model; ``where`` names the data in errors."""
    name = f"{where}: edge {edge}"
    if not np.max(pts.q_m3s) > 0.0:
        raise EhssError(f"{name}: every flow is 0; measure the edge open")
    d = edge_data(cfg, edge, pts, law, shape)
    q = pts.q_m3s
    scale = np.maximum(q, Q_FLOOR * float(np.max(q)))
    prob = Problem([Term(edge, d)], q, scale, relative=q >= scale)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        sol = solve(prob, starts(cfg, edge, law, prob.lo, prob.hi),
                    config_values(cfg, edge, law),
                    fixed_entries(holds, edge, law), [coverage(d.s, d.dp, SPOOL_RESOLUTION)],
                    [name])
        f = sol.residuals
        return EdgeFit(edge=edge, estimates=estimates(sol, prob, 0), points=pts, data=d,
                       q_fit=prob.predict(sol.z), residuals=f,
                       outliers=np.abs(f) > OUTLIER_SIGMAS * sol.sigma, sigma=sol.sigma,
                       f_scale=sol.f_scale, bic=bic(f, sol.n_free),
                       at_limits=at_limit_names(sol, prob, 0))


def misfits(ident: Identification) -> list[str]:
    """One line for each edge with more than MISFIT_OUTLIER_FRACTION of its points flagged,
    and for each parameter the data push to a limit of its range."""
    lines = []
    for edge, f in ident.edges.items():
        k = int(f.outliers.sum())
        if k > MISFIT_OUTLIER_FRACTION * f.n:
            lines.append(f"edge {edge}: {k} of {f.n} points ({100.0 * k / f.n:.2g} %) beyond "
                         f"{OUTLIER_SIGMAS:g} sigma (sigma {f.sigma * 100:.2g} %), where "
                         "normal noise puts 0.3 %: the law "
                         f"({f.data.model}) may not describe this edge (see the residual "
                         "plot and the flagged rows)")
        for name in f.at_limits:
            e = f.estimates[name]
            lines.append(f"edge {edge}: {name} ran to the limit {e.value:g} of its range and "
                         f"the data ask for a value beyond it: the law ({f.data.model}) or "
                         "the config's geometry (valve.w_m, valve.x_max_m, oil.rho_kg_m3) "
                         "may not describe this edge (see the residual plot)")
    return lines


def _laminar_fitted(f: EdgeFit) -> bool:
    return f.estimates[edge_law.LAMINAR[f.law]].fitted


def config_law(cfg: Config, edge: str) -> str:
    law = plant_edges(cfg)[edge.lower()].law
    return law if law in LAWS else "paper"


def _choose(cfg: Config, cands: dict[str, list[Candidate]], shapes: Sequence[str],
            laws: Sequence[str]) -> tuple[str, dict[str, EdgeFit], list[str]]:
    """The valve's shape and each edge's chosen fit (module docstring), with the notes."""
    notes: list[str] = []

    def ok(edge: str, shape: str) -> list[EdgeFit]:
        return [c.fit for c in cands[edge] if c.shape == shape and c.fit is not None]

    eligible = [s for s in shapes if all(ok(e, s) for e in cands)]
    if not eligible:
        edge = next(e for e in cands if not any(c.fit for c in cands[e]))
        mine = [c for c in cands[edge] if c.shape == cfg.plant.underlap_edges
                and c.law == config_law(cfg, edge)] or cands[edge]
        raise EhssError(mine[0].error)
    total = {s: sum(min(f.bic for f in ok(e, s)) for e in cands) for s in eligible}
    shape = min(eligible, key=lambda s: total[s])
    if len(shapes) > 1:
        sees_lap = any(f.estimates["underlap"].fitted for e in cands for s in eligible
                       for f in ok(e, s))
        if not sees_lap and cfg.plant.underlap_edges in eligible:
            shape = cfg.plant.underlap_edges
            notes.append(f"edge shape: the data identify no underlap, so they cannot tell a "
                         f"sharp edge from a rounded one: the config's ({shape}) is kept")
    chosen = {}
    for edge in cands:
        fits = ok(edge, shape)
        best = min(fits, key=lambda f: f.bic)
        if len(laws) > 1 and not any(_laminar_fitted(f) for f in fits):
            kept = [f for f in fits if f.law == config_law(cfg, edge)]
            if kept:
                best = kept[0]
                notes.append(f"edge {edge}: the data identify the laminar parameter of no law "
                             "(R_c, p_cr), so they cannot choose between the laws: the "
                             f"config's ({best.law}) is kept")
        chosen[edge] = best
    return shape, chosen, notes


def identify(test: FlowTest, cfg: Config, *, holds: Holds = NONE,
             laws: Sequence[str] = LAWS, shapes: Sequence[str] = SHAPES) -> Identification:
    """Fit every edge the flow test has points for (a datasheet's rows included,
    :mod:`.datasheet`) with every candidate model, choose (module docstring), and the config
    with the chosen values (:func:`ehss.identify.fitted.fitted_config`)."""
    where = str(test.path)
    cands: dict[str, list[Candidate]] = {}
    for edge, pts in edge_points(test).items():
        cands[edge] = []
        for shape in shapes:
            for law in laws:
                try:
                    f: EdgeFit | None = fit_edge(cfg, edge, pts, where, law=law, shape=shape,
                                                 holds=holds)
                    err = ""
                except EhssError as e:
                    f, err = None, str(e)
                cands[edge].append(Candidate(law, shape, f, err))
    shape, chosen, notes = _choose(cfg, cands, shapes, laws)
    for edge, f in chosen.items():
        notes += [f"edge {edge}: {e.name} " + (f"held at {e.value:.4g} (--fix)" if
                                                e.held == "--fix" else e.held)
                  + (f"; {e.moves}" if e.moves else "") for e in f.estimates.values()
                  if e.held]
    comp = {}
    for edge in ("PA", "AT"):
        paper = [c.fit for c in cands.get(edge, []) if c.fit is not None
                 and c.law == "paper" and c.shape == shape]
        if edge in chosen and chosen[edge].law == "paper":
            comp[edge] = chosen[edge]
        elif paper:
            comp[edge] = paper[0]
        elif edge in chosen:
            notes.append(f"edge {edge}: no paper-law fit for the compensator "
                         f"([valve.{edge.lower()}] keeps the config's c_dt and r_c)")
    return Identification(config=fitted_config(cfg, chosen, comp, shape), edges=chosen,
                          source=cfg, candidates=cands, compensator=comp, notes=tuple(notes),
                          shape=shape)

