"""Scenarios: the paper's experiments as data (``hil/sim/scenarios/<name>.toml``) and their
references.

Two kinds:

``sine``   the P position loop tracks ``center_m + amplitude_m sin(2 pi frequency_hz t)`` for
           ``periods`` periods after ``settle_s`` of holding ``center_m``; the load is the load
           cylinder's relief valves (``relief_extend_pa`` resists driving out,
           ``relief_retract_pa`` driving in) and an optional constant ``force_n``.
``steady`` the valve test of the paper's Figs. 3-9: for every demanded opening in ``inputs``
           and valve drop in ``dps_pa`` the valve command is held (through the compensator when
           it is on) while the bench trims the load force until the active edge sees that drop;
           the flow is measured from the piston velocity over the last ``measure_s`` of
           ``hold_s``.

A sine scenario may give the oil a temperature profile: ``oil_temp_start_c`` (degC) at the
start of the run (the start of settling), warming or cooling linearly to ``oil_temp_end_c`` at
its end (:attr:`Scenario.run_s`); with only the start, the oil stays there; without either it
stays at the config's ``oil.temperature_c``. The plant follows it (:mod:`ehss.hil.sim.plant`).

A scenario is named by its file stem (``sine-heavy-load``) or given as a path to a TOML file.
Unknown keys, missing keys and bad values are an :class:`~ehss.config.errors.EhssError`
naming them.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ehss.config import Oil
from ehss.config.errors import EhssError
from ehss.config.resources import package_dir

SCENARIO_DIR = package_dir("ehss.hil.sim") / "scenarios"

_COMMON = {"kind", "description", "center_m", "relief_extend_pa", "relief_retract_pa", "force_n"}
_KEYS = {
    "sine": _COMMON | {"amplitude_m", "frequency_hz", "periods", "settle_s", "oil_temp_start_c",
                       "oil_temp_end_c"},
    "steady": _COMMON | {"inputs", "dps_pa", "hold_s", "measure_s"},
}
# a profile's temperatures lie where the config's oil.temperature_c may
_OIL_TEMP = next(f for f in fields(Oil) if f.name == "temperature_c").metadata
OIL_TEMP_MIN_C, OIL_TEMP_MAX_C = float(_OIL_TEMP["ge"]), float(_OIL_TEMP["le"])
_REQUIRED = {
    "sine": {"amplitude_m", "frequency_hz", "periods", "center_m"},
    "steady": {"inputs", "dps_pa", "center_m"},
}


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str
    description: str = ""
    center_m: float = 0.1
    relief_extend_pa: float = 0.0
    relief_retract_pa: float = 0.0
    force_n: float = 0.0
    # sine
    amplitude_m: float = 0.0
    frequency_hz: float = 0.0
    periods: float = 0.0
    settle_s: float = 1.0
    oil_temp_start_c: float | None = None   # None: the config's oil.temperature_c
    oil_temp_end_c: float | None = None     # None: as the start (no change)
    # steady
    inputs: tuple[float, ...] = field(default_factory=tuple)
    dps_pa: tuple[float, ...] = field(default_factory=tuple)
    hold_s: float = 1.0
    measure_s: float = 0.3

    @property
    def start_m(self) -> float:
        return self.center_m

    @property
    def duration_s(self) -> float:
        """Recorded time of a sine run (s)."""
        return self.periods / self.frequency_hz if self.kind == "sine" else 0.0

    @property
    def run_s(self) -> float:
        """Simulated time of a sine run, settling included (s): the span of the oil's
        temperature profile."""
        return self.settle_s + self.duration_s if self.kind == "sine" else 0.0

    def oil_temp_profile(self, default_c: float) -> tuple[float, float]:
        """(start, end) oil temperature of the run (degC); ``default_c`` where not given."""
        start = default_c if self.oil_temp_start_c is None else self.oil_temp_start_c
        return start, start if self.oil_temp_end_c is None else self.oil_temp_end_c

    def reference(self, t: float) -> float:
        """Position reference (m) at recorded time t (t < 0: settling, held at the centre)."""
        if self.kind != "sine" or t <= 0.0:
            return self.center_m
        return self.center_m + self.amplitude_m * math.sin(2.0 * math.pi * self.frequency_hz * t)

    def with_(self, **changes: Any) -> "Scenario":
        """A modified copy (e.g. fewer periods for a quick test)."""
        return replace(self, **changes)


def available(kind: str | None = None) -> list[str]:
    """The bundled scenarios' names (of that kind only, given one)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")
                  if kind is None or tomllib.loads(p.read_text()).get("kind") == kind)


