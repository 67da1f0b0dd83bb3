"""The position loop's fixed-point design: the P_1 plausibility bound from the cylinder's force
balance, the velocity feedforward's gain, and the proven ranges of the loop step's integers.

Plausibility (docs/math.md, "Plausibility of P_1 from the force balance"). With F the largest
force on the rod besides the chamber pressures (``cylinder.max_external_force_n``; without it
P_S A_a, the largest load the axis can hold), A_a, A_b the piston and annulus areas and
r = A_b / A_a < 1, a chamber above the supply is one the piston compresses while the other
one is fed or expands (at most P_S), so the force balance A_a P_1 - A_b P_2 = F_rod bounds

    P_1 <= max(P_S, F / A_a + r P_S),      P_2 <= max(P_S, F / A_b + P_S / r).

In sensor counts, with the measured supply ps and one count for the two readings' rounding,
the loop's check is ``p1 > bound(ps)``::

    bound(ps) = max(ps, F1 + ceil(r ps)) + TOL,   F1 = ceil(F / (A_a lsb)),
    ceil(r ps) <= (R_Q ps + 0xFFFF) >> 16,        R_Q = ceil(r 2^16),
    TOL = 1 + ceil(controller.p1_margin_pa / lsb)

which is never below the physical bound plus the rounding (checked here for every ps of the
sensor's range). F1 and TOL are held at most at p_max + 1, where the check can no longer fire
either way; when bound(0) >= p_max the check cannot fire at all and the C has none. The fault
latches after ``controller.p1_implausible_periods`` consecutive periods above the bound.

Feedforward (docs/math.md, "Velocity feedforward"). The compensator makes the active edge pass
K_e u L, so the opening that moves the piston at the reference's velocity v is
u_ff = A_a v / (K_e L), K_e that of the edge the sign of v opens (P->A when extending, A->T
when retracting). v comes from the reference stream, one period back: v = dr x_lsb / T with dr
the change of the reference in counts, so in Q15 codes u_ff = G dr, G = A_a x_lsb N /
(K_e L T), stored as FF_Q / 2^FF_SHIFT per direction, rounded half away from zero and held at
u_limit. A gain above u_limit is held at u_limit: one count of dr then already gives the limit,
as it did.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ehss.config import Config, key
from ehss.config.errors import DesignError
from .model import COMPENSATED_EDGES, compensator_from_config
from .qformat import Q15_ONE, U32_MAX, U64_MAX, Intermediate, frac_bits_for, round_half_away

N = Q15_ONE
R_BITS = 16                 # R_Q's fraction bits: R_Q ps + 0xFFFF < 2^32 for every uint16 ps
FF_SHIFT_MAX = 63           # a uint64_t shifted right by at most 63


@dataclass(frozen=True)
class Plausibility:
    """The P_1 check of ``ehss_loop_step`` and the pressures it allows."""

    force_n: float           # F, the largest force on the rod besides the chamber pressures
    force_declared: bool     # F from cylinder.max_external_force_n (else P_S A_a)
    area_a_m2: float
    area_b_m2: float
    lsb_pa: float
    supply_pa: float         # nominal P_S
    f_counts: int            # F1 = ceil(F / (A_a lsb)), at most p_max + 1
    r_q: int                 # R_Q = ceil(A_b / A_a 2^16)
    tol_counts: int          # TOL = 1 + ceil(p1_margin_pa / lsb), at most p_max + 1
    margin_pa: float
    periods: int             # consecutive periods above the bound before the fault
    period_s: float
    p_max_counts: int
    slack_max_counts: float  # the integer bound's largest excess over the exact one

    def bound(self, ps: Any) -> Any:
        """bound(ps) in counts as the C forms it (an int, or an int64 array)."""
        ps64 = np.asarray(ps, dtype=np.int64)
        r = (self.r_q * ps64 + 0xFFFF) >> R_BITS
        b = np.maximum(ps64, self.f_counts + r) + self.tol_counts
        return int(b) if np.ndim(ps) == 0 else b

    @property
    def can_fire(self) -> bool:
        """Whether some in-range p1 lies above the bound of some in-range ps (the bound is
        non-decreasing in ps, so bound(0) decides)."""
        return self.bound(0) < self.p_max_counts

    @property
    def reaction_time_s(self) -> float:
        """Worst case from the first implausible sample to the fault: every one of
        ``periods`` samples must be above the bound."""
        return self.periods * self.period_s

    @property
    def p1_max_pa(self) -> float:
        """The physical bound of P_1 at the nominal supply."""
        r = self.area_b_m2 / self.area_a_m2
        return max(self.supply_pa, self.force_n / self.area_a_m2 + r * self.supply_pa)

    @property
    def p2_max_pa(self) -> float:
        """The physical bound of P_2 at the nominal supply."""
        r = self.area_b_m2 / self.area_a_m2
        return max(self.supply_pa, self.force_n / self.area_b_m2 + self.supply_pa / r)

    @property
    def fires_above_pa(self) -> float:
        """P_1 that the check takes as implausible at the nominal supply (above this)."""
        ps = min(round_half_away(self.supply_pa / self.lsb_pa), 65535)
        return self.bound(ps) * self.lsb_pa


def max_force_n(cfg: Config) -> tuple[float, bool]:
    """(F, declared): cylinder.max_external_force_n, or P_S times the bore area."""
    c = cfg.cylinder
    if c.max_external_force_n > 0.0:
        return c.max_external_force_n, True
    return cfg.supply.P_S * c.area_a, False


def plausibility(cfg: Config) -> Plausibility:
    """The bound's integer constants, checked against the exact bound for every ps."""
    c, ctl, pz = cfg.cylinder, cfg.controller, cfg.sensors.pressure
    force, declared = max_force_n(cfg)
    a, b = c.area_a, c.area_b
    r = b / a
    cap = pz.max_counts + 1
    f_exact = force / (a * pz.lsb_pa)
    f_counts = min(math.ceil(f_exact - 1e-9 * max(1.0, f_exact)), cap)
    r_q = math.ceil(r * (1 << R_BITS))
    tol = min(1 + math.ceil(ctl.p1_margin_pa / pz.lsb_pa - 1e-9), cap)
    p = Plausibility(force_n=force, force_declared=declared, area_a_m2=a, area_b_m2=b,
                     lsb_pa=pz.lsb_pa, supply_pa=cfg.supply.P_S, f_counts=f_counts, r_q=r_q,
                     tol_counts=tol, margin_pa=ctl.p1_margin_pa,
                     periods=ctl.p1_implausible_periods, period_s=ctl.sample_period_s,
                     p_max_counts=pz.max_counts, slack_max_counts=0.0)
    # for every ps the C can see: the bound covers the physical one, its rounding and the
    # margin (where F1 or TOL is held at p_max + 1, the bound is above every p1 anyway)
    ps = np.arange(min(pz.max_counts, 65535) + 1, dtype=np.int64)
    exact = np.maximum(ps, f_exact + r * ps) + 1.0 + ctl.p1_margin_pa / pz.lsb_pa
    got = p.bound(ps)
    held = got > pz.max_counts
    if np.any((got < exact - 1e-6) & ~held):
        raise AssertionError("the P_1 bound's integers fall short of the physical bound")
    slack = float(np.max(np.where(held, 0.0, got - exact), initial=0.0))
    return replace(p, slack_max_counts=slack)


