"""The narrow path of ehss_compensate: the same integers on cores without a 32x32->64 multiply
or a divide instruction (ARMv6-M: Cortex-M0/M0+); docs/math.md, "The narrow path".

Every 64-bit quantity of the wide path is held as digits of 2^16 in uint32_t words, and
every product is a 16x16->32 or 32x16->32 one (one MULS), so no library call is needed.
The statements are built here as small expression trees that carry their exact range over
the input space (interval arithmetic: sums, products and right shifts of non-negative
values are monotone; a mask is bounded by itself); a statement whose range could reach
2^32 is refused. The values are the wide path's, bit for bit: each step is an identity of
integers (a floor by 2^s of a sum of digits, a sum of digits, a product of digits).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ehss.config.errors import DesignError
from .qformat import Q15_ONE, U32_MAX

N = Q15_ONE

U16 = 0xFFFF


@dataclass(frozen=True)
class Expr:
    """A uint32_t expression of the narrow path and its range [lo, hi] over the inputs."""

    op: str                       # "var", "const", "+", "*", ">>", "<<", "&"
    args: tuple[Any, ...]
    lo: int
    hi: int
    cname: str = ""               # a constant's or variable's C spelling, e.g. "(EHSS_K3_Q >> 16)"

    def c(self) -> str:
        """C text (fully parenthesised inside, none outside)."""
        if self.op == "var":
            return self.cname or str(self.args[0])
        if self.op == "const":
            return self.cname or f"{self.args[0]}u"
        a, b = self.args
        right = f"{b}u" if self.op in (">>", "<<") else (
            f"0x{b:X}u" if self.op == "&" else _paren(b))
        return f"{_paren(a)} {self.op} {right}"

    def ev(self, env: dict[str, Any]) -> Any:
        """The value on Python ints or numpy uint64 arrays (exact: every value < 2^32)."""
        if self.op == "var":
            return env[self.args[0]]
        if self.op == "const":
            return _np_like(env, self.args[0])
        a = self.args[0].ev(env)
        b = self.args[1]
        if self.op == "+":
            return a + b.ev(env)
        if self.op == "*":
            return a * b.ev(env)
        k = _np_like(env, b)
        return {">>": lambda: a >> k, "<<": lambda: a << k, "&": lambda: a & k}[self.op]()


def _paren(e: Expr) -> str:
    return e.c() if e.op in ("var", "const") else f"({e.c()})"


def _np_like(env: dict[str, Any], v: int) -> Any:
    arr = next((x for x in env.values() if isinstance(x, np.ndarray)), None)
    return np.uint64(v) if arr is not None else v


def _checked(op: str, args: tuple[Any, ...], lo: int, hi: int) -> Expr:
    if hi > U32_MAX:
        raise DesignError("valve", f"the ARMv6-M path's {op} reaches {hi} > 2^32 - 1; "
                          "allowed: configs whose products fit 32-bit digits")
    return Expr(op, args, lo, hi)


def ex_var(name: str, lo: int, hi: int, cname: str = "") -> Expr:
    return Expr("var", (name,), lo, hi, cname)


def ex_const(v: int, cname: str = "") -> Expr:
    return Expr("const", (v,), v, v, cname)


def ex_add(x: Expr, y: Expr) -> Expr:
    if x.op == "const" and x.lo == 0:
        return y
    if y.op == "const" and y.lo == 0:
        return x
    if x.op == "const" and y.op == "const":
        return ex_const(x.lo + y.lo)
    return _checked("+", (x, y), x.lo + y.lo, x.hi + y.hi)


def ex_mul(x: Expr, y: Expr) -> Expr:
    for p, q in ((x, y), (y, x)):
        if p.op == "const" and p.lo == 0:
            return ex_const(0)
        if p.op == "const" and p.lo == 1:
            return q
    return _checked("*", (x, y), x.lo * y.lo, x.hi * y.hi)


def ex_shr(x: Expr, k: int) -> Expr:
    if k == 0:
        return x
    if x.op == "const":
        return ex_const(x.lo >> k)
    return Expr(">>", (x, k), x.lo >> k, x.hi >> k)


def ex_shl(x: Expr, k: int) -> Expr:
    if k == 0:
        return x
    if x.op == "const":
        return ex_const(x.lo << k)
    return _checked("<<", (x, k), x.lo << k, x.hi << k)


def ex_and(x: Expr, mask: int) -> Expr:
    if x.hi <= mask:
        return x
    if x.op == "const":
        return ex_const(x.lo & mask)
    return Expr("&", (x, mask), 0, mask)


class NarrowProgram:
    """Straight-line uint32_t statements (``name = expr``) building digits of 2^16."""

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self.stmts: list[tuple[str, Expr]] = []

    def let(self, e: Expr) -> Expr:
        if e.op in ("var", "const"):
            return e
        name = f"{self.prefix}{len(self.stmts)}"
        self.stmts.append((name, e))
        return ex_var(name, e.lo, e.hi)

    def kmul(self, k: list[Expr], v: Expr) -> list[Expr]:
        """Digits of k v for a 32-bit constant's digits k (:meth:`kdigits`, or the run-time
        constants' :func:`set_digits`) and v < 2^16: [k_lo v, k_hi v]."""
        if v.hi > U16:
            raise DesignError("valve", f"the ARMv6-M path multiplies a 32-bit constant by a "
                              f"value up to {v.hi} >= 2^16")
        return [self.let(ex_mul(h, v)) for h in k]

    @staticmethod
    def kdigits(c: int, name: str) -> list[Expr]:
        """The constant ``name`` = c as digits, printed as its halves."""
        lo, hi = c & U16, c >> 16
        return [ex_const(lo, f"({name} & 0xFFFFu)" if lo > 1 else ""),
                ex_const(hi, f"({name} >> 16)" if hi > 1 else "")]

    def normalize(self, x: list[Expr], upto: int | None = None,
                  split_top: bool = False) -> list[Expr]:
        """Carry so that digits 0..top-1 are below 2^16; the digit ``top`` (``upto``, by
        default the last) takes the carries, and ``split_top`` splits it too."""
        top = len(x) - 1 if upto is None else upto
        split = split_top and upto is None
        out: list[Expr] = []
        carry = ex_const(0)
        for i, xi in enumerate(x):
            if i > top:
                out.append(xi)
                continue
            t = ex_add(xi, carry)
            carry = ex_const(0)
            if t.hi <= U16 or (i == top and not split):
                out.append(t)
                continue
            t = self.let(t)
            out.append(ex_and(t, U16))
            carry = ex_shr(t, 16)
            if i == top:
                out.append(carry)
        return out

    def add(self, x: list[Expr], y: list[Expr]) -> list[Expr]:
        """Digitwise sum (carrying first where a digit sum could reach 2^32)."""
        n = max(len(x), len(y))
        x = x + [ex_const(0)] * (n - len(x))
        y = y + [ex_const(0)] * (n - len(y))
        if any(a.hi + b.hi > U32_MAX for a, b in zip(x, y)):
            x, y = self.normalize(x), self.normalize(y)
            n = max(len(x), len(y))
            x = x + [ex_const(0)] * (n - len(x))
            y = y + [ex_const(0)] * (n - len(y))
        return [ex_add(a, b) for a, b in zip(x, y)]

    def mul_small(self, x: list[Expr], v: Expr) -> list[Expr]:
        """Digits of x v for v < 2^16 (x carried first where a digit product could overflow)."""
        if any(xi.hi * v.hi > U32_MAX for xi in x[:-1]):
            x = self.normalize(x)
        return [self.let(ex_mul(xi, v)) for xi in x]

    def floor_shift(self, x: list[Expr], s: int) -> list[Expr]:
        """Digits of floor(x / 2^s)."""
        q, r = divmod(s, 16)
        if q >= len(x):
            x = x + [ex_const(0)] * (q + 1 - len(x))
        if q:
            # carry the digits below q into digit q; below it they are < 2^16 each, so their
            # sum is < 2^(16 q) and the floor drops it exactly
            x = self.normalize(x, upto=q)[q:]
        if r == 0:
            return x
        x = [self.let(xi) for xi in x]
        out = []
        for j, xj in enumerate(x):
            y = ex_shr(xj, r)
            if j + 1 < len(x):
                y = ex_add(y, ex_shl(ex_and(x[j + 1], (1 << r) - 1), 16 - r))
            out.append(y)
        return out

    def to_u32(self, x: list[Expr]) -> Expr:
        """The value of digits known to be < 2^32."""
        x = self.normalize(x)
        if any(xi.hi for xi in x[2:]):
            raise DesignError("valve", "the ARMv6-M path: a 32-bit quantity spans 3 digits")
        v = x[0]
        if len(x) > 1:
            v = ex_add(v, ex_shl(x[1], 16))
        return v


