"""Golden integer model: the generated C's arithmetic, bit for bit, in numpy (vectorised).

Each function mirrors its C counterpart in ``templates/ehss_ctrl.c.j2`` step by step, on uint64
arrays (products that the C forms in uint64_t; the overflow proof in :mod:`codegen.design`
shows that none wraps). The tests compare the compiled C with these functions exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .design import SEED_FIRST, CompSet, Design, w_terms

I64 = NDArray[np.int64]
U64 = NDArray[np.uint64]

FLAG_P_SAT = 0x01
FLAG_COMP_SAT = 0x02
FLAG_DP_CLAMPED = 0x04
FLAG_FAULT = 0x08
FLAG_P1_HIGH = 0x10

FAULT_NONE = 0
FAULT_PRESSURE_RANGE = 1
FAULT_POSITION_RANGE = 2
FAULT_P1_IMPLAUSIBLE = 3


def _u(x: ArrayLike) -> U64:
    return np.asarray(x).astype(np.uint64)


def clz_even(v: U64) -> U64:
    """Even shift k with (v << k) in [2^62, 2^64) for 0 < v < 2^64 (portable C fallback)."""
    v = _u(v).copy()
    k = np.zeros_like(v)
    for width, mask in ((32, 0xFFFFFFFF), (16, 0xFFFFFFFFFFFF), (8, 0xFFFFFFFFFFFFFF),
                        (4, 0x0FFFFFFFFFFFFFFF), (2, 0x3FFFFFFFFFFFFFFF)):
        small = v <= np.uint64(mask)
        k = np.where(small, k + np.uint64(width), k)
        v = np.where(small, v << np.uint64(width), v)
    return k


def isqrt(y: ArrayLike, seeds: tuple[int, ...]) -> U64:
    """The C's square root of 0 < y < 2^62: a line seed and one Newton step, floored."""
    y = _u(y)
    table = np.asarray(seeds, dtype=np.uint64)
    k = clz_even(y)
    x = (y << k) >> np.uint64(32)                              # [2^30, 2^32)
    e = table[(x >> np.uint64(26)) - np.uint64(SEED_FIRST)]
    f = (x >> np.uint64(10)) & np.uint64(0xFFFF)
    s16 = e & np.uint64(0xFFFF)
    r = (e - s16) - s16 * f                                    # UQ2.30
    r2 = (r * r) >> np.uint64(32)                              # UQ4.28
    xr2 = (x * r2) >> np.uint64(32)                            # UQ4.28
    t = np.uint64(3 << 28) - xr2                               # UQ4.28
    r = ((r * t) >> np.uint64(29)) & np.uint64(0xFFFFFFFF)     # UQ2.30
    s = (x * r) >> np.uint64(32)                               # UQ2.30, sqrt(x / 2^32)
    return ((s << np.uint64(1)) & np.uint64(0xFFFFFFFF)) >> ((k >> np.uint64(1)) - np.uint64(1))


def edge_constants(d: Design, k: CompSet, neg: NDArray[np.bool_]) -> dict[str, Any]:
    """The constants ``ehss_compensate_with`` uses for each element: the set's A->T edge
    where u < 0, its P->A edge elsewhere (uint64 arrays; the shifts are common)."""
    out: dict[str, Any] = {name: np.uint64(v) if isinstance(v, int) else v
                           for name, v in d.constants(k.edges[0]).items()}
    for name in ("kp_q", "k2_q", "k0_q"):
        out[name] = np.where(neg, np.uint64(getattr(k.edges[1], name)),
                             np.uint64(getattr(k.edges[0], name)))
    return out


@dataclass(frozen=True)
class CompResult:
    u: I64        # commanded opening, Q15
    flags: I64    # FLAG_COMP_SAT (output at +-32767), FLAG_DP_CLAMPED (drop below D_min)
    dp: I64       # drop across the active edge (P->A for u >= 0), counts, clamped


