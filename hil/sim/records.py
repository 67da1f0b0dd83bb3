"""Recorded runs: a run's identity, its columns and its summary (the keys of summary.json).

The simulation without CAN and the CAN runner both record a sine run with the columns of
:data:`SINE_COLUMNS` and summarise it with :func:`sine_summary`, so their ``summary.json``
files have the same keys (the CAN runner adds its counters); a steady valve test is summarised
by :func:`steady_summary`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .scenarios import Scenario

Array = NDArray[np.float64]

# Summary keys only a real-time CAN run measures (a lockstep run waits for every answer, so
# they mean nothing there): a lockstep summary has the first three (the summary contract's) as
# null and none of the others (:func:`lockstep_summary`).
REALTIME_CONTRACT_KEYS = ("deadline_misses", "latency_us_p50", "latency_us_p99")
REALTIME_TIMING_KEYS = ("latency_us_p99_9", "latency_us_max",
                        *(f"wakeup_late_us_{q}" for q in ("p50", "p99", "p99_9", "max")),
                        "overruns",
                        *(f"deadline_miss_late_us_{q}" for q in ("p50", "p99", "p99_9", "max")))
REALTIME_KEYS = (*REALTIME_CONTRACT_KEYS, *REALTIME_TIMING_KEYS, "jitter_us_p99", "plant_rt")


def lockstep_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """A CAN run's summary as a lockstep run has it: the real-time keys null or gone."""
    return {k: (None if k in REALTIME_CONTRACT_KEYS else v) for k, v in summary.items()
            if k in REALTIME_CONTRACT_KEYS or k not in REALTIME_KEYS}


# The columns of a sine run (run.csv), in order; oil_temp_c is the plant's oil temperature,
# degC (over CAN as EHSS_Position carried it, to 0.1 degC). New columns go at the end.
SINE_COLUMNS = ("t_s", "ref_m", "pos_m", "err_m", "u_demand", "u_cmd", "p1_pa", "p2_pa",
                "ps_pa", "pr_pa", "dp_pa", "v_m_s", "oil_temp_c")

# The columns of a steady valve test (run.csv), one row per (input, drop), in order.
STEADY_COLUMNS = ("u_demand", "dp_target_pa", "dp_pa", "u_cmd", "q_m3_s", "q_expected_m3_s",
                  "q_model_m3_s", "cd", "cd_model", "err_pct")


@dataclass
class Record:
    """One run: its identity, its columns (equal-length arrays) and its summary."""

    scenario: Scenario
    compensator: bool
    controller: str
    columns: dict[str, Array]
    summary: dict[str, Any]
    bus: str | None = None
    node: str | None = None


def _mpa(f: Any, a: Array) -> float | None:
    """f(a) in MPa; None for a run that recorded no row."""
    return float(f(a) / 1e6) if len(a) else None


def _max_abs_mm(err: Array | None) -> float | None:
    """The largest |error| in mm; None for no error column or a run that recorded no row."""
    return float(np.max(np.abs(err)) * 1e3) if err is not None and len(err) else None


def _rms_mm(err: Array | None) -> float | None:
    """The rms error in mm; None as for :func:`_max_abs_mm`."""
    return float(np.sqrt(np.mean(err ** 2)) * 1e3) if err is not None and len(err) else None


def _summary(sc: Scenario, comp: bool, controller: str, *, err: Array | None, dp: Array,
             bus: str | None, node: str | None, **extra: Any) -> dict[str, Any]:
    """The keys every summary has, then ``extra`` in its order."""
    s: dict[str, Any] = {
        "scenario": sc.name, "compensator": comp, "controller": controller,
        "bus": bus, "node": node,
        "max_abs_error_mm": _max_abs_mm(err), "rms_error_mm": _rms_mm(err),
        "dp_min_mpa": _mpa(np.min, dp), "dp_max_mpa": _mpa(np.max, dp),
    }
    s.update(extra)
    return s


# The start-up of a sine run, in periods of its reference (:func:`startup_s`).
STARTUP_PERIODS = 0.25


def startup_s(sc: Scenario) -> float:
    """The start-up of a sine run (s): its first quarter period. The reference leaves the
    centre at its full velocity, a step the P loop lags behind for a few of its time constants
    (20 ms on the paper's bench); from the reference's first peak on the error repeats from
    period to period."""
    return STARTUP_PERIODS / sc.frequency_hz


def sine_summary(sc: Scenario, comp: bool, controller: str, cols: dict[str, Array], *,
                 bus: str | None = None, node: str | None = None,
                 **extra: Any) -> dict[str, Any]:
    """The summary of a sine run from its columns (also used by the CAN runner).

    A run that recorded no row (ended before its first period) has None for these values.
    ``dp_*_mpa`` is the P->A drop P_S - P_1, as the paper quotes it ("valve drop 0.8 to 3 MPa");
    ``dp_active_*_mpa`` the drop across the edge the compensator uses at each instant.
    ``max_abs_error_after_startup_mm`` and ``rms_error_after_startup_mm`` leave out the first
    ``startup_s`` (:func:`startup_s`), where ``max_abs_error_mm`` is the start-up transient."""
    t0 = startup_s(sc)
    after = cols["err_m"][cols["t_s"] >= t0]
    return _summary(sc, comp, controller, err=cols["err_m"], dp=cols["ps_pa"] - cols["p1_pa"],
                    bus=bus, node=node, p1_min_mpa=_mpa(np.min, cols["p1_pa"]),
                    p1_max_mpa=_mpa(np.max, cols["p1_pa"]),
                    dp_active_min_mpa=_mpa(np.min, cols["dp_pa"]),
                    dp_active_max_mpa=_mpa(np.max, cols["dp_pa"]), startup_s=t0,
                    max_abs_error_after_startup_mm=_max_abs_mm(after),
                    rms_error_after_startup_mm=_rms_mm(after),
                    **extra)


def steady_summary(sc: Scenario, comp: bool, controller: str,
                   cols: dict[str, Array]) -> dict[str, Any]:
    """The summary of a steady valve test: the drops held and the largest flow error (%) over
    the inputs of at least 4 % (below that the expected flow is too small to compare)."""
    big = np.abs(cols["u_demand"]) >= 0.04 - 1e-12
    return _summary(sc, comp, controller, err=None, dp=cols["dp_pa"], bus=None, node=None,
                    max_abs_flow_error_pct=float(np.max(np.abs(cols["err_pct"][big])))
                    if big.any() else None)
