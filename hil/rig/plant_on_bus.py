"""The plant on the CAN bus: :class:`ehss.hil.sim.plant.Plant` behind EHSS_Sensor/EHSS_Position
frames.

Lockstep (deterministic whatever the scheduling): for each control period the plant waits for
the host's EHSS_Setpoint of that period (the one whose alive counter is the pair's: frames are
paired by counter, so one that comes early is kept for its wait), sends EHSS_Sensor and
EHSS_Position (quantised exactly as :func:`ehss.hil.sim.sensors.sense`; the oil temperature of the
measurement as :func:`ehss.codegen.dbc.oil_temp_raw`), waits for the EHSS_Command
answering them (its SensorAlive), and advances one period with that command held. A pair the
controller cannot answer (a fault the plant injected) is not waited for. A silent peer ends the
run after ``peer_timeout_s`` with :class:`PeerLost`, never a hang; the plant first simulates
that silence as that many periods without a command, so the valve's command timeout shows.

Real time: a sensor pair goes out every period on the wall clock whatever happens; the plant
advances with the latest accepted command. It measures the latency (sensor pair out to the
command answering it in, matched by the command's SensorAlive), the jitter of its own send
times against the schedule, and deadline misses (a period whose command did not arrive before
the next sensor pair went out).

Every frame the plant decodes is checked (length, CRC, counter, ranges, sequence) and a
rejection counted by reason; after ``plant.command_timeout_periods`` periods without a valid
command the valve goes to ``plant.failsafe_opening`` through its spool dynamics; the faults of
:mod:`ehss.hil.native.plant_faults` are injected where the run spec says (docs/bench.md, "The plant
as a CAN peer").

:meth:`PlantNode.run` runs either mode and keeps any failure in ``error``; :meth:`PlantNode.result`
has the counters. Where the node runs (a thread of the host or its own process) is
:mod:`ehss.hil.rig.plant_peer`'s business.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
import time
import traceback
from collections.abc import Sequence
from typing import Any

import numpy as np

from ehss.config import Config
from ehss.codegen.dbc import oil_temp_raw
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec, E2EReceiver
from ehss.codegen.qformat import Q15_ONE

from .can_bus import BusSpec, message, open_bus
from ..sim.plant import Plant
from ..native.plant_faults import (COUNTER_JUMP, PLANT_FAULT_KINDS, REJECT_REASONS, SETPOINT_AHEAD,
                           Injection, PairCheck, at, check_for, mangle_sensor, reason, since,
                           to_spec)
from ..sim.scenarios import Scenario
from ..sim.sensors import sense


class PeerLost(EhssError):
    """A peer stopped answering within the timeout. ``result`` is the run so far
    (:class:`ehss.hil.rig.hil_run.HilResult`) once :func:`ehss.hil.rig.hil_run.run_hil` has
    recorded it."""

    result: Any = None


def percentiles(lat_us: list[float]) -> dict[str, float | None]:
    """p50, p99, p99.9 (numpy's linear interpolation) and max of the samples (us)."""
    if not lat_us:
        return {"p50": None, "p99": None, "p99_9": None, "max": None}
    a = np.asarray(lat_us)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "p99_9": float(np.percentile(a, 99.9)), "max": float(a.max())}


PENDING_MAX = 16   # lockstep: accepted setpoints kept for a later wait (oldest dropped beyond)


