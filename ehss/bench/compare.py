"""The comparison that matters: the compensator against plants that are not its model.

For each plant case of :data:`CASES` (the paper's law with Table 1; the paper's law with other
parameters; the critical-pressure law; the flow map of ``examples/flowtest.csv``; the oil
warming up, on ``examples/warm-oil.toml``) the closed loop runs the case's sine scenario
(``sine-heavy-load``, ``warm-up`` for the last) and the ``flow-compensated`` valve test with
each compensator setting of :data:`SETTINGS`:

``none``        the compensator off;
``Table 1``     the compensator of the case's config, designed from the paper's Table 1 (a
                fixed design at ``oil.temperature_c``, never scheduled);
``identified``  the compensator identified from that plant's own flow test: sampled from the
                plant (:func:`ehss.hil.sim.flow_sample.sample_flowtest`, 1 % noise) and fitted
                (:func:`ehss.identify.fit.identify`); in the warm-up case the flow test spans
                the profile's temperatures and the compensator is scheduled with the measured
                oil temperature (``controller.oil_temp_schedule``).

Each row has the sine's max and rms error after the start-up
(:func:`ehss.hil.sim.records.startup_s`) and the range of the flow error against the expected flow
over the inputs of 4 % and more and the drops 0.5 to 4 MPa (the warm-up case at its config's
``oil.temperature_c``: a steady test has no temperature profile). Only the compensator
changes between the rows of a case: the plant is the case's, the same for all three.
"""

from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from rich.text import Text

from ehss.config import flowtest
from ehss.config import Config, from_dict, input_path, to_dict
from ehss.config import load as load_config
from ehss.config.errors import ConfigError, EhssError
from ehss.codegen.model import plant_edges, plant_orifice
from ehss.config.resources import example_config
from ehss.config.tables import sig, table

from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.flow_sample import sample_flowtest
from ehss.hil.sim.controllers import make_controller
from ehss.hil.sim.records import Record
from ehss.hil.sim.scenarios import Scenario
from ehss.hil.sim.scenarios import load as load_scenario

from ehss.identify.fit import identify

from .result import Result

SETTINGS = ("none", "Table 1", "identified")

FLOW_SCENARIO = "flow-compensated"
FLOW_MIN_INPUT = 0.04       # the flow error is compared from 4 % opening up, as the paper does

# the flow test each plant's compensator is identified from: both directions of every edge,
# from null to full opening, at drops from nearly laminar to the supply's
FLOWTEST_SPOOLS = (-1.0, -0.7, -0.4, -0.2, -0.1, -0.05, -0.02, -0.01, 0.0, 0.01, 0.02, 0.05,
                   0.1, 0.2, 0.4, 0.7, 1.0)
FLOWTEST_DROPS_PA = (0.1e6, 0.3e6, 1e6, 2e6, 4e6)
FLOWTEST_NOISE = 0.01       # relative, one standard deviation: a good flowmeter's
FLOWTEST_SEED = 0

# the short version of the runs (tests): one period of the sine, 4 inputs x 2 drops
QUICK_SINE_PERIODS = 1.0
QUICK_FLOW_INPUTS = (-0.1, -0.04, 0.04, 0.1)
QUICK_FLOW_DROPS_PA = (0.5e6, 4e6)


@dataclass(frozen=True)
class PlantCase:
    """One plant: its config (an example config, or the bench's), the ``[plant]`` keys that
    make it differ from the compensator's model (TOML names; a function of the config's
    valve), its sine scenario and, for a warming oil, the flow test's temperatures."""

    name: str
    what: str
    plant: Callable[[Config], Mapping[str, Any]]
    config: str | None = None           # an example config's file name; None: the bench's
    sine: str = "sine-heavy-load"
    temps_c: tuple[float, ...] | None = None   # not None: flow test over these, scheduled


def _table_path() -> str:
    return str(example_config("flowtest.csv"))


