"""A problem's parameters fitted, held or set to 0, until every free one is identified
(docs/identify.md, "When the data cannot identify a parameter").

:func:`solve` fits the free parameters (:func:`.problem.robust_fit`) and then checks them:

* a leakage the data cannot tell from 0 (its interval reaches 0) is set to 0 and the rest
  fitted again (its interval from the fit with it free is still reported);
* a parameter is identified when its interval (clipped to the range) is narrow: the upper end
  at most MAX_CI_RATIO times the lower end for C_dt, R_c and p_cr; for the underlap a
  half-width of at most UNDERLAP_HALF_WIDTH_MAX (fraction of x_max) and at least
  MIN_NEAR_NULL points within NEAR_NULL of null (away from null a rounded edge's opening
  hardly depends on the underlap, and the interval linearised at the kink of zero lap would
  claim more than those points hold). The least identified one (its width against the
  allowed) is held at the config's value, with a note naming it, why and the points that
  would identify it, and the rest fitted again, until every free one is identified;
* an estimate at a limit of its range with a narrow interval is kept there: the data ask for
  a value beyond the range (a warning, :func:`ehss.identify.fit.misfits`).

An error remains where nothing at all can be identified: every parameter but the leakage
held (by ``--fix`` or because the data do not identify it), or fewer points than the free
parameters plus MIN_DOF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from ehss.config.errors import EhssError

from . import edge_law
from .problem import NZ, Problem, half_widths, robust_fit
from .results import Estimate

Array = NDArray[np.float64]

MIN_DOF = 6                   # points beyond the free parameters, for an interval worth having
MAX_CI_RATIO = {"C_dt": 3.0, "R_c": 10.0, "p_cr": 10.0}   # upper / lower end of the interval
UNDERLAP_HALF_WIDTH_MAX = 0.02
NEAR_NULL = 0.05              # the underlap needs MIN_NEAR_NULL points within +-this of null
MIN_NEAR_NULL = 3
# the laminar parameter needs the flow's growth with the drop at one opening: at least this
# many openings measured at drops at least MULTI_DROP_SPAN apart (a datasheet's curve, all at
# one drop, has none: there the laminar part cannot be told from the opening's shape)
MIN_MULTI_DROP = 2
MULTI_DROP_SPAN = 2.0
LEAK = 3                      # z's entry of the leakage
# how far off a held value is asked about (the note says how far the free estimates would
# move): in z's units, so a factor 2 for R_c and p_cr
HELD_STEP = {"C_dt": 0.05, "R_c": math.log(2.0), "p_cr": math.log(2.0), "underlap": 0.005,
             "leakage": 1e-13 / edge_law.LEAK_UNIT}
HELD_STEP_TEXT = {"C_dt": "0.05", "R_c": "a factor 2", "p_cr": "a factor 2",
                  "underlap": "0.005", "leakage": "1e-13 m^3/(s Pa)"}
FIXED = "--fix"               # the reason of a value held by --fix

UNITS = {"C_dt": "", "R_c": "", "p_cr": "Pa", "underlap": "fraction of x_max",
         "leakage": "m^3/(s Pa)"}
HINTS = {
    "C_dt": "points at large openings and high drops, where the flow is turbulent",
    "R_c": "points at small openings and low drops, where the flow is laminar (as well as "
           "turbulent ones at the same openings)",
    "p_cr": "points at the same openings at drops below and above the critical pressure",
    "underlap": "points near null, on both sides of it (|spool| up to a few times the "
                "underlap), at more than one drop",
}


@dataclass(frozen=True)
class Solution:
    """The fitted problem: z of every edge, the intervals' half-widths, what was held."""

    z: Array
    half: Array                   # 0 for a held entry; the leakage's from its free fit
    held: dict[int, str]          # z index -> FIXED, or why the data do not identify it
    held_values: dict[int, float]  # z index -> the value held, in its unit
    zeroed: frozenset[int]        # leakages the data cannot tell from 0, set to 0
    at_limits: tuple[int, ...]
    residuals: Array
    sigma: float
    f_scale: float
    n_free: int
    # held z index -> how far each free entry would move were the held value HELD_STEP off
    moves: dict[int, Array]


def _value_text(name: str, v: float) -> str:
    return f"{v:.4g}" + (" Pa" if name == "p_cr" else "")


@dataclass(frozen=True)
class Coverage:
    """What one edge's points cover, besides the intervals: the points within NEAR_NULL of
    null, and the openings measured at drops MULTI_DROP_SPAN apart."""

    near_null: int
    multi_drop: int


def coverage(s: Array, dp: Array, resolution: float) -> Coverage:
    """The coverage of points at spool positions s (the edge's opening direction) and drops
    dp; openings closer than ``resolution`` count as one."""
    a = np.abs(dp)
    near = int(np.count_nonzero((np.abs(s) <= NEAR_NULL) & (a > 0.0)))
    keys = np.round(s / resolution).astype(np.int64)
    multi = 0
    for k in np.unique(keys[a > 0.0]):
        d = a[(keys == k) & (a > 0.0)]
        multi += bool(d.max() >= MULTI_DROP_SPAN * d.min())
    return Coverage(near_null=near, multi_drop=multi)