# The constants that differ per edge and oil temperature (kP 2^F, kP^2 2^2F, kP 2 mu N 2^2F):
# read at run time from the edge's constants, which the narrow path keeps as two 16-bit digits
# (e->kp_q[0] the low, e->kp_q[1] the high), the variables <short>l and <short>h here.
SET_CONSTANTS = {"kp_q": "kp", "k2_q": "k2", "k0_q": "k0"}


def set_digits(sets: list[dict[str, Any]]) -> dict[str, list[Expr]]:
    """Each run-time constant as its two digits, variables ranging from the smallest to the
    largest digit over every edge of every set (the statements are monotone in each)."""
    out = {}
    for name, short in SET_CONSTANTS.items():
        lo = [s[name] & U16 for s in sets]
        hi = [s[name] >> 16 for s in sets]
        out[name] = [ex_var(f"{short}l", min(lo), max(lo), f"e->{name}[0]"),
                     ex_var(f"{short}h", min(hi), max(hi), f"e->{name}[1]")]
    return out


def digit_env(consts: dict[str, Any]) -> dict[str, Any]:
    """The digit variables' values for one edge's constants (ints or uint64 arrays)."""
    out = {}
    for name, short in SET_CONSTANTS.items():
        out[f"{short}l"] = consts[name] & (np.uint64(U16) if isinstance(consts[name], np.ndarray)
                                           else U16)
        out[f"{short}h"] = consts[name] >> (np.uint64(16) if isinstance(consts[name], np.ndarray)
                                            else 16)
    return out