CASES: tuple[PlantCase, ...] = (
    PlantCase("paper", "paper law, Table 1", lambda cfg: {}),
    PlantCase("paper-off", "paper law, C_dt -20 %, R_c x2",
              lambda cfg: {"c_dt": 0.8 * (cfg.plant.C_dt or cfg.valve.C_dt),
                           "r_c": 2.0 * (cfg.plant.R_c or cfg.valve.R_c)}),
    PlantCase("pcr", "critical-pressure law", lambda cfg: {"law": "pcr"}),
    PlantCase("table", "flow map examples/flowtest.csv",
              lambda cfg: {"law": "table", "flow_table": _table_path()}),
    PlantCase("warm-up", "warm-up 20 -> 60 degC, examples/warm-oil.toml", lambda cfg: {},
              config="warm-oil.toml", sine="warm-up", temps_c=(20.0, 30.0, 40.0, 50.0, 60.0)),
)
PAPER_LAW_CASES = ("paper", "paper-off")


@dataclass(frozen=True)
class Row:
    """One plant case with one compensator setting."""

    case: str
    plant: str
    compensator: str
    sine_max_after_startup_mm: float
    sine_rms_after_startup_mm: float
    flow_error_min_pct: float
    flow_error_max_pct: float

    @property
    def flow_error_max_abs_pct(self) -> float:
        return max(abs(self.flow_error_min_pct), abs(self.flow_error_max_pct))


def _validated(case: PlantCase, doc: dict[str, Any]) -> Config:
    try:
        return from_dict(doc)
    except ConfigError as e:
        raise EhssError(f"compare: plant case {case.name}: {e}") from None


def plant_config(case: PlantCase, bench: Config) -> Config:
    """The case's config with its plant: ``bench`` (or the case's example config) with the
    case's ``[plant]`` keys; a flow table path resolved, since the variant is read from a
    dict, not from the config's folder."""
    base = load_config(example_config(case.config)) if case.config else bench
    doc = to_dict(base)
    doc["plant"].update(case.plant(base))
    if doc["plant"]["flow_table"]:
        doc["plant"]["flow_table"] = str(input_path(base, doc["plant"]["flow_table"]).resolve())
    return _validated(case, doc)


def _plant_of(cfg: Config) -> tuple[Any, ...]:
    """What the simulated plant meters with: its edges' laws and parameters and orifices."""
    edges = plant_edges(cfg)
    return (cfg.plant, tuple(edges.items()),
            tuple(plant_orifice(cfg, e) for e in edges))


def identified_config(case: PlantCase, plant_cfg: Config) -> Config:
    """The fitted config of the plant's own flow test (:data:`FLOWTEST_SPOOLS` x
    :data:`FLOWTEST_DROPS_PA`, at the case's temperatures), through the CSV format an engineer
    would hand to ``ehss identify``."""
    rows = sample_flowtest(plant_cfg, spools=FLOWTEST_SPOOLS, dps_pa=FLOWTEST_DROPS_PA,
                           temps_c=case.temps_c, noise=FLOWTEST_NOISE, seed=FLOWTEST_SEED)
    with tempfile.TemporaryDirectory(prefix="ehss-compare-") as tmp:
        path = Path(tmp) / f"{case.name}-flowtest.csv"
        flowtest.write(path, rows)
        return identify(flowtest.read(path), plant_cfg).config


def controller_config(case: PlantCase, plant_cfg: Config, setting: str,
                      fitted: Config | None = None) -> tuple[Config, bool]:
    """The config a setting runs with, and whether its compensator is on: the plant's config
    with the controller side (``[valve]``, the temperature schedule) of the setting. Raises
    if that would change the plant."""
    if setting == "none":
        return plant_cfg, False
    schedule = setting == "identified" and case.temps_c is not None
    valve = plant_cfg.valve
    if setting == "identified":
        if fitted is None:
            raise EhssError("compare: the identified setting needs the fitted config")
        valve = fitted.valve
    elif setting != "Table 1":
        raise EhssError(f"compare: setting: got {setting!r}; allowed: "
                        f"{', '.join(map(repr, SETTINGS))}")
    cfg = _validated(case, to_dict(plant_cfg.replace(valve=valve, controller=dataclasses.replace(
        plant_cfg.controller, oil_temp_schedule=schedule))))
    if _plant_of(cfg) != _plant_of(plant_cfg):
        raise EhssError(f"compare: plant case {case.name}: the {setting} compensator's valve "
                        "parameters would change the simulated plant")
    return cfg, True


