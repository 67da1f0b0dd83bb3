"""Fixed-point design: integer constants, formats and the overflow proof of the generated C.

The compensator is computed in the division-last form (docs/math.md, "The compensator in
integers"; the dimensionless one is in "The compensator in real numbers").
With A = |u| in Q15 counts (N = 32767 is 100 %), D the active drop in pressure counts, clamped to
[D_min, D_cap], Dn = (P_S - P_R) / lsb the nominal drop in counts and kP = Dn / lambda:

    U = N u'' = ( P + sqrt(Y) ) / D,     P = kP A,
    Y = A W,   W = kP^2 A + (kP 2 mu N) D + (Dn / 2) (A D),

which is the stable form of docs/math.md multiplied through by N Dn / lambda (checked numerically by
the tests). Every quantity is an unsigned integer with F fractional bits per pressure-count unit
(P, sqrt(Y): 2^-F; W, Y: 2^-2F). The one division is the last step and is rounded to nearest,
so the result is within 0.5 LSB plus a few thousandths of the exact value.

The square root is a fixed number of steps, no data-dependent loop: normalise Y by an even
shift k (count leading zeros), take a straight-line 1/sqrt seed from a 48-entry table indexed
by its top bits, do one Newton step for 1/sqrt in Q30 with 32x32->64 products, multiply back.

kP differs per compensated edge (P->A for u >= 0, A->T for u < 0: each its own C_dt, R_c) and
per oil temperature (lambda ~ 1/nu), so kP's three constants (kp_q, k2_q, k0_q) come in sets,
one per edge and temperature of the schedule (docs/math.md, "Per-edge constants and the
oil-temperature schedule"); F, the shifts, the pairing and Dn/2's constant k3_q are common,
chosen for the largest kP of all (every other constant is then smaller and fits too).

Interval analysis: every intermediate is a monotone non-decreasing function of A, D and each
constant (each step is a sum, a product or a floor shift of non-negative terms), so its exact
range over the whole input space and every set is its value at (A, D) = (1, D_min) with the
component-wise smallest constants and at (N, D_cap) with the largest, computed here with Python
integers through the same operations. The design picks the largest F for which every range fits
its C type and records each one in the manifest (`proof`); if none does, the config is
rejected. The error bound is each edge's own (its constants' rounding), the worst reported.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ehss import __version__
from ehss.config import Config, config_sha256, key
from ehss.config.errors import DesignError
from .model import COMPENSATED_EDGES, CompensatorParams, compensator_from_config
from .narrow import NarrowPlan, narrow_plan
from .loop_design import (Feedforward, Plausibility, feedforward, loop_intermediates,
                          plausibility)
from .qformat import (Q15_ONE, TOL_BACK_TO_BACK_LSB, U32_MAX, U64_MAX, Intermediate,
                      frac_bits_for, round_half_away)

N = Q15_ONE

# 1/sqrt seed table: x = Yn >> 32 in [2^30, 2^32); index (x >> 26) - 16 in 0..47. Each entry
# packs a straight line over its interval: (T << 16) | S, with the seed in UQ2.30
#     r0 = (T << 16) - S f,   f = (x >> 10) & 0xFFFF (the position inside the interval),
# T the line's start in UQ2.14 and S its slope per f step in UQ2.30.
SEED_BITS = 6
SEED_FIRST = 1 << (SEED_BITS - 2)            # x >> 26 >= 16 for x >= 2^30
SEED_COUNT = (1 << SEED_BITS) - SEED_FIRST   # 48 entries
NEWTON_STEPS = 1
# The root's last step is (s << 1) >> (k/2 - 1) with s <= 2^30 (1 + eta): a radicand below 2^62
# has k >= 2.
Y_LIMIT = (1 << 62) - 1
_SAMPLES = 513  # points per interval where the seed's error is evaluated


def _seed_x(i: int, f: Any) -> Any:
    """X = x / 2^32 at position f (0..65535) of interval i."""
    return (SEED_FIRST + i) / 64.0 + f * 2.0 ** -22


@functools.lru_cache(maxsize=None)
def seed_table() -> tuple[int, ...]:
    """Packed (T << 16) | S lines fitted to 1/sqrt(X) on each interval (minimax offset)."""
    table = []
    for i in range(SEED_COUNT):
        r0 = 1.0 / math.sqrt(_seed_x(i, 0.0))
        r1 = 1.0 / math.sqrt(_seed_x(i, 65536.0))
        slope = round_half_away((r0 - r1) * 2.0 ** 14)       # UQ2.30 per f step
        f = np.linspace(0.0, 65535.0, _SAMPLES)
        # the secant lies above the convex 1/sqrt: lower the line by half its largest gap
        gap = (r0 - slope * f * 2.0 ** -30) - 1.0 / np.sqrt(_seed_x(i, f))
        start = round_half_away((r0 - 0.5 * float(gap.max())) * 2.0 ** 14)   # UQ2.14
        table.append((start << 16) | slope)
    return tuple(table)


def seed_values(entry: int, f: NDArray[np.int64]) -> NDArray[np.int64]:
    """r0 in UQ2.30 from a packed entry (as the C computes it)."""
    return (entry >> 16 << 16) - (entry & 0xFFFF) * f


def seed_rel_error(table: tuple[int, ...]) -> float:
    """Largest |r0 sqrt(X) - 1| of the seeds, sampled densely on every interval."""
    f = np.unique(np.concatenate([np.linspace(0, 65535, 4 * _SAMPLES).round(),
                                  [0.0, 65535.0]])).astype(np.int64)
    worst = 0.0
    for i, e in enumerate(table):
        r = seed_values(e, f) * 2.0 ** -30
        x = np.concatenate([_seed_x(i, f), _seed_x(i, f + 1023.0 / 1024.0)])
        rr = np.concatenate([r, r])
        worst = max(worst, float(np.max(np.abs(rr * np.sqrt(x) - 1.0))))
    return worst


@functools.lru_cache(maxsize=None)
def isqrt_rel_error_bound(table: tuple[int, ...]) -> float:
    """Bound on |s / sqrt(Y) - 1| of the square-root routine (s before the final floor)."""
    e = seed_rel_error(table) + 2.0 ** -20  # margin for the gaps between the samples
    trunc = 3.0 * 2.0 ** -28       # three floored products per Newton step, Q28/Q30
    for _ in range(NEWTON_STEPS):
        e = 1.5 * e * e + 0.5 * e ** 3 + trunc
    return e + 2.0 ** -29 + 2.0 ** -30  # final product floor, dropped bits of y << k


@dataclass(frozen=True)
class EdgeConstants:
    """One compensated edge at one oil temperature: its double model and its integer
    constants (the shifts are the design's, common to every set)."""

    params: CompensatorParams  # the double model, with the effective delta_min of the design
    kp_counts: float           # kP = Dn / lambda of this edge at this temperature
    kp_q: int
    k2_q: int
    k0_q: int
    error_bound_lsb: float     # this edge's own bound (its constants' rounding)

    @property
    def lam(self) -> float:
        return self.params.lam


@dataclass(frozen=True)
class CompSet:
    """The constants of both compensated edges at one oil temperature."""

    temp_c: float
    nu: float
    edges: tuple[EdgeConstants, EdgeConstants]   # [0] P->A (u >= 0), [1] A->T (u < 0)


@dataclass(frozen=True)
class Schedule:
    """The temperature table of the C (ehss_comp_for_temp): entry i is for min_dc + i step_dc
    (0.1 degC); a temperature is clamped to [min_dc, max_dc] and takes the nearest entry,
    i = ((t - min_dc + step_dc / 2) recip) >> shift (checked exact for every t of the range)."""

    on: bool
    min_dc: int
    max_dc: int
    step_dc: int
    count: int        # entries of the table (1 when off: the design temperature)
    recip: int
    shift: int

    def index(self, temp_dc: Any) -> Any:
        """The entry for a temperature in 0.1 degC (ints or int64 arrays), as the C computes."""
        t = np.clip(np.asarray(temp_dc, dtype=np.int64), self.min_dc, self.max_dc)
        i = ((t - self.min_dc + self.step_dc // 2) * self.recip) >> self.shift
        return int(i) if np.ndim(temp_dc) == 0 else i


@dataclass(frozen=True)
class Design:
    """Everything the templates substitute, worked out in Python (none of it in Jinja)."""

    generator_version: str
    config_sha256: str
    name: str
    # physics (double) the constants come from
    mu: float
    dp_nominal_pa: float
    supply_pa: float
    tank_pa: float
    pressure_lsb_pa: float
    position_lsb_m: float
    valve_L_m: float
    dn_counts: float
    delta_min: float          # effective: D_min / Dn
    # compensator constants common to every set
    d_min: int
    d_cap: int
    frac: int                 # F
    kp_shift: int
    k2_shift: int
    k0_shift: int
    k3_q: int
    k3_shift: int
    w_pair: str               # "ad", "d" or "": which term kP^2 A is summed with before a shift
    seeds: tuple[int, ...]
    # the constants per edge and oil temperature: sets[:schedule.count] is the C's table
    # (ehss_comp_for_temp), sets[design_set] the fixed design's (ehss_compensate; the last
    # entry when oil.temperature_c is not on the table's grid)
    sets: tuple[CompSet, ...]
    design_set: int
    schedule: Schedule
    # loop constants
    K_p: float                # 1/m, as configured
    kq: float                 # K_p in Q15 codes per position count (double)
    kq_q: int
    kq_shift: int
    u_limit_q15: int
    p_max_counts: int
    x_max_counts: int
    compensator_default: bool
    sample_period_s: float
    sample_period_us: int
    # the P_1 check and the velocity feedforward of the loop step (codegen/loop_design.py)
    plausibility: Plausibility
    feedforward: Feedforward
    # proof and accuracy: the compensator's intermediates, and the loop step's
    intermediates: tuple[Intermediate, ...] = field(default=())
    loop_intermediates: tuple[Intermediate, ...] = field(default=())
    isqrt_rel_error: float = 0.0
    error_bound_lsb: float = 0.0   # the worst over every edge of every set
    # the same arithmetic for cores without a 32x32->64 multiply or a divide (ARMv6-M)
    narrow: NarrowPlan | None = None

    def proof(self) -> list[dict[str, Any]]:
        return _rows(self.intermediates)

    def loop_proof(self) -> list[dict[str, Any]]:
        return _rows(self.loop_intermediates)

    @property
    def design(self) -> CompSet:
        """The set of the fixed design (oil.temperature_c)."""
        return self.sets[self.design_set]

    @property
    def params(self) -> CompensatorParams:
        """The double model of the design set's P->A edge (the manifest's lambda)."""
        return self.design.edges[0].params

    @property
    def lam(self) -> float:
        return self.params.lam

    @property
    def x_bits(self) -> int:
        """Bits of the largest position error, |ref - pos| <= x_max_counts."""
        return max(1, math.ceil(math.log2(self.x_max_counts + 1)))

    @property
    def design_temp_dc(self) -> int:
        """The design's oil temperature in 0.1 degC (the C's EHSS_OIL_TEMP_DESIGN_DC)."""
        return round(self.design.temp_c * 10.0)

    def constants(self, edge: EdgeConstants) -> dict[str, Any]:
        """The integer constants of one edge with the common shifts (for :func:`w_terms`)."""
        return dict(frac=self.frac, kp_q=edge.kp_q, kp_shift=self.kp_shift, k2_q=edge.k2_q,
                    k2_shift=self.k2_shift, k0_q=edge.k0_q, k0_shift=self.k0_shift,
                    k3_q=self.k3_q, k3_shift=self.k3_shift, w_pair=self.w_pair)


def _rows(rows: tuple[Intermediate, ...]) -> list[dict[str, Any]]:
    return [dict(asdict(i), headroom_bits=round(i.headroom_bits, 3)) for i in rows]


def w_terms(d: Any, A: Any, D: Any, AD: Any) -> Any:
    """W = kP^2 A + kP 2 mu N D + Dn/2 A D as the C forms it, on ints or uint64 arrays.

    ``d`` is the constants (a mapping or a :class:`Design`)."""
    g = d.__getitem__ if isinstance(d, dict) else lambda k: getattr(d, k)
    t2 = g("k2_q") * A
    t0 = g("k0_q") * D
    t3 = g("k3_q") * AD
    if g("w_pair") == "ad":
        return ((t2 + t3) >> g("k3_shift")) + (t0 >> g("k0_shift"))
    if g("w_pair") == "d":
        return ((t2 + t0) >> g("k0_shift")) + (t3 >> g("k3_shift"))
    return (t2 >> g("k2_shift")) + (t0 >> g("k0_shift")) + (t3 >> g("k3_shift"))


def _eval(d: dict[str, Any], A: int, D: int) -> dict[str, int]:
    """The generated arithmetic on exact Python integers (unsaturated path, for the proof)."""
    F = d["frac"]
    P = (d["kp_q"] * A) >> d["kp_shift"]
    AD = A * D
    W = w_terms(d, A, D, AD)
    Y = A * W
    S = math.isqrt(Y)
    den = D << F
    M = N * den
    pair_sum = {"ad": d["k2_q"] * A + d["k3_q"] * AD, "d": d["k2_q"] * A + d["k0_q"] * D,
                "": 0}[str(d["w_pair"])]
    return dict(P=P, AD=AD, W=W, Y=Y, S=S, den=den, M=M, pair=pair_sum,
                KA=d["kp_q"] * A, K2A=d["k2_q"] * A, K0D=d["k0_q"] * D, K3AD=d["k3_q"] * AD)


def _loop_constants(cfg: Config) -> dict[str, Any]:
    c, pos = cfg.controller, cfg.sensors.position
    kq = c.K_p * pos.lsb_m * N  # Q15 codes per count of position error
    if kq * pos.max_counts < 1.0:
        raise DesignError(key("controller.K_p"),
                          f"got {c.K_p:g} 1/m, which is {kq:.3g} Q15 LSB per position count: "
                          f"a full-range error gives less than 1 LSB; allowed: K_p >= "
                          f"{1.0 / (pos.lsb_m * N * pos.max_counts):.3g} 1/m")
    shift = min(frac_bits_for(kq), 56)
    if shift < 16:
        kmax = 65536.0 / (pos.lsb_m * N)
        raise DesignError(key("controller.K_p"),
                          f"got {c.K_p:g} 1/m, which is {kq:.6g} Q15 LSB per position count; its "
                          f"fixed-point form (uint32 with 16 or more fraction bits) would "
                          f"overflow; allowed: K_p < {kmax:.6g} 1/m")
    kq_q = round_half_away(kq * 2.0 ** shift)
    u_limit = max(1, round_half_away(c.u_limit * N))
    plaus, ff = plausibility(cfg), feedforward(cfg, u_limit)
    return dict(K_p=c.K_p, kq=kq, kq_q=kq_q, kq_shift=shift, u_limit_q15=u_limit,
                p_max_counts=cfg.sensors.pressure.max_counts, x_max_counts=pos.max_counts,
                compensator_default=c.compensator, sample_period_s=c.sample_period_s,
                sample_period_us=c.sample_period_us, plausibility=plaus, feedforward=ff,
                loop_intermediates=tuple(loop_intermediates(kq_q, shift, u_limit,
                                                            pos.max_counts, plaus, ff)))


# The config key each compensator constant answers to: kP = Dn / lambda (lambda from the
# oil and the valve; nu the widest-ranging of them), kP 2 mu N (mu = w / x_max), Dn / 2 (the
# pressure sensor's counts).
K_KEYS = {"kp": "oil.nu", "k2": "oil.nu", "k0": "valve.L", "k3": "sensors.pressure.lsb_pa"}
SHIFT_MAX_U64 = 63        # a uint64_t shifted right by at most 63


def _const(value: float, what: str, name: str, shift_max: int = SHIFT_MAX_U64
           ) -> tuple[int, int]:
    """(q, shift) with q = round(value 2^shift) in [2^31, 2^32): full 32-bit precision, the
    shift a count its C type allows (0..shift_max)."""
    # the shift frac_bits_for would find, roughly, first: 2^shift itself must stay a float
    rough = 31 - math.floor(math.log2(value)) if value > 0 and math.isfinite(value) else -1
    shift = frac_bits_for(value) if 0 <= rough <= shift_max + 1 else rough
    if not 0 <= shift <= shift_max:
        raise DesignError(key(K_KEYS[name]),
                          f"{what} = {value:.6g} needs a shift of {shift} to be a 32-bit "
                          f"constant; allowed: a shift of 0 to {shift_max} (the C shifts a "
                          f"{'uint64_t' if shift_max > 31 else 'uint32_t'})")
    return round_half_away(value * 2.0 ** shift), shift


def _comp_constants(F: int, kP: float, w2: float, dn: float) -> dict[str, Any]:
    kp_q, sp = _const(kP * 2.0 ** F, "kP 2^F", "kp")
    if sp > 32:  # the C forms P as the high word of KP_Q (a << (32 - KP_SHIFT))
        sp = 32
        kp_q = round_half_away(kP * 2.0 ** (F + sp))
    if sp < 15:
        raise DesignError(key(K_KEYS["kp"]), f"kP = Dn/lambda = {kP:.6g} counts is too large; "
                          "allowed: lambda = 8 c_dt w sqrt((P_S - P_R)/rho) / (r_c nu) > Dn / "
                          "2^15 (a thinner oil, a larger valve, or coarser pressure counts)")
    k2_q, s2 = _const(kP * kP * 2.0 ** (2 * F), "kP^2 2^2F", "k2")
    k0_q, s0 = _const(w2 * 2.0 ** (2 * F), "kP 2 mu N 2^2F", "k0")
    k3_q, s3 = _const(dn / 2.0 * 2.0 ** (2 * F), "Dn/2 2^2F", "k3")
    # The small kP^2 A term shares the shift of a partner whose own shift is not larger, so
    # the two are summed before one 64-bit shift (the partner keeps its full precision; the
    # error bound weighs kP^2 A's coarser constant by its small share of W).
    pair = "ad" if s3 <= s2 else ("d" if s0 <= s2 else "")
    if pair:
        s2 = s3 if pair == "ad" else s0
        k2_q = round_half_away(kP * kP * 2.0 ** (2 * F + s2))
    return dict(frac=F, kp_q=kp_q, kp_shift=sp, k2_q=k2_q, k2_shift=s2, k0_q=k0_q,
                k0_shift=s0, k3_q=k3_q, k3_shift=s3, w_pair=pair)


def _w_constant_error(d: dict[str, Any], kP: float, w2: float, dn: float, d_min: int,
                      d_cap: int) -> float:
    """Bound on W's relative error from its rounded constants: each constant's relative
    rounding error times the largest share of W its term takes (shares are monotone in A and
    D, so the largest is at a corner of the domain)."""
    F = d["frac"]
    terms = ((kP * kP, "k2_q", lambda A, D: kP * kP * A),
             (w2, "k0_q", lambda A, D: w2 * D),
             (dn / 2.0, "k3_q", lambda A, D: dn / 2.0 * A * D))
    total = 0.0
    for value, name, term in terms:
        shift = d[name.replace("_q", "_shift")]
        exact = value * 2.0 ** (2 * F + shift)
        rel = abs(d[name] - exact) / exact
        share = max(term(A, D) / sum(t(A, D) for _, _, t in terms)
                    for A in (1, N) for D in (d_min, d_cap))
        total += rel * share
    return total


def _intermediates(d_lo: dict[str, Any], d: dict[str, Any], d_min: int, d_cap: int
                   ) -> list[Intermediate]:
    """The ranges over the input space and every set: ``d_lo`` has the component-wise
    smallest constants of all edges and sets, ``d`` the largest (the shifts are common), and
    every quantity is non-decreasing in A, D and each constant."""
    F = d["frac"]
    lo, hi = _eval(d_lo, 1, d_min), _eval(d, N, d_cap)
    u32, u64 = "uint32_t", "uint64_t"
    def f(frac: int, width: int = 64) -> str:
        return f"UQ{width - frac}.{frac}" if frac else "integer"

    rows = [
        ("A", "uint32_t", "Q15", "1/32767 of full opening", 1, N, U32_MAX,
         "|u_q15|; -32768 reads as 32767"),
        ("D", "uint32_t", "integer", "1 pressure count", d_min, d_cap, U32_MAX,
         "active drop ps-p1 (u>0) or p1-pr (u<0), clamped to [D_min, D_cap]"),
        ("kp_q*A", u64, f(F + d["kp_shift"]), f"2^-{F + d['kp_shift']} count", lo["KA"],
         hi["KA"], U64_MAX, "product for P"),
        ("P", u32, f(F, 32), f"2^-{F} pressure count", lo["P"], hi["P"], U32_MAX,
         "kP A, floored: the linear term"),
        ("A*D", u32, "integer", "count", lo["AD"], hi["AD"], U32_MAX, "exact product"),
        ("k2_q*A", u64, f(2 * F + d["k2_shift"]), f"2^-{2 * F + d['k2_shift']} count^2",
         lo["K2A"], hi["K2A"], U64_MAX, "product for kP^2 A"),
        ("k0_q*D", u64, f(2 * F + d["k0_shift"]), f"2^-{2 * F + d['k0_shift']} count^2",
         lo["K0D"], hi["K0D"], U64_MAX, "product for kP 2 mu N D"),
        ("k3_q*AD", u64, f(2 * F + d["k3_shift"]), f"2^-{2 * F + d['k3_shift']} count^2",
         lo["K3AD"], hi["K3AD"], U64_MAX, "product for Dn/2 A D"),
        ("pair", u64, "", "", lo["pair"], hi["pair"], U64_MAX,
         "the two products summed before their common shift"),
        ("W", u64, f(2 * F), f"2^-{2 * F} count^2", lo["W"], hi["W"], U64_MAX,
         "sum of the three floored terms"),
        ("Y", u64, f(2 * F), f"2^-{2 * F} count^2", lo["Y"], hi["Y"], Y_LIMIT,
         "A W, the radicand; < 2^62 so the root's normalising shift k >= 2"),
        ("S", u32, f(F, 32), f"2^-{F} count", lo["S"], hi["S"], U32_MAX,
         "sqrt(Y) (1 +- eta), from (s << 2) >> k/2, k >= 2"),
        ("den", u32, f(F, 32), f"2^-{F} count", lo["den"], hi["den"], U32_MAX, "D << F"),
        ("M", u32, f(F, 32), f"2^-{F} count", lo["M"], hi["M"], U32_MAX,
         "N den: P + S >= M saturates"),
        ("num", u32, f(F, 32), f"2^-{F} count", 0, hi["M"] + (hi["den"] >> 1) - 1, U32_MAX,
         "P + S + den/2, formed only when P + S < M"),
        ("U", "uint32_t", "Q15", "1/32767 of full opening", 0, N, N,
         "(num / den), <= N because P + S < M"),
    ]
    return [Intermediate(*r) for r in rows]


def _edge_constants(F: int, shifts: dict[str, Any], kP: float, w2: float) -> dict[str, int]:
    """One edge's constants at the common shifts (at most those of the largest set, which
    the shifts were chosen for: each fits its uint32_t)."""
    return dict(kp_q=round_half_away(kP * 2.0 ** (F + shifts["kp_shift"])),
                k2_q=round_half_away(kP * kP * 2.0 ** (2 * F + shifts["k2_shift"])),
                k0_q=round_half_away(w2 * 2.0 ** (2 * F + shifts["k0_shift"])))


def _edge_bound(d: dict[str, Any], kP: float, w2: float, dn: float, d_min: int, d_cap: int,
                eta: float) -> float:
    """The error bound (LSB of Q15) of one edge's constants: docs/math.md, "Accuracy"."""
    F = d["frac"]
    w_min = _eval(d, 1, d_min)["W"]
    eta_w = 0.5 * (3.0 / w_min + _w_constant_error(d, kP, w2, dn, d_min, d_cap))
    # rounding; S relative (root, W); P's constant; S's and P's floors (1 unit each)
    kp_exact = kP * 2.0 ** (F + d["kp_shift"])
    return (0.5 + N * (eta + eta_w + abs(d["kp_q"] - kp_exact) / kp_exact)
            + 2.0 / (d_min * 2.0 ** F))


def schedule_for(cfg: Config) -> Schedule:
    """The temperature table's grid in 0.1 degC (one entry, the design's, when off) and the
    exact multiply-shift that finds the nearest entry."""
    c = cfg.controller
    if not c.oil_temp_schedule:
        t = round_half_away(cfg.oil.temperature_c * 10.0)
        return Schedule(on=False, min_dc=t, max_dc=t, step_dc=1, count=1, recip=0, shift=0)
    dc = {}
    for name in ("oil_temp_min_c", "oil_temp_max_c", "oil_temp_step_c"):
        v = getattr(c, name) * 10.0
        dc[name] = round_half_away(v)
        if abs(v - dc[name]) > 1e-6:
            raise DesignError(key(f"controller.{name}"),
                              f"got {getattr(c, name):g} degC; allowed: a whole number of "
                              "0.1 degC (the C's temperature unit)")
    lo, hi, step = dc["oil_temp_min_c"], dc["oil_temp_max_c"], dc["oil_temp_step_c"]
    if (hi - lo) % step:
        raise DesignError(key("controller.oil_temp_step_c"),
                          f"got {step / 10:g} degC over {lo / 10:g} to {hi / 10:g} degC; "
                          "allowed: a step that divides the range into whole steps")
    span, half = hi - lo, step // 2
    for shift in range(32):
        recip = -(-(1 << shift) // step)
        off = np.arange(span + 1, dtype=np.int64)
        if ((span + half) * recip < (1 << 31)
                and np.array_equal(((off + half) * recip) >> shift, (off + half) // step)):
            return Schedule(on=True, min_dc=lo, max_dc=hi, step_dc=step,
                            count=span // step + 1, recip=recip, shift=shift)
    raise AssertionError("no exact reciprocal for the temperature step")  # 2^31 > span^2


def _sets(cfg: Config, sch: Schedule, d_min: int, dn: float) -> tuple[list[Any], int]:
    """(temperature, nu, [(params, kP, w2) per edge]) per table entry, plus the design's at
    the end when oil.temperature_c is not on the grid; and the design's index."""
    temps = [(sch.min_dc + i * sch.step_dc) / 10.0 for i in range(sch.count)]
    design_dc = round_half_away(cfg.oil.temperature_c * 10.0)
    on_grid = (sch.min_dc <= design_dc <= sch.max_dc
               and (design_dc - sch.min_dc) % sch.step_dc == 0
               and abs(cfg.oil.temperature_c * 10.0 - design_dc) < 1e-9)
    if sch.on and not on_grid:
        temps.append(cfg.oil.temperature_c)
    index = sch.index(design_dc) if on_grid else len(temps) - 1
    out = []
    for i, t in enumerate(temps):
        t_arg = None if i == index else t   # the design set is exactly the fixed design's
        edges = []
        for e in COMPENSATED_EDGES:
            p = compensator_from_config(cfg, edge=e, temp_c=t_arg)
            kP = dn / p.lam
            edges.append((CompensatorParams(orifice=p.orifice, dp_nominal=p.dp_nominal,
                                            delta_min=d_min / dn), kP, kP * 2.0 * p.mu * N))
        out.append((t, edges[0][0].orifice.nu, edges))
    return out, index


def design(cfg: Config) -> Design:
    """Work out the integer constants for ``cfg`` (each compensated edge, each temperature of
    the schedule) and prove that nothing can overflow for any of them."""
    p = compensator_from_config(cfg)
    sha = config_sha256(cfg)
    lsb = cfg.sensors.pressure.lsb_pa
    dn = p.dp_nominal / lsb
    mu = p.mu
    d_min = max(1, math.ceil(cfg.controller.delta_min * dn - 1e-9))
    d_cap = cfg.sensors.pressure.max_counts
    sch = schedule_for(cfg)
    raw, design_index = _sets(cfg, sch, d_min, dn)
    every = [e for _t, _nu, edges in raw for e in edges]
    kP = max(kp for _p, kp, _w in every)      # the largest set sets the shifts (w2 ~ kP)
    w2 = kP * 2.0 * mu * N
    lam = dn / kP
    largest = _largest_key(cfg, raw, design_index, kP)

    f_div = 0
    while (2 * N + 1) * d_cap * (1 << (f_div + 1)) < (1 << 33):
        f_div += 1
    chosen = None
    failure = "no fraction bits tried"
    failure_key = _dominant_key(kP, w2, dn, d_cap, largest)
    for F in range(f_div, -1, -1):
        try:
            d = _comp_constants(F, kP, w2, dn)
        except DesignError as e:
            failure, failure_key = e.detail, _kp_key(e.key, largest)
            continue
        qs = [_edge_constants(F, d, kp, w) for _p, kp, w in every]
        d_lo = dict(d, **{k: min(q[k] for q in qs) for k in ("kp_q", "k2_q", "k0_q")})
        d_hi = dict(d, **{k: max(q[k] for q in qs) for k in ("kp_q", "k2_q", "k0_q")})
        rows = _intermediates(d_lo, d_hi, d_min, d_cap)
        worst = max(rows, key=lambda r: r.hi / r.limit)
        if worst.hi <= worst.limit:
            chosen = (d, qs, d_lo, d_hi, rows)
            break
        failure = f"{worst.name} reaches {worst.hi} > {worst.limit}"
    if chosen is None:
        raise DesignError(failure_key, f"no overflow-free fixed-point design even with F = 0 "
                          f"({failure}; lambda = {lam:.4g}, mu = {mu:.4g}, Dn = {dn:.4g} "
                          "counts); allowed: configs whose radicand A W fits 64 bits")
    d, qs, d_lo, d_hi, rows = chosen
    F = d["frac"]
    seeds = seed_table()
    eta = isqrt_rel_error_bound(seeds)
    sets = []
    it = iter(qs)
    for t, nu, edges in raw:
        out_edges = []
        for params, kp, w in edges:
            q = next(it)
            out_edges.append(EdgeConstants(params=params, kp_counts=kp, **q,
                                           error_bound_lsb=_edge_bound(dict(d, **q), kp, w, dn,
                                                                       d_min, d_cap, eta)))
        sets.append(CompSet(temp_c=t, nu=nu, edges=(out_edges[0], out_edges[1])))
    worst_set = max(sets, key=lambda s: max(e.error_bound_lsb for e in s.edges))
    bound = max(e.error_bound_lsb for e in worst_set.edges)
    if bound > TOL_BACK_TO_BACK_LSB:
        where = (f" at {worst_set.temp_c:g} degC" if sch.on else "")
        raise DesignError(key("controller.delta_min"),
                          f"the design's error bound is {bound:.3g} LSB of Q15 (F = {F}, "
                          f"D_min = {d_min} counts{where}); allowed: at most "
                          f"{TOL_BACK_TO_BACK_LSB:g} LSB: a larger delta_min or finer pressure "
                          "counts")
    rows_by = {r.name: r for r in rows}
    try:
        narrow = narrow_plan(d, [dict(d, **q) for q in qs], d_min, d_cap, rows_by["Y"].lo,
                             rows_by["P"].hi, rows_by["S"].hi)
    except DesignError as e:   # narrow's proof speaks of the arithmetic, not of the config
        raise DesignError(_dominant_key(kP, w2, dn, d_cap, largest), e.detail) from None
    common = {k: d[k] for k in ("frac", "kp_shift", "k2_shift", "k0_shift", "k3_q",
                                "k3_shift", "w_pair")}
    out = Design(
        generator_version=__version__, config_sha256=sha, name=cfg.name, mu=mu,
        dp_nominal_pa=p.dp_nominal, supply_pa=cfg.supply.P_S, tank_pa=cfg.supply.P_R,
        pressure_lsb_pa=lsb,
        position_lsb_m=cfg.sensors.position.lsb_m, valve_L_m=cfg.valve.L, dn_counts=dn,
        delta_min=d_min / dn, d_min=d_min, d_cap=d_cap, seeds=seeds, **common,
        sets=tuple(sets), design_set=design_index, schedule=sch,
        **_loop_constants(cfg), intermediates=tuple(rows), isqrt_rel_error=eta,
        error_bound_lsb=bound, narrow=narrow)
    check_literals(out)
    return out


def _largest_key(cfg: Config, raw: list[Any], design_index: int, kP: float) -> str | None:
    """The config key that made the largest kP, when it is not the plain design's: the
    schedule's coldest end, or the edge's own parameter (None: the keys of K_KEYS)."""
    for i, (_t, _nu, edges) in enumerate(raw):
        for name, (_p, kp, _w) in zip(COMPENSATED_EDGES, edges):
            if kp == kP:
                if i != design_index:
                    return key("controller.oil_temp_min_c")
                own = getattr(cfg.valve, name)
                if own.R_c or own.C_dt:
                    return key(f"valve.{name}.{'R_c' if own.R_c else 'C_dt'}")
    return None


def _kp_key(k: str, largest: str | None) -> str:
    """``k``, or the key of the largest kP where ``k`` is one of kP's constants'."""
    kp_keys = {key(K_KEYS[n]) for n in ("kp", "k2", "k0")}
    return largest if largest is not None and k in kp_keys else k


def _dominant_key(kP: float, w2: float, dn: float, d_cap: int,
                  largest: str | None = None) -> str:
    """The config key of the largest term of W at the top of the domain (A = N, D = D_cap):
    the one to change when W or its products do not fit."""
    terms = {"k2": kP * kP * N, "k0": w2 * d_cap, "k3": dn / 2.0 * N * d_cap}
    return _kp_key(key(K_KEYS[max(terms, key=terms.__getitem__)]), largest)


def check_literals(d: Design) -> None:
    """Every integer the templates print, against the C type it is used in (ehss_ctrl.[ch]):
    refused with the config key it comes from when it does not fit."""
    x_bits = d.x_bits
    rows = (
        # (value, lo, hi, key, what and where)
        (d.frac, 0, 31, "sensors.pressure.max_counts", "EHSS_F, a uint32_t shift"),
        (d.kp_shift, 15, 32, K_KEYS["kp"], "EHSS_KP_SHIFT (32 - it shifts a)"),
        (d.k2_shift, 0, SHIFT_MAX_U64, K_KEYS["k2"], "EHSS_K2_SHIFT, a uint64_t shift"),
        (d.k0_shift, 0, SHIFT_MAX_U64, K_KEYS["k0"], "EHSS_K0_SHIFT, a uint64_t shift"),
        (d.k3_shift, 0, SHIFT_MAX_U64, K_KEYS["k3"], "EHSS_K3_SHIFT, a uint64_t shift"),
        *((getattr(e, q), lo, U32_MAX, K_KEYS[q[:2]], f"{q} of the constant sets, a uint32_t")
          for s in d.sets for e in s.edges for q, lo in (("kp_q", 1), ("k2_q", 0), ("k0_q", 0))),
        (d.k3_q, 0, U32_MAX, K_KEYS["k3"], "EHSS_K3_Q, a uint32_t"),
        (d.kq_q, 1, U32_MAX, "controller.K_p", "EHSS_KQ_Q, a uint32_t"),
        (d.kq_shift, 1, SHIFT_MAX_U64, "controller.K_p", "EHSS_KQ_SHIFT, a uint64_t shift"),
        (x_bits + 32, 33, SHIFT_MAX_U64, "sensors.position.max_counts",
         "bits of |e| KQ_Q, a uint64_t with 2^(KQ_SHIFT-1) added"),
        (d.u_limit_q15, 1, Q15_ONE, "controller.u_limit", "EHSS_U_LIMIT, Q15"),
        (d.plausibility.f_counts, 0, 65536, "cylinder.max_external_force_n",
         "EHSS_P1_F_COUNTS, pressure counts summed in uint32_t"),
        (d.plausibility.r_q, 1, 65536, "cylinder.rod_m",
         "EHSS_P1_R_Q, times a uint16_t plus 0xFFFF in uint32_t"),
        (d.plausibility.tol_counts, 1, 65536, "controller.p1_margin_pa",
         "EHSS_P1_TOL_COUNTS, pressure counts summed in uint32_t"),
        (d.plausibility.periods, 1, 65535, "controller.p1_implausible_periods",
         "EHSS_P1_PERIODS, a uint16_t count"),
        *(((q, 1, U32_MAX, "controller.feedforward",
            "EHSS_FF_Q_*, a uint32_t") for q in (d.feedforward.q_ext, d.feedforward.q_ret))
          if d.feedforward.on else ()),
        *(((d.feedforward.shift, 1, SHIFT_MAX_U64, "controller.feedforward",
            "EHSS_FF_SHIFT, a uint64_t shift"),) if d.feedforward.on else ()),
        (d.d_min, 1, d.d_cap, "controller.delta_min", "EHSS_D_MIN, counts up to D_CAP"),
        (d.d_cap, 1, 65535, "sensors.pressure.max_counts", "EHSS_D_CAP, a uint16_t"),
        (d.sample_period_us, 1, U32_MAX, "controller.sample_period_s",
         "EHSS_CTRL_PERIOD_US, a uint32_t"),
        (round(d.pressure_lsb_pa * 1000.0), 1, U32_MAX, "sensors.pressure.lsb_pa",
         "EHSS_PRESSURE_LSB_MPA, a uint32_t"),
        (round(d.position_lsb_m * 1e9), 1, U32_MAX, "sensors.position.lsb_m",
         "EHSS_POSITION_LSB_NM, a uint32_t"),
        (d.x_max_counts, 1, (1 << 31) - 1, "sensors.position.max_counts",
         "EHSS_POSITION_MAX_COUNTS, an int32_t"),
    )
    for value, lo, hi, path, what in rows:
        if not lo <= value <= hi:
            raise DesignError(key(path), f"the generated {what} would be {value}; allowed: "
                              f"{lo} to {hi}")
