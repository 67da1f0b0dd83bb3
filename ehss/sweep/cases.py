"""One batch of cases, run where it lands (a Dask worker, or this process).

A case is the base config and scenario with its sampled values put in; its config is built by
:func:`ehss.config.from_dict`, so a value outside a key's limits is that case's error.
The case runs the closed loop in C end to end (:func:`ehss.hil.sim.loop_in_c.simulate_sine_c`,
bit for bit the loop of ``ehss sim``) with the compensator off, then on, with the fixed-point
controller generated from the base config: that C is built once per process (its cffi module
is cached by the config's hash, and the build on disk by :mod:`ehss.codegen.build`), and every
run starts from a fresh loop state.

The figures of each run (suffix ``_off`` / ``_on``): ``err_max_mm`` and ``err_rms_mm`` of the
tracking error after the start-up (the first quarter period of the recorded run is left out,
:func:`ehss.hil.sim.records.startup_s`: the transient of the step onto the sine), ``dp_min_mpa`` the
smallest drop across
the active metering edge, ``sat_share`` the share of recorded control steps whose P loop or
compensator output was at its limit, ``fault_steps`` the recorded steps with a sensor fault,
``diverged`` (a non-finite plant state, or the plant raised), ``wall_s``. A case's ``status``
is ``failed`` (its values were rejected), ``diverged``, ``faulted`` or ``ok``; ``error`` says
why for the first three.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ehss.config import Config, config_sha256, from_dict, to_dict
from ehss.config.errors import EhssError
from ehss.hil.sim.loop_in_c import SineRun, loop_module, simulate_sine_c
from ehss.hil.sim.records import STARTUP_PERIODS
from ehss.hil.sim.scenarios import Scenario
from ehss.hil.sim.scenarios import from_dict as scenario_from_dict

from .spec import SCENARIO, SCENARIO_KEYS, Value

MODES = ("off", "on")
# name, unit, what it is; worst is the largest but for the drop (the smallest)
FIGURES = (("err_max_mm", "mm", "max |error| after the start-up"),
           ("err_rms_mm", "mm", "rms error after the start-up"),
           ("dp_min_mpa", "MPa", "min drop across the active edge"),
           ("sat_share", "", "share of steps at an output limit"),
           ("fault_steps", "", "steps with a sensor fault"),
           ("wall_s", "s", "wall time of the run"))
STATUSES = ("ok", "faulted", "diverged", "failed")


@dataclass(frozen=True)
class Job:
    """What every case of a sweep shares: the base config (as its TOML table, with the folder
    its paths resolve against) and the scenario."""

    config: dict[str, Any]
    source_dir: str | None
    scenario: Scenario

    @classmethod
    def of(cls, cfg: Config, sc: Scenario) -> "Job":
        return cls(to_dict(cfg), getattr(cfg, "_source_dir", None), sc)


_BASE: dict[str, Config] = {}     # per process: the base config by its hash


def _with_source(cfg: Config, source_dir: str | None) -> Config:
    object.__setattr__(cfg, "_source_dir", source_dir)
    return cfg


def base_config(job: Job) -> Config:
    """The base config of a job (built once per process)."""
    cfg = _with_source(from_dict(job.config), job.source_dir)
    return _BASE.setdefault(config_sha256(cfg), cfg)


def case_inputs(job: Job, values: dict[str, Value]) -> tuple[Config, Scenario]:
    """The config and scenario of one case; an :class:`EhssError` naming a rejected value."""
    data = copy.deepcopy(job.config)
    sc_values: dict[str, Any] = {}
    for key, v in values.items():
        parts = key.split(".")
        if parts[0] == SCENARIO:
            sc_values[parts[1]] = v
            continue
        table = data
        for p in parts[:-1]:
            table = table[p]
        table[parts[-1]] = v
    cfg = _with_source(from_dict(data), job.source_dir)
    sc = job.scenario
    if sc_values:
        table = {k: v for k, v in dataclasses.asdict(sc).items()
                 if k in ("kind", "description", *SCENARIO_KEYS)}
        sc = scenario_from_dict(sc.name, {**table, **sc_values}, cfg.cylinder.stroke)
    return cfg, sc


def _nan_for_none(v: float | None) -> float:
    """A figure of a run too short to leave a row after the start-up is NaN."""
    return math.nan if v is None else v


def _figures(run: SineRun, sat_mask: int) -> dict[str, Any]:
    summ, cols = run.record.summary, run.record.columns
    return {"err_max_mm": _nan_for_none(summ["max_abs_error_after_startup_mm"]),
            "err_rms_mm": _nan_for_none(summ["rms_error_after_startup_mm"]),
            "dp_min_mpa": float(cols["dp_pa"].min()) / 1e6,
            "sat_share": float(np.mean((run.flags & sat_mask) != 0)),
            "fault_steps": int(np.count_nonzero(run.faults))}


def _blank(mode: str) -> dict[str, Any]:
    return {**{f"{f}_{mode}": math.nan for f, _, _ in FIGURES},
            f"fault_steps_{mode}": 0, f"diverged_{mode}": False}


def run_case(job: Job, index: int, values: dict[str, Value]) -> dict[str, Any]:
    """One case's row: index, status, error, the sampled values, the figures off and on."""
    row: dict[str, Any] = {"index": index, "status": "ok", "error": "", **values}
    for mode in MODES:
        row.update(_blank(mode))
    try:
        cfg, sc = case_inputs(job, values)
        if sc.periods <= STARTUP_PERIODS:
            raise EhssError(f"scenario.periods = {sc.periods:g}; allowed: more than the "
                            f"{STARTUP_PERIODS:g} period of start-up the figures leave out")
    except EhssError as e:
        row.update(status="failed", error=str(e))
        return row
    base = base_config(job)
    lib = loop_module(base).lib
    sat_mask = int(lib.EHSS_FLAG_P_SAT) | int(lib.EHSS_FLAG_COMP_SAT)
    errors = []
    for mode in MODES:
        t0 = time.perf_counter()
        try:
            figs = _figures(simulate_sine_c(base, cfg, sc, mode == "on"), sat_mask)
        except Exception as e:   # noqa: BLE001 - a plant that fails is a result to record
            row[f"diverged_{mode}"] = True
            errors.append(f"{mode}: {type(e).__name__}: {e}")
            figs = {}
        row.update({f"{k}_{mode}": v for k, v in figs.items()})
        row[f"wall_s_{mode}"] = time.perf_counter() - t0
    if errors:
        row.update(status="diverged", error="; ".join(errors))
    elif row["fault_steps_off"] or row["fault_steps_on"]:
        row["status"] = "faulted"
    return row


def run_batch(job: Job, batch: Sequence[tuple[int, dict[str, Value]]]) -> list[dict[str, Any]]:
    """The rows of a batch of (index, values), in its order (a Dask task)."""
    return [run_case(job, i, v) for i, v in batch]
