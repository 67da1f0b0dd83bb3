"""Known values held: ``ehss identify --fix KEY=VALUE`` (docs/identify.md, "Known values").

KEY is a parameter of the edge laws under its config key (``c_dt``, ``r_c``, ``p_cr_pa``,
``underlap``, ``leakage_m3_s_pa``; also ``C_dt``, ``R_c``, ``p_cr``, ``leakage``), for every
edge, or for one edge with its name in front (``pa.underlap``, ``BT.r_c``). VALUE is a number
within the parameter's range (that of its config field). A value for one edge wins over one
for every edge. A parameter of one law (``r_c``: paper, ``p_cr_pa``: pcr) holds where that law
is fitted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ehss.config.errors import EhssError
from ehss.config.numbers import parse_float

from .edge_law import LAWS
from .problem import bounds

EDGES = ("PA", "AT", "PB", "BT")
# config key (and its short spelling) -> the parameter's name in the fit
NAMES = {"c_dt": "C_dt", "r_c": "R_c", "p_cr_pa": "p_cr", "p_cr": "p_cr",
         "underlap": "underlap", "leakage_m3_s_pa": "leakage", "leakage": "leakage"}
CONFIG_KEY = {"C_dt": "c_dt", "R_c": "r_c", "p_cr": "p_cr_pa", "underlap": "underlap",
              "leakage": "leakage_m3_s_pa"}


@dataclass(frozen=True)
class Holds:
    """The values ``--fix`` holds: (edge or None for every edge, parameter) -> value."""

    values: dict[tuple[str | None, str], float]

    def get(self, edge: str, name: str) -> float | None:
        v = self.values.get((edge, name))
        return self.values.get((None, name)) if v is None else v

    def __bool__(self) -> bool:
        return bool(self.values)


NONE = Holds({})


def _range(name: str) -> tuple[float, float]:
    for law in LAWS:
        b = bounds(law)
        if name in b:
            return b[name]
    raise AssertionError(name)


def parse(texts: Sequence[str]) -> Holds:
    """The ``--fix`` options; one :class:`EhssError` naming the first bad one."""
    out: dict[tuple[str | None, str], float] = {}
    allowed = ("c_dt, r_c, p_cr_pa, underlap, leakage_m3_s_pa, each for every edge or for "
               "one (pa.underlap)")
    for text in texts:
        key, eq, val = text.partition("=")
        key, val = key.strip(), val.strip()
        if not eq or not key or not val:
            raise EhssError(f"--fix {text[:60]}: expected KEY=VALUE, e.g. pa.underlap=0.01")
        parts = key.split(".")
        edge = parts[0].upper() if len(parts) == 2 else None
        pname = NAMES.get(parts[-1].lower()) if len(parts) <= 2 else None
        if (len(parts) == 2 and edge not in EDGES) or pname is None:
            raise EhssError(f"--fix {text[:60]}: unknown key {key[:40]!r}; allowed: {allowed}")
        v = parse_float(val)
        lo, hi = _range(pname)
        if v is None or not lo <= v <= hi:
            raise EhssError(f"--fix {text[:60]}: got {val[:20]!r}; allowed: a number from "
                            f"{lo:g} to {hi:g} ({CONFIG_KEY[pname]}'s range)")
        if (edge, pname) in out:
            raise EhssError(f"--fix {text[:60]}: {key} is given twice; allowed: once")
        out[(edge, pname)] = v
    return Holds(out)
