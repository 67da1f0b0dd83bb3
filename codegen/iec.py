"""The IEC 61131-3 elementary types of the generated Structured Text: names, value ranges and
how a value is written (the one table the ST view model and the ST evaluator share)."""

from __future__ import annotations

# name -> (smallest, largest) value. BOOL is FALSE/TRUE; BYTE is a bit string (8 bits).
INTEGER_RANGES: dict[str, tuple[int, int]] = {
    "USINT": (0, (1 << 8) - 1),
    "UINT": (0, (1 << 16) - 1),
    "UDINT": (0, (1 << 32) - 1),
    "INT": (-(1 << 15), (1 << 15) - 1),
    "DINT": (-(1 << 31), (1 << 31) - 1),
    "LINT": (-(1 << 63), (1 << 63) - 1),
}
BIT_STRING_RANGES: dict[str, tuple[int, int]] = {"BYTE": (0, (1 << 8) - 1)}
SIGNED = frozenset({"INT", "DINT", "LINT"})
ELEMENTARY = frozenset({"BOOL", *INTEGER_RANGES, *BIT_STRING_RANGES})


def value_range(type_name: str) -> tuple[int, int]:
    """The values a variable of an integer or bit-string type holds."""
    return {**INTEGER_RANGES, **BIT_STRING_RANGES}[type_name]


def fits(type_name: str, lo: int, hi: int) -> bool:
    """Whether every value of lo..hi is a value of the type."""
    tlo, thi = value_range(type_name)
    return tlo <= lo and hi <= thi


def literal(value: int, hex_digits: int = 0) -> str:
    """An integer as an ST literal: decimal, or 16#... with at least ``hex_digits`` digits
    (non-negative values only; a literal takes the type of what it is combined with)."""
    if hex_digits:
        if value < 0:
            raise ValueError("a hexadecimal ST literal is not negative")
        return f"16#{value:0{hex_digits}X}"
    return str(value)
