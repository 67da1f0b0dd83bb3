"""FITTED.toml: the input config with the fitted values of the edges the flow test measured.

* ``[valve.pa]``, ``[valve.at]``: c_dt and r_c of the edges the compensator inverts (P->A for
  u >= 0, A->T for u < 0);
* ``[plant.pa|at|pb|bt]``: c_dt, r_c, underlap, leakage_m3_s_pa and law ``paper``, with
  ``plant.law = "paper"``, so that ``ehss sim``/``ehss hil`` simulate the fitted valve. The
  fit used the valve's w and x_max, the oil's density and viscosity, so the plant's overrides
  of those (``plant.w_m``, ``x_max_m``, ``rho_kg_m3``, ``nu_m2_s``) are reset to 0 ("as the
  controller's"). Edges without points keep their law and parameters.

The file begins with comments naming the flow test, its sha256 and the ehss version, and is
written whole (a temporary file, then one rename).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Mapping

import tomli_w

from ehss import __version__
from ehss.config import Config, PlantEdge, from_dict, input_path, to_dict
from ehss.config.flowtest import FlowTest

from .results import EdgeFit, Identification

# an exact 0 means "as plant.underlap" in [plant.<edge>]: a fitted zero lap is written as this
ZERO_LAP = 1e-9


def fitted_config(cfg: Config, edges: Mapping[str, EdgeFit]) -> Config:
    """``cfg`` with the fitted values of ``edges`` (see the module docstring), validated
    (a :class:`~ehss.config.errors.ConfigError` if the fitted values break a cross-check)."""
    p = cfg.plant
    plant_changes: dict[str, object] = {"law": "paper", "w": 0.0, "L": 0.0, "rho": 0.0,
                                        "nu": 0.0}
    for name in ("pa", "at", "pb", "bt"):
        old: PlantEdge = getattr(p, name)
        fit = edges.get(name.upper())
        if fit is None:    # keep the edge as it was, whatever plant.law becomes
            plant_changes[name] = dataclasses.replace(old, law=old.law or p.law)
            continue
        est = fit.estimates
        lap = est["underlap"].value
        plant_changes[name] = PlantEdge(law="paper", C_dt=est["C_dt"].value,
                                        R_c=est["R_c"].value,
                                        underlap=lap if lap != 0.0 else ZERO_LAP,
                                        leakage_m3_s_pa=est["leakage"].value)
    if p.flow_table:   # an edge still on law table: its CSV wherever FITTED.toml is written
        plant_changes["flow_table"] = str(input_path(cfg, p.flow_table).resolve())
    v = cfg.valve
    valve_changes = {}
    for name in ("pa", "at"):
        fit = edges.get(name.upper())
        if fit is not None:
            valve_changes[name] = dataclasses.replace(
                getattr(v, name), C_dt=fit.estimates["C_dt"].value,
                R_c=fit.estimates["R_c"].value)
    changed = cfg.replace(plant=dataclasses.replace(p, **plant_changes),  # type: ignore[arg-type]
                          valve=dataclasses.replace(v, **valve_changes))
    return from_dict(to_dict(changed))     # validated as FITTED.toml will be loaded


def fitted_text(ident: Identification, test: FlowTest) -> str:
    """The text of FITTED.toml."""
    name = "".join(c if c.isprintable() else "?" for c in test.path.name)  # one comment line
    head = (f"# fitted by ehss {__version__} (ehss identify) to the flow test {name}\n"
            f"# flowtest_sha256 {test.sha256}\n"
            f"# edges fitted: {', '.join(ident.edges)}; the 95 % intervals: ehss identify "
            f"--json, docs/identify.md\n")
    return head + tomli_w.dumps(to_dict(ident.config))


def write_fitted(path: str | Path, ident: Identification, test: FlowTest) -> Path:
    """Write FITTED.toml whole; returns its path."""
    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(fitted_text(ident, test), encoding="utf-8", newline="\n")
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p
