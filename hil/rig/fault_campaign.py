"""The fault campaign (``ehss faults``): every injection kind, one short HIL run each, per node.

Each kind of :data:`ehss.hil.rig.inject.FAULT_KINDS` runs as a short lockstep or real-time run
(:data:`PLANS`: the timeouts need the controller's clock, which only runs in real time) with
the fault injected :data:`INJECT_AFTER` periods after the settling. Each run gives a
:class:`Outcome`:

* the fault seen: the controller's fault codes, the plant's fail-safe, the peer deaths;
* periods from the injection to the safe state (the first EHSS_Command with its Fault bit and
  u = 0, or the plant's fail-safe), against the first period the fault could be detected
  (the timeout elapsed since the last sensor pair accepted or the last setpoint; for a supply
  loss, the first recorded P_S below the controller's minimum): the goal is at most
  :data:`GOAL_PERIODS` periods after that;
* whether the log is complete: ``can.log`` holds, per sender, as many frames as it counted
  sending (a sender killed by the injection has no counters, and is not compared);
* whether nothing was lost, for the kinds after which the run should go on (frame faults):
  every period expected recorded, no frame lost in flight.

A real-time run in which the controller faulted before the injection (its Python peers
starved on a loaded machine) says nothing of the injection: it is run again, at most
:data:`ATTEMPTS` times, and the outcome says so.

A config with ``can.profile = "cia408"`` runs the CANopen master's kinds instead
(:mod:`ehss.hil.rig.canopen_faults`: lockstep, each judged by its plan there; the table adds the
EMCYs heard and the CiA 408 state after the run).

:func:`run_campaign` runs them and writes ``campaign.json`` and ``campaign.csv``.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import can

from ehss.codegen.design import design
from ehss.codegen.golden import FAULT_P1_IMPLAUSIBLE
from ehss.codegen.protocol import FAULT_SENSOR_TIMEOUT, FAULT_SETPOINT_TIMEOUT, FAULT_SUPPLY_LOSS
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.files import write_text

from .can_bus import parse_bus
from .hil_run import HilResult, run_hil
from ..sim.control_task import FAULT_NAMES
from .canopen_faults import CANOPEN_FAULT_KINDS, judge as canopen_judge
from .canopen_run import FAULT_NAMES as CANOPEN_FAULT_NAMES
from .inject import FAULT_KINDS
from ..sim.outputs import write_outputs
from ..native.plant_faults import Injection
from .plant_on_bus import PeerLost
from ..sim.scenarios import Scenario

GOAL_PERIODS = 2          # safe state at most this many periods after detection is possible
SETTLE_S = 0.1            # each run: this much settling ...
RUN_S = 0.4               # ... then this much sine
INJECT_AFTER = 150        # periods after the settling
ATTEMPTS = 3              # runs of a kind at most, while the rig faults before the injection


@dataclass(frozen=True)
class Plan:
    """How a kind runs and what must follow: ``expect`` the controller fault codes allowed
    (None: no fault), ``safe`` who reaches the safe state ("controller", "plant" or None),
    ``goes_on`` whether the run must record every period."""

    mode: str
    expect: tuple[int | None, ...]
    safe: str | None
    goes_on: bool


_FRAME_FAULT = Plan("lockstep", (None,), None, True)
PLANS: dict[str, Plan] = {
    "bad-crc": _FRAME_FAULT, "repeated-counter": _FRAME_FAULT, "short-frame": _FRAME_FAULT,
    "out-of-range": _FRAME_FAULT, "stale-frame": _FRAME_FAULT, "flood-bad": _FRAME_FAULT,
    "flood-unknown": _FRAME_FAULT,
    # the pair after the jump is refused (MaxDeltaCounter), the next one resynchronises: in
    # lockstep the host numbers its setpoints with the jump and does not wait for the refused
    # pair's command, so the run goes on with nothing else lost
    "counter-jump": _FRAME_FAULT,
    "sensor-stall": Plan("realtime", (FAULT_SENSOR_TIMEOUT,), "controller", False),
    "plant-death": Plan("realtime", (FAULT_SENSOR_TIMEOUT,), "controller", False),
    "setpoint-loss": Plan("realtime", (FAULT_SETPOINT_TIMEOUT,), "controller", False),
    "supply-loss": Plan("lockstep", (FAULT_SUPPLY_LOSS,), "controller", False),
    # P_1 above the force balance's bound: the loop faults after its persistence count
    "p1-high": Plan("lockstep", (FAULT_P1_IMPLAUSIBLE,), "controller", False),
    "controller-death": Plan("realtime", (None,), "plant", False),
}


def plan_for(kind: str, cfg: Config) -> Plan:
    """The kind's plan on this config: a P_1 stuck at full scale is no fault where the
    cylinder's force balance allows full scale at the nominal supply (the controller's
    ``loop.plausibility``), and the run must then go on undisturbed."""
    if kind == "p1-high":
        pl = design(cfg).plausibility
        ps = round(cfg.supply.P_S / cfg.sensors.pressure.lsb_pa)
        if not pl.can_fire or pl.bound(ps) >= cfg.sensors.pressure.max_counts:
            return _FRAME_FAULT
    return PLANS[kind]


@dataclass
class Outcome:
    """One kind on one node: what was seen and whether it met its goal."""

    kind: str
    node: str
    mode: str
    injected_at: int
    fault_seen: str
    expected: str
    periods_to_safe: int | None
    detectable_after: int | None
    log_complete: bool
    nothing_lost: bool | None
    rejected: int
    ok: bool
    why: str
    attempts: int             # runs it took (a run the rig faulted before the injection in
    rig_fault: bool           # says nothing of the injection, and is repeated)
    emcy: str | None = None           # cia408: the EMCY codes heard
    device_state: str | None = None   # cia408: the CiA 408 state read after the run


def _supply_min_pa(cfg: Config) -> float:
    """The controller's supply-loss threshold (controller.supply_min_pa; 0: half P_S)."""
    m = float(getattr(cfg.controller, "supply_min_pa", 0.0))
    return m if m > 0 else 0.5 * cfg.supply.P_S


