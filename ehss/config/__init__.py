"""The bench description, validated: the ground every other part of ehss stands on.

:mod:`~ehss.config.loader` reads TOML into a typed, immutable :class:`Config` (and writes and
hashes it), over :mod:`~ehss.config.schema` (the sections and every key's metadata) and
:mod:`~ehss.config.cross_checks` (the checks across fields). Beside them, what every layer
above uses: :mod:`~ehss.config.errors` (the one root of user errors), :mod:`~ehss.config.resources`
(package data and the user's cache folder), :mod:`~ehss.config.tables` (tables for people) and
:mod:`~ehss.config.flowtest` (the flow-test CSV, the other file a user hands in).

``from ehss import config`` then ``config.load(path)``: the names of the loader are read here.
"""

from .loader import (
    BXCAN_PRESCALER_MAX, PLANT_SUBSTEPS_MAX, RK4_STEP_RATE_MAX, PERIODIC_MESSAGES, PLANT_EDGES,
    SCALARS, SECTIONS, STATUS_EVERY_MAX, Can, CanMessage, Config, Controller, Firmware, Oil,
    PlantEdge, ValveEdge, Viscosity, field_type, input_path, key, old_name, source_dir, toml_name,
    with_source_dir, with_written, written, ConfigError, show, number_text, limits_text,
    in_limits, from_dict, loads, load, to_dict, config_sha256,
)

__all__ = [
    "BXCAN_PRESCALER_MAX", "PLANT_SUBSTEPS_MAX", "RK4_STEP_RATE_MAX", "PERIODIC_MESSAGES",
    "PLANT_EDGES", "SCALARS", "SECTIONS", "STATUS_EVERY_MAX", "Can", "CanMessage", "Config",
    "Controller", "Firmware", "Oil", "PlantEdge", "ValveEdge", "Viscosity", "field_type",
    "input_path", "key", "old_name", "source_dir", "toml_name", "with_source_dir",
    "with_written", "written", "ConfigError", "show", "number_text", "limits_text", "in_limits",
    "from_dict", "loads", "load", "to_dict", "config_sha256",
]