def _number(name: str, key: str, v: Any, *, gt: float | None = None,
            ge: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise EhssError(f"scenario {name}: {key}: got {v!r}; expected a finite number")
    if gt is not None and not v > gt:
        raise EhssError(f"scenario {name}: {key}: got {v!r}; allowed: > {gt:g}")
    if ge is not None and not v >= ge:
        raise EhssError(f"scenario {name}: {key}: got {v!r}; allowed: >= {ge:g}")
    return float(v)


def from_dict(name: str, data: dict[str, Any], stroke_m: float | None = None) -> Scenario:
    """Validate a parsed scenario table."""
    kind = data.get("kind")
    if kind not in _KEYS:
        raise EhssError(f"scenario {name}: kind: got {kind!r}; allowed: "
                        f"{', '.join(map(repr, sorted(_KEYS)))}")
    for k in data:
        if k not in _KEYS[kind]:
            raise EhssError(f"scenario {name}: {k}: unknown key; allowed for kind {kind!r}: "
                            f"{', '.join(sorted(_KEYS[kind]))}")
    for k in sorted(_REQUIRED[kind]):
        if k not in data:
            raise EhssError(f"scenario {name}: {k}: missing (required for kind {kind!r})")
    kw: dict[str, Any] = {"name": name, "kind": kind}
    if "description" in data:
        if not isinstance(data["description"], str):
            raise EhssError(f"scenario {name}: description: expected a string")
        kw["description"] = data["description"]
    positive = {"amplitude_m", "frequency_hz", "periods", "hold_s", "measure_s"}
    nonneg = {"relief_extend_pa", "relief_retract_pa", "settle_s", "center_m"}
    for k in positive | nonneg | {"force_n"}:
        if k in data:
            kw[k] = _number(name, k, data[k], gt=0.0 if k in positive else None,
                            ge=0.0 if k in nonneg else None)
    if "oil_temp_end_c" in data and "oil_temp_start_c" not in data:
        raise EhssError(f"scenario {name}: oil_temp_end_c: given without oil_temp_start_c; "
                        "allowed: both (a profile), only the start (a constant) or neither")
    for k in ("oil_temp_start_c", "oil_temp_end_c"):
        if k in data:
            v = _number(name, k, data[k])
            if not OIL_TEMP_MIN_C <= v <= OIL_TEMP_MAX_C:
                raise EhssError(f"scenario {name}: {k}: got {v:g} degC; allowed: "
                                f"{OIL_TEMP_MIN_C:g} to {OIL_TEMP_MAX_C:g} degC (as "
                                "oil.temperature_c)")
            kw[k] = v
    for k, lo, hi in (("inputs", -1.0, 1.0), ("dps_pa", 0.0, math.inf)):
        if k in data:
            vals = data[k]
            if not isinstance(vals, list) or not vals:
                raise EhssError(f"scenario {name}: {k}: expected a non-empty list of numbers")
            out = tuple(_number(name, f"{k}[{i}]", v) for i, v in enumerate(vals))
            bad = [v for v in out if not (lo <= v <= hi) or (k == "dps_pa" and v <= 0)]
            if bad:
                allowed = "-1 <= u <= 1" if k == "inputs" else "dp > 0 Pa"
                raise EhssError(f"scenario {name}: {k}: got {bad[0]!r}; allowed: {allowed}")
            kw[k] = out
    sc = Scenario(**kw)
    if sc.kind == "steady" and sc.measure_s >= sc.hold_s:
        raise EhssError(f"scenario {name}: measure_s: got {sc.measure_s:g} s with hold_s = "
                        f"{sc.hold_s:g} s; allowed: measure_s < hold_s")
    if stroke_m is not None:
        lo_m = sc.center_m - sc.amplitude_m
        hi_m = sc.center_m + sc.amplitude_m
        if lo_m < 0.0 or hi_m > stroke_m:
            raise EhssError(f"scenario {name}: center_m/amplitude_m: the motion "
                            f"{lo_m:g}..{hi_m:g} m leaves the stroke; allowed: within "
                            f"0..{stroke_m:g} m (cylinder.stroke)")
    return sc


def load(name_or_path: str, stroke_m: float | None = None) -> Scenario:
    """A scenario by name (``hil/sim/scenarios/<name>.toml``) or by path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        path, name = p, p.stem
    else:
        path, name = SCENARIO_DIR / f"{name_or_path}.toml", str(name_or_path)
        if not path.exists():
            raise EhssError(f"scenario: got {name_or_path!r}; allowed: "
                            f"{', '.join(available())} or a path to a .toml file")
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise EhssError(f"scenario {name}: cannot read {path}: {e}") from None
    return from_dict(name, data, stroke_m)
