"""The config reference, generated from the field metadata of :mod:`ehss.config`: a JSON
Schema (draft 2020-12, ``ehss config --schema``), the Markdown of docs/config.md and the
commented config ``ehss init`` writes (:func:`starter`).

One walk over the dataclasses (:func:`keys`) gives every TOML key with its type, unit,
default, limits, meaning and deprecated old name; every rendering reads it, so they never
disagree with each other or with what :func:`ehss.config.load` checks. Regenerate the page
with ``python -m ehss.codegen.reference docs/config.md``; tests/test_config_reference.py
fails when it is out of date.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import textwrap
from dataclasses import dataclass
from typing import Any, Iterator

from ehss import config
from ehss.config import (PERIODIC_MESSAGES, SCALARS, Config, field_type, limits_text,
                     number_text, old_name, toml_name)

SCHEMA_ID = "https://ehss.invalid/config.schema.json"
_JSON_TYPES = {float: "number", int: "integer", bool: "boolean", str: "string"}


@dataclass(frozen=True)
class Key:
    """One scalar TOML key of the config."""

    key: str                 # dotted TOML key, e.g. "valve.w_m"
    old: str | None          # its deprecated dotted key, e.g. "valve.w"
    type: type
    unit: str
    default: Any             # dataclasses.MISSING: required
    default_text: str        # how the reference prints the default
    limits: str
    doc: str


def _default_text(value: Any, meta: Any) -> str:
    if value is dataclasses.MISSING:
        return "required"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    return number_text(value, meta)


def _limits(f: dataclasses.Field[Any], tp: type) -> str:
    meta = f.metadata
    if meta.get("choices"):
        return "one of " + ", ".join(json.dumps(c) for c in meta["choices"])
    if meta.get("pattern"):
        return meta["pattern"][1]
    if tp in (int, float):
        return limits_text(meta)
    return ""


def keys(cls: type = Config, prefix: str = "", old_prefix: str = "",
         base: Any = None) -> Iterator[Key]:
    """Every scalar key below ``cls``, in the order of the dataclasses; ``base`` is the
    section instance whose values are the defaults (a default section's own)."""
    for f in dataclasses.fields(cls):
        tp = field_type(f)
        name, old = toml_name(f), old_name(f)
        k = f"{prefix}{name}"
        old_k = f"{old_prefix}{old}" if old else None
        default = _default(f, base)
        if tp in SCALARS.values():
            text = _default_text(default, f.metadata)
            if cls is config.CanMessage and f.name == "period_s" and \
                    prefix.split(".")[-2] in PERIODIC_MESSAGES:
                text = "controller.sample_period_s"
            yield Key(k, old_k, tp, f.metadata.get("unit", ""), default, text,
                      _limits(f, tp), f.metadata.get("doc", ""))
        else:
            yield from keys(tp, f"{k}.", f"{prefix}{old or name}.",
                            None if default is dataclasses.MISSING else default)


def _default(f: dataclasses.Field[Any], base: Any) -> Any:
    """A field's default: its value in ``base`` (a section instance) when given, else the
    dataclass default; ``dataclasses.MISSING`` for a required key."""
    if base is not None:
        return getattr(base, f.name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _scalar_schema(f: dataclasses.Field[Any], tp: type, default: Any) -> dict[str, Any]:
    meta = f.metadata
    s: dict[str, Any] = {"type": _JSON_TYPES[tp]}
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    s["description"] = f"{meta.get('doc', '')}{unit}"
    bounds = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum",
              "le": "maximum"}
    for n, kw in bounds.items():
        if meta.get(n) is not None:
            s[kw] = meta[n]
    if meta.get("zero"):
        rng = {k: s.pop(k) for k in list(s) if k in bounds.values()}
        s["anyOf"] = [{"const": 0}, rng]
        s["description"] += f"; 0: {meta['zero']}"
    if meta.get("choices"):
        s["enum"] = list(meta["choices"])
    if meta.get("pattern"):
        s["pattern"] = f"^(?:{meta['pattern'][0]})$"
    if default is not dataclasses.MISSING:
        s["default"] = default
    return s


def _table_schema(cls: type, base: Any = None, path: str = "") -> dict[str, Any]:
    props: dict[str, Any] = {}
    required: list[str] = []
    alternatives: list[dict[str, Any]] = []
    for f in dataclasses.fields(cls):
        tp = field_type(f)
        name, old = toml_name(f), old_name(f)
        default = _default(f, base)
        if tp in SCALARS.values():
            sub = _scalar_schema(f, tp, default)
        else:
            sub = _table_schema(tp, None if default is dataclasses.MISSING else default,
                                f"{path}{name}.")
            sub["description"] = f.metadata.get("doc") or f"[{path}{name}]"
        props[name] = sub
        if old:
            props[old] = {**sub, "deprecated": True,
                          "description": f"deprecated name of {name}: {sub['description']}"}
            alternatives.append({"not": {"required": [name, old]}})
        if default is dataclasses.MISSING:
            if old:
                alternatives.append({"anyOf": [{"required": [name]}, {"required": [old]}]})
            else:
                required.append(name)
    schema: dict[str, Any] = {"type": "object", "properties": props,
                              "additionalProperties": False}
    if required:
        schema["required"] = required
    if alternatives:
        schema["allOf"] = alternatives
    return schema


def json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of a config file, from the field metadata. The
    cross-checks (P_S above P_R, ...) are beyond a schema: docs/config.md lists them."""
    s = _table_schema(Config)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "$id": SCHEMA_ID,
            "title": "ehss bench config", **s}


# The cross-checks of ehss.config and codegen.design, in words (the reference's last part).
CROSS_CHECKS = (
    "`supply.p_s_pa` above `supply.p_r_pa`.",
    "The pressure sensor's full scale (`lsb_pa` x `max_counts`) at least `supply.p_s_pa` (and "
    "`plant.supply_pa`); `controller.delta_min` at least one pressure count of "
    "`p_s_pa - p_r_pa`.",
    "`cylinder.rod_m` below the bore diameter; `plant.load_rod_m` below `plant.load_bore_m`; "
    "the position sensor's range (`lsb_m` x `max_counts`) at least `cylinder.stroke_m`.",
    "`controller.sample_period_s` a whole number of microseconds.",
    "The periods of `can.sensor`, `can.position`, `can.setpoint` and `can.command` equal to "
    "the control period (left out, they follow it); `can.status.period_s` a whole multiple of "
    f"it, 1 to {config.STATUS_EVERY_MAX} periods (a config that leaves it out and whose "
    "control period does not divide its default is refused under "
    "`controller.sample_period_s`); distinct CAN identifiers and E2E data IDs.",
    "`can.data_bitrate` only with `can.fd = true`, and at least `firmware.can_bitrate`; "
    "`can.position` left at its defaults with `can.fd = true` (CAN FD has no position frame).",
    "`firmware.core_hz` x the control period: 2 to 2^24 SysTick clocks; `firmware.can_pclk_hz` "
    "/ (`can_bitrate` x 8..16 time quanta) a whole bxCAN prescaler of 1 to "
    f"{config.BXCAN_PRESCALER_MAX}; `stack_bytes` a multiple of 8, the origins word-aligned.",
    f"`plant.step_s`: at most {config.PLANT_SUBSTEPS_MAX} steps per control period, and "
    f"step x the plant's fastest linear mode (spool, hydraulic spring, leakage, load valves, "
    f"friction) at most {config.RK4_STEP_RATE_MAX:g}, inside the RK4's stability region.",
    "The fixed-point design (`ehss generate`) then refuses, naming the key, a config whose "
    "constants, shift counts or intermediates do not fit their C types, or whose error bound "
    "exceeds 1 LSB of Q15 (see docs/math.md).",
    "The CAN message set (`ehss generate`) then refuses a set that needs more than the whole "
    "bus in the worst case at `firmware.can_bitrate` (and `can.data_bitrate`), or a frame whose "
    "worst-case response time exceeds its period; a worst case above `can.max_bus_load` is a "
    "warning (see docs/can.md, \"Bus load\").",
)


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def markdown() -> str:
    """docs/config.md."""
    out = [
        "# Config reference",
        "",
        "<!-- Generated from the field metadata of ehss/config/loader.py by",
        "     `python -m ehss.codegen.reference docs/config.md`; do not edit by hand. -->",
        "",
        "A bench config is a TOML file (`ehss init DIR` writes a commented one). Every key is "
        "checked against the limits below; a value outside them, an unknown or missing key, a "
        "wrong type or a failed cross-check is one error line naming the key, and exit code "
        "2. `ehss config --schema` prints the same keys as a JSON Schema; `ehss config --check "
        "CONFIG` validates a file and prints it in full under the current key names.",
        "",
        "Key names are lower-case snake case and end in their SI unit where they have one "
        "(`_m`, `_pa`, `_s`, `_hz`, `_kg`, `_m2_s`, `_kg_m3`, `_per_m`, ...). The keys renamed "
        "to this scheme still read under their old name, with one warning line per key "
        "(`ehss: warning: oil.rho: deprecated key name, write oil.rho_kg_m3 ...`), for one "
        "more release; a key given under both names is an error.",
        "",
    ]
    section = None
    for k in keys():
        sec = k.key.rsplit(".", 1)[0] if "." in k.key else ""
        if sec != section:
            section = sec
            out += ["", f"## `[{sec}]`" if sec else "## Top level", "",
                    "| key | unit | default | limits | meaning | old name |",
                    "|---|---|---|---|---|---|"]
        leaf = k.key.rsplit(".", 1)[-1]
        old = f"`{k.old.rsplit('.', 1)[-1]}`" if k.old else ""
        out.append(f"| `{leaf}` | {_md(k.unit)} | {_md(k.default_text)} | {_md(k.limits)} | "
                   f"{_md(k.doc)} | {old} |")
    out += ["", "## Cross-checks", ""]
    out += [f"- {c}" for c in CROSS_CHECKS]
    return "\n".join(out) + "\n"


# the sections of a starter config left commented out: their defaults fit a new bench, and
# each is documented in docs/config.md ([firmware] is written out: its CAN bit rate is the
# bench's, 1 Mbit/s, which the message set needs; the default 500 kbit/s is refused)
OPTIONAL_SECTIONS = ("oil.viscosity", "valve.pa", "valve.at", "plant.pa", "plant.at",
                     "plant.pb", "plant.bt", "can")
# what each section of a starter config describes (a comment above its header)
SECTION_DOCS = {
    "oil": "The oil: density, viscosity, stiffness, temperature.",
    "valve": "The servo valve as the compensator models it: its metering edges' law.",
    "supply": "The nominal supply and tank pressures.",
    "cylinder": "The controlled cylinder.",
    "sensors.pressure": "The pressure sensors (P_1, P_2, P_S, P_R): the scale of their counts.",
    "sensors.position": "The position sensor: the scale of its counts.",
    "controller": "The generated controller: the P position loop and the compensator.",
    "plant": "The simulated plant of ehss sim / hil: the valve's dynamics, the moving mass, "
             "friction, and the default load cylinder. 0 means \"as the controller's "
             "config\" where the comment says so.",
    "oil.viscosity": "Optional: a viscosity-temperature law instead of one oil.nu_m2_s.",
    "valve.pa": "Optional: constants of one compensated edge of its own (0: as [valve]).",
    "valve.at": "Optional: as [valve.pa], for the edge A->T.",
    "plant.pa": "Optional: the plant's edge P->A of its own (law, coefficients, underlap, "
                "leakage; 0 or \"\": as [plant]).",
    "plant.at": "Optional: as [plant.pa], for the edge A->T.",
    "plant.pb": "Optional: as [plant.pa], for the edge P->B.",
    "plant.bt": "Optional: as [plant.pa], for the edge B->T.",
    "can": "Optional: the CAN message set; the defaults follow the control period.",
    "firmware": "The Cortex-M build (memory, clocks) and the CAN bit rate the message set needs "
                "(docs/can.md, \"Bus load\").",
}
# a comment before a key, for the group of keys it starts
KEY_GROUPS = {
    "plant.load_bore_m": "The default load cylinder, coupled to the piston; its relief valves' "
                         "settings are the scenario's (docs/scenarios.md).",
}
STARTER_WIDTH = 96   # the comments' width
STARTER_HEADER = """\
# ehss bench config for a new axis: {name}.
# It starts from the paper's bench (Zeng, Tan, Yang 2021, Table 1): change every value to your
# own valve, oil, supply, cylinder, sensors and loop. Above each key: what it is [its unit];
# the limits it must keep. Sections commented out are optional, their defaults fit a new bench.
# Every key: docs/config.md (or ehss config --schema); check this file with
#   ehss config --check {file}
# What a run applies to the axis (its motion and its load) is a scenario, a file of its own:
# docs/scenarios.md.
"""


def _toml_value(v: Any) -> str:
    """A scalar as TOML, floats in their shortest form that reads back the same."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != 0 and not 1e-3 <= abs(v) < 1e5:     # 5e6, 6e-5: mantissa and exponent
            mantissa, exp = f"{v:.12e}".split("e")
            text = f"{mantissa.rstrip('0').rstrip('.')}e{int(exp)}"
            if float(text) == v:
                return text
        text = repr(v)
        return text if any(c in text for c in ".enix") else text + ".0"
    if isinstance(v, str):
        return json.dumps(v)
    return str(v)


def starter(cfg: Config, file: str = "bench.toml") -> str:
    """The commented config of ``cfg`` for a new bench: every section, each key with its
    meaning, unit and limits in a comment above it; the :data:`OPTIONAL_SECTIONS` commented
    out with their defaults. It loads back equal to ``cfg`` where ``cfg`` keeps the optional
    sections at their defaults."""
    values = config.to_dict(cfg)
    sections: dict[str, list[Key]] = {"": []}
    for k in keys():
        sections.setdefault(k.key.rsplit(".", 1)[0] if "." in k.key else "", []).append(k)
    def comment(text: str) -> list[str]:
        return textwrap.wrap(text, STARTER_WIDTH, initial_indent="# ", subsequent_indent="#   ",
                             break_on_hyphens=False)

    order: list[str] = []
    for sec in sections:      # a table before its sub-tables ([can] before [can.sensor])
        parts = sec.split(".") if sec else []
        for i in range(1, len(parts) + 1):
            parent = ".".join(parts[:i])
            if parent in sections and parent not in order:
                order.append(parent)
    out = [STARTER_HEADER.format(name=cfg.name, file=file)]
    for sec in ["", *order]:
        ks = sections[sec]
        optional = any(sec == o or sec.startswith(o + ".") for o in OPTIONAL_SECTIONS)
        mark = "# " if optional else ""
        if sec:
            doc = SECTION_DOCS.get(sec, f"Optional: part of [{sec.rsplit('.', 1)[0]}]."
                                   if "." in sec else "")
            out += ["", *comment(doc), f"{mark}[{sec}]"]
        for k in ks:
            if k.key in KEY_GROUPS:
                out += ["", *comment(KEY_GROUPS[k.key])]
            unit = f" [{k.unit}]" if k.unit else ""
            limits = f"; {k.limits}" if k.limits else ""
            leaf = k.key.rsplit(".", 1)[-1]
            if optional:     # the default, where it is a value; else what it follows
                hex_id = k.default_text.startswith("0x")
                value = k.default_text if hex_id else _toml_value(k.default)
                if not hex_id and k.default_text != _default_text(k.default, {}):
                    limits += f"; default {k.default_text}"     # what it follows
            else:
                v: Any = values
                for part in k.key.split("."):
                    v = v[part]
                value = _toml_value(v)
            out += [*comment(f"{k.doc}{unit}{limits}"), f"{mark}{leaf} = {value}"]
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m ehss.codegen.reference PATH``: write docs/config.md to PATH."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m ehss.codegen.reference docs/config.md", file=sys.stderr)
        return 2
    with open(args[0], "w", encoding="utf-8", newline="\n") as fh:
        fh.write(markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
