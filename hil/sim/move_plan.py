"""Point-to-point moves with velocity, acceleration and jerk limits: the reference of a
``move`` scenario (docs/scenarios.md).

Each move from a to b starts at rest and ends at rest. Its speed rises along an acceleration
phase, may cruise at the velocity limit, and falls along the mirror image of the acceleration
phase. With a jerk limit j the acceleration phase is the classic S-curve (jerk +j, constant
acceleration, jerk -j), its peak acceleration the smaller of the limit a and sqrt(v j); without
one (j = inf) the acceleration is a step (a trapezoidal velocity profile). A move too short to
reach the velocity limit peaks at the speed whose acceleration and deceleration phases cover
exactly its distance (found by bisection: the phases' distance grows with the speed).

The plan (:func:`plan`) holds the moves in time order, each followed by its dwell;
:meth:`Plan.position` is the reference at any time.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Sequence


@dataclass(frozen=True)
class Ramp:
    """The acceleration phase from rest to speed v: peak acceleration ap, jerk time tj (0: no
    jerk limit), constant-acceleration time tc; it lasts 2 tj + tc and covers v (2 tj + tc) / 2."""

    v: float
    ap: float
    tj: float
    tc: float

    @property
    def duration(self) -> float:
        return 2.0 * self.tj + self.tc

    @property
    def distance(self) -> float:
        return 0.5 * self.v * self.duration

    def position(self, t: float) -> float:
        """Distance covered t after the start of the phase (0 <= t <= duration)."""
        ap, tj, tc = self.ap, self.tj, self.tc
        j = ap / tj if tj > 0.0 else 0.0
        if t <= tj:
            return j * t ** 3 / 6.0
        s1, v1 = j * tj ** 3 / 6.0, 0.5 * ap * tj
        if t <= tj + tc:
            u = t - tj
            return s1 + v1 * u + 0.5 * ap * u * u
        s2, v2 = s1 + v1 * tc + 0.5 * ap * tc * tc, v1 + ap * tc
        u = min(t, self.duration) - tj - tc
        return s2 + v2 * u + 0.5 * ap * u * u - j * u ** 3 / 6.0


def ramp(v: float, a: float, j: float) -> Ramp:
    """The acceleration phase to speed v under the limits a and j (j = inf: none)."""
    if v <= 0.0:
        return Ramp(v=0.0, ap=a, tj=0.0, tc=0.0)
    ap = min(a, math.sqrt(v * j)) if math.isfinite(j) else a
    tj = ap / j if math.isfinite(j) else 0.0
    return Ramp(v=v, ap=ap, tj=tj, tc=max(v / ap - tj, 0.0))


@dataclass(frozen=True)
class Move:
    """One move: from ``start_m`` at ``t0`` to ``end_m`` at ``t0 + duration``, then its dwell
    until ``t0 + duration + dwell``."""

    t0: float
    start_m: float
    end_m: float
    ramp: Ramp
    cruise_s: float
    dwell_s: float

    @property
    def duration(self) -> float:
        return 2.0 * self.ramp.duration + self.cruise_s

    @property
    def t_end(self) -> float:
        """When the move arrives (its dwell begins)."""
        return self.t0 + self.duration

    def position(self, t: float) -> float:
        """The reference at time t within this move or its dwell."""
        d = abs(self.end_m - self.start_m)
        sign = 1.0 if self.end_m >= self.start_m else -1.0
        r, u = self.ramp, t - self.t0
        if u <= 0.0:
            s = 0.0
        elif u <= r.duration:
            s = r.position(u)
        elif u <= r.duration + self.cruise_s:
            s = r.distance + r.v * (u - r.duration)
        elif u < self.duration:
            s = d - r.position(self.duration - u)
        else:
            s = d
        return self.start_m + sign * min(max(s, 0.0), d)


def move_ramp(distance: float, v: float, a: float, j: float) -> tuple[Ramp, float]:
    """The acceleration phase and the cruise time of a move over ``distance`` (m)."""
    full = ramp(v, a, j)
    if 2.0 * full.distance <= distance:
        return full, (distance - 2.0 * full.distance) / v
    lo, hi = 0.0, v
    for _ in range(200):      # bisection on the peak speed, to the double's resolution
        mid = 0.5 * (lo + hi)
        if 2.0 * ramp(mid, a, j).distance > distance:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-15 * v:
            break
    return ramp(lo, a, j), 0.0


@dataclass(frozen=True)
class Plan:
    """The moves of a run in time order (each followed by its dwell)."""

    start_m: float
    moves: tuple[Move, ...]

    @property
    def duration(self) -> float:
        """The end of the last dwell (s)."""
        return self.moves[-1].t_end + self.moves[-1].dwell_s if self.moves else 0.0

    def position(self, t: float) -> float:
        """The reference at time t (the start before 0, the last point after the end)."""
        if not self.moves or t <= 0.0:
            return self.start_m
        i = bisect.bisect_right([m.t0 for m in self.moves], t) - 1
        return self.moves[max(i, 0)].position(t)

    def moving(self, t: float) -> bool:
        """Whether t lies inside a move (not in a dwell)."""
        return any(m.t0 < t < m.t_end for m in self.moves)


def plan(points: Sequence[float], *, velocity: float, acceleration: float, jerk: float,
         dwell_s: float, repeat: int) -> Plan:
    """The moves through ``points`` (the first is the start), the sequence run ``repeat`` times
    (a repeat first moves from the last point back to the first); ``jerk`` inf: no jerk limit.
    A move of zero distance is a dwell of its own."""
    seq = list(points[1:])
    for _ in range(repeat - 1):
        seq += list(points)
    moves, t, at = [], 0.0, points[0]
    for p in seq:
        r, cruise = move_ramp(abs(p - at), velocity, acceleration, jerk)
        m = Move(t0=t, start_m=at, end_m=p, ramp=r, cruise_s=cruise, dwell_s=dwell_s)
        moves.append(m)
        t, at = m.t_end + dwell_s, p
    return Plan(start_m=points[0], moves=tuple(moves))
