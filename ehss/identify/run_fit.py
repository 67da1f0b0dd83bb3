"""The valve's edges fitted to closed-loop records of the axis (docs/identify.md, "From the
axis's own logs").

Nothing meters an edge on a running axis, but each chamber's oil balance does: the oil a
chamber holds, as a volume at zero pressure, is m = V exp(P / beta) (the plant's
compressibility, docs/plant.md; to first order m = V (1 + P / beta), Merritt's), with
V_A = V_h + A_1 y and V_B = V_h + A_2 (stroke - y) from the config's cylinder, hose volume and
bulk modulus. Its change is the net flow into the chamber:

    m_A' = Q_PA(s, P_S - P_1) - Q_AT(s, P_1 - P_R) - C_l (P_1 - P_2)
    m_B' = Q_PB(s, P_S - P_2) - Q_BT(s, P_2 - P_R) + C_l (P_1 - P_2)

with C_l the config's leak across the piston (``plant.leakage_m3_s_pa``), and the spool
position s the response of the config's spool (``plant.spool_freq_hz``, ``spool_damping``)
to the logged command, held over each period (its exact discretisation).

The filter: the records are cut into windows of WINDOW control periods (the first one left
out: the spool's state is not known there), and both sides of
each balance are averaged over each window: the measured side is the change of m across the
window (the position and the pressures at its two ends, no derivative taken) over its length;
the model's side is the trapezoidal mean of the flows at the periods in it. The same filter
on both sides leaves the fit unbiased however fast the flow changes within a window; what it
costs is resolution (one point per window), and what it buys is noise: a position LSB of
1 um on a 1.96e-3 m^2 piston is an error of 1.96e-9 m^3 in m_A, 9.8e-8 m^3/s over a 20 ms
window, against chamber flows of 1e-5 to 3e-5 m^3/s in the paper's sine. Windows in which a
chamber cavitates (a pressure below P_FLOOR_PA) or the piston sits at an end stop are left
out.

The two edges of a chamber are fitted together (:class:`~ehss.identify.problem.Problem` with
two terms), for each candidate model (edge shape, and a law shared by the chamber's two
edges), by the same robust fit, holds and criterion as a flow test; the edge shape is chosen
for the valve by the sum of the two chambers' BIC, the law per chamber.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, sparse

from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.flowtest import EdgePoints
from ehss.codegen.oil import design_nu, nu_at

from . import edge_law
from .edge_law import LAWS, SHAPES, EdgeData
from .fit import OUTLIER_SIGMAS, config_law, config_values, fixed_entries, starts
from .fitted import fitted_config
from .holds import NONE, Holds
from .problem import MAD_TO_SIGMA, NZ, Problem, Term, bic
from .results import Candidate, EdgeFit, Identification
from .run_data import RunData
from .solve import at_limit_names, coverage, estimates, solve

Array = NDArray[np.float64]

WINDOW = 20                   # control periods per window of the oil balance
# a window is flagged only where its residual is beyond this share of the largest chamber
# flow too: the model's own error (the flows' trapezoidal mean over 1 ms periods, the spool
# reconstructed), below 0.02 % on the noise-free simulations of tests/test_identify_run.py
FLAG_FLOOR = 1e-3
P_FLOOR_PA = 0.05e6           # a window with a chamber below this is left out (cavitation)
OPENING_RESOLUTION = 0.005    # windows closer in opening than this count as one opening
# per chamber: its edges (name, how its flow enters the chamber, how it opens with s) and the
# drop across each from (P_S, P_R, its chamber's pressure)
CHAMBERS = {"A": (("PA", 1.0), ("AT", -1.0)), "B": (("PB", 1.0), ("BT", -1.0))}


def spool(cfg: Config, u_cmd: Array, period_s: float) -> Array:
    """The spool position s (fraction of x_max, clipped to -1..1) at the start of each
    period: the config's second-order spool, u_cmd held over each period, from rest at the
    first command."""
    wv = 2.0 * math.pi * cfg.plant.spool_freq_hz
    zeta = cfg.plant.spool_damping
    M = np.array([[0.0, 1.0, 0.0], [-wv * wv, -2.0 * zeta * wv, wv * wv], [0.0, 0.0, 0.0]])
    Phi = linalg.expm(M * period_s)           # (x, x', u) with u held: exact over a period
    x = np.array([u_cmd[0], 0.0])
    out = np.empty(len(u_cmd))
    for k, u in enumerate(u_cmd):
        out[k] = x[0]
        x = Phi[:2, :2] @ x + Phi[:2, 2] * u
    return np.clip(out, -1.0, 1.0)


def oil(cfg: Config, r: RunData) -> tuple[Array, Array]:
    """The oil each chamber holds, m = V exp(P / beta) (m^3 at zero pressure)."""
    c, beta = cfg.cylinder, cfg.oil.bulk_modulus
    vh = cfg.plant.hose_volume_m3
    va = vh + c.area_a * r.y
    vb = vh + c.area_b * (c.stroke - r.y)
    return va * np.exp(r.p1 / beta), vb * np.exp(r.p2 / beta)


@dataclass(frozen=True)
class Series:
    """The records as the fit takes them: per period s, the pressures and viscosity; per
    window its measured mean flows, its averaging row (A), its mean opening and drops, and
    the record line it starts at."""

    s: Array
    p1: Array
    p2: Array
    ps: Array
    pr: Array
    nu: Array
    A: sparse.csr_matrix
    flow: dict[str, Array]             # chamber -> measured mean flow per window
    leak: dict[str, Array]             # chamber -> the piston leak's mean per window
    lines: NDArray[np.int64]           # the line of the record each window starts at
    record: NDArray[np.int64]          # the record each window is of
    n_periods: int

    @property
    def n(self) -> int:
        return self.A.shape[0]


def series(cfg: Config, runs: Sequence[RunData], window: int = WINDOW) -> Series:
    """The windows of every record (module docstring)."""
    T = cfg.controller.sample_period_s
    cols: dict[str, list[Array]] = {k: [] for k in ("s", "p1", "p2", "ps", "pr", "nu")}
    rows, cols_i, vals = [], [], []
    flow: dict[str, list[float]] = {"A": [], "B": []}
    lines: list[int] = []
    record: list[int] = []
    offset, w_i = 0, 0
    stroke = cfg.cylinder.stroke
    for ri, r in enumerate(runs):
        s = spool(cfg, r.u_cmd, T)
        nu = (np.full(r.n, design_nu(cfg.oil)) if r.temp_c is None
              else np.asarray(nu_at(cfg.oil, r.temp_c), dtype=np.float64))
        for k, v in (("s", s), ("p1", r.p1), ("p2", r.p2), ("ps", r.ps), ("pr", r.pr),
                     ("nu", nu)):
            cols[k].append(v)
        ma, mb = oil(cfg, r)
        for k0 in range(window, r.n - window, window):   # the first: the spool's start
            k1 = k0 + window
            seg = slice(k0, k1 + 1)
            if (min(r.p1[seg].min(), r.p2[seg].min()) < P_FLOOR_PA
                    or r.y[seg].min() <= 0.0 or r.y[seg].max() >= stroke):
                continue
            dt = r.t[k1] - r.t[k0]
            wts = np.full(window + 1, 1.0 / window)
            wts[[0, -1]] *= 0.5
            rows += [w_i] * (window + 1)
            cols_i += list(range(offset + k0, offset + k1 + 1))
            vals += list(wts)
            flow["A"].append((ma[k1] - ma[k0]) / dt)
            flow["B"].append((mb[k1] - mb[k0]) / dt)
            lines.append(k0 + 2)               # the header is line 1
            record.append(ri)
            w_i += 1
        offset += r.n
    if w_i < 10:
        raise EhssError(f"{runs[0].source}: {w_i} windows of {window} periods without "
                        "cavitation or an end stop; at least 10 are needed")
    A = sparse.csr_matrix((vals, (rows, cols_i)), shape=(w_i, offset))
    c = {k: np.concatenate(v) for k, v in cols.items()}
    lk = A @ (cfg.plant.leakage_m3_s_pa * (c["p1"] - c["p2"]))
    return Series(s=c["s"], p1=c["p1"], p2=c["p2"], ps=c["ps"], pr=c["pr"], nu=c["nu"], A=A,
                  flow={k: np.asarray(v) for k, v in flow.items()}, leak={"A": -lk, "B": lk},
                  lines=np.asarray(lines, dtype=np.int64),
                  record=np.asarray(record, dtype=np.int64), n_periods=offset)


def _edge_data(cfg: Config, ser: Series, edge: str, law: str, shape: str) -> EdgeData:
    sg = edge_law.SPOOL_SIGN[edge]
    p = ser.p1 if edge in ("PA", "AT") else ser.p2
    dp = ser.ps - p if edge in ("PA", "PB") else p - ser.pr
    return EdgeData(s=sg * ser.s, dp=dp, nu=ser.nu, w=cfg.valve.w, L=cfg.valve.L,
                    rho=cfg.oil.rho, sharp=shape == "sharp", law=law)


def _edge_fit(prob: Problem, sol: object, t: int, ser: Series, chamber: str,
              f: Array, sigma: float, f_scale: float, b: float) -> EdgeFit:
    d = prob.terms[t].data
    mean = ser.A @ np.ones(ser.n_periods)
    pts = EdgePoints(spool=edge_law.SPOOL_SIGN[prob.terms[t].edge] * (ser.A @ d.s) / mean,
                     dp_pa=(ser.A @ d.dp) / mean, q_m3s=ser.flow[chamber], temp_c=None,
                     lines=ser.lines, source=np.full(ser.n, chamber))
    win = EdgeData(s=(ser.A @ d.s) / mean, dp=pts.dp_pa, nu=(ser.A @ d.nu) / mean, w=d.w,
                   L=d.L, rho=d.rho, sharp=d.sharp, law=d.law)
    return EdgeFit(edge=prob.terms[t].edge, estimates=estimates(sol, prob, t),  # type: ignore[arg-type]
                   points=pts, data=win, q_fit=prob.predict(sol.z),  # type: ignore[attr-defined]
                   residuals=f, outliers=np.abs(f) > max(OUTLIER_SIGMAS * sigma, FLAG_FLOOR),
                   sigma=sigma,
                   f_scale=f_scale, bic=b, at_limits=at_limit_names(sol, prob, t))  # type: ignore[arg-type]


def fit_chamber(cfg: Config, ser: Series, chamber: str, law: str, shape: str,
                holds: Holds, where: str, noise: Array | None = None
                ) -> tuple[EdgeFit, EdgeFit]:
    """The chamber's two edges fitted together with one model; ``noise``: each window's noise
    relative to the others' (records of different noise, :func:`record_noise`)."""
    (e1, s1), (e2, s2) = CHAMBERS[chamber]
    terms = [Term(e, _edge_data(cfg, ser, e, law, shape), sg) for e, sg in ((e1, s1), (e2, s2))]
    y = ser.flow[chamber]
    scale = np.full(ser.n, max(float(np.max(np.abs(y))), 1e-12))
    if noise is not None:
        scale = scale * noise
    prob = Problem(terms, y, scale, A=ser.A, offset=ser.leak[chamber])
    st = [np.concatenate(z) for z in zip(*(starts(cfg, t.edge, law, prob.lo[i * NZ:i * NZ + NZ],
                                                  prob.hi[i * NZ:i * NZ + NZ])[:2]
                                           for i, t in enumerate(terms)))]
    fixed = {**fixed_entries(holds, e1, law), **fixed_entries(holds, e2, law, NZ)}
    mean = ser.A @ np.ones(ser.n_periods)
    cov = [coverage((ser.A @ t.data.s) / mean, (ser.A @ t.data.dp) / mean, OPENING_RESOLUTION)
           for t in terms]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        sol = solve(prob, st, np.concatenate([config_values(cfg, e, law) for e in (e1, e2)]),
                    fixed, cov, [f"{where}: chamber {chamber} (edges {e1}, {e2})"] * 2)
        b = bic(sol.residuals, sol.n_free)
        return (_edge_fit(prob, sol, 0, ser, chamber, sol.residuals, sol.sigma, sol.f_scale, b),
                _edge_fit(prob, sol, 1, ser, chamber, sol.residuals, sol.sigma, sol.f_scale, b))


