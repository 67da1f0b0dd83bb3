"""Bench configuration: TOML in, a validated, typed, immutable :class:`Config` out.

Every section is a frozen dataclass of :mod:`ehss.config.schema`; its fields carry their TOML key,
their unit, their engineering limits and a one line description in the field metadata, and
:func:`load` checks every value against them: unknown or missing keys, wrong types, NaN/inf and
out-of-range values are a :class:`~ehss.config.errors.ConfigError` naming the dotted TOML key, the
value and what is allowed. Cross-field physics (P_S above P_R, a sensor range that covers P_S,
CAN periods that match the control period, a SysTick and a CAN bit timing the target can
reach, a plant integrator step that is stable, ...) is checked after the per-field pass, by
:mod:`ehss.config.cross_checks`.
Checks that need the fixed-point design (a K_p whose Q form would overflow) live in
:mod:`codegen.design`, which raises the same error type. The reference of every key
(docs/config.md, ``ehss config --schema``) is generated from the same metadata
(:mod:`codegen.reference`).

Key names: lower-case snake case with the SI unit as a suffix where the key has a unit
(``valve.w_m``, ``oil.nu_m2_s``, ``supply.p_s_pa``). The Python attribute names stay the
short symbols of docs/math.md (``cfg.valve.w``, ``cfg.supply.P_S``); a field whose TOML key was
renamed keeps its old key in the metadata (``old``), and :func:`from_dict` still accepts it
with one :class:`~ehss.config.errors.DeprecatedKeyWarning` per key.

The config hash (:func:`config_sha256`) is taken over the canonical JSON of the validated
values under their attribute names, so comments, layout and key spelling of the TOML file do
not change generated code.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import reprlib
import tomllib
import warnings
from pathlib import Path
from typing import Any, Mapping

from .cross_checks import BXCAN_PRESCALER_MAX, PLANT_SUBSTEPS_MAX, RK4_STEP_RATE_MAX, check
from .errors import ConfigError, DeprecatedKeyWarning, InputFileError
from .files import CONFIG_BYTES_MAX, FLOW_TABLE_BYTES_MAX, read_bytes, regular_file
from .schema import (PERIODIC_MESSAGES, PLANT_EDGES, SCALARS, SECTIONS, STATUS_EVERY_MAX, Can,
                     CanMessage, Config, Controller, Firmware, Oil, PlantEdge, ValveEdge,
                     Viscosity, _join, can_defaults, field_type, input_path, key, old_name,
                     source_dir, toml_name, with_source_dir, with_written, written)

# read through this module by the rest of ehss: the schema's names and the checks' limits
__all__ = [
    "BXCAN_PRESCALER_MAX", "PLANT_SUBSTEPS_MAX", "RK4_STEP_RATE_MAX", "PERIODIC_MESSAGES",
    "PLANT_EDGES", "SCALARS", "SECTIONS", "STATUS_EVERY_MAX", "Can", "CanMessage", "Config",
    "Controller", "Firmware", "Oil", "PlantEdge", "ValveEdge", "Viscosity", "field_type",
    "input_path", "key", "old_name", "source_dir", "toml_name", "with_source_dir",
    "with_written", "written", "ConfigError", "show", "number_text", "limits_text",
    "in_limits", "from_dict", "loads", "load", "to_dict", "config_sha256"]


# --------------------------------------------------------------------------------------------
# Validation

_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxstring, _SHOW.maxother, _SHOW.maxlong = 2, 40, 40, 40
_SHOW.maxdict = _SHOW.maxlist = 4


def show(value: Any) -> str:
    """A value as an error message quotes it: one short line, whatever it is."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 128:
        return f"an integer of {value.bit_length()} bits"
    return _SHOW.repr(value)


def _show_key(k: Any) -> str:
    """A key the user wrote, as TOML would spell it (quoted when it is not a bare key)."""
    if isinstance(k, str) and re.fullmatch(r"[A-Za-z0-9_-]{1,64}", k):
        return k
    return show(k) if not isinstance(k, str) else json.dumps(k[:64], ensure_ascii=True)


