"""Fault injection into a ``cia408`` HIL run, and the profile's rows of the fault campaign.

The kinds (``ehss hil --inject KIND@PERIOD`` with a cia408 config; ``ehss faults``), each
applied by the master (:class:`CanopenInjector`) in lockstep period PERIOD:

* ``master-heartbeat-lost``: the master's heartbeat stops; the master waits (wall clock, at
  most the 0x1016 time plus the peer timeout) for the device's EMCY before the period's SYNC;
* ``sync-lost``: the master sets 0x1006 to the control period (SYNC monitoring on the clock,
  off in lockstep otherwise), sends no SYNC until the device's EMCY came, then turns the
  monitoring off again and goes on;
* ``setpoint-late``: the set-point RPDO comes ``can.timeout_periods`` + 1 periods late (none
  in between): later than the device allows;
* ``wrong-pdo-length``: from PERIOD on, the set-point RPDO is one byte short (the device
  refuses each, EMCY 0x8210, so the set-point times out);
* ``sdo-read-only``: an SDO download to the status word 0x6041, read-only (abort 0x06010002;
  not a fault: the value stays, the run goes on).

Each fault ends in the device's safe state: its EMCY, the latched fault code 0x2111, the CiA
408 state FAULT_DISABLED and the valve command 0 in the period's TPDO. The lockstep master
waits for the EMCYs the device detects on the wall clock, so every row is deterministic.
:func:`judge` compares a run with :data:`PLANS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

from ehss.config.errors import EhssError

if TYPE_CHECKING:      # the CLI imports this module for --inject: no canopen at start-up
    from .canopen_master import CanopenMaster
    from ..native.plant_faults import Injection

CANOPEN_FAULT_KINDS = ("master-heartbeat-lost", "sync-lost", "setpoint-late",
                       "wrong-pdo-length", "sdo-read-only")
ABORT_READ_ONLY = 0x06010002
READ_ONLY_TARGET = (0x6041, 0x000F)     # the status word, a value of ACTIVE
STATE_FAULT = "FAULT_DISABLED"


@dataclass(frozen=True)
class CanopenPlan:
    """What a kind must give: ``code`` the latched fault (None: none), ``emcy`` the EMCY
    codes that must be heard, ``detect_after_timeout`` whether the device can detect it only
    ``can.timeout_periods`` periods after the injection (else in the period itself: the
    master waits for the detection), ``abort`` the SDO abort expected."""

    code: int | None
    emcy: tuple[int, ...]
    detect_after_timeout: bool
    abort: int | None = None


PLANS: dict[str, CanopenPlan] = {
    "master-heartbeat-lost": CanopenPlan(8, (0x8130,), False),
    "sync-lost": CanopenPlan(7, (0x8100,), False),
    "setpoint-late": CanopenPlan(5, (0x8251,), True),
    "wrong-pdo-length": CanopenPlan(5, (0x8210, 0x8251), True),
    "sdo-read-only": CanopenPlan(None, (), False, ABORT_READ_ONLY),
}


def check_canopen_injections(injections: Sequence["Injection"], total: int) -> None:
    """Each a kind of the profile, at a period within the run."""
    for inj in injections:
        if inj.kind not in CANOPEN_FAULT_KINDS:
            raise EhssError(f"--inject: got {inj.kind}@{inj.period} with can.profile = "
                            f"\"cia408\"; allowed: {', '.join(CANOPEN_FAULT_KINDS)}")
        if inj.period >= total:
            raise EhssError(f"--inject: got {inj.kind}@{inj.period}; allowed: a period "
                            f"0..{total - 1} (this run has {total} control periods)")


class CanopenInjector:
    """The master's share of a run's injections (all of them: the plant injects none)."""

    def __init__(self, injections: Sequence["Injection"], timeout_periods: int,
                 period_us: int, wait_s: float) -> None:
        self.at = {i.kind: i.period for i in injections}
        self.timeout_periods = timeout_periods
        self.period_us = period_us
        self.wait_s = wait_s
        self.fired: dict[str, int] = {}
        self.aborts: list[dict[str, Any]] = []
        self.waits_missed: list[str] = []

    def _due(self, kind: str, j: int) -> bool:
        return self.at.get(kind) == j

    def setpoint(self, j: int) -> bool:
        """Whether period j's set-point RPDO goes out as it should."""
        late = self.at.get("setpoint-late")
        if late is not None and late <= j <= late + self.timeout_periods:
            self.fired.setdefault("setpoint-late", late)
            return False
        short = self.at.get("wrong-pdo-length")
        return short is None or j < short

    def before(self, j: int, master: "CanopenMaster", counts: int) -> None:
        """What fires at the start of period j (before its set-point)."""
        import canopen

        short = self.at.get("wrong-pdo-length")
        if short is not None and j >= short:
            self.fired.setdefault("wrong-pdo-length", short)
            for cob, data in master.setpoint_data(counts).items():
                master.send(cob, data[:-1])
        if self._due("master-heartbeat-lost", j):
            self.fired["master-heartbeat-lost"] = j
            master.stop_heartbeat()
            if not master.wait_emcy(0x8130, master.consumer_ms / 1000 + self.wait_s):
                self.waits_missed.append("no EMCY 0x8130 after the heartbeat stopped")
        if self._due("sdo-read-only", j):
            self.fired["sdo-read-only"] = j
            index, value = READ_ONLY_TARGET
            code = None
            try:
                master.sdo_write(index, None, value)
            except canopen.SdoAbortedError as e:
                code = int(e.code)
            self.aborts.append({"index": index, "code": code, "period": j})

    def holds_sync(self, j: int, master: "CanopenMaster") -> bool:
        """Before period j's SYNC: True when the SYNC is held back (sync-lost) and sent by
        :meth:`release_sync`."""
        if not self._due("sync-lost", j):
            return False
        self.fired["sync-lost"] = j
        master.sdo_write(0x1006, None, self.period_us)
        return True

    def release_sync(self, master: "CanopenMaster", timeout_periods: int) -> None:
        if not master.wait_emcy(0x8100, timeout_periods * self.period_us / 1e6 + self.wait_s):
            self.waits_missed.append("no EMCY 0x8100 after SYNC stopped")
        master.sdo_write(0x1006, None, 0)