@dataclass(frozen=True)
class NarrowPlan:
    """The narrow path's statements, its proof and its division, worked out for the C."""

    p_stmts: tuple[tuple[str, Expr], ...]    # P = kP A (floored), in compensate
    p: Expr
    root_stmts: tuple[tuple[str, Expr], ...]  # Y = A W as (hi, lo), in ehss_root16
    y_hi: Expr
    y_lo: Expr
    div_steps: tuple[int, ...]               # correction steps of the division: 4, 2, 1 ...
    div_deficiency: int                      # the reciprocal's quotient is at most this low
    clz_branch: str                          # "hi", "lo" or "both": which bytes of D occur
    sat_form: str                            # "even" (F >= 1) or "odd": the saturation limit

    def proof_lines(self) -> list[str]:
        """One line per statement: name = expression, range, bits spare below 2^32."""
        out = []
        for name, e in (*self.p_stmts, ("P", self.p), *self.root_stmts,
                        ("hi", self.y_hi), ("lo", self.y_lo)):
            spare = math.log2((U32_MAX + 1) / (e.hi + 1))
            out.append(f"{name} = {e.c()}: {e.lo}..{e.hi} ({spare:.2f} bits spare)")
        return out

    def evaluate(self, A: Any, D: Any, consts: dict[str, Any]) -> dict[str, Any]:
        """P, and Y's words, for one edge's constants (``consts``: kp_q, k2_q, k0_q), on ints
        or uint64 arrays (the tests compare with the golden)."""
        env: dict[str, Any] = {"a": A, "d": D, **digit_env(consts)}
        for name, e in (*self.p_stmts, *self.root_stmts):
            env[name] = e.ev(env)
        return dict(P=self.p.ev(env), hi=self.y_hi.ev(env), lo=self.y_lo.ev(env))


# Reciprocal of the normalised divisor dn in [2^15, 2^16): 128 straight lines over dn >> 8,
# R(dn) = (T - S dn) >> 7 for the line of i = (dn >> 8) - 128, packed in one word as
# (S << 24) | T, each R at most 2^31 / dn. With 128 lines the quotient
# q0 = ((nn >> 15) R) >> 16 is at most 3 below floor(nn / dn) for every dn and every numerator
# a design can divide (nn < (N + 1/2) dn), so two correction steps (2, 1) suffice whatever the
# config; with 64 lines it can be 4 below (three steps).
RECIP_BITS = 7
RECIP_EXTRA = 7              # the lines are kept in 2^-7
RECIP_T_BITS = 24            # T < 2^24 below the slope's byte
RECIP_MAX_DEFICIENCY = 3     # covered by the two binary steps 2, 1
_RECIP_SLOPES = 4            # slopes tried on either side of the secant's