def _describe_type(tp: Any) -> str:
    if tp in SCALARS.values():
        return {float: "a number", int: "an integer", bool: "true or false",
                str: "a string"}[tp]
    fields = dataclasses.fields(tp)
    need = [toml_name(f) for f in fields if _required(f)]
    opt = [toml_name(f) for f in fields if not _required(f)]
    text = "a table with keys " + ", ".join(need) if need else "a table"
    if opt:
        text += (" (optional: " if need else " with the optional keys ") + ", ".join(opt)
        text += ")" if need else ""
    return text


def _required(f: dataclasses.Field[Any]) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING


def number_text(value: float, meta: Mapping[str, Any]) -> str:
    """A limit or a default as the reference and the errors print it."""
    if isinstance(value, bool) or not isinstance(value, int):
        return f"{value:g}"
    return f"{value:#x}" if meta.get("as_hex") else str(value)


def limits_text(meta: Mapping[str, Any]) -> str:
    """What a number may be, e.g. ">= 1e-07 and <= 0.01 m^2/s" (or "0 (as ...) or ...")."""
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    parts = [f"{s} {number_text(meta[n], meta)}" for n, s in (("gt", ">"), ("ge", ">="),
                                                              ("lt", "<"), ("le", "<="))
             if meta.get(n) is not None]
    text = " and ".join(parts) + unit
    if meta.get("zero"):
        text = f"0 ({meta['zero']}) or {text}"
    return text


def in_limits(value: float, meta: Mapping[str, Any]) -> bool:
    """Whether a number is inside a key's limits (its field metadata)."""
    if meta.get("zero") and value == 0:
        return True
    checks = (("gt", lambda b: value > b), ("ge", lambda b: value >= b),
              ("lt", lambda b: value < b), ("le", lambda b: value <= b))
    return all(meta.get(n) is None or ok(meta[n]) for n, ok in checks)


def _check_scalar(key_: str, value: Any, tp: Any, meta: Mapping[str, Any]) -> Any:
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key_, f"got {show(value)}; expected a number")
        try:
            value = float(value)
        except OverflowError:
            value = math.inf
        if not math.isfinite(value):
            raise ConfigError(key_, f"got {show(value)}; expected a finite number")
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key_, f"got {show(value)}; expected an integer")
    elif tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(key_, f"got {show(value)}; expected true or false")
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(key_, f"got {show(value)}; expected a string")
    if tp in (float, int) and not in_limits(value, meta):
        unit = f" {meta['unit']}" if meta.get("unit") else ""
        raise ConfigError(key_, f"got {show(value)}{unit}; allowed: {limits_text(meta)}")
    pattern = meta.get("pattern")
    if pattern and not re.fullmatch(pattern[0], value):
        raise ConfigError(key_, f"got {show(value)}; allowed: {pattern[1]}")
    choices = meta.get("choices") or ()
    if choices and value not in choices:
        raise ConfigError(key_, f"got {show(value)}; allowed: {', '.join(map(repr, choices))}")
    return value


def _value(data: Mapping[str, Any], f: dataclasses.Field[Any], prefix: str) -> tuple[bool, Any]:
    """(given, value) of a field in ``data``, under its TOML key or its deprecated one."""
    new, old = toml_name(f), old_name(f)
    if old and old in data:
        if new in data:
            raise ConfigError(_join(prefix, new), f"given twice, as {_join(prefix, new)} and "
                              f"as the deprecated {_join(prefix, old)}; allowed: {new} only")
        warnings.warn(DeprecatedKeyWarning(
            f"{_join(prefix, old)}: deprecated key name, write {_join(prefix, new)} (the old "
            "name is accepted for one more release)"), stacklevel=2)
        return True, data[old]
    return (new in data), data.get(new)


