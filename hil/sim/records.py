"""Recorded runs: a run's identity, its columns and its summary (the keys of summary.json).

The simulation without CAN and the CAN runner both record a position-loop run (sine, step,
move, profile) with the columns of :data:`LOOP_COLUMNS` and summarise it with
:func:`loop_summary`, so their ``summary.json`` files have the same keys (the CAN runner adds
its counters); a steady valve test is summarised by :func:`steady_summary` (the compensator
alone, open loop: no fault checks, so its ``faults`` is empty and its ``fault_share`` null).

Every loop run's summary has ``faults`` (each fault of a node: ``{"node", "code", "name",
"period"}``, the period the run's control period it was first seen in, counted from the first
period of settling) and ``fault_share`` (the share of recorded periods with a latched fault, from
the ``fault`` column); a step run adds ``overshoot_pct``, ``settling_time_s`` (2 % band),
``rise_time_s`` (10 to 90 %) and ``steady_state_error_mm``, a move run the errors while moving
and at the end of each move and its settling (:func:`move_figures`).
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


# The columns of a position-loop run (run.csv), in order; oil_temp_c is the plant's oil
# temperature, degC (over CAN as EHSS_Position carried it, to 0.1 degC); flags the controller's
# EHSS_FLAG_* of the period (EHSS_Command.LoopFlags), fault the latched fault code (0: none,
# the EHSS_Status.FaultCode in force; -1: a faulted command whose code was never heard). New
# columns go at the end.
MEASURED_COLUMNS = ("t_s", "ref_m", "pos_m", "err_m", "u_demand", "u_cmd", "p1_pa", "p2_pa",
                    "ps_pa", "pr_pa", "dp_pa", "v_m_s", "oil_temp_c")
CONTROLLER_COLUMNS = ("flags", "fault")
LOOP_COLUMNS = (*MEASURED_COLUMNS, *CONTROLLER_COLUMNS)
FAULT_CODE_UNHEARD = -1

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
SETTLING_BAND = 0.02        # the settling band: 2 % of the step's (the move's) size
STEADY_TAIL = 0.1           # a step's steady state: the last 10 % of the time after the step


def startup_s(sc: Scenario) -> float:
    """The start-up of a run (s): a sine's first quarter period, else none (0). The sine leaves
    the centre at its full velocity, a step the P loop lags behind for a few of its time
    constants (20 ms on the paper's bench); from the reference's first peak on the error repeats
    from period to period. A step, move or profile run is measured from its start."""
    return STARTUP_PERIODS / sc.frequency_hz if sc.kind == "sine" else 0.0


def fault_share(cols: dict[str, Array]) -> float | None:
    """The share of recorded periods with a latched fault; None for a run without rows."""
    f = cols.get("fault")
    return float(np.mean(f != 0)) if f is not None and len(f) else None


def _first_at(t: Array, mask: NDArray[np.bool_]) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if len(idx) else None


def settling_s(t: Array, pos: Array, target: float, band: float, t0: float) -> float | None:
    """Time from t0 until pos stays within +-band of target to the end of t; None if the last
    sample is outside the band (not settled within the record)."""
    out = np.flatnonzero(np.abs(pos - target) > band)
    if not len(out):
        return 0.0
    if out[-1] == len(t) - 1:
        return None
    return float(t[out[-1] + 1] - t0)


def step_figures(sc: Scenario, cols: dict[str, Array]) -> dict[str, Any]:
    """A step's overshoot (% of its size), rise time (10 to 90 % of it), settling time (into
    a band of 2 % of it, for the rest of the run) and steady-state error (mean reference minus
    position over the last 10 % of the time after the step, mm; positive: short of the
    target). None where the record does not show it (a run that never rises or settles)."""
    t, pos = cols["t_s"], cols["pos_m"]
    after = t >= sc.step_at_s
    size = sc.to_m - sc.from_m
    if not after.any():
        return dict.fromkeys(("overshoot_pct", "rise_time_s", "settling_time_s",
                              "steady_state_error_mm"))
    ta, pa = t[after], pos[after]
    progress = (pa - sc.from_m) / size
    t10, t90 = _first_at(ta, progress >= 0.1), _first_at(ta, progress >= 0.9)
    tail = ta >= ta[-1] - STEADY_TAIL * (ta[-1] - sc.step_at_s)
    return {"overshoot_pct": max(0.0, float(progress.max()) - 1.0) * 100.0,
            "rise_time_s": None if t10 is None or t90 is None else t90 - t10,
            "settling_time_s": settling_s(ta, pa, sc.to_m, SETTLING_BAND * abs(size),
                                          sc.step_at_s),
            "steady_state_error_mm": float(np.mean(sc.to_m - pa[tail])) * 1e3}


def move_figures(sc: Scenario, cols: dict[str, Array]) -> dict[str, Any]:
    """A move run's figures: ``max_abs_error_moving_mm`` (while a move runs),
    ``max_abs_error_end_of_move_mm`` (the largest |error| at the first period at or after each
    move's end), ``settling_time_s`` (the longest over the moves of the time from a move's end
    until the position stays within 2 % of its distance of its target for the rest of its
    dwell; None if one does not settle within its dwell), and per move ``moves``: start and end
    time, from and to, error at the end, settling time."""
    t, err, pos = cols["t_s"], cols["err_m"], cols["pos_m"]
    moving = np.zeros(len(t), dtype=bool)
    moves, settles, ends = [], [], []
    for m in sc.plan.moves:
        moving |= (t > m.t0) & (t < m.t_end)
        at = np.flatnonzero(t >= m.t_end - 1e-12)
        end_err = float(err[at[0]]) * 1e3 if len(at) else None
        dist = abs(m.end_m - m.start_m)
        settle = None
        dwell = (t >= m.t_end - 1e-12) & (t <= m.t_end + m.dwell_s + 1e-12)
        if dist > 0.0 and dwell.any():
            settle = settling_s(t[dwell], pos[dwell], m.end_m, SETTLING_BAND * dist, m.t_end)
            settles.append(settle)
        if end_err is not None:
            ends.append(abs(end_err))
        moves.append({"start_s": m.t0, "end_s": m.t_end, "from_m": m.start_m,
                      "to_m": m.end_m, "error_at_end_mm": end_err,
                      "settling_time_s": settle})
    return {"max_abs_error_moving_mm": _max_abs_mm(err[moving]),
            "max_abs_error_end_of_move_mm": max(ends) if ends else None,
            "settling_time_s": None if not settles or any(s is None for s in settles)
            else max(s for s in settles if s is not None),
            "moves": moves}


def loop_summary(sc: Scenario, comp: bool, controller: str, cols: dict[str, Array], *,
                 bus: str | None = None, node: str | None = None,
                 faults: list[dict[str, Any]] | None = None, **extra: Any) -> dict[str, Any]:
    """The summary of a position-loop run from its columns (also used by the CAN runner).

    A run that recorded no row (ended before its first period) has None for these values.
    ``dp_*_mpa`` is the P->A drop P_S - P_1, as the paper quotes it ("valve drop 0.8 to 3 MPa");
    ``dp_active_*_mpa`` the drop across the edge the compensator uses at each instant.
    ``max_abs_error_after_startup_mm`` and ``rms_error_after_startup_mm`` leave out the first
    ``startup_s`` (:func:`startup_s`), where ``max_abs_error_mm`` is the start-up transient.
    ``faults`` is the run's list of faults (none: empty); the kind's own figures follow."""
    t0 = startup_s(sc)
    after = cols["err_m"][cols["t_s"] >= t0]
    kind: dict[str, Any] = {}
    if sc.kind == "step" and len(cols["t_s"]):
        kind = step_figures(sc, cols)
    elif sc.kind == "move" and len(cols["t_s"]):
        kind = move_figures(sc, cols)
    return _summary(sc, comp, controller, err=cols["err_m"], dp=cols["ps_pa"] - cols["p1_pa"],
                    bus=bus, node=node, p1_min_mpa=_mpa(np.min, cols["p1_pa"]),
                    p1_max_mpa=_mpa(np.max, cols["p1_pa"]),
                    dp_active_min_mpa=_mpa(np.min, cols["dp_pa"]),
                    dp_active_max_mpa=_mpa(np.max, cols["dp_pa"]), startup_s=t0,
                    max_abs_error_after_startup_mm=_max_abs_mm(after),
                    rms_error_after_startup_mm=_rms_mm(after),
                    faults=list(faults or []), fault_share=fault_share(cols),
                    **kind, **extra)


def steady_summary(sc: Scenario, comp: bool, controller: str,
                   cols: dict[str, Array]) -> dict[str, Any]:
    """The summary of a steady valve test: the drops held and the largest flow error (%) over
    the inputs of at least 4 % (below that the expected flow is too small to compare)."""
    big = np.abs(cols["u_demand"]) >= 0.04 - 1e-12
    return _summary(sc, comp, controller, err=None, dp=cols["dp_pa"], bus=None, node=None,
                    max_abs_flow_error_pct=float(np.max(np.abs(cols["err_pct"][big])))
                    if big.any() else None, faults=[], fault_share=None)