def _detectable(kind: str, code: int | None, cfg: Config, r: HilResult, at: int,
                n_settle: int) -> int | None:
    """The first period at which the fault could be detected, None where it cannot be
    known."""
    if kind == "controller-death":
        n = getattr(cfg.plant, "command_timeout_periods", None)
        return None if n is None else at + int(n)
    if code == FAULT_P1_IMPLAUSIBLE:
        # the injected reading is above the bound from ``at`` on: the loop's count is full
        # with the controller.p1_implausible_periods-th pair
        return at + cfg.controller.p1_implausible_periods - 1
    if code == FAULT_SUPPLY_LOSS:
        low = [i for i, ps in enumerate(r.record.columns["ps_pa"])
               if i + n_settle >= at and ps < _supply_min_pa(cfg)]
        return low[0] + n_settle if low else None
    timeout = cfg.can.timeout_periods
    s = r.record.summary
    if code == FAULT_SENSOR_TIMEOUT and s["last_sensor_period"] is not None:
        # the node counts its ticks from the last pair it accepted
        return s["last_sensor_period"] + timeout + 1
    if code == FAULT_SETPOINT_TIMEOUT and s["last_setpoint_period"] is not None:
        # and its control steps from the last setpoint (sent late by a starved host, it can
        # come before the injection's period)
        return s["last_setpoint_period"] + timeout
    return None


def log_counts(r: HilResult, codec_ids: dict[str, int]) -> tuple[bool, str]:
    """Does can.log hold every frame each sender counted? (True, "") or (False, why). On a
    CAN FD set the plant's frames are EHSS_Sensor alone (no EHSS_Position)."""
    s = r.record.summary
    by = Counter(m.arbitration_id for m in can.LogReader(str(r.log_path)))
    ours = set(codec_ids.values())
    checks = [("host setpoints", by[codec_ids["setpoint"]], s["frames_sent_by"]["host"]),
              ("unknown-id frames", sum(n for i, n in by.items() if i not in ours),
               s["frames_unknown_sent"])]
    plant, ctrl = s["frames_sent_by"]["plant"], s["frames_sent_by"]["controller"]
    if plant is not None:
        sensors = sum(by[codec_ids[k]] for k in ("sensor", "position") if k in codec_ids)
        checks.append(("sensor frames", sensors, plant + s["frames_bad_sent"]))
    if ctrl is not None:
        checks.append(("controller frames", by[codec_ids["command"]] + by[codec_ids["status"]],
                       ctrl))
    bad = [f"{what}: {got} logged, {want} sent" for what, got, want in checks if got != want]
    return not bad, "; ".join(bad)