@dataclass(frozen=True)
class Feedforward:
    """The velocity feedforward of the loop step (``controller.feedforward``)."""

    on: bool
    gain_ext: float          # G of extension (dr > 0, P->A's K_e), Q15 codes per count
    gain_ret: float          # G of retraction (dr < 0, A->T's K_e)
    q_ext: int               # FF_Q_EXT = round(min(G_ext, u_limit) 2^FF_SHIFT)
    q_ret: int
    shift: int               # FF_SHIFT, common

    def u(self, dr: Any, u_limit: int) -> Any:
        """u_ff in Q15 codes for reference changes dr (counts; int64 array) as the C forms
        it: |dr| times the direction's constant, rounded half away from zero, held at
        u_limit, with the sign of dr."""
        dr = np.asarray(dr, dtype=np.int64)
        mag = np.abs(dr).astype(np.uint64)
        q = np.where(dr < 0, np.uint64(self.q_ret), np.uint64(self.q_ext))
        v = (mag * q + np.uint64(1 << (self.shift - 1))) >> np.uint64(self.shift)
        v = np.minimum(v, np.uint64(u_limit)).astype(np.int64)
        return np.where(dr < 0, -v, v)


def feedforward(cfg: Config, u_limit: int) -> Feedforward:
    """G per direction from the compensator's flow law; refused with controller.feedforward
    on when no reference change the position sensor can show gives 1 LSB of opening."""
    ctl, pos = cfg.controller, cfg.sensors.position
    ke = [compensator_from_config(cfg, edge=e).K_e for e in COMPENSATED_EDGES]
    g = [cfg.cylinder.area_a * pos.lsb_m * N / (k * cfg.valve.L * ctl.sample_period_s)
         for k in ke]
    held = [min(x, float(u_limit)) for x in g]
    shift = min(frac_bits_for(max(held)), FF_SHIFT_MAX)
    q = [round_half_away(x * 2.0 ** shift) for x in held]
    ff = Feedforward(on=ctl.feedforward, gain_ext=g[0], gain_ret=g[1], q_ext=q[0], q_ret=q[1],
                     shift=shift)
    if ff.on:
        least = int(np.min(np.abs(ff.u(np.array([pos.max_counts, -pos.max_counts]), u_limit))))
        if least < 1:
            raise DesignError(key("controller.feedforward"),
                              f"the feedforward gain is {min(g):.3g} Q15 LSB per position count "
                              "per period: no reference change the position sensor can show "
                              "gives 1 LSB of opening; allowed: true only where it does (finer "
                              "position counts or a shorter period), else false")
    return ff