def _check(name: str, z: float, half: float, lo: float, hi: float, cov: Coverage
           ) -> tuple[float, str]:
    """(how far from identified: <= 1 is identified, the reason when it is not)."""
    if name in ("R_c", "p_cr") and cov.multi_drop < MIN_MULTI_DROP:
        return math.inf, (f"{cov.multi_drop} openings measured at drops a factor "
                          f"{MULTI_DROP_SPAN:g} apart, at least {MIN_MULTI_DROP} needed: the "
                          "laminar part shows in how the flow grows with the drop at one "
                          "opening")
    near_null = cov.near_null
    if name == "underlap":
        if near_null < MIN_NEAR_NULL:
            return math.inf, (f"{near_null} points within +-{NEAR_NULL:g} of null, at least "
                              f"{MIN_NEAR_NULL} needed")
        a, b = max(z - half, lo), min(z + half, hi)
        return ((b - a) / 2.0 / UNDERLAP_HALF_WIDTH_MAX,
                f"95 % interval {a:+.3g} to {b:+.3g}, wider than +-{UNDERLAP_HALF_WIDTH_MAX:g}")
    ratio = MAX_CI_RATIO[name]
    if name == "C_dt":
        a, b = max(z - half, lo), min(z + half, hi)
    else:                       # ln of R_c or p_cr: the interval is a factor
        with np.errstate(over="ignore"):
            a = float(np.exp(max(z - half, lo)))
            b = float(np.exp(min(z + half, hi)))
    what = f"95 % interval {a:.3g} to {b:.3g}, wider than a factor {ratio:g}"
    if not a > 0.0:
        return math.inf, what
    return math.log(b / a) / math.log(ratio), what


def solve(prob: Problem, starts: Sequence[Array], config_values: Array,
          fixed: dict[int, float], covered: Sequence[Coverage], where: Sequence[str]
          ) -> Solution:
    """The loop of the module docstring. ``config_values``: the config's values of z's
    entries in their units (what an unidentified parameter is held at); ``fixed``: z index ->
    value (its unit) held by ``--fix``;
    ``covered``: per edge what its points cover; ``where``: per edge the text that names it
    in errors ("ft.csv: edge PA")."""
    nt = len(prob.terms)
    held = {i: FIXED for i in fixed}
    values = np.asarray(config_values, dtype=np.float64).copy()
    for i, v in fixed.items():
        values[i] = v
    base = np.array([edge_law.z_entry(i % NZ, float(v)) for i, v in enumerate(values)])
    starts = [np.where(np.isin(np.arange(len(base)), list(fixed)), base, s) for s in starts]
    zeroed: set[int] = set()
    leak_half: dict[int, float] = {}
    for _ in range(NZ * nt + 1):
        free = np.ones(len(base), dtype=bool)
        free[list(held) + list(zeroed)] = False
        p = int(free.sum())
        _nothing_left(prob, free, held, where)
        if prob.n < p + MIN_DOF:
            raise EhssError(f"{where[0]}: {prob.n} points; at least {p + MIN_DOF} are needed to "
                            f"fit {p} parameters with confidence intervals (hold known ones "
                            "with --fix; docs/flowtest.md says which points identify each)")
        z, f_scale = robust_fit(prob, starts, free)
        half = half_widths(prob, z, free, f_scale)
        new_zero = [NZ * t + LEAK for t in range(nt)
                    if free[NZ * t + LEAK] and not z[NZ * t + LEAK] - half[NZ * t + LEAK] > 0.0]
        if new_zero:
            for i in new_zero:
                zeroed.add(i)
                leak_half[i] = float(half[i])
                z[i] = 0.0
            starts = [z]
            continue
        worst, worst_i, worst_why = 1.0, -1, ""
        at_limits = []
        for i in map(int, np.flatnonzero(free)):
            t, k = divmod(int(i), NZ)
            if k == LEAK:
                continue
            name = edge_law.params(prob.terms[t].data.law)[k]
            badness, why = _check(name, float(z[i]), float(half[i]), float(prob.lo[i]),
                                  float(prob.hi[i]), covered[t])
            at_limit = min(z[i] - prob.lo[i], prob.hi[i] - z[i]) <= 1e-6 * (prob.hi[i]
                                                                            - prob.lo[i])
            if badness <= 1.0:
                if at_limit:
                    at_limits.append(int(i))
            elif badness > worst:
                worst, worst_i, worst_why = badness, int(i), why
        if worst_i >= 0:
            t, k = divmod(worst_i, NZ)
            name = edge_law.params(prob.terms[t].data.law)[k]
            held[worst_i] = worst_why
            z[worst_i] = base[worst_i]
            starts = [z]
            continue
        for i, h in leak_half.items():
            half[i] = h
        return Solution(z=z, half=half, held=held,
                        held_values={i: float(values[i]) for i in held},
                        zeroed=frozenset(zeroed),
                        at_limits=tuple(at_limits), residuals=prob.residuals(z),
                        sigma=prob.sigma(z), f_scale=f_scale, n_free=p,
                        moves=_moves(prob, z, free, list(held)))
    raise AssertionError("the loop holds one more parameter each round")