def compensate_ex(d: Design, u_q15: ArrayLike, p1: ArrayLike, ps: ArrayLike,
                  pr: ArrayLike, k: CompSet | None = None) -> CompResult:
    """``ehss_compensate_with(k, ...)`` (``k`` default: the design set, ``ehss_compensate``)."""
    k = d.design if k is None else k
    u = np.asarray(u_q15, dtype=np.int64)
    p1 = np.asarray(p1, dtype=np.int64)
    ps = np.asarray(ps, dtype=np.int64)
    pr = np.asarray(pr, dtype=np.int64)
    u, p1, ps, pr = np.broadcast_arrays(u, p1, ps, pr)
    neg = u < 0
    c = edge_constants(d, k, neg)
    a = np.minimum(np.abs(u), 32767)
    dp = np.where(neg, p1 - pr, ps - p1)
    clamped = dp < d.d_min
    D = np.clip(dp, d.d_min, d.d_cap)
    A = _u(a)
    Du = _u(D)
    F = np.uint64(d.frac)
    P = (c["kp_q"] * A) >> c["kp_shift"]
    AD = A * Du
    W = w_terms(c, A, Du, AD)
    Y = A * W
    # A == 0 returns before the root in C; feed a harmless 1 here and mask the result below.
    S = isqrt(np.where(A == 0, np.uint64(1), Y), d.seeds)
    den = Du << F
    M = np.uint64(32767) * den
    sat = (P >= M) | (S >= M - np.minimum(P, M))
    num = np.where(sat, np.uint64(0), P + S + (den >> np.uint64(1)))
    U = np.where(sat, np.uint64(32767), num // den).astype(np.int64)
    U = np.where(a == 0, 0, U)
    out = np.where(neg, -U, U)
    flags = (np.where(np.abs(out) == 32767, FLAG_COMP_SAT, 0)
             | np.where(clamped, FLAG_DP_CLAMPED, 0))
    return CompResult(u=out, flags=flags.astype(np.int64), dp=D)


def compensate(d: Design, u_q15: ArrayLike, p1: ArrayLike, ps: ArrayLike,
               pr: ArrayLike, k: CompSet | None = None) -> I64:
    """``ehss_compensate`` (or ``ehss_compensate_with(k, ...)``): commanded opening (Q15) for
    a demand (Q15) and pressures (counts)."""
    return compensate_ex(d, u_q15, p1, ps, pr, k).u


def comp_for_temp(d: Design, oil_temp_dc: int) -> CompSet:
    """``ehss_comp_for_temp``: the table's entry nearest to the temperature (0.1 degC),
    clamped to the table's range."""
    return d.sets[d.schedule.index(oil_temp_dc)]


def p_term(d: Design, e: ArrayLike) -> I64:
    """The P term of ``ehss_loop_step``: round(K_p x_lsb N e) in Q15 codes, rounded half away
    from zero, its magnitude held at 2 u_limit (the sum with the feedforward is exact)."""
    e = np.asarray(e, dtype=np.int64)
    mag = _u(np.abs(e))
    v = (mag * np.uint64(d.kq_q) + np.uint64(1 << (d.kq_shift - 1))) >> np.uint64(d.kq_shift)
    v = np.minimum(v, np.uint64(2 * d.u_limit_q15)).astype(np.int64)
    return np.where(e < 0, -v, v)


def p1_high(d: Design, p1: ArrayLike, ps: ArrayLike) -> NDArray[np.bool_]:
    """P_1 above the bound the force balance allows (``Plausibility.bound``) at that supply;
    never where the check cannot fire."""
    pl = d.plausibility
    p1 = np.asarray(p1, dtype=np.int64)
    if not pl.can_fire:
        return np.zeros(p1.shape, dtype=bool)
    return p1 > pl.bound(np.asarray(ps, dtype=np.int64))


def fault_code(d: Design, ref: ArrayLike, pos: ArrayLike, p1: ArrayLike, ps: ArrayLike,
               pr: ArrayLike) -> tuple[I64, NDArray[np.bool_]]:
    """The fault of each step of a sequence from ``ehss_loop_init`` (along the first axis: each
    column of a 2-D array is a loop of its own), and whether P_1 was above its bound in a step
    without a fault (EHSS_FLAG_P1_HIGH): P1_IMPLAUSIBLE once P_1 was above it in
    ``p1_implausible_periods`` consecutive steps without a range fault."""
    ref, pos = np.asarray(ref, dtype=np.int64), np.asarray(pos, dtype=np.int64)
    p1, ps, pr = (np.asarray(v, dtype=np.int64) for v in (p1, ps, pr))
    pmax, xmax = d.p_max_counts, d.x_max_counts
    prange = (p1 > pmax) | (ps > pmax) | (pr > pmax)
    xrange = (pos < 0) | (pos > xmax) | (ref < 0) | (ref > xmax)
    high = p1_high(d, p1, ps) & ~prange & ~xrange
    # consecutive high steps up to each one (the C's counter, held at the count that faults)
    idx = np.broadcast_to(np.arange(high.shape[0]).reshape((-1,) + (1,) * (high.ndim - 1)),
                          high.shape)
    run = idx - np.maximum.accumulate(np.where(high, -1, idx), axis=0)
    impl = high & (run >= d.plausibility.periods)
    code = np.where(prange, FAULT_PRESSURE_RANGE,
                    np.where(xrange, FAULT_POSITION_RANGE,
                             np.where(impl, FAULT_P1_IMPLAUSIBLE, FAULT_NONE))).astype(np.int64)
    return code, high & ~impl


def loop_step_vec(d: Design, comp_on: ArrayLike, ref: ArrayLike, pos: ArrayLike,
                  p1: ArrayLike, ps: ArrayLike, pr: ArrayLike,
                  oil_temp_dc: int | None = None) -> dict[str, I64]:
    """``ehss_loop_step`` called once per element, in order, on one loop from
    ``ehss_loop_init`` (the loop remembers the reference of its last good step and how long
    P_1 has been implausible), after ``ehss_loop_set_oil_temp(oil_temp_dc)`` when given (else
    the design set). The steps run along the first axis: each column of 2-D inputs is a loop
    of its own."""
    ref = np.asarray(ref, dtype=np.int64)
    fault, high = fault_code(d, ref, pos, p1, ps, pr)
    ok = fault == FAULT_NONE
    refc = np.where(ok, ref, 0)
    posc = np.where(ok, pos, 0)
    lim = d.u_limit_q15
    total = p_term(d, refc - posc)
    u_ff = np.zeros(ref.shape, dtype=np.int64)
    if d.feedforward.on:
        # the reference change since the previous step, where that step had no fault
        prev_ok = np.concatenate([np.zeros_like(ok[:1]), ok[:-1]], axis=0)
        prev = np.concatenate([np.zeros_like(ref[:1]), ref[:-1]], axis=0)
        u_ff = d.feedforward.u(np.where(ok & prev_ok, ref - prev, 0), lim)
        total = total + u_ff
    u = np.clip(total, -lim, lim)
    pflags = np.where(np.abs(total) > lim, FLAG_P_SAT, 0) | np.where(high, FLAG_P1_HIGH, 0)
    k = None if oil_temp_dc is None else comp_for_temp(d, oil_temp_dc)
    c = compensate_ex(d, u, np.where(ok, p1, 0), np.where(ok, ps, 0), np.where(ok, pr, 0), k)
    on = np.asarray(comp_on, dtype=np.int64) != 0
    cmd = np.where(on, c.u, u)
    flags = pflags | np.where(on, c.flags, 0)
    dp = np.where(on, c.dp, 0)
    out = dict(u_cmd=np.where(ok, cmd, 0), u_demand=np.where(ok, u, 0),
               flags=np.where(ok, flags, FLAG_FAULT), fault=fault, dp=np.where(ok, dp, 0))
    if d.feedforward.on:
        out["u_ff"] = np.where(ok, u_ff, 0)
    return out


def small_drop_facts(d: Design) -> dict[str, dict[str, int | float]]:
    """What the compensator of the design set commands where the drop is clamped to D_min (a
    drop below it, zero or reversed), over every demand 1..32767 of each edge: the smallest
    demand whose command saturates, the command for 1 LSB, and the largest command-to-demand
    ratio (which is at the smallest demands: the laminar inverse grows like sqrt(u))."""
    a = np.arange(1, 32768, dtype=np.int64)
    out: dict[str, dict[str, int | float]] = {}
    for name, sign in (("pa", 1), ("at", -1)):
        u = sign * a
        # the drop D_min on the edge the sign of u opens: ps - p1 (u > 0), p1 - pr (u < 0)
        p1 = np.full(a.shape, d.d_min if sign < 0 else 0, dtype=np.int64)
        ps = np.full(a.shape, d.d_min, dtype=np.int64)
        cmd = np.abs(compensate(d, u, p1, ps, np.zeros(a.shape, dtype=np.int64)))
        sat = np.flatnonzero(cmd == 32767)
        out[name] = {"saturating_demand_q15": int(a[sat[0]]) if sat.size else 0,
                     "command_at_1_lsb_q15": int(cmd[0]),
                     "largest_gain": float(np.max(cmd / a))}
    return out