def loop_intermediates(kq_q: int, kq_shift: int, u_limit: int, x_max: int,
                       plaus: Plausibility, ff: Feedforward) -> list[Intermediate]:
    """The ranges of the loop step's integers: ref and pos are checked to 0..x_max before any
    of them is formed, so |e| and |dr| are at most x_max; every step is monotone in them."""
    half_p = 1 << (kq_shift - 1)
    rows = [
        ("|e|", "uint32_t", "integer", "1 position count", 0, x_max, U32_MAX,
         "|ref - pos|, ref and pos in 0..x_max"),
        ("|e|*KQ_Q+h", "uint64_t", f"UQ{64 - kq_shift}.{kq_shift}", "", half_p,
         x_max * kq_q + half_p, U64_MAX, "the P term before its rounding shift"),
        ("v_p", "uint32_t", "Q15", "1/32767 of full opening", 0, 2 * u_limit, U32_MAX,
         "|P term|, held at 2 u_limit (an exact sum below: |u_ff| <= u_limit)"),
    ]
    if ff.on:
        half_f = 1 << (ff.shift - 1)
        rows += [
            ("|dr|", "uint32_t", "integer", "1 position count per period", 0, x_max, U32_MAX,
             "|ref - ref_prev|, both checked to 0..x_max"),
            ("|dr|*FF_Q+h", "uint64_t", f"UQ{64 - ff.shift}.{ff.shift}", "", half_f,
             x_max * max(ff.q_ext, ff.q_ret) + half_f, U64_MAX,
             "the feedforward before its rounding shift"),
            ("v_f", "uint32_t", "Q15", "1/32767 of full opening", 0, u_limit, U32_MAX,
             "|u_ff|, held at u_limit"),
            ("sum", "int32_t", "Q15", "1/32767 of full opening", -3 * u_limit, 3 * u_limit,
             (1 << 31) - 1, "P term + u_ff before the u_limit saturation"),
        ]
    if plaus.can_fire:
        rows += [
            ("R_Q*ps+h", "uint32_t", f"UQ16.{R_BITS}", "", 0xFFFF,
             plaus.r_q * 65535 + 0xFFFF, U32_MAX, "ceil(r ps) before its shift, any uint16 ps"),
            ("bound", "uint32_t", "integer", "1 pressure count", plaus.bound(0),
             plaus.bound(65535), U32_MAX, "max(ps, F1 + ceil(r ps)) + TOL"),
        ]
    return [Intermediate(*r) for r in rows]