def _moves(prob: Problem, z: Array, free: NDArray[np.bool_], held: list[int]
           ) -> dict[int, Array]:
    """Per held entry, the free entries' shift (linearised, least squares) were the held value
    HELD_STEP off: -pinv(J_free) J_held step."""
    if not held or not free.any():
        return {}
    J = prob.jac(z)
    pinv = np.linalg.pinv(J[:, free])
    out = {}
    for i in held:
        name = edge_law.params(prob.terms[i // NZ].data.law)[i % NZ]
        d = np.zeros(len(z))
        d[free] = -pinv @ J[:, i] * HELD_STEP[name]
        out[i] = d
    return out


def _moves_text(sol: Solution, prob: Problem, i: int) -> str:
    """What a held entry's error would do to the free estimates, for people."""
    d = sol.moves.get(i)
    if d is None:
        return ""
    name = edge_law.params(prob.terms[i // NZ].data.law)[i % NZ]
    parts = []
    for j in np.flatnonzero(d):
        t, k = divmod(int(j), NZ)
        other = edge_law.params(prob.terms[t].data.law)[k]
        edge = "" if t == i // NZ else f"{prob.terms[t].edge} "
        if other in ("R_c", "p_cr"):
            parts.append(f"{edge}{other} by a factor {math.exp(abs(d[j])):.3g}")
        elif other == "leakage":
            parts.append(f"{edge}{other} by {abs(d[j]) * edge_law.LEAK_UNIT:.2g} m^3/(s Pa)")
        else:
            parts.append(f"{edge}{other} by {abs(d[j]):.2g}")
    return (f"were it {HELD_STEP_TEXT[name]} off, the fit would move " + ", ".join(parts)
            if parts else "")


def hold_note(name: str, value: float, why: str) -> str:
    """What an estimate held at ``value`` says: "--fix", or that the data do not identify
    it, why, and what would."""
    if why == FIXED:
        return FIXED
    return (f"not identified ({why}); held at the config's {_value_text(name, value)}; to "
            f"identify it, measure {HINTS[name]}")


def _nothing_left(prob: Problem, free: NDArray[np.bool_], held: dict[int, str],
                  where: Sequence[str]) -> None:
    """The error when no parameter but leakages is free."""
    if any(free[i] for i in range(len(free)) if i % NZ != LEAK):
        return
    reasons = []
    for i, why in sorted(held.items()):
        t, k = divmod(i, NZ)
        name = edge_law.params(prob.terms[t].data.law)[k]
        if why != FIXED:
            reasons.append(f"{name} is not identified ({why}); measure {HINTS[name]}")
    if not reasons:
        raise EhssError(f"{where[0]}: every parameter is held by --fix; leave one free to "
                        "fit")
    raise EhssError(f"{where[0]}: nothing can be identified: " + "; ".join(reasons))


def estimates(sol: Solution, prob: Problem, t: int) -> dict[str, Estimate]:
    """The estimates of edge t of the problem, in their units."""
    law = prob.terms[t].data.law
    names = edge_law.params(law)
    z, half = sol.z[NZ * t:NZ * t + NZ], sol.half[NZ * t:NZ * t + NZ]
    lo, hi = prob.lo[NZ * t:NZ * t + NZ], prob.hi[NZ * t:NZ * t + NZ]
    vals = edge_law.to_params(z, law)
    out = {}
    for k, name in enumerate(names):
        why = sol.held.get(NZ * t + k, "")
        v = sol.held_values.get(NZ * t + k, vals[name])
        if why:
            out[name] = Estimate(name, v, v, v, UNITS[name], held=hold_note(name, v, why),
                                 moves=_moves_text(sol, prob, NZ * t + k))
        elif name in ("R_c", "p_cr"):
            with np.errstate(over="ignore"):
                out[name] = Estimate(name, v, float(np.exp(max(z[k] - half[k], lo[k]))),
                                     float(np.exp(min(z[k] + half[k], hi[k]))), UNITS[name])
        elif name == "leakage":
            zeroed = NZ * t + k in sol.zeroed
            a = 0.0 if zeroed else max((z[k] - half[k]), 0.0)
            b = max(half[k], 0.0) if zeroed else z[k] + half[k]
            out[name] = Estimate(name, v, a * edge_law.LEAK_UNIT,
                                 min(b * edge_law.LEAK_UNIT, hi[k] * edge_law.LEAK_UNIT),
                                 UNITS[name], significant=not zeroed)
        else:
            out[name] = Estimate(name, v, max(z[k] - half[k], lo[k]),
                                 min(z[k] + half[k], hi[k]), UNITS[name])
    return out


def at_limit_names(sol: Solution, prob: Problem, t: int) -> tuple[str, ...]:
    names = edge_law.params(prob.terms[t].data.law)
    return tuple(names[i - NZ * t] for i in sol.at_limits if NZ * t <= i < NZ * t + NZ)