def judge(kind: str, summary: dict[str, Any], at: int, timeout_periods: int) -> dict[str, Any]:
    """A row of the campaign for one cia408 run: the fields of
    :class:`ehss.hil.rig.fault_campaign.Outcome` but kind, node, mode and attempts."""
    plan = PLANS[kind]
    co = summary["canopen"]
    why: list[str] = []
    codes = sorted({f["code"] for f in summary["faults"] if f["code"] is not None})
    heard = sorted({e["code"] for e in co["emcy"] if e["code"] != 0})
    want_code = [] if plan.code is None else [plan.code]
    if codes != want_code:
        why.append(f"fault {codes or 'none'}, expected {want_code or 'none'}")
    for c in plan.emcy:
        if c not in heard:
            why.append(f"no EMCY 0x{c:04X}")
    state = co["device"]["state"]
    if plan.code is not None and state != STATE_FAULT:
        why.append(f"408 state {state}, expected {STATE_FAULT}")
    if plan.code is None and state == STATE_FAULT:
        why.append("the device faulted")
    if plan.abort is not None:
        got = [a["code"] for a in co["sdo_aborts"]]
        if got != [plan.abort]:
            why.append(f"SDO aborts {[hex(c) if c else c for c in got]}, expected "
                       f"[0x{plan.abort:08X}]")
    why += co["injection_waits_missed"]
    safe = co["safe_period"]
    detect = at + (timeout_periods if plan.detect_after_timeout else 0)
    if plan.code is not None:
        if safe is None:
            why.append("no safe state recorded")
        elif safe - detect > 2:
            why.append(f"safe {safe - detect} periods after detection was possible (goal <= 2)")
    elif not summary["complete"]:
        why.append("the run did not go on to its end")
    return {"injected_at": at,
            "fault_seen": ", ".join(f"{f['code']} {f['name']}" for f in summary["faults"])
            or "none",
            "expected": "none" if plan.code is None else f"{plan.code}",
            "periods_to_safe": None if safe is None else safe - at,
            "detectable_after": None if plan.code is None else detect - at,
            "nothing_lost": summary["complete"] if plan.code is None else None,
            "rejected": sum(1 for e in co["emcy"] if e["code"] in (0x8210, 0x8220)),
            "ok": not why, "why": "; ".join(why),
            "emcy": " ".join(f"0x{c:04X}" for c in heard) or "none",
            "device_state": state or "?"}
