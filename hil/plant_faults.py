"""The faults the plant injects into its own frames or its own physics at a control period.

``PLANT_FAULT_KINDS`` names them; an :class:`Injection` asks for one kind at period ``period``
(the plant's control period, counted from the start of the run). The host parses ``--inject``
(:mod:`ehss.hil.inject`) and hands the plant's share to it (``inject=`` of
:func:`ehss.hil.plant_proc.spec_dict` and :class:`ehss.hil.plant_proc.PlantPeer`).
"""

from __future__ import annotations

from dataclasses import dataclass

PLANT_FAULT_KINDS = ("bad-crc", "repeated-counter", "counter-jump", "short-frame", "out-of-range",
                     "stale-frame", "sensor-stall", "supply-loss")


@dataclass(frozen=True)
class Injection:
    """One fault of kind ``kind`` at control period ``period``."""

    kind: str
    period: int
