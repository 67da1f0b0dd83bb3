"""The files of a run folder the report reads, each checked against its JSON Schema before a
value of it is shown: a run's ``summary.json`` (one run, or ``{"runs": [...]}``), a firmware
build's ``size.json`` and the generator's ``manifest.json``. The schemas hold the keys the
report reads to their types (the keys of the architecture's contracts); other keys may be
there, and are shown as they are.

:func:`read_checked` reads a file bounded (:func:`ehss.config.files.read_json`) and validates
it (:func:`ehss.config.documents.checked`); any fault is one :class:`EhssError` naming the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from ehss.config.documents import NUMBER_OR_NULL, checked
from ehss.config.errors import EhssError, InputFileError
from ehss.config.files import read_json

_TEXT = {"type": "string", "maxLength": 10_000}
_TEXT_OR_NULL = {"type": ["string", "null"], "maxLength": 10_000}
_COUNT = {"type": ["integer", "null"], "minimum": 0}
_SCALAR = {"type": ["string", "number", "boolean", "null"]}

RUN_SUMMARY: dict[str, Any] = {
    "type": "object",
    "properties": {
        "scenario": _TEXT, "compensator": {"type": "boolean"}, "controller": _TEXT_OR_NULL,
        "bus": _TEXT_OR_NULL, "node": _TEXT_OR_NULL, "plant": _TEXT_OR_NULL,
        "mode": _TEXT_OR_NULL,
        **{k: NUMBER_OR_NULL for k in (
            "max_abs_error_mm", "rms_error_mm", "max_abs_error_after_startup_mm",
            "rms_error_after_startup_mm", "dp_min_mpa", "dp_max_mpa", "p1_min_mpa",
            "p1_max_mpa", "fault_share", "latency_us_p50", "latency_us_p99", "latency_us_max",
            "wakeup_late_us_p99", "overshoot_pct", "settling_time_s", "rise_time_s",
            "steady_state_error_mm", "max_abs_flow_error_pct")},
        **{k: _COUNT for k in ("frames_sent", "frames_received", "frames_rejected",
                               "deadline_misses", "overruns")},
        "faults": {"type": "array", "items": {
            "type": "object", "properties": {"node": _SCALAR, "code": _SCALAR,
                                             "name": _SCALAR, "period": _SCALAR}}},
    },
}
SUMMARY: dict[str, Any] = {"oneOf": [
    {"type": "object", "required": ["runs"],
     "properties": {"runs": {"type": "array", "minItems": 1, "items": RUN_SUMMARY}}},
    {"allOf": [RUN_SUMMARY, {"not": {"required": ["runs"]}}]},
]}

_SIZES = {"type": "object", "properties": {k: {"type": ["integer", "null"]}
                                           for k in ("text", "data", "bss")}}
SIZE: dict[str, Any] = {
    "type": "object", "required": ["objects"],
    "properties": {
        "target": _SCALAR, "image": _SCALAR,
        "objects": {"type": "object", "additionalProperties": _SIZES},
        "total": _SIZES,
        "controller_core": {"type": "object", "properties": {
            "object": _SCALAR, "flash": _SCALAR, "ram": _SCALAR,
            "helpers": {"type": "array", "items": _SCALAR}}},
        "stack": {"type": "object", "additionalProperties": {
            "type": ["object", "array", "string", "number", "boolean", "null"],
            "properties": {"bytes": _SCALAR, "path": {"type": "array", "items": _SCALAR}}}},
    },
}

MANIFEST: dict[str, Any] = {
    "type": "object", "required": ["proof"],
    "properties": {
        "name": _TEXT, "config_sha256": _TEXT, "generator_version": _TEXT,
        "proof": {"type": "array", "items": {"type": "object", "additionalProperties": _SCALAR}},
        "can": {"type": "object", "properties": {
            "dbc": _TEXT, "timeout_periods": _SCALAR,
            "messages": {"type": "array", "items": {"type": "object", "properties": {
                "name": _SCALAR, "data_id": _SCALAR}}}}},
    },
}

WHAT = {"summary.json": (SUMMARY, "a summary of ehss sim or hil"),
        "size.json": (SIZE, "a size report of ehss firmware"),
        "manifest.json": (MANIFEST, "a manifest of ehss generate")}


def read_checked(path: Path, schema: Mapping[str, Any] | None = None,
                 what: str | None = None) -> Any:
    """The JSON file ``path`` once it matches its schema (by its name in :data:`WHAT`, or the
    one given); one :class:`EhssError` naming the file otherwise."""
    default_schema, default_what = WHAT.get(path.name, ({}, "JSON"))
    try:
        return checked(read_json(path), schema or default_schema, str(path),
                       what or default_what)
    except InputFileError as e:
        raise EhssError(str(e)) from None
