"""Numbers read from text a user typed (a command-line option, a sweep's distribution): plain
decimal notation with the ASCII digits 0-9 only.

Python's ``float()`` and ``int()`` also take ``1_0`` (ten), digits of other scripts
(Arabic-Indic ``١٠``, full-width ``１０``), surrounding white space, ``nan`` and ``inf``: none
of that is a number a user of a bench tool means to write, and each would be read as a value
the user never saw. :func:`parse_float` and :func:`parse_int` return None for any of it.
"""

from __future__ import annotations

import math
import re

FLOAT = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
INT = re.compile(r"[+-]?[0-9]+")
INT_DIGITS_MAX = 30      # far beyond any count or seed here; int() of 4300+ digits raises


def parse_float(text: str) -> float | None:
    """The finite number ``text`` writes in plain decimal (``2.5e6``, ``-0.1``, ``3``), or
    None."""
    if not FLOAT.fullmatch(text):
        return None
    x = float(text)
    return x if math.isfinite(x) else None


def parse_int(text: str) -> int | None:
    """The whole number ``text`` writes in decimal digits (``12``, ``-3``), or None."""
    if not INT.fullmatch(text) or len(text) > INT_DIGITS_MAX:
        return None
    return int(text)
