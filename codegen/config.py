"""Bench configuration: TOML in, a validated, typed, immutable :class:`Config` out.

Every section is a frozen dataclass; its fields carry their unit, their allowed range and a one
line description in the field metadata, and :func:`load` checks every value against them:
unknown or missing keys, wrong types, NaN/inf and out-of-range values are a
:class:`~codegen.errors.ConfigError` naming the dotted key, the value and what is allowed.
Cross-field physics (P_S > P_R, a sensor range that covers P_S, ...) is checked after the
per-field pass. Checks that need the fixed-point design (a K_p whose Q form would overflow) live
in :mod:`codegen.design`, which raises the same error type.

The config hash (:func:`config_sha256`) is taken over the canonical JSON of the validated
values, so comments and layout of the TOML file do not change generated code.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from .errors import ConfigError


# Config text that reaches the generated C (comments) and the manifest: a safe character set
# only, so that no config can close a comment, start a preprocessor line or smuggle bytes in.
SAFE_TEXT = (r"[A-Za-z0-9][A-Za-z0-9 _.+-]{0,63}",
             "1 to 64 of the characters A-Z a-z 0-9 space _ . + -, starting with a letter or "
             "digit (it is printed into the generated C)")


def _f(doc: str, unit: str = "", *, gt: float | None = None, ge: float | None = None,
       lt: float | None = None, le: float | None = None, choices: tuple[str, ...] = (),
       pattern: tuple[str, str] | None = None, default: Any = dataclasses.MISSING) -> Any:
    """A config field: its meaning, unit, limits; ``pattern`` is (regex, its description)."""
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices,
            "pattern": pattern}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Oil:
    rho: float = _f("oil density", "kg/m^3", gt=0.0)
    nu: float = _f("kinematic viscosity", "m^2/s", gt=0.0)
    bulk_modulus: float = _f("effective bulk modulus (plant)", "Pa", gt=0.0, default=1.4e9)


@dataclass(frozen=True)
class Valve:
    C_dt: float = _f("turbulent discharge coefficient", "", gt=0.0, le=1.0)
    R_c: float = _f("critical Reynolds number", "", gt=0.0)
    w: float = _f("orifice area gradient (port width)", "m", gt=0.0)
    L: float = _f("maximum spool opening x_vmax", "m", gt=0.0)


@dataclass(frozen=True)
class Supply:
    P_S: float = _f("nominal supply pressure", "Pa", gt=0.0)
    P_R: float = _f("nominal tank (return) pressure", "Pa", ge=0.0)


@dataclass(frozen=True)
class Cylinder:
    bore: float = _f("bore, read as `bore_means` says", "m", gt=0.0)
    rod: float = _f("rod diameter", "m", gt=0.0)
    stroke: float = _f("stroke", "m", gt=0.0, default=0.2)
    bore_means: str = _f("whether `bore` is the diameter or the radius", "",
                         choices=("diameter", "radius"), default="diameter")

    @property
    def bore_diameter(self) -> float:
        return self.bore if self.bore_means == "diameter" else 2.0 * self.bore

    @property
    def area_a(self) -> float:
        """Piston area of the rodless chamber (A side), m^2."""
        return math.pi / 4.0 * self.bore_diameter ** 2

    @property
    def area_b(self) -> float:
        """Annulus area of the rod chamber (B side), m^2."""
        return math.pi / 4.0 * (self.bore_diameter ** 2 - self.rod ** 2)


@dataclass(frozen=True)
class PressureSensor:
    lsb_pa: float = _f("pressure per sensor count", "Pa", gt=0.0)
    max_counts: int = _f("largest count the sensor reports (full scale)", "counts", ge=1, le=65535)


@dataclass(frozen=True)
class PositionSensor:
    lsb_m: float = _f("position per sensor count", "m", gt=0.0)
    max_counts: int = _f("largest count the sensor reports (full scale)", "counts",
                         ge=1, le=1 << 24)


@dataclass(frozen=True)
class Sensors:
    pressure: PressureSensor
    position: PositionSensor


@dataclass(frozen=True)
class Controller:
    K_p: float = _f("position gain: opening fraction per metre of error", "1/m", gt=0.0)
    sample_period_s: float = _f("control period", "s", gt=0.0, le=1.0, default=1e-3)
    delta_min: float = _f("smallest normalised valve drop the compensator uses", "",
                          gt=0.0, lt=1.0, default=0.02)
    u_limit: float = _f("output limit, fraction of full opening", "", gt=0.0, le=1.0,
                        default=1.0)
    compensator: bool = _f("compensator on at start-up", "", default=True)
    p1_margin_pa: float = _f("P_1 above measured P_S by more than this is a sensor fault", "Pa",
                             ge=0.0, default=0.5e6)

    @property
    def sample_period_us(self) -> int:
        """The control period in whole microseconds (at least 1), as the C and the nodes use it."""
        return max(1, round(self.sample_period_s * 1e6))


@dataclass(frozen=True)
class Plant:
    """Simulated plant (used by `ehss sim`/`ehss hil`); may differ from the controller's model.

    A value of 0 for `nu`, `R_c`, `C_dt` or `supply_pa` means "same as the controller's config".
    The equations are in the docstring of :mod:`hil.plant`; the load cylinder's relief
    settings belong to the scenario (``hil/scenarios/*.toml``), not here.
    """

    spool_freq_hz: float = _f("spool natural frequency", "Hz", gt=0.0, default=100.0)
    spool_damping: float = _f("spool damping ratio", "", gt=0.0, default=0.7)
    underlap: float = _f("valve underlap, fraction of L", "", ge=0.0, lt=0.5, default=0.02)
    underlap_edges: str = _f("edge shape of the underlap (see hil.plant)", "",
                             choices=("rounded", "sharp"), default="rounded")
    leakage_m3_s_pa: float = _f("internal leakage coefficient A<->B", "m^3/(s Pa)", ge=0.0,
                                default=1e-14)
    hose_volume_m3: float = _f("dead volume per chamber (hoses, ports)", "m^3", gt=0.0,
                               default=5e-5)
    mass_kg: float = _f("moving mass (both rods and the coupling)", "kg", gt=0.0, default=60.0)
    viscous_n_s_m: float = _f("viscous friction", "N s/m", ge=0.0, default=2000.0)
    coulomb_n: float = _f("Coulomb friction", "N", ge=0.0, default=100.0)
    coulomb_velocity_m_s: float = _f("velocity over which Coulomb friction is smoothed (tanh)",
                                     "m/s", gt=0.0, default=1e-3)
    nu: float = _f("plant viscosity (0: as the controller's)", "m^2/s", ge=0.0, default=0.0)
    R_c: float = _f("plant critical Reynolds number (0: as the controller's)", "", ge=0.0,
                    default=0.0)
    C_dt: float = _f("plant discharge coefficient (0: as the controller's)", "", ge=0.0,
                     le=1.0, default=0.0)
    supply_pa: float = _f("constant supply pressure of the plant (0: supply.P_S)", "Pa", ge=0.0,
                          default=0.0)
    load_bore_m: float = _f("load cylinder bore diameter (0: no load cylinder)", "m", ge=0.0,
                            default=0.05)
    load_rod_m: float = _f("load cylinder rod diameter", "m", ge=0.0, default=0.028)
    load_hose_volume_m3: float = _f("dead volume per load-cylinder chamber", "m^3", gt=0.0,
                                    default=5e-5)
    relief_gain_m3_s_pa: float = _f("load relief valves: flow per Pa above the set pressure",
                                    "m^3/(s Pa)", gt=0.0, default=1e-10)
    check_gain_m3_s_pa: float = _f("load check valves: refill flow per Pa below the charge "
                                   "pressure", "m^3/(s Pa)", gt=0.0, default=3e-10)
    load_charge_pa: float = _f("charge pressure the load chambers refill from", "Pa", ge=0.0,
                               default=0.1e6)
    step_s: float = _f("fixed integrator (RK4) step; the control period is split into "
                       "ceil(period/step) equal steps", "s", gt=0.0, le=1e-2, default=1e-4)
    backend: str = _f("plant inner loop: compiled C or the numpy reference", "",
                      choices=("c", "numpy"), default="c")
    command_timeout_periods: int = _f("periods without a valid command after which the valve "
                                      "goes to its fail-safe opening", "", ge=1, le=1000,
                                      default=10)
    failsafe_opening: float = _f("fail-safe opening of the valve, signed fraction of full "
                                 "opening", "", ge=-1.0, le=1.0, default=0.0)


@dataclass(frozen=True)
class CanMessage:
    id: int = _f("11-bit CAN identifier", "", ge=0, le=0x7FF)
    period_s: float = _f("transmit period", "s", gt=0.0, le=10.0)
    data_id: int = _f("E2E data ID folded into the CRC", "", ge=0, le=0xFFFF)


def _msg(id_: int, period: float, data_id: int) -> Any:
    return field(default_factory=lambda: CanMessage(id=id_, period_s=period, data_id=data_id),
                 metadata={"doc": "CAN message", "unit": "", "gt": None, "ge": None, "lt": None,
                           "le": None, "choices": ()})


@dataclass(frozen=True)
class Can:
    sensor: CanMessage = _msg(0x101, 1e-3, 0x0101)
    position: CanMessage = _msg(0x102, 1e-3, 0x0102)  # second sensor frame, sent after sensor
    setpoint: CanMessage = _msg(0x201, 1e-3, 0x0201)
    command: CanMessage = _msg(0x111, 1e-3, 0x0111)
    status: CanMessage = _msg(0x301, 0.1, 0x0301)
    timeout_periods: int = _f("frames missing this many periods in a row is a fault", "",
                              ge=1, le=1000, default=20)


@dataclass(frozen=True)
class Firmware:
    """Cortex-M builds (`ehss firmware`); 0 KiB means the target's default part."""

    flash_kb: int = _f("flash size (0: the target's default part)", "KiB", ge=0, le=65536,
                       default=0)
    ram_kb: int = _f("RAM size (0: the target's default part)", "KiB", ge=0, le=65536,
                     default=0)
    flash_origin: int = _f("flash start address", "", ge=0, le=0xFFFFFFFF, default=0x08000000)
    ram_origin: int = _f("RAM start address", "", ge=0, le=0xFFFFFFFF, default=0x20000000)
    stack_bytes: int = _f("main stack size, a multiple of 8", "bytes", ge=256, le=1 << 20,
                          default=1024)
    core_hz: int = _f("core clock", "Hz", ge=1, le=2_000_000_000, default=16_000_000)
    can_pclk_hz: int = _f("CAN peripheral clock", "Hz", ge=1, le=1_000_000_000,
                          default=16_000_000)
    can_bitrate: int = _f("CAN bit rate", "bit/s", ge=10_000, le=1_000_000, default=500_000)
    opt: str = _f("optimisation level", "", choices=("-O0", "-O1", "-O2", "-O3", "-Os", "-Og"),
                  default="-O2")


def _default_section(cls: type) -> Any:
    return field(default_factory=cls, metadata={"doc": cls.__doc__ or "", "unit": "", "gt": None,
                                                "ge": None, "lt": None, "le": None,
                                                "choices": ()})


@dataclass(frozen=True)
class Config:
    oil: Oil
    valve: Valve
    supply: Supply
    cylinder: Cylinder
    sensors: Sensors
    controller: Controller
    plant: Plant = _default_section(Plant)
    can: Can = _default_section(Can)
    firmware: Firmware = _default_section(Firmware)
    name: str = _f("bench name, printed into the generated files' comments", "",
                   pattern=SAFE_TEXT, default="bench")

    def replace(self, **changes: Any) -> "Config":
        """A copy with whole sections replaced (``cfg.replace(plant=...)``)."""
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------------------------
# Validation


def _describe_type(tp: Any) -> str:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(
        tp, "a table")


def _check_scalar(key: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"got {value!r}; expected a number")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(key, f"got {value!r}; expected a finite number")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"got {value!r}; expected an integer")
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"got {value!r}; expected true or false")
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"got {value!r}; expected a string")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    bounds = [("gt", ">", lambda v, b: v > b), ("ge", ">=", lambda v, b: v >= b),
              ("lt", "<", lambda v, b: v < b), ("le", "<=", lambda v, b: v <= b)]
    for name, sym, ok in bounds:
        b = meta.get(name)
        if b is not None and not ok(value, b):
            allowed = " and ".join(f"{s} {meta[n]:g}" for n, s, _ in bounds
                                   if meta.get(n) is not None)
            raise ConfigError(key, f"got {value!r}{unit}; allowed: {allowed}{unit}")
    pattern = meta.get("pattern")
    if pattern and not re.fullmatch(pattern[0], value):
        raise ConfigError(key, f"got {value!r}; allowed: {pattern[1]}")
    choices = meta.get("choices") or ()
    if choices and value not in choices:
        raise ConfigError(key, f"got {value!r}; allowed: {', '.join(map(repr, choices))}")
    return value


def _build(cls: type, data: Any, prefix: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(prefix, f"got {data!r}; expected a table")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            where = f"{prefix}.{k}" if prefix else k
            raise ConfigError(where, f"unknown key; allowed here: {', '.join(sorted(fields))}")
    kwargs: dict[str, Any] = {}
    hints = {f.name: f.type for f in dataclasses.fields(cls)}
    types = {"float": float, "int": int, "bool": bool, "str": str}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        tp_name = hints[name] if isinstance(hints[name], str) else hints[name].__name__
        tp = types.get(tp_name) or _SECTIONS[tp_name]
        if name not in data:
            if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
                continue  # the dataclass default applies
            raise ConfigError(key, f"missing; expected {_describe_type(tp)}"
                              + (f" ({f.metadata.get('doc')})" if f.metadata.get("doc") else ""))
        if tp in types.values():
            kwargs[name] = _check_scalar(key, data[name], tp, f.metadata)
        else:
            sub = data[name]
            if isinstance(sub, dict) and f.default_factory is not dataclasses.MISSING:
                # a partly given section keeps the defaults of the keys it leaves out
                base = dataclasses.asdict(f.default_factory())
                sub = {**{k: v for k, v in base.items() if not isinstance(v, dict)}, **sub}
            kwargs[name] = _build(tp, sub, key)
    return cls(**kwargs)


_SECTIONS: dict[str, type] = {c.__name__: c for c in (
    Oil, Valve, Supply, Cylinder, PressureSensor, PositionSensor, Sensors, Controller, Plant,
    CanMessage, Can, Firmware, Config)}


def _cross_checks(cfg: Config) -> None:
    s, p, c, cyl = cfg.supply, cfg.sensors.pressure, cfg.controller, cfg.cylinder
    if not s.P_S > s.P_R:
        raise ConfigError("supply.P_S", f"got {s.P_S:g} Pa with P_R = {s.P_R:g} Pa; "
                          "allowed: P_S > P_R")
    full = p.lsb_pa * p.max_counts
    if full * (1.0 + 1e-9) < s.P_S:
        raise ConfigError("sensors.pressure.max_counts",
                          f"got {p.max_counts} counts x {p.lsb_pa:g} Pa = {full:g} Pa full scale; "
                          f"allowed: full scale >= supply.P_S = {s.P_S:g} Pa")
    if cyl.rod >= cyl.bore_diameter:
        raise ConfigError("cylinder.rod", f"got {cyl.rod:g} m with a bore of "
                          f"{cyl.bore_diameter:g} m diameter; allowed: rod < bore")
    pos = cfg.sensors.position
    if pos.lsb_m * pos.max_counts * (1.0 + 1e-9) < cyl.stroke:
        raise ConfigError("sensors.position.max_counts",
                          f"got {pos.max_counts} counts x {pos.lsb_m:g} m = "
                          f"{pos.lsb_m * pos.max_counts:g} m; allowed: range >= cylinder.stroke "
                          f"= {cyl.stroke:g} m")
    dn = (s.P_S - s.P_R) / p.lsb_pa
    if c.delta_min * dn < 1.0:
        raise ConfigError("controller.delta_min",
                          f"got {c.delta_min:g}, which is {c.delta_min * dn:.3g} pressure counts; "
                          f"allowed: at least one count, delta_min >= {1.0 / dn:.3g}")
    fw = cfg.firmware
    if fw.stack_bytes % 8:
        raise ConfigError("firmware.stack_bytes", f"got {fw.stack_bytes}; allowed: a multiple of 8")
    for key in ("flash_origin", "ram_origin"):
        if getattr(fw, key) % 4:
            raise ConfigError(f"firmware.{key}", f"got {getattr(fw, key):#x}; allowed: "
                              "word-aligned addresses")
    names = ("sensor", "position", "setpoint", "command", "status")
    for attr, what in (("id", "identifiers"), ("data_id", "E2E data IDs")):
        seen: dict[int, str] = {}
        for n in names:
            i = getattr(getattr(cfg.can, n), attr)
            if i in seen:
                raise ConfigError(f"can.{n}.{attr}", f"got {i:#x}, already used by "
                                  f"can.{seen[i]}; allowed: distinct {what}")
            seen[i] = n


def from_dict(data: Mapping[str, Any]) -> Config:
    """Validate a parsed TOML document into a :class:`Config`."""
    cfg = _build(Config, dict(data), "")
    _cross_checks(cfg)
    return cfg


def load(path: str | Path) -> Config:
    """Read and validate a TOML config file."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(str(path), f"cannot read config: {e.strerror or e}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(str(path), f"not valid TOML: {e}") from None
    return from_dict(data)


def to_dict(cfg: Config) -> dict[str, Any]:
    """The validated values as plain data (the canonical form that is hashed)."""
    return dataclasses.asdict(cfg)


def config_sha256(cfg: Config) -> str:
    text = json.dumps(to_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
