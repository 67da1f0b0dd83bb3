"""The recommended gain and its margins (docs/tune.md).

The rule, for a valve-controlled cylinder under proportional position control: the loop's
velocity gain stays a third of the lowest natural frequency in the loop,

    K_v <= w_0 / 3,    w_0 = min(w_h at the worst position, w_v),

the classic rule of thumb for valve-cylinder drives (Jelali & Kroll, Hydraulic Servo-systems,
2003; the stability limit it keeps its distance from is Merritt's, Hydraulic Control Systems,
1967: K_v < 2 zeta_h w_h for the integrator and the hydraulic resonance). The recommended gain
is the rule's K_v as a position gain, rounded down to two significant digits.

Two margins say how far a gain is from the limits: the rule's, (w_0 / 3) / K_v (at least 1
within the rule), and the linear stability margin 2 zeta_h w_h / K_v of Merritt's criterion
with the damping computed from the plant (:mod:`.hydraulics`), which leaves out the Coulomb
friction and so is a floor: below 1 the rule's gain rests on damping the linear model does not
show, and the closed-loop check (:mod:`.check`) decides.
"""

from __future__ import annotations

import math

from .hydraulics import Hydraulics

RULE_FRACTION = 1.0 / 3.0        # K_v = w_0 / 3


def w_0(h: Hydraulics) -> float:
    """The lowest natural frequency in the loop (rad/s)."""
    return min(h.w_h, h.w_v)


def rule_k_v(h: Hydraulics) -> float:
    """The largest velocity gain the rule allows (1/s)."""
    return RULE_FRACTION * w_0(h)


def round_down(x: float, digits: int = 2) -> float:
    """x rounded down to ``digits`` significant digits (x > 0)."""
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.floor(x / scale + 1e-9) * scale


def recommended_k_p(h: Hydraulics) -> float:
    """The rule's gain as ``controller.k_p_per_m`` (1/m), two significant digits, rounded down."""
    return round_down(h.k_p(rule_k_v(h)))


def rule_margin(h: Hydraulics, k_p: float) -> float:
    """(w_0 / 3) / K_v: at least 1 within the rule."""
    return rule_k_v(h) / h.k_v(k_p)


def linear_margin(h: Hydraulics, k_p: float) -> float:
    """2 zeta_h w_h / K_v: Merritt's linear stability margin without Coulomb friction."""
    return 2.0 * h.zeta_h * h.w_h / h.k_v(k_p)
