"""The HIL host's side of the bus: setpoints out; sensors, commands and status in.

:class:`Host` drives a position-loop scenario (sine, step, move, profile) with EHSS_Setpoint
frames and turns the frames it hears into the rows of the run (the columns of
:data:`ehss.hil.sim.records.LOOP_COLUMNS`; the velocity, which no frame carries, is NaN; the
fault column is the command's Fault bit, which the runner turns into the latched code):

* lockstep (:meth:`Host.run_lockstep`): setpoint of period k out; EHSS_Sensor/EHSS_Position and
  the EHSS_Command answering them in, paired by alive counter whatever order they arrive in
  (frames of other counters are kept for their period, at most one a counter; frames already
  there with this period's counter when its setpoint goes out are stale and dropped);
* realtime (:meth:`Host.run_realtime`): setpoints on the wall clock from a thread; a row per
  command heard whose sensor pair was heard too.

The host trusts no frame: each goes through :meth:`ehss.codegen.protocol.Codec.receive`
(length, E2E CRC, alive counter, declared ranges, sequence) with a receive state per message;
a rejected frame is counted in :attr:`Host.rejected` by reason (:data:`REJECT_REASONS`) and
never reaches a row. EHSS_Status fault codes and EHSS_Command fault bits are collected with
the moment they were first seen (:attr:`Host.codes`, :attr:`Host.safe`), as marks that
:meth:`Host.period_of` turns into the run's period: in lockstep the period being run, in real
time the plant's period at the frame's bus timestamp (counted in EHSS_Sensor frames, one a
period, and extrapolated on the clock after the last one), so that a host that reads behind
the bus still dates every event in the plant's periods.

A peer that stops answering raises :class:`~ehss.hil.rig.plant_on_bus.PeerLost` within the peer
timeout; one killed by an injection (:mod:`ehss.hil.rig.inject`) is listened past for
:meth:`Host.grace_s` of bus time first, so that the other peer's reaction (its timeout, its
fail-safe) is on record.
"""

from __future__ import annotations

import bisect
import itertools
import threading
import time
from typing import Any, Sequence

from ehss.config import Config
from ehss.codegen.dbc import oil_temp_c
from ehss.codegen.e2e import (E2E_BAD_COUNTER, E2E_BAD_CRC, E2E_BAD_LENGTH,
                              E2E_BAD_RANGE, E2E_REPEATED)
from ehss.codegen.protocol import Codec, E2EReceiver
from ehss.codegen.qformat import Q15_ONE

from .can_bus import message
from .inject import HostInjector
from .controller_nodes import Node
from ..native.plant_faults import COUNTER_JUMP
from .plant_on_bus import PeerLost
from .plant_peer import PlantPeer
from ..sim.scenarios import Scenario
from ..sim.sensors import quantise

# why the host rejected a frame (the plant counts its rejections under the same names)
REJECT_REASONS = ("length", "crc", "sequence", "range", "unknown_id")
_REASON_OF = {E2E_BAD_LENGTH: "length", E2E_BAD_CRC: "crc", E2E_BAD_COUNTER: "sequence",
              E2E_REPEATED: "sequence", E2E_BAD_RANGE: "range"}
RX_KEYS = ("sensor", "position", "command", "status")
Mark = tuple[int, float]        # (lockstep period, bus time): see Host.period_of