def record_noise(ser: Series, f: Array) -> Array:
    """Per window, its record's robust noise (from the residuals f of a fit) over the
    smallest record's: records of different noise (a simulation's run.csv and a CAN log of
    quantised sensors) weigh as their noise says."""
    sig = np.array([MAD_TO_SIGMA * float(np.median(np.abs(f[ser.record == i])))
                    if np.any(ser.record == i) else np.inf
                    for i in range(int(ser.record.max()) + 1)])
    ref = max(float(np.min(sig)), 1e-15)
    return np.maximum(sig / ref, 1.0)[ser.record]


def identify_run(runs: Sequence[RunData], cfg: Config, *, holds: Holds = NONE,
                 laws: Sequence[str] = LAWS, shapes: Sequence[str] = SHAPES,
                 window: int = WINDOW) -> Identification:
    """Fit the four edges to the records (module docstring) and the config with the values."""
    where = str(runs[0].source)
    ser = series(cfg, runs, window)
    cands: dict[str, dict[tuple[str, str], tuple[EdgeFit, EdgeFit] | str]] = {}
    for chamber in CHAMBERS:
        cands[chamber] = {}
        for shape in shapes:
            for law in laws:
                try:
                    cands[chamber][(law, shape)] = fit_chamber(cfg, ser, chamber, law, shape,
                                                               holds, where)
                except EhssError as e:
                    cands[chamber][(law, shape)] = str(e)
    ok = {s: all(any(not isinstance(v, str) for (lw, sh), v in c.items() if sh == s)
                 for c in cands.values()) for s in shapes}
    eligible = [s for s in shapes if ok[s]]
    if not eligible:
        raise EhssError(next(v for c in cands.values() for v in c.values()
                             if isinstance(v, str)))

    def best(chamber: str, shape: str) -> tuple[EdgeFit, EdgeFit]:
        fits = [v for (lw, sh), v in cands[chamber].items() if sh == shape
                and not isinstance(v, str)]
        return min(fits, key=lambda v: v[0].bic)  # type: ignore[index]

    shape = min(eligible, key=lambda s: sum(best(c, s)[0].bic for c in CHAMBERS))
    notes: list[str] = []
    chosen: dict[str, EdgeFit] = {}
    per_edge: dict[str, list[Candidate]] = {}
    for chamber, (a_edge, b_edge) in CHAMBERS.items():
        pair = best(chamber, shape)
        if len(laws) > 1 and not any(
                f.estimates[edge_law.LAMINAR[f.law]].fitted
                for (lw, sh), v in cands[chamber].items() if sh == shape
                and not isinstance(v, str) for f in v):
            kept = cands[chamber].get((config_law(cfg, a_edge[0]), shape))
            if kept is not None and not isinstance(kept, str):
                pair = kept
                notes.append(f"chamber {chamber}: the data identify the laminar parameter of "
                             "no law, so they cannot choose between the laws: the config's "
                             f"({pair[0].law}) is kept")
        if len(runs) > 1:         # the chosen model again, each record weighed by its noise
            law = pair[0].law
            pair = fit_chamber(cfg, ser, chamber, law, shape, holds, where,
                               record_noise(ser, pair[0].residuals))
        for i, edge in enumerate((a_edge[0], b_edge[0])):
            chosen[edge] = pair[i]
            per_edge[edge] = [Candidate(lw, sh, None if isinstance(v, str) else v[i],
                                        v if isinstance(v, str) else "")
                              for (lw, sh), v in cands[chamber].items()]
    order = {e: chosen[e] for e in ("PA", "AT", "PB", "BT")}
    for edge, f in order.items():
        notes += [f"edge {edge}: {e.name} " + (f"held at {e.value:.4g} (--fix)" if
                                                e.held == "--fix" else e.held)
                  + (f"; {e.moves}" if e.moves else "") for e in f.estimates.values()
                  if e.held]
    comp = {}
    for edge in ("PA", "AT"):
        if order[edge].law == "paper":
            comp[edge] = order[edge]
        else:
            paper = [c.fit for c in per_edge[edge] if c.fit is not None and c.law == "paper"
                     and c.shape == shape]
            if paper:
                comp[edge] = paper[0]
    return Identification(config=fitted_config(cfg, order, comp, shape), edges=order,
                          source=cfg, candidates=per_edge, compensator=comp,
                          notes=tuple(notes), shape=shape)
