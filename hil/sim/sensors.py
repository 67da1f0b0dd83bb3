"""The bench's sensors as the controller sees them: values quantised to counts.

counts = clamp(round(value / lsb), 0, max_counts), with each sensor's LSB and range from the
config (``sensors.pressure``, ``sensors.position``). The simulation without CAN and the CAN
plant both quantise here, so the controller gets the same counts either way.
"""

from __future__ import annotations

from dataclasses import dataclass

from ehss.config import Config


def quantise(value: float, lsb: float, max_counts: int) -> int:
    """counts = clamp(round(value / lsb), 0, max_counts)."""
    return int(min(max(round(value / lsb), 0), max_counts))


@dataclass(frozen=True)
class Counts:
    """One reading of every sensor, in counts."""

    p1: int
    p2: int
    ps: int
    pr: int
    position: int


def sense(cfg: Config, p1: float, p2: float, ps: float, pr: float, pos: float) -> Counts:
    """The counts for chamber, supply and return pressures (Pa) and the position (m)."""
    pz, xz = cfg.sensors.pressure, cfg.sensors.position
    return Counts(p1=quantise(p1, pz.lsb_pa, pz.max_counts),
                  p2=quantise(p2, pz.lsb_pa, pz.max_counts),
                  ps=quantise(ps, pz.lsb_pa, pz.max_counts),
                  pr=quantise(pr, pz.lsb_pa, pz.max_counts),
                  position=quantise(pos, xz.lsb_m, xz.max_counts))