class Host:
    """The host's side: setpoints out; sensors, commands and status in."""

    def __init__(self, cfg: Config, sc: Scenario, codec: Codec, bus: Any, comp: bool,
                 timeout: float, plant: PlantPeer, ctrl: Node,
                 injector: HostInjector | None = None) -> None:
        self.cfg, self.sc, self.codec, self.bus = cfg, sc, codec, bus
        self.comp, self.timeout, self.plant, self.ctrl = comp, timeout, plant, ctrl
        self.injector = injector if injector is not None else HostInjector((), codec)
        self.T = codec.period_s("setpoint")     # the DBC's period of the frames it sends
        self.sent = 0
        self.rx_keys = tuple(k for k in RX_KEYS if k in codec.specs)  # CAN FD: no position
        self.rx: dict[str, E2EReceiver] = {k: codec.receiver(k) for k in self.rx_keys}
        self.key_of = {codec.id(k): k for k in self.rx_keys}
        self.counters = codec.profile.alive_max + 1
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.stale = 0                      # accepted frames no period used (old counters)
        self.skipped = 0                    # lockstep periods after settling left unanswered
        self.rows: list[tuple[float, ...]] = []
        self.codes: dict[int, Mark] = {}    # controller fault code -> when first reported
        self.safe: Mark | None = None       # first command with its Fault bit and u = 0
        self.last_sensor: Mark | None = None    # the last EHSS_Sensor accepted before that
        self.last_setpoint: Mark | None = None  # the last EHSS_Setpoint sent
        self.scenario_over = False          # after it, fault reports are not the run's
        self.period = 0                     # lockstep: the period being run
        self.realtime = False
        self.sensor_ts: list[float] = []    # real time: the plant's period clock
        self.last_rx = (0.0, 0.0)           # the last frame read: its bus time, when read
        self.setpoint_id = codec.id("setpoint")
        self.enable = 1
        self.plsb = cfg.sensors.pressure.lsb_pa
        self.xlsb = cfg.sensors.position.lsb_m

    # -- frames ---------------------------------------------------------------------------
    def send_setpoint(self, ref_m: float, alive: int | None = None) -> None:
        """EHSS_Setpoint for reference ref_m (m); ``alive`` None: the codec's own counter."""
        x = self.cfg.sensors.position
        raw = {"PositionRef": quantise(ref_m, x.lsb_m, x.max_counts), "Enable": self.enable,
               "CompensatorOn": 1 if self.comp else 0}
        self.send_frame(self.setpoint_id, self.codec.encode_raw("setpoint", raw, alive=alive))
        self.sent += 1
        self.last_setpoint = self.mark()

    def send_frame(self, frame_id: int, data: bytes) -> None:
        self.bus.send(message(frame_id, data, self.codec.fd, self.codec.brs))

    def mark(self, ts: float | None = None) -> Mark:
        """Now (or bus time ``ts``, time.time() based) as a mark for :meth:`period_of`."""
        return (self.period, time.time() if ts is None else ts)

    def period_of(self, mark: Mark) -> int:
        """The run's period of a mark (see the module docstring)."""
        period, ts = mark
        if not self.realtime or not self.sensor_ts:
            return period
        i = max(0, bisect.bisect_right(self.sensor_ts, ts) - 1)
        if i < len(self.sensor_ts) - 1:
            return i          # between two sensor frames: that period (monotonic in ts)
        return i + max(0, int((ts - self.sensor_ts[i]) / self.T))

    def take(self, msg: Any) -> tuple[str, dict[str, Any], int] | None:
        """(message key, raw signals, alive counter) of an accepted frame, else None (the
        rejection counted by reason). Fault reports of accepted status and command frames
        are noted with the period they came in."""
        if msg.arbitration_id == self.setpoint_id:
            return None         # ours, echoed back by udp_multicast; the controller checks it
        key = self.key_of.get(msg.arbitration_id)
        if key is None or msg.is_error_frame or msg.is_remote_frame:
            self.rejected["unknown_id"] += 1
            return None
        if key == "sensor":
            self.sensor_ts.append(msg.timestamp)
        data = bytes(msg.data)
        code, raw = self.codec.receive(key, self.rx[key], data)
        if raw is None:
            self.rejected[_REASON_OF.get(code, "sequence")] += 1
            return None
        if key == "sensor" and self.safe is None:
            self.last_sensor = self.mark(msg.timestamp)
        if not self.scenario_over:
            if key == "status" and raw["FaultCode"]:
                self.codes.setdefault(int(raw["FaultCode"]), self.mark(msg.timestamp))
            elif key == "command" and raw["Fault"] and raw["UCmd"] == 0 and self.safe is None:
                self.safe = self.mark(msg.timestamp)
        return key, raw, self.codec.profile.alive(data)

    # -- peers ----------------------------------------------------------------------------
    def grace_s(self) -> float:
        """How long the host listens on after an injected death: the longest detection time
        of the survivor (three times the CAN timeout) plus a fifth of a second."""
        return 3 * self.cfg.can.timeout_periods * self.T + 0.2

    def _grace_over(self) -> bool:
        """After an injected death: the host has read past :meth:`grace_s` of bus time after
        it, or the bus has been silent that long (a host reading behind the bus, as in the
        emulated VM, still reads the survivor's reaction first)."""
        died = min(t for _, t in self.injector.deaths.values())
        bus_ts, read_at = self.last_rx
        return (bus_ts > died + self.grace_s()
                or time.time() - max(read_at, died) > self.grace_s())

    def _death(self) -> str | None:
        why = self.plant.alive() or self.ctrl.alive()
        if why is None and "plant" in self.injector.deaths:
            why = "plant killed"
        return why

    def _recv(self, deadline: float, what: str, k: int, end_ok: bool = False) -> Any:
        """The next frame; None only when end_ok and the plant has finished its run."""
        deaths = self.injector.deaths
        while True:
            if end_ok and not deaths and self.plant.done_ok():
                return self.bus.recv(0.0)       # what is still queued, then the end
            if deaths and self._grace_over():
                who = ", ".join(f"{w} killed at period {self.period_of(m)}"
                                for w, m in deaths.items())
                raise PeerLost(f"hil: peer lost: {who} (injected); the CAN log so far is kept")
            left = deadline - time.monotonic()
            if left <= 0:
                why = self._death()
                raise PeerLost(f"hil: peer lost: no {what} for period {k} within "
                               f"{self.timeout:g} s"
                               + (f" ({why})" if why else " (controller node or plant silent)")
                               + "; the CAN log so far is kept")
            msg = self.bus.recv(min(left, 0.1 if not deaths else self.T))
            if msg is not None:
                self.last_rx = (msg.timestamp, time.time())
                return msg
            if end_ok and not deaths and self.plant.done_ok():
                return None                     # (the native plant: done once we are idle)
            why = self._death()
            if why and not deaths:
                raise PeerLost(f"hil: peer lost: {why} (period {k}); the CAN log so far is kept")

    # -- lockstep -------------------------------------------------------------------------
    def run_lockstep(self, n_settle: int, n: int, *, unanswered: frozenset[int] = frozenset(),
                     jumps: Sequence[int] = ()) -> list[tuple[float, ...]]:
        """Period k: setpoint k out (the alive counter of the plant's sensor pair k: k mod 15,
        plus :data:`~ehss.hil.native.plant_faults.COUNTER_JUMP` from each period in ``jumps``, where
        the plant's counter jumps); then wait for sensor, position and command of that
        counter, in whatever order the bus delivers frames of different senders. In the
        periods of ``unanswered`` (an injected fault makes the controller refuse the pair:
        :func:`~ehss.hil.native.plant_faults.unanswered`) no command comes: the host sends the
        setpoint and goes on, and the period has no row (:attr:`skipped` counts them)."""
        rows = self.rows
        parts = [k for k in ("sensor", "position", "command") if k in self.rx_keys]
        got: dict[str, dict[int, dict[str, Any]]] = {k: {} for k in parts}
        for k in range(-n_settle, n + 1):
            self.period = j = k + n_settle
            t = k * self.T
            ref = self.sc.reference(t)
            a = (j + COUNTER_JUMP * sum(1 for p in jumps if p <= j)) % self.counters
            for d in got.values():
                if d.pop(a, None) is not None:
                    self.stale += 1
            self.injector.fire(j, self)
            if "plant" not in self.injector.deaths:
                # (to a killed plant thread neither: it ends only at its next check)
                self.send_setpoint(ref, alive=a)
            if j in unanswered:
                self.skipped += k >= 0
                continue
            deadline = time.monotonic() + self.timeout
            while not all(a in d for d in got.values()):
                msg = self._recv(deadline, "EHSS_Sensor/EHSS_Position/EHSS_Command", k)
                frame = self.take(msg)
                if frame is None or frame[0] == "status":
                    continue
                key, raw, alive = frame
                # a command is filed under the counter of the sensor pair it answers
                got[key][int(raw["SensorAlive"]) if key == "command" else alive] = raw
            s_raw, cmd = got["sensor"].pop(a), got["command"].pop(a)
            p_raw = got["position"].pop(a) if "position" in got else s_raw   # CAN FD: one frame
            if k >= 0:
                rows.append(self._row(t, ref, s_raw, p_raw, cmd))
        return rows

    def _row(self, t: float, ref: float, sens: dict[str, Any], pos: dict[str, Any],
             cmd: dict[str, Any]) -> tuple[float, ...]:
        p1, p2, ps = (sens[k] * self.plsb for k in ("P_1", "P_2", "P_S"))
        pr = pos["P_R"] * self.plsb
        x = pos["Position"] * self.xlsb
        u_cmd = cmd["UCmd"] / Q15_ONE
        return (t, ref, x, ref - x, cmd["UDemand"] / Q15_ONE, u_cmd, p1, p2, ps, pr,
                (ps - p1) if u_cmd >= 0 else (p1 - pr), float("nan"), oil_temp_c(pos["OilTemp"]),
                float(cmd["LoopFlags"]), float(cmd["Fault"]))

    # -- real time ------------------------------------------------------------------------
    def run_realtime(self, n_settle: int, n: int) -> list[tuple[float, ...]]:
        """Setpoints on the wall clock from a thread (host injections fired there on the
        plant's period clock); a row per command heard whose sensor pair was heard."""
        self.realtime = True
        stop = threading.Event()
        refs: dict[int, float] = {}
        inj = self.injector

        failed: list[BaseException] = []

        def sender() -> None:
            try:
                send_all()
            except BaseException as e:     # re-raised by the receiving thread, never lost
                failed.append(e)

        def send_all() -> None:
            t0 = time.perf_counter()
            # on until the receiving side ends: a plant running late (a starved Python plant
            # misses periods) still gets a setpoint every period of its own
            for k in itertools.count(-n_settle):
                if stop.is_set():
                    return
                target = t0 + (k + n_settle) * self.T
                d = target - time.perf_counter()
                if d > 0:
                    time.sleep(d)
                if self.sensor_ts:
                    inj.fire(self.period_of(self.mark()), self)
                ref = self.sc.reference(k * self.T)
                refs[k] = ref
                if inj.setpoints_on:
                    self.send_setpoint(ref)

        th = threading.Thread(target=sender, name="ehss-host-setpoints", daemon=True)
        th.start()
        rows = self.rows
        sens: dict[int, dict[str, Any]] = {}
        pos: dict[int, dict[str, Any]] = {}
        k = -n_settle
        deadline = time.monotonic() + self.timeout
        try:
            while k <= n:
                msg = self._recv(deadline, "frame", k, end_ok=True)
                if msg is None:
                    break                       # the plant ran its periods: the run is over
                frame = self.take(msg)
                if frame is None:
                    continue
                key, raw, alive = frame
                if key == "sensor":
                    sens[alive] = raw
                elif key == "position":
                    pos[alive] = raw
                elif key == "command":
                    deadline = time.monotonic() + self.timeout
                    a = int(raw["SensorAlive"])
                    s_raw = sens.pop(a, None)
                    p_raw = pos.pop(a, None) if "position" in self.rx_keys else s_raw
                    if k >= 0 and s_raw is not None and p_raw is not None:
                        t = k * self.T
                        rows.append(self._row(t, refs.get(k, self.sc.reference(t)), s_raw,
                                              p_raw, raw))
                    k += 1
        finally:
            stop.set()
            th.join(timeout=2.0)
        if failed:
            raise failed[0]
        return rows

    def drain(self, quiet_s: float) -> None:
        """Take frames until the bus has been quiet for quiet_s (checked and counted; the
        fault reports among them are not the run's: the scenario is over)."""
        self.scenario_over = True
        while True:
            msg = self.bus.recv(quiet_s)
            if msg is None:
                break
            self.take(msg)