def _scenarios(case: PlantCase, cfg: Config, quick: bool) -> tuple[Scenario, Scenario]:
    sine = load_scenario(case.sine, cfg.cylinder.stroke)
    flow = load_scenario(FLOW_SCENARIO, cfg.cylinder.stroke)
    if quick:
        sine = sine.with_(periods=QUICK_SINE_PERIODS)
        flow = flow.with_(inputs=QUICK_FLOW_INPUTS, dps_pa=QUICK_FLOW_DROPS_PA)
    return sine, flow


def flow_error_range(rec: Record) -> tuple[float, float]:
    """The smallest and largest flow error (%) of a steady run over inputs of 4 % and more."""
    c = rec.columns
    err = c["err_pct"][np.abs(c["u_demand"]) >= FLOW_MIN_INPUT - 1e-12]
    return float(err.min()), float(err.max())


def run_case(case: PlantCase, bench: Config, *, settings: Sequence[str] = SETTINGS,
             quick: bool = False) -> list[Row]:
    """The rows of one plant case, one per setting (``quick``: the short runs)."""
    plant_cfg = plant_config(case, bench)
    sine, flow = _scenarios(case, plant_cfg, quick)
    fitted = identified_config(case, plant_cfg) if "identified" in settings else None
    rows = []
    for setting in settings:
        cfg, on = controller_config(case, plant_cfg, setting, fitted)
        ctrl = make_controller(cfg, "fixed")
        s = simulate(cfg, sine, compensator=on, ctrl=ctrl).summary
        lo, hi = flow_error_range(simulate(cfg, flow, compensator=on, ctrl=ctrl))
        rows.append(Row(case.name, case.what, setting, s["max_abs_error_after_startup_mm"],
                        s["rms_error_after_startup_mm"], lo, hi))
    return rows


def compare(bench: Config, *, cases: Sequence[PlantCase] = CASES,
            settings: Sequence[str] = SETTINGS, quick: bool = False) -> list[Row]:
    """Every case with every setting."""
    return [r for case in cases for r in run_case(case, bench, settings=settings, quick=quick)]


def rows_table(rows: Sequence[Row], *, title: str) -> Any:
    return table(("plant", "compensator", "sine max after start-up mm", "sine rms mm",
                  "flow error %"),
                 [(r.plant, r.compensator, sig(r.sine_max_after_startup_mm),
                   sig(r.sine_rms_after_startup_mm),
                   f"{r.flow_error_min_pct:+.1f} .. {r.flow_error_max_pct:+.1f}") for r in rows],
                 title=title, numeric_from=2)


def bench(cfg: Config) -> Result:
    """The comparison table of every case and setting (``ehss bench --only compare``)."""
    rows = compare(cfg)
    return Result([dataclasses.asdict(r) for r in rows], [
        rows_table(rows, title="The compensator against plants that are not its model: "
                               "sine-heavy-load (warm-up: the warm-up scenario), "
                               f"{FLOW_SCENARIO} (inputs >= 4 %, 0.5-4 MPa)"),
        Text("sine errors after the start-up (the first quarter period); identified: from "
             f"the plant's own flow test ({len(FLOWTEST_SPOOLS)} spools x "
             f"{len(FLOWTEST_DROPS_PA)} drops per edge, {100 * FLOWTEST_NOISE:g} % noise), "
             "scheduled with the oil temperature in the warm-up")])
