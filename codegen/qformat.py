"""Q-format helpers shared by the generator, the golden model and the tests.

One place decides how a real constant becomes an integer (round half away from zero), how a
signed Q15 code maps to a fraction, and what the named error budgets are, so the generator and
the tests round the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Q15_ONE = 32767          # +100 %: the largest output code (outputs are symmetric)
Q15_MIN = -32768         # the input type's minimum; treated as -32767 (saturated)
U32_MAX = (1 << 32) - 1
U64_MAX = (1 << 64) - 1

# Named error budgets, in LSB of Q15.
TOL_BACK_TO_BACK_LSB = 1.0   # |C - double| where the double result is inside (-1, 1)
CORRECT_ROUNDING_LSB = 0.5   # the limit of a correctly rounded result


def round_half_away(x: float) -> int:
    """Round to the nearest integer, halves away from zero (the C code's convention)."""
    return int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)


def frac_bits_for(max_value: float, width: int = 32) -> int:
    """The largest shift s with max_value * 2**s rounding to below 2**width."""
    if max_value <= 0:
        raise ValueError("max_value must be positive")
    s = width - 1 - math.floor(math.log2(max_value))
    while round_half_away(max_value * 2.0 ** s) >= (1 << width):
        s -= 1
    while round_half_away(max_value * 2.0 ** (s + 1)) < (1 << width):
        s += 1
    return s


def q15_to_frac(code: ArrayLike) -> NDArray[np.float64]:
    """Signed Q15 code -> fraction of full opening (32767 = +1; -32768 reads as -1)."""
    c = np.asarray(code, dtype=np.float64)
    return np.clip(c / Q15_ONE, -1.0, 1.0)




@dataclass(frozen=True)
class Intermediate:
    """One quantity of the generated arithmetic, with its proven range."""

    name: str
    ctype: str
    fmt: str
    lsb: str
    lo: int
    hi: int
    limit: int
    doc: str

    @property
    def headroom_bits(self) -> float:
        return math.log2((self.limit + 1) / (abs(self.hi) + 1))