def _build(cls: type, data: Any, prefix: str, base: Any = None) -> Any:
    """``cls`` from a TOML table; keys it leaves out come from ``base`` (an instance of cls)
    or else the field's default."""
    if not isinstance(data, dict):
        raise ConfigError(prefix, f"got {show(data)}; expected {_describe_type(cls)}")
    fields = dataclasses.fields(cls)
    known = {toml_name(f) for f in fields} | {old_name(f) for f in fields if old_name(f)}
    for k in data:
        if k not in known:
            raise ConfigError(_join(prefix, _show_key(k)), "unknown key; allowed here: "
                              + ", ".join(sorted(toml_name(f) for f in fields)))
    kwargs: dict[str, Any] = {}
    for f in fields:
        key_ = _join(prefix, toml_name(f))
        tp = field_type(f)
        given, value = _value(data, f, prefix)
        sub_base = getattr(base, f.name) if base is not None else (
            f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        if cls is Config and f.name == "can":
            sub_base = can_defaults(kwargs["controller"].sample_period_s)
        if not given:
            if sub_base is not None and tp in SECTIONS.values():
                kwargs[f.name] = sub_base
            elif base is not None:
                kwargs[f.name] = getattr(base, f.name)
            elif _required(f):
                raise ConfigError(key_, f"missing; expected {_describe_type(tp)}"
                                  + (f" ({f.metadata['doc']})" if tp in SCALARS.values()
                                     and f.metadata.get("doc") else ""))
            continue
        if tp in SCALARS.values():
            kwargs[f.name] = _check_scalar(key_, value, tp, f.metadata)
        else:
            kwargs[f.name] = _build(tp, value, key_, sub_base)
    return cls(**kwargs)


def _written_keys(cls: type, data: Mapping[str, Any], prefix: str = "") -> set[str]:
    """The dotted keys (current names) a validated TOML table gives, sections included."""
    out = set()
    for f in dataclasses.fields(cls):
        given, value = _value(data, f, prefix)
        if not given:
            continue
        k = _join(prefix, toml_name(f))
        out.add(k)
        if field_type(f) in SECTIONS.values() and isinstance(value, dict):
            out |= _written_keys(field_type(f), value, k)
    return out


def from_dict(data: Mapping[str, Any]) -> Config:
    """Validate a parsed TOML document into a :class:`Config`."""
    cfg = _build(Config, dict(data), "")
    with warnings.catch_warnings():     # _build warned about deprecated keys already
        warnings.simplefilter("ignore", DeprecatedKeyWarning)
        with_written(cfg, frozenset(_written_keys(Config, data)))
    check(cfg)
    return cfg


def loads(text: str, where: str = "config") -> Config:
    """Parse and validate TOML text; ``where`` names it in errors about the text itself."""
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))   # a BOM (Windows editors) is no error
    except RecursionError:
        raise ConfigError(where, "not valid TOML: nested too deeply") from None
    except (ValueError, MemoryError) as e:
        # TOMLDecodeError is a ValueError, and so is an integer beyond Python's digit limit
        detail = str(e).splitlines()[0] if str(e) else type(e).__name__
        if "integer string conversion" in detail:
            detail = "an integer with more digits than any value here could need"
        raise ConfigError(where, f"not valid TOML: {detail[:200]}") from None
    return from_dict(data)


def load(path: str | Path) -> Config:
    """Read and validate a TOML config file (a regular file of at most
    :data:`~ehss.config.files.CONFIG_BYTES_MAX` bytes); a ``plant.flow_table`` it names must
    be a regular file (its contents are read where the table is used)."""
    p = Path(path)
    try:
        raw = read_bytes(p, CONFIG_BYTES_MAX)
    except InputFileError as e:
        raise ConfigError(str(path), f"cannot read config: {e.detail}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(str(path), f"not valid TOML: not UTF-8 ({e.reason} at byte "
                          f"{e.start})") from None
    cfg = with_source_dir(loads(text, str(path)), str(p.resolve().parent))
    if cfg.plant.flow_table:
        table = input_path(cfg, cfg.plant.flow_table)
        try:
            regular_file(table, FLOW_TABLE_BYTES_MAX)
        except InputFileError as e:
            raise ConfigError("plant.flow_table", f"{table}: {e.detail}") from None
    return cfg


def to_dict(cfg: Config) -> dict[str, Any]:
    """The validated values as a TOML document under the current key names (every key given);
    :func:`from_dict` reads it back to an equal config."""
    def table(obj: Any) -> dict[str, Any]:
        return {toml_name(f): table(getattr(obj, f.name))
                if dataclasses.is_dataclass(getattr(obj, f.name)) else getattr(obj, f.name)
                for f in dataclasses.fields(obj)}
    return table(cfg)


def config_sha256(cfg: Config) -> str:
    """The hash of the canonical JSON of the values under their attribute names (the form it
    has always had: generated C embeds it)."""
    text = json.dumps(dataclasses.asdict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()