class PlantNode:
    """The plant's side of the bus (one Bus of its own, used from one thread)."""

    def __init__(self, cfg: Config, scenario: Scenario, bus: BusSpec, *,
                 peer_timeout_s: float = 2.0, inject: Sequence[Injection] = ()) -> None:
        self.cfg, self.sc = cfg, scenario
        self.codec = Codec(cfg)
        self.inject = tuple(inject)
        check_for(cfg, self.inject)
        self.plant = Plant(cfg, scenario)
        self.T = self.codec.period_s("sensor")  # the DBC's period of the frames it sends
        self.peer_timeout_s = peer_timeout_s
        self.bus = open_bus(bus)
        self.cmd_rx: E2EReceiver = self.codec.receiver("command")
        self.ids: dict[str, int] = {k: self.codec.id(k)
                                    for k in ("sensor", "position", "command", "setpoint")
                                    if k in self.codec.specs}   # CAN FD: no position frame
        self.counters = self.codec.profile.alive_max + 1
        self.known_ids = {m.frame_id for m in self.codec.specs.values()}
        self.pair_check = PairCheck(self.codec)
        self.lockstep = True
        self.sent = 0
        self.steps = 0
        self.stop_event = threading.Event()
        self.error: str | None = None
        self.terminated = False
        self.latency_us: list[float] = []
        self.jitter_us: list[float] = []
        self.wake_us: list[float] = []       # real time: wake-up lateness against the schedule
        self.deadline_misses = 0
        self.mismatched = 0
        self.alive = 0
        self.rejected_by_reason = {r: 0 for r in REJECT_REASONS}
        self.setpoints_accepted = 0          # lockstep: setpoints taken for their period
        # lockstep: setpoints that came early, taken by the wait for their counter (a frame is
        # never dropped for arriving early); only accepted frames of the next SETPOINT_AHEAD
        # periods get here, so a flood of bad, foreign or stale ones cannot fill it
        self.pending: collections.deque[int] = collections.deque()
        self.pending_dropped = 0
        # the valve's command timeout (docs/bench.md, "The plant as a CAN peer")
        self.timeout_periods = cfg.plant.command_timeout_periods
        self.failsafe_u = cfg.plant.failsafe_opening
        self.u_held = 0.0
        self.missing = 0                     # periods in a row without a valid command
        self.periods_without_command = 0
        self.failsafe = False
        self.command_timeouts = 0
        self.failsafe_since: int | None = None
        self.failsafe_periods = 0
        self.silence_periods = 0
        self.applied: list[Injection] = []
        self.last_pair: tuple[bytes, ...] | None = None   # CAN FD: the one sensor frame
        self.last_alive = 0

    def terminate(self, why: str) -> None:
        """Stop the run at once (a signal, the host): the result says ``terminated``."""
        self.terminated = True
        if self.error is None:
            self.error = f"plant: stopped ({why}) at step {self.steps}"
        self.stop_event.set()

    # -- frames ---------------------------------------------------------------------------
    def _begin_period(self, k: int) -> None:
        """The lasting faults that start at period k (before its pair is measured)."""
        for i in self.inject:
            if i.period != k:
                continue
            if i.kind == "counter-jump":
                self.alive = (self.alive + COUNTER_JUMP) % self.counters
                self.applied.append(i)
            elif i.kind == "supply-loss":
                self.plant.params.P_S = self.plant.params.P_R
                self.applied.append(i)

    def _send_sensors(self, k: int) -> bool:
        """The sensor pair of period k (with the faults injected there): whether the
        controller will answer it (:class:`ehss.hil.native.plant_faults.PairCheck`)."""
        stall = since(self.inject, "sensor-stall")
        if stall is not None and k >= stall:
            if k == stall:
                self.applied.append(Injection("sensor-stall", k))
            return False
        kinds = at(self.inject, k)
        frames: tuple[bytes, ...]
        if "stale-frame" in kinds and self.last_pair is not None:
            frames = self.last_pair
        else:
            m = self.plant.measure()
            c = sense(self.cfg, m.p1, m.p2, m.ps, m.pr, m.position)
            high = since(self.inject, "p1-high")
            if high is not None and k >= high:    # the sensor failed high: full scale
                c = dataclasses.replace(c, p1=self.cfg.sensors.pressure.max_counts)
                if k == high:
                    self.applied.append(Injection("p1-high", k))
            a = self.last_alive if "repeated-counter" in kinds else self.alive
            pressures = {"P_1": c.p1, "P_2": c.p2, "P_S": c.ps}
            rest = {"Position": c.position, "P_R": c.pr, "OilTemp": oil_temp_raw(m.temp_c)}
            if self.codec.fd:       # the whole input in one CAN FD frame
                sensor = self.codec.encode_raw("sensor", {**pressures, **rest}, alive=a)
                frames = (mangle_sensor(self.codec, kinds, sensor),)
            else:
                sensor = self.codec.encode_raw("sensor", pressures, alive=a)
                position = self.codec.encode_raw("position", rest, alive=a)
                frames = (mangle_sensor(self.codec, kinds, sensor), position)
            self.last_alive = a
        self.applied.extend(Injection(kd, k) for kd in PLANT_FAULT_KINDS if kd in kinds)
        for key, data in zip(("sensor", "position"), frames):
            self.bus.send(message(self.ids[key], data, self.codec.fd, self.codec.brs))
            self.sent += 1
        self.last_pair = frames
        return self.pair_check.answers(*frames)

    def _reject(self, code: int) -> None:
        self.rejected_by_reason[reason(code)] += 1

    def _take(self, msg: Any) -> tuple[str, int, float] | None:
        """Check one received frame: an accepted command (length, CRC, counter, ranges,
        sequence) as ("command", SensorAlive, u fraction), a setpoint (lockstep; length, CRC,
        counter, ranges: its sequence is the pairing by counter) as ("setpoint", its counter,
        0.0); anything else None, a rejection counted by reason."""
        fid = msg.arbitration_id
        if fid == self.ids["command"]:
            code, raw = self.codec.receive("command", self.cmd_rx, msg.data)
            if raw is None:
                self._reject(code)
                return None
            return "command", int(raw["SensorAlive"]), int(raw["UCmd"]) / Q15_ONE
        if fid == self.ids["setpoint"]:
            if not self.lockstep:
                return None                  # real time: the plant does not use setpoints
            code, raw = self.codec.receive("setpoint", self.codec.receiver("setpoint"),
                                           msg.data)
            if raw is None:
                self._reject(code)
                return None
            return "setpoint", self.codec.profile.alive(msg.data), 0.0
        if fid not in self.known_ids:
            self.rejected_by_reason["unknown_id"] += 1
        return None

    def _valve(self, u: float | None, k: int) -> float:
        """The valve command held over the next period, given the command of period k (None:
        no valid one): after ``command_timeout_periods`` periods without one, the fail-safe
        opening."""
        if u is not None:
            self.u_held, self.missing, self.failsafe = u, 0, False
            return u
        self.missing += 1
        self.periods_without_command += 1
        if self.missing >= self.timeout_periods and not self.failsafe:
            self._engage_failsafe(k)
        if self.failsafe:
            self.failsafe_periods += 1
            return self.failsafe_u
        return self.u_held

    def _engage_failsafe(self, k: int) -> None:
        self.failsafe = True
        self.command_timeouts += 1
        if self.failsafe_since is None:
            self.failsafe_since = k

    def _peer_lost(self, e: PeerLost, k: int) -> PeerLost:
        """The peer went silent in period k: the valve ends at its fail-safe opening; the
        error says so."""
        if not self.failsafe:
            self._engage_failsafe(k)
        return PeerLost(f"{e}; the plant's valve went to its fail-safe opening "
                        f"{self.failsafe_u:g} at period {self.failsafe_since}")

    # -- lockstep -------------------------------------------------------------------------
    def _wait_for(self, kind: str, alive: int, what: str) -> tuple[str, int, float] | None:
        """The accepted frame of ``kind`` with counter ``alive`` (a setpoint's own counter, a
        command's SensorAlive) of the present period; None once stopped, PeerLost after the
        peer timeout. A setpoint up to SETPOINT_AHEAD periods early is kept for its wait, any
        other is stale; a command answering another pair is stale too (both counted,
        dropped)."""
        if kind == "setpoint":
            kept = [c for c in self.pending if (c - alive) % self.counters <= SETPOINT_AHEAD]
            self.pending_dropped += len(self.pending) - len(kept)   # passed by a counter jump
            self.pending = collections.deque(kept)
            if alive in self.pending:
                self.pending.remove(alive)
                self.setpoints_accepted += 1
                return kind, alive, 0.0
        deadline = time.monotonic() + self.peer_timeout_s
        while not self.stop_event.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLost(f"plant: no {what} within {self.peer_timeout_s:g} s at step "
                               f"{self.steps}: peer lost")
            msg = self.bus.recv(min(left, 0.1))
            if msg is None:
                continue
            f = self._take(msg)
            if f is None:
                continue
            if f[0] == "command":
                if kind == "command" and f[1] == alive:
                    return f
                self.mismatched += 1
                continue
            ahead = (f[1] - self.alive) % self.counters
            if kind == "setpoint" and ahead == 0:
                self.setpoints_accepted += 1
                return f
            if not 1 <= ahead <= SETPOINT_AHEAD:
                self.rejected_by_reason["sequence"] += 1      # this period's again, or older
                continue
            if len(self.pending) >= PENDING_MAX:
                self.pending.popleft()
                self.pending_dropped += 1
            self.pending.append(f[1])
        return None

    def _silence(self, k: int, n_steps: int) -> None:
        """Lockstep, the peer lost in period k: its silence of ``peer_timeout_s`` is that many
        periods without a command (at most the rest of the run), simulated now."""
        for j in range(min(int(self.peer_timeout_s / self.T), n_steps - k)):
            self.plant.step(self._valve(None, k + j), self.T)
            self.silence_periods += 1

    def run_lockstep(self, n_steps: int) -> None:
        """n_steps periods: setpoint in, sensors out, command in, advance."""
        for k in range(n_steps):
            try:
                self._begin_period(k)
                if self._wait_for("setpoint", self.alive, "EHSS_Setpoint") is None:
                    return
                ts = time.perf_counter()
                u: float | None = None
                if self._send_sensors(k):
                    f = self._wait_for("command", self.alive, "EHSS_Command")
                    if f is None:
                        return
                    lat = time.perf_counter() - ts
                    self.latency_us.append(lat * 1e6)
                    if lat > self.T:
                        self.deadline_misses += 1   # would have missed the period in real time
                    u = f[2]
            except PeerLost as e:
                self._silence(k, n_steps)
                raise self._peer_lost(e, k) from None
            u_next = self._valve(u, k)
            self.alive = self.codec.profile.next_alive(self.alive)
            self.steps += 1
            if k < n_steps - 1:
                self.plant.step(u_next, self.T)

    # -- real time ------------------------------------------------------------------------
    def run_realtime(self, duration_s: float) -> None:
        """Sensor pairs on the wall clock for duration_s; the latest command is applied."""
        self.lockstep = False
        lock = threading.Lock()
        state: dict[str, Any] = {"u": 0.0, "got": False, "pending": None,
                                 "last_rx": time.monotonic()}

        def rx() -> None:
            while not self.stop_event.is_set():
                msg = self.bus.recv(0.05)
                if msg is None:
                    continue
                t = time.perf_counter()
                with lock:                   # the counters are the loop's too
                    got = self._take(msg)
                    if got is None or got[0] != "command":
                        continue
                    _, alive, u = got
                    state["u"], state["got"] = u, True
                    state["last_rx"] = time.monotonic()
                    p = state["pending"]
                    if p is not None and p[0] == alive:
                        self.latency_us.append((t - p[1]) * 1e6)
                        state["pending"] = None

        th = threading.Thread(target=rx, name="ehss-plant-rx", daemon=True)
        th.start()
        k = 0
        try:
            n = int(round(duration_s / self.T))
            t0 = time.perf_counter() + 0.01
            # A plant that falls behind catches up (each late period is a miss); one that is
            # still behind half a peer timeout after the run's end (an emulated VM) stops
            # there, counting the periods it never served as misses, so the host's wait for
            # its counters is bounded.
            give_up = t0 + duration_s + 0.5 * self.peer_timeout_s
            for k in range(n):
                target = t0 + k * self.T
                if time.perf_counter() > give_up:
                    self.deadline_misses += n - k
                    break
                delay = target - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                self.wake_us.append((time.perf_counter() - target) * 1e6)
                with lock:
                    if state["pending"] is not None:
                        self.deadline_misses += 1
                    u, got = state["u"], state["got"]
                    state["got"] = False
                    if time.monotonic() - state["last_rx"] > self.peer_timeout_s:
                        raise PeerLost(f"plant: no EHSS_Command for {self.peer_timeout_s:g} s "
                                       f"at period {k}: peer lost")
                    u_next = self._valve(u if got else None, k - 1) if k else 0.0
                if k:
                    self.plant.step(u_next, self.T)
                ts = time.perf_counter()
                self.jitter_us.append((ts - target) * 1e6)
                with lock:
                    self._begin_period(k)
                    expect = self._send_sensors(k)
                    state["pending"] = (self.alive, ts) if expect else None
                self.alive = self.codec.profile.next_alive(self.alive)
                self.steps += 1
                if self.stop_event.is_set():
                    break
            time.sleep(min(0.05, 20 * self.T))
            with lock:
                if state["pending"] is not None:
                    self.deadline_misses += 1
                    state["pending"] = None
        except PeerLost as e:
            with lock:
                raise self._peer_lost(e, k) from None
        finally:
            self.stop_event.set()
            th.join(timeout=2.0)

    # -- the run --------------------------------------------------------------------------
    def run(self, mode: str, steps: int, duration_s: float) -> None:
        """``steps`` lockstep periods, or ``duration_s`` of real time; a failure ends the run
        and is kept in ``error`` (the host reads it), never raised."""
        try:
            if mode == "lockstep":
                self.run_lockstep(steps)
            else:
                self.run_realtime(duration_s)
        except EhssError as e:
            self.error = str(e)
        except Exception as e:  # a bug, but the host must hear of it rather than time out
            self.error = f"plant: {type(e).__name__}: {e}\n{traceback.format_exc()}"

    # -- results --------------------------------------------------------------------------
    def result(self) -> dict[str, Any]:
        """The counters; the keys of the native plant's (:func:`ehss.hil.native.result_file.
        result_dict`) where the Python plant measures the same thing, None where it does not
        (it catches up instead of skipping, so it has no overruns)."""
        lat = percentiles(self.latency_us)
        jit = percentiles([abs(j) for j in self.jitter_us])
        wake = percentiles(self.wake_us)
        res: dict[str, Any] = {
            "plant": "python", "steps": self.steps, "frames_sent": self.sent,
            "commands_accepted": self.cmd_rx.accepted,
            "commands_rejected": self.cmd_rx.rejected, "reject_reasons": self.cmd_rx.reasons,
            "commands_lost": self.cmd_rx.lost, "commands_mismatched": self.mismatched,
            "deadline_misses": self.deadline_misses, "overruns": None, "rt": None,
            "state": self.plant.state.tolist(), "error": self.error,
            **self.fault_counters()}
        for key, p in (("latency_us", lat), ("jitter_us", jit), ("wakeup_late_us", wake)):
            for q, v in p.items():
                res[f"{key}_{q}"] = v
        return res

    def fault_counters(self) -> dict[str, Any]:
        """What the plant rejected, its command timeout and the faults it injected: the same
        keys as the native plant's result (docs/bench.md, "The plant as a CAN peer")."""
        return {
            "rejected_by_reason": dict(self.rejected_by_reason),
            "setpoints_accepted": self.setpoints_accepted,
            "pending_dropped": self.pending_dropped,
            "periods_without_command": self.periods_without_command,
            "command_timeouts": self.command_timeouts,
            "failsafe_since_period": self.failsafe_since,
            "failsafe_periods": self.failsafe_periods,
            "silence_periods": self.silence_periods,
            "injections_applied": to_spec(self.applied),
            "terminated": self.terminated}

    def close(self) -> None:
        self.bus.shutdown()