def _deficiency_bound(nn: Any, dn: Any, R: Any) -> Any:
    """The largest integer below nn (1/dn - R/2^31) + R/2^16 + 1, which bounds
    floor(nn / dn) - q0 for q0 = ((nn >> 15) R) >> 16 when R dn <= 2^31. Exact on int64 arrays:
    nn < 2^31, 0 <= 2^31 - R dn <= 2^31 and dn < 2^16 keep the sum below 2^63."""
    nn, dn, R = (np.asarray(x, dtype=np.int64) for x in (nn, dn, R))
    num = nn * ((1 << 31) - R * dn) + R * dn * (1 << 15) + dn * (1 << 31)
    return -(-num // (dn << 31)) - 1


def _nn_any(dn: Any) -> Any:
    """The largest normalised numerator of any design's unsaturated path, (N + 1/2) dn - 1/2."""
    return ((2 * N + 1) * np.asarray(dn, dtype=np.int64) - 1) // 2


@functools.lru_cache(maxsize=None)
def recip_table() -> tuple[int, ...]:
    """The packed lines (S << 24) | T: T the start (offset to dn = 0) and S the fall per unit of
    dn, both in 2^-7. On each interval the slope is the one (near the secant's) that gives the
    smallest deficiency at the largest numerator, and the start the largest for which every
    R(dn) of the interval is at most floor(2^31 / dn); both evaluated exactly, dn by dn."""
    n = 1 << RECIP_BITS
    width = 1 << (15 - RECIP_BITS)
    table = []
    for i in range(n):
        dn = np.arange((n + i) * width, (n + i + 1) * width, dtype=np.int64)
        # (start - slope dn) >> 7 <= floor(2^31 / dn)  iff  start <= cap + slope dn
        cap = (((1 << 31) // dn) << RECIP_EXTRA) + ((1 << RECIP_EXTRA) - 1)
        scale = 2.0 ** (31 + RECIP_EXTRA)
        secant = (scale / float(dn[0]) - scale / float(dn[0] + width)) / width
        best: tuple[tuple[int, float], int, int] | None = None
        for slope in range(max(0, math.floor(secant) - _RECIP_SLOPES),
                           math.ceil(secant) + _RECIP_SLOPES + 1):
            start = int(np.min(cap + slope * dn))
            R = (start - slope * dn) >> RECIP_EXTRA
            key = (int(np.max(_deficiency_bound(_nn_any(dn), dn, R))),
                   float(np.max(2.0 ** 31 / dn - R)))
            if best is None or key < best[0]:
                best = (key, start, slope)
        assert best is not None
        _key, start, slope = best
        # the C takes T - S dn as the low 24 bits of e - S dn: exact when 0 <= T - S dn < 2^24
        assert 0 <= slope < (1 << (32 - RECIP_T_BITS)) and 0 < start < (1 << RECIP_T_BITS)
        assert int(np.min(start - slope * dn)) >= 0
        table.append((slope << RECIP_T_BITS) | start)
    # checked exactly, for every dn: R is at most 2^31 / dn, above zero and below 2^16, and
    # the quotient from it is at most RECIP_MAX_DEFICIENCY too low at any numerator of any
    # design
    dn = np.arange(1 << 15, 1 << 16, dtype=np.int64)
    R = _recip_values(dn, tuple(table))
    assert np.all(R * dn <= (1 << 31)) and np.all(R > 0) and np.all(R < (1 << 16))
    assert int(np.max(_deficiency_bound(_nn_any(dn), dn, R))) <= RECIP_MAX_DEFICIENCY
    return tuple(table)


def _recip_values(dn: Any, table: tuple[int, ...]) -> Any:
    dn = np.asarray(dn, dtype=np.int64)
    e = np.asarray(table, dtype=np.int64)[(dn >> (15 - RECIP_BITS)) - (1 << RECIP_BITS)]
    low = (e - (e >> RECIP_T_BITS) * dn) & ((1 << RECIP_T_BITS) - 1)
    return low >> RECIP_EXTRA


def recip_values(dn: Any) -> Any:
    """R(dn) as the C computes it: ((e - (e >> 24) dn) & 0xFFFFFF) >> 7."""
    return _recip_values(dn, recip_table())


def clz16(d: Any) -> Any:
    """Leading zeros of a 16-bit value d >= 1 (as the C's byte table gives them)."""
    d = np.asarray(d, dtype=np.int64)
    bl = np.floor(np.log2(d)).astype(np.int64) + 1
    return 16 - bl


@functools.lru_cache(maxsize=None)
def division_deficiency(d_min: int, d_cap: int, frac: int) -> int:
    """How far below floor(n / D) the reciprocal's quotient can be, over every D of the
    design and every numerator of the unsaturated path (n < N den + den/2, den = D 2^F):
    with dn = D << c, nn = (n >> F) << c and q0 = ((nn >> 15) R(dn)) >> 16,

        q0 <= q = floor(nn / dn)   (R dn <= 2^31)
        q - q0 < nn_max (1/dn - R/2^31) + R/2^16 + 1

    evaluated exactly, D by D. At most RECIP_MAX_DEFICIENCY for any config (recip_table)."""
    D = np.arange(d_min, d_cap + 1, dtype=np.int64)
    c = clz16(D)
    dn = D << c
    den = D << frac
    nn = ((N * den + (den >> 1) - 1) >> frac) << c
    assert int(nn.max()) < (1 << 31)
    worst = int(np.max(_deficiency_bound(nn, dn, recip_values(dn))))
    assert worst <= RECIP_MAX_DEFICIENCY
    return worst


def narrow_plan(d: dict[str, Any], sets: list[dict[str, Any]], d_min: int, d_cap: int,
                y_min: int, p_max: int, s_max: int) -> NarrowPlan:
    """The statements for the common shifts of ``d`` and the run-time constants of every
    edge of every set in ``sets`` (their digits are variables over the sets' range)."""
    kv = set_digits(sets)
    a = ex_var("a", 1, N)
    dv = ex_var("d", d_min, d_cap)
    pp = NarrowProgram("pk")
    P = pp.to_u32(pp.floor_shift(pp.kmul(kv["kp_q"], a), d["kp_shift"]))
    g = NarrowProgram("t")
    k3 = g.kdigits(d["k3_q"], "EHSS_K3_Q")
    if d["w_pair"] == "ad":      # floor(A (K3 D + K2) / 2^s3) + floor(K0 D / 2^s0)
        V = g.normalize(g.add(g.kmul(k3, dv), kv["k2_q"]), split_top=True)
        terms = [g.floor_shift(g.mul_small(V, a), d["k3_shift"]),
                 g.floor_shift(g.kmul(kv["k0_q"], dv), d["k0_shift"])]
    else:
        k3d = g.normalize(g.kmul(k3, dv), split_top=True)
        t3 = g.floor_shift(g.mul_small(k3d, a), d["k3_shift"])
        if d["w_pair"] == "d":   # floor((K2 A + K0 D) / 2^s0) + floor(A K3 D / 2^s3)
            terms = [g.floor_shift(g.add(g.kmul(kv["k2_q"], a), g.kmul(kv["k0_q"], dv)),
                                   d["k0_shift"]),
                     t3]
        else:
            terms = [g.floor_shift(g.kmul(kv["k2_q"], a), d["k2_shift"]),
                     g.floor_shift(g.kmul(kv["k0_q"], dv), d["k0_shift"]), t3]
    W = terms[0]
    for t in terms[1:]:
        W = g.add(W, t)
    W = g.normalize(W, split_top=True)
    Y = g.normalize(g.mul_small(W, a))
    lo = ex_add(Y[0], ex_shl(Y[1], 16)) if len(Y) > 1 else Y[0]
    hi = ex_const(0)
    for j, yj in enumerate(Y[2:]):
        hi = ex_add(hi, ex_shl(yj, 16 * j))
    if y_min <= 0:
        raise DesignError("valve", "the radicand can be 0")
    F = d["frac"]
    den_max = d_cap << F
    if p_max + s_max + (den_max >> 1) > U32_MAX:
        raise DesignError("valve", "the ARMv6-M path needs P + S + den/2 < 2^32")
    deficiency = division_deficiency(d_min, d_cap, F)
    # binary correction steps covering 0..deficiency (at least one: the C uses the remainder)
    steps = tuple(1 << k for k in range(max(1, deficiency.bit_length()) - 1, -1, -1))
    clz_branch = "hi" if d_min >= 256 else ("lo" if d_cap < 256 else "both")
    sat_form = "even" if F >= 1 and (den_max << 15) <= U32_MAX else "odd"
    return NarrowPlan(p_stmts=tuple(pp.stmts), p=P,
                      root_stmts=tuple(g.stmts), y_hi=hi, y_lo=lo, div_steps=steps,
                      div_deficiency=deficiency, clz_branch=clz_branch, sat_form=sat_form)


