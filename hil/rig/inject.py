"""Fault injection into a HIL run: ``ehss hil SCENARIO --inject KIND@PERIOD[,KIND@PERIOD...]``.

PERIOD is the control period of the run counted from its first one (settling included), the
period the plant counts. The kinds are the plant's (:data:`ehss.hil.native.plant_faults.
PLANT_FAULT_KINDS`: the plant corrupts its own frames or its own supply) and the host's
(:data:`HOST_FAULT_KINDS`, applied here by :class:`HostInjector`); a config with
``can.profile = "cia408"`` has the CANopen master's kinds instead
(:data:`ehss.hil.rig.canopen_faults.CANOPEN_FAULT_KINDS`):

* ``setpoint-loss``: the host sends no setpoint from PERIOD on (real time only: in lockstep the
  plant waits for every setpoint);
* ``plant-death`` / ``controller-death``: the plant (process: SIGKILL; thread: stopped) or the
  controller node (native: SIGKILL; python: its thread stopped) dies at PERIOD;
* ``flood-unknown``: :data:`FLOOD_FRAMES` frames with identifiers outside the message set;
* ``flood-bad``: :data:`FLOOD_FRAMES` frames with the EHSS_Sensor and EHSS_Position identifiers
  (CAN FD: EHSS_Sensor's alone), every other one with a bad CRC, the rest one length short.

:func:`parse_injections` is the ``type=`` of ``--inject``; :func:`check_injections` checks the
periods against the run once its length is known.
"""

from __future__ import annotations

import argparse
import threading
from typing import TYPE_CHECKING, Any, Sequence

from ehss.config.errors import EhssError

from .canopen_faults import CANOPEN_FAULT_KINDS
from ..native.plant_faults import PLANT_FAULT_KINDS, Injection, short_length

if TYPE_CHECKING:       # the CLI imports this module for --inject: no cantools at start-up
    from ehss.codegen.protocol import Codec

HOST_FAULT_KINDS = ("setpoint-loss", "plant-death", "controller-death", "flood-unknown",
                    "flood-bad")
FAULT_KINDS = PLANT_FAULT_KINDS + HOST_FAULT_KINDS
# what --inject takes: the ehss profile's kinds and the cia408 profile's (each run checks its own)
INJECT_KINDS = FAULT_KINDS + CANOPEN_FAULT_KINDS
REALTIME_ONLY = ("setpoint-loss",)
FLOOD_FRAMES = 200


def parse_injections(text: str) -> tuple[Injection, ...]:
    """``KIND@PERIOD[,KIND@PERIOD...]`` -> injections in the order given (argparse ``type=``:
    a bad item is an ArgumentTypeError naming it and what is allowed)."""
    out = []
    for item in text.split(","):
        kind, at, period = item.strip().partition("@")
        if kind not in INJECT_KINDS or not at:
            raise argparse.ArgumentTypeError(
                f"got {item.strip()!r}; allowed: KIND@PERIOD with KIND one of "
                f"{', '.join(INJECT_KINDS)}")
        try:
            p = int(period)
        except ValueError:
            p = -1
        if p < 0:
            raise argparse.ArgumentTypeError(
                f"got {item.strip()!r}: PERIOD {period!r}; allowed: an integer >= 0 (a control "
                "period of the run)")
        out.append(Injection(kind, p))
    return tuple(out)


def check_injections(injections: Sequence[Injection], total: int, mode: str) -> None:
    """Each period within the run's ``total`` periods, each kind possible in ``mode``."""
    for inj in injections:
        if inj.kind not in FAULT_KINDS:
            raise EhssError(f"--inject: got {inj.kind}@{inj.period} with can.profile = "
                            f"\"ehss\"; allowed: {', '.join(FAULT_KINDS)} (the others are the "
                            "cia408 profile's)")
        if inj.period >= total:
            raise EhssError(f"--inject: got {inj.kind}@{inj.period}; allowed: a period "
                            f"0..{total - 1} (this run has {total} control periods)")
        if inj.kind in REALTIME_ONLY and mode != "realtime":
            raise EhssError(f"--inject: got {inj.kind}@{inj.period} with --mode {mode}; "
                            "allowed: only with --mode realtime (in lockstep the plant waits "
                            "for every setpoint)")


def plant_share(injections: Sequence[Injection]) -> tuple[Injection, ...]:
    """The injections the plant applies itself."""
    return tuple(i for i in injections if i.kind in PLANT_FAULT_KINDS)


def kill_node(node: Any) -> None:
    """The controller node dies: SIGKILL for the native process, the python node's thread
    stopped (it cannot be killed alone: it shares the host's process)."""
    proc = getattr(node, "proc", None)
    if proc is not None:
        if proc.poll() is None:
            proc.kill()
    else:
        node._stop.set()


class HostInjector:
    """The host's share of the injections, fired by the host at each period (:meth:`fire`);
    remembers when it fired each (``fired``: kind -> the host's mark, see
    :meth:`ehss.hil.rig.bus_master.Host.period_of`)."""

    def __init__(self, injections: Sequence[Injection], codec: "Codec") -> None:
        self.todo = sorted((i for i in injections if i.kind in HOST_FAULT_KINDS),
                           key=lambda i: i.period)
        self.codec = codec
        self.fired: dict[str, tuple[int, float]] = {}
        # "plant"/"controller" -> the mark of its death
        self.setpoints_on = True
        self.deaths: dict[str, tuple[int, float]] = {}
        self.bad_sent = 0                         # flood-bad frames (the controller rejects)
        self.unknown_sent = 0                     # flood-unknown frames (nobody's)
        self._lock = threading.Lock()

    def fire(self, period: int, host: Any) -> None:
        """Apply every injection due at or before ``period``."""
        with self._lock:
            while self.todo and self.todo[0].period <= period:
                inj = self.todo.pop(0)
                self.fired[inj.kind] = host.mark()
                getattr(self, "_" + inj.kind.replace("-", "_"))(period, host)

    def _setpoint_loss(self, period: int, host: Any) -> None:
        self.setpoints_on = False

    def _plant_death(self, period: int, host: Any) -> None:
        self.deaths["plant"] = self.fired["plant-death"]
        host.plant.kill()

    def _controller_death(self, period: int, host: Any) -> None:
        self.deaths["controller"] = self.fired["controller-death"]
        kill_node(host.ctrl)

    def _flood_unknown(self, period: int, host: Any) -> None:
        used = {self.codec.id(k) for k in self.codec.specs}
        ids = [i for i in range(0x7FF, 0, -1) if i not in used][:16]
        for n in range(FLOOD_FRAMES):
            host.send_frame(ids[n % len(ids)], bytes(8))
            self.unknown_sent += 1

    def _flood_bad(self, period: int, host: Any) -> None:
        keys = [k for k in ("sensor", "position") if k in self.codec.specs]
        counters = self.codec.profile.alive_max + 1
        for n in range(FLOOD_FRAMES):
            key = keys[n % len(keys)]
            good = bytearray(self.codec.encode_raw(key, {}, alive=n % counters))
            if (n // len(keys)) % 2 == 0:
                good[0] ^= 0xFF                   # bad CRC
                data = bytes(good)
            else:
                data = bytes(good[:short_length(self.codec, len(good))])
            host.send_frame(self.codec.id(key), data)
            self.bad_sent += 1
