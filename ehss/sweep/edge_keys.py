"""A ``[plant]`` key that the metering edges override with values of their own (a config
``ehss identify`` fitted, docs/sweep.md, "Plants with values per edge").

``plant.c_dt``, ``plant.r_c``, ``plant.p_cr_pa``, ``plant.underlap`` and ``plant.law`` are
what an edge (``[plant.pa]`` ... ``[plant.bt]``) takes where its own key is 0 (or ""); an edge
with its own value does not see them. So that a sweep of such a key never runs the same plant
in every case:

* ``pct(p)`` scales the key and every edge's own value by the same draw (a case's value over
  the key's value in the config): each edge varies within +-p % of its own value;
* any other distribution is refused, naming the edges' keys (vary those instead).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ehss.config import PLANT_EDGES, Config, PlantEdge, toml_name
from ehss.config.errors import EhssError

from .spec import Value, Vary, _config_field

KEYS = ("plant.c_dt", "plant.r_c", "plant.p_cr_pa", "plant.underlap", "plant.law")


def _field_name(key: str) -> str:
    """The attribute of PlantEdge a plant key names (``plant.c_dt`` -> ``C_dt``)."""
    name = key.split(".", 1)[1]
    return next(f for f in dataclasses.fields(PlantEdge) if toml_name(f) == name).name


def own_values(cfg: Config, key: str) -> dict[str, Any]:
    """The edges with a value of their own for ``key`` (one of KEYS): edge -> that value."""
    if key not in KEYS:
        return {}
    attr = _field_name(key)
    return {e: getattr(getattr(cfg.plant, e), attr) for e in PLANT_EDGES
            if getattr(getattr(cfg.plant, e), attr)}


def check(cfg: Config, vary: Vary) -> None:
    """Refuse a ``--vary`` of a key the edges override, unless it is ``pct`` (scaled)."""
    own = own_values(cfg, vary.key)
    if not own or vary.dist == "pct":
        return
    name = vary.key.split(".", 1)[1]
    keys = ", ".join(f"plant.{e}.{name}" for e in own)
    raise EhssError(f"--vary {vary.text}: the edges' own values ({keys}) override "
                    f"{vary.key}, so it would not vary them; allowed: pct(p), which scales "
                    f"each edge's value by the same draw, or a --vary of each of {keys}")


def scale(data: dict[str, Any], cfg: Config, key: str, value: Value) -> None:
    """Scale the edges' own values of ``key`` in a case's TOML table ``data`` by the case's
    ``value`` over the config's value of the key."""
    own = own_values(cfg, key)
    if not own:
        return
    base = float(_config_field(cfg, key.split("."), key)[2])
    name = key.split(".", 1)[1]
    for edge, v in own.items():
        data["plant"][edge][name] = float(v) * float(value) / base