def _safe_period(plan: Plan, summary: dict[str, Any], at: int) -> int | None:
    """The first period at or after the injection ``at`` in which the plan's safe state held."""
    for f in summary["faults"]:
        if f["period"] is None or f["period"] < at:
            continue
        if plan.safe == "controller" and f["node"] == "controller" and f["code"] is not None:
            return int(f["period"])
        if plan.safe == "plant" and f["node"] == "plant" and "fail-safe" in f["name"]:
            return int(f["period"])
    return None


def _fault_text(summary: dict[str, Any]) -> str:
    parts = []
    for f in summary["faults"]:
        if f["node"] == "controller" and f["code"] is not None:
            parts.append(f"{f['code']} {f['name']}")
        else:
            parts.append(f"{f['node']}: {f['name']}")
    return ", ".join(parts) or "none"


def judge(kind: str, node: str, cfg: Config, r: HilResult, at: int, n_settle: int,
          ids: dict[str, int], attempt: int = 1) -> Outcome:
    """The outcome of one run against its plan."""
    plan = plan_for(kind, cfg)
    s = r.record.summary
    at = s["injected_at"].get(kind, at)     # the host's kinds: the period they fired in
    why: list[str] = []
    # a controller fault or a valve fail-safe before the injection: the rig's (starved peers)
    early = [f for f in s["faults"] if f["node"] in ("controller", "plant")
             and f["period"] is not None and f["period"] < at]
    if early:
        why.append(f"the rig faulted before the injection ({_fault_text({'faults': early})} "
                   f"at period {early[0]['period']}; {s['deadline_misses']} deadline misses)")
    codes = sorted({f["code"] for f in s["faults"] if f["node"] == "controller"
                    and f["code"] is not None and f not in early})
    code = codes[0] if codes else None
    if len(codes) > 1 or code not in plan.expect:
        why.append(f"fault {codes or 'none'}, expected "
                   f"{' or '.join('none' if c is None else str(c) for c in plan.expect)}")
    deaths = [f for f in s["faults"] if f["name"].startswith("died")]
    if deaths and not kind.endswith("-death"):
        why.append("a peer died")
    safe = _safe_period(plan, s, at) if plan.safe and (code is not None or plan.safe == "plant") \
        else None
    detect = _detectable(kind, code, cfg, r, at, n_settle) if plan.safe else None
    if plan.safe and (code is not None or plan.safe == "plant"):
        if safe is None:
            why.append("no safe state recorded")
        elif detect is None:
            why.append("detection time unknown")
        elif safe - detect > GOAL_PERIODS:
            why.append(f"safe {safe - detect} periods after detection was possible (goal "
                       f"<= {GOAL_PERIODS})")
    complete_log, log_why = log_counts(r, ids)
    if not complete_log:
        why.append(f"log: {log_why}")
    lost = None
    if plan.goes_on:
        lost = not (s["complete"] and s["frames_lost"] == 0)
        if lost:
            why.append(f"lost: {s['periods_recorded']} of {s['periods_expected']} periods "
                       f"recorded, {s['frames_lost']} frames lost")
    rejected = sum(s["host_rejected"].values()) + int(s["controller_rejected"] or 0)
    return Outcome(kind, node, plan.mode, at, _fault_text(s),
                   " or ".join("none" if c is None else f"{c} {FAULT_NAMES[c]}"
                               for c in plan.expect)
                   + {"plant": " + plant fail-safe", "controller": "", None: ""}[plan.safe],
                   None if safe is None else safe - at,
                   None if detect is None else detect - at, complete_log,
                   None if lost is None else not lost, rejected, not why, "; ".join(why),
                   attempt, bool(early))


