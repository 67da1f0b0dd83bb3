"""FITTED.toml: the input config with the values of the edges the data measured.

* ``[valve.pa]``, ``[valve.at]``: c_dt and r_c of the edges the compensator inverts (P->A for
  u >= 0, A->T for u < 0), from their paper-law fits (the compensator's law);
* ``[plant.pa|at|pb|bt]``: the chosen law, c_dt, r_c (law paper) or p_cr_pa (law pcr),
  underlap and leakage_m3_s_pa, and ``plant.underlap_edges`` the chosen edge shape, so that
  ``ehss sim``/``ehss hil`` simulate the fitted valve. The fit used the valve's w and x_max,
  the oil's density and viscosity, so the plant's overrides of those (``plant.w_m``,
  ``x_max_m``, ``rho_kg_m3``, ``nu_m2_s``) are reset to 0 ("as the controller's"). Edges
  without points keep their law and parameters.

The text is the input file's, edited in place (tomlkit): its comments, order and number
formats (hexadecimal CAN identifiers) stay, and only the values that changed are written,
under the key the file spells them with. It begins with comments naming the data, their
sha256 and the ehss version (those of an earlier fit replaced), is checked to load to the
fitted config, and is written whole (a temporary file, then one rename).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path
from typing import Any, Mapping, Sequence

import tomli_w
import tomlkit
from tomlkit.items import Item, Table

from ehss.config import (PLANT_EDGES, Config, PlantEdge, from_dict, input_path, loads,
                         old_name, to_dict, toml_name)
from ehss.config.errors import DeprecatedKeyWarning

from .results import EdgeFit

# an exact 0 means "as plant.underlap" in [plant.<edge>]: a fitted zero lap is written as this
ZERO_LAP = 1e-9
HEAD = "# fitted by ehss "          # the first line of the comments this module writes
HEAD_LINES = 3


def fitted_config(cfg: Config, edges: Mapping[str, EdgeFit],
                  compensator: Mapping[str, EdgeFit], shape: str) -> Config:
    """``cfg`` with the fitted values of ``edges`` and the compensator's of ``compensator``
    (see the module docstring), validated (a :class:`~ehss.config.errors.ConfigError` if the
    fitted values break a cross-check)."""
    p = cfg.plant
    plant_changes: dict[str, object] = {"w": 0.0, "L": 0.0, "rho": 0.0, "nu": 0.0,
                                        "underlap_edges": shape}
    for name in PLANT_EDGES:
        fit = edges.get(name.upper())
        if fit is None:
            continue
        old: PlantEdge = getattr(p, name)
        est = fit.estimates
        lap = est["underlap"].value
        kw: dict[str, Any] = {"law": fit.law, "C_dt": est["C_dt"].value,
                              "underlap": lap if lap != 0.0 else ZERO_LAP,
                              "leakage_m3_s_pa": est["leakage"].value}
        if fit.law == "paper":
            kw["R_c"] = est["R_c"].value
        else:
            kw["p_cr_pa"] = est["p_cr"].value
        plant_changes[name] = dataclasses.replace(old, **kw)
    if p.flow_table:   # an edge still on law table: its CSV wherever FITTED.toml is written
        plant_changes["flow_table"] = str(input_path(cfg, p.flow_table).resolve())
    v = cfg.valve
    valve_changes = {}
    for name in ("pa", "at"):
        fit = compensator.get(name.upper())
        if fit is not None:
            valve_changes[name] = dataclasses.replace(
                getattr(v, name), C_dt=fit.estimates["C_dt"].value,
                R_c=fit.estimates["R_c"].value)
    changed = cfg.replace(plant=dataclasses.replace(p, **plant_changes),  # type: ignore[arg-type]
                          valve=dataclasses.replace(v, **valve_changes))
    return from_dict(to_dict(changed))     # validated as FITTED.toml will be loaded


def _changes(old: Mapping[str, Any], new: Mapping[str, Any]) -> dict[str, Any]:
    """The leaves of ``new`` that differ from ``old`` (two to_dict documents), as a tree."""
    out: dict[str, Any] = {}
    for k, v in new.items():
        if isinstance(v, dict):
            sub = _changes(old.get(k, {}), v)
            if sub:
                out[k] = sub
        elif old.get(k) != v:
            out[k] = v
    return out


def _spelled(obj: Any, key: str, table: Any) -> tuple[str, Any]:
    """(the key as ``table`` spells it: its deprecated name where the file uses that, the
    field's value in ``obj``)."""
    f = next(f for f in dataclasses.fields(obj) if toml_name(f) == key)
    old = old_name(f)
    return (old if old and old in table else key), getattr(obj, f.name)


def _apply(table: Any, obj: Any, tree: Mapping[str, Any]) -> None:
    """The changed values of ``tree`` into the document's ``table`` (``obj``: the config's
    section it holds), each keeping the comment of the value it replaces; a table the
    document lacks is made whole, then added with a blank line after it."""
    for key, value in tree.items():
        key, sub = _spelled(obj, key, table)
        if isinstance(value, dict):
            if key in table:
                _apply(table[key], sub, value)
            else:
                t = tomlkit.table()
                _apply(t, sub, value)
                t.add(tomlkit.nl())
                table[key] = t
            continue
        new = tomlkit.item(value)
        old = table.get(key) if isinstance(table, (Table, tomlkit.TOMLDocument)) else None
        if isinstance(old, Item) and old.trivia.comment:
            new.trivia.comment = old.trivia.comment
            new.trivia.comment_ws = old.trivia.comment_ws
        table[key] = new


def _body(text: str) -> str:
    """The text without the head an earlier fit wrote."""
    lines = text.splitlines(keepends=True)
    if lines and lines[0].startswith(HEAD):
        lines = lines[HEAD_LINES:]
    return "".join(lines)


def fitted_text(config: Config, source: Config, head: Sequence[str],
                source_text: str | None) -> str:
    """The text of FITTED.toml: ``head`` (comment lines) and ``source_text`` (the input
    config's file; None: the source config written out) with the values of ``config`` that
    differ from ``source``'s."""
    base = tomli_w.dumps(to_dict(source)) if source_text is None else (
        _body(source_text.removeprefix("\ufeff")))
    doc = tomlkit.parse(base)
    _apply(doc, source, _changes(to_dict(source), to_dict(config)))
    one_line = ["".join(c if c.isprintable() else "?" for c in h) for h in head]
    text = "".join(f"# {h}\n" for h in one_line) + tomlkit.dumps(doc)
    with warnings.catch_warnings():      # a deprecated key of the input: said when it loaded
        warnings.simplefilter("ignore", DeprecatedKeyWarning)
        same = loads(text, "FITTED.toml") == config
    if not same:
        raise AssertionError("FITTED.toml does not load to the fitted config")
    return text


def head_lines(what: str, sha256: str, sha_key: str, edges: Mapping[str, EdgeFit],
               version: str) -> list[str]:
    """The three comment lines FITTED.toml begins with (HEAD_LINES)."""
    models = ", ".join(f"{e} {f.law}/{f.shape}" for e, f in edges.items())
    return [HEAD.removeprefix("# ") + f"{version} (ehss identify) to {what}",
            f"{sha_key} {sha256}",
            f"edges fitted (law/edge shape): {models}; the estimates and their 95 % "
            "intervals: FITTED.identify.json beside this file, docs/identify.md"]


def write_text(path: str | Path, text: str) -> Path:
    """Write a file whole (a temporary file, then one rename); returns its path."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(text, encoding="utf-8", newline="\n")
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p