def run_campaign(cfg: Config, sc: Scenario, *, bus: str | None, nodes: Sequence[str],
                 out_dir: Path, kinds: Sequence[str] = FAULT_KINDS, plant: str = "python",
                 peer_timeout_s: float | None = None, progress: Any = None
                 ) -> list[Outcome]:
    """Every kind on every node; writes each run's files into OUT/KIND/NODE and
    campaign.json / campaign.csv into OUT. ``progress(kind, node)`` is called before each."""
    from ehss.codegen.protocol import Codec

    if cfg.can.profile == "cia408":
        return _canopen_campaign(cfg, sc, bus=bus, nodes=nodes, out_dir=out_dir,
                                 kinds=kinds, plant=plant, peer_timeout_s=peer_timeout_s,
                                 progress=progress)
    T = cfg.controller.sample_period_s
    short = sc.with_(settle_s=SETTLE_S, periods=RUN_S * sc.frequency_hz)
    n_settle = int(round(SETTLE_S / T))
    at = n_settle + INJECT_AFTER
    codec = Codec(cfg)
    ids = {k: codec.id(k) for k in codec.specs}
    outcomes = []
    for kind in kinds:
        for node in nodes:
            if progress is not None:
                progress(kind, node)
            run_bus = bus or f"virtual:ehss-faults-{os.getpid()}-{kind}-{node}"
            parse_bus(run_bus)
            d = out_dir / kind / node
            for attempt in range(1, ATTEMPTS + 1):
                try:
                    r = run_hil(cfg, short, bus=run_bus, node=node, compensator=True,
                                mode=plan_for(kind, cfg).mode, out_dir=d, plant=plant,
                                peer_timeout_s=peer_timeout_s, inject=(Injection(kind, at),))
                except PeerLost as e:
                    if getattr(e, "result", None) is None:
                        raise             # the run never started: nothing to judge
                    r = e.result
                outcome = judge(kind, node, cfg, r, at, n_settle, ids, attempt)
                if not outcome.rig_fault:
                    break
            write_outputs(d, [r.record], cfg=cfg, plots=False)
            outcomes.append(outcome)
    return _write_campaign(out_dir, outcomes)


CAMPAIGN_FILES = ("campaign.json", "campaign.csv")


def _write_campaign(out_dir: Path, outcomes: list[Outcome]) -> list[Outcome]:
    """campaign.json and campaign.csv, each written whole."""
    rows = [asdict(o) for o in outcomes]
    write_text(out_dir / "campaign.json", json.dumps(rows, indent=2) + "\n")
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=list(rows[0]) if rows else [])
    w.writeheader()
    w.writerows(rows)
    write_text(out_dir / "campaign.csv", text.getvalue())
    return outcomes


def _canopen_campaign(cfg: Config, sc: Scenario, *, bus: str | None, nodes: Sequence[str],
                      out_dir: Path, kinds: Sequence[str], plant: str,
                      peer_timeout_s: float | None, progress: Any) -> list[Outcome]:
    """The cia408 profile's rows (:mod:`ehss.hil.rig.canopen_faults`): each kind as a short
    lockstep run, the fault :data:`INJECT_AFTER` periods after the settling."""
    bad = [k for k in kinds if k not in CANOPEN_FAULT_KINDS]
    if bad:
        raise EhssError(f"--kind: got {bad[0]!r} with can.profile = \"cia408\"; allowed: "
                        f"{', '.join(CANOPEN_FAULT_KINDS)}")
    T = cfg.controller.sample_period_s
    short = sc.with_(settle_s=SETTLE_S, periods=RUN_S * sc.frequency_hz)
    at = int(round(SETTLE_S / T)) + INJECT_AFTER
    outcomes = []
    for kind in kinds:
        for node in nodes:
            if progress is not None:
                progress(kind, node)
            run_bus = bus or f"virtual:ehss-faults-{os.getpid()}-{kind}-{node}"
            d = out_dir / kind / node
            try:
                r = run_hil(cfg, short, bus=run_bus, node=node, compensator=True,
                            mode="lockstep", out_dir=d, plant=plant,
                            peer_timeout_s=peer_timeout_s, inject=(Injection(kind, at),))
            except PeerLost as e:
                if getattr(e, "result", None) is None:
                    raise
                r = e.result
            write_outputs(d, [r.record], cfg=cfg, plots=False)
            row = canopen_judge(kind, r.record.summary, at, cfg.can.timeout_periods)
            outcomes.append(Outcome(kind=kind, node=node, mode="lockstep",
                                    expected=("none" if row["expected"] == "none" else
                                              f"{row['expected']} "
                                              f"{CANOPEN_FAULT_NAMES[int(row['expected'])]}"),
                                    log_complete=r.log_path.is_file(), attempts=1,
                                    rig_fault=False,
                                    **{k: v for k, v in row.items() if k != "expected"}))
    return _write_campaign(out_dir, outcomes)

