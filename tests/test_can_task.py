"""The portable control task (firmware/core/ehss_task.c) through the in-memory port: frame
checks, counting, pairing, timeouts, the fault latch and its re-arm, lockstep; the watchdogs
in the native node too."""

from __future__ import annotations

import json
import os
import select
import subprocess
import time
from typing import Any

import pytest

from ehss.codegen import e2e, protocol
from ehss.config import Config
from ehss.codegen.cache import generated_dir
from ehss.hil.rig.controller_nodes import build_native_node, build_python_node
from ehss.hil.rig.stdio_bridge import REC


class Harness:
    def __init__(self, cfg: Config) -> None:
        self.mod = build_python_node(generated_dir(cfg))
        self.ffi, self.lib = self.mod.ffi, self.mod.lib
        self.codec = protocol.Codec(cfg)
        self.task = self.ffi.new("ehss_task_t *")
        self.lib.ehss_shim_reset()
        self.lib.ehss_task_init(self.task, 1)
        self.alive = 0
        self.x = cfg.sensors.position

    def push(self, key: str, data: bytes) -> list[tuple[int, bytes]]:
        buf = self.ffi.from_buffer("uint8_t[]", data.ljust(8, b"\0"))
        assert self.lib.ehss_shim_push_rx(self.codec.id(key), len(data), buf) == 0
        self.lib.ehss_task_poll(self.task)
        return self.pop()

    def pop(self) -> list[tuple[int, bytes]]:
        out = []
        fid, n, data = self.ffi.new("uint32_t *"), self.ffi.new("uint8_t *"), \
            self.ffi.new("uint8_t[8]")
        while self.lib.ehss_shim_pop_tx(fid, n, data):
            out.append((int(fid[0]), bytes(self.ffi.buffer(data, n[0]))))
        return out

    def setpoint(self, ref: int, enable: int = 1, comp: int = 1) -> bytes:
        return self.codec.encode_raw("setpoint", {"PositionRef": ref, "Enable": enable,
                                                  "CompensatorOn": comp})

    def sensors(self, pos: int, p1: int = 15000, ps: int = 25000,
                oil: int = 800) -> tuple[bytes, bytes]:
        a = self.alive
        self.alive = e2e.next_alive(a)
        return (self.codec.encode_raw("sensor", {"P_1": p1, "P_2": 10000, "P_S": ps}, alive=a),
                self.codec.encode_raw("position", {"Position": pos, "P_R": 0, "OilTemp": oil},
                                      alive=a))

    def period(self, pos: int, **kw: Any) -> list[tuple[int, bytes]]:
        s, p = self.sensors(pos, **kw)
        assert self.push("sensor", s) == []
        return self.push("position", p)

    def command(self, frames: list[tuple[int, bytes]]) -> dict[str, Any]:
        cmd = [d for i, d in frames if i == self.codec.id("command")]
        assert len(cmd) == 1, frames
        assert self.codec.receiver("command").check(cmd[0]) == e2e.E2E_OK
        return self.codec.decode(self.codec.id("command"), cmd[0], scaling=False)


@pytest.fixture()
def h(bench_cfg: Config) -> Harness:
    return Harness(bench_cfg)


def test_pair_runs_one_step_and_matches_loop(h: Harness) -> None:
    h.push("setpoint", h.setpoint(100_500))
    cmd = h.command(h.period(100_000))
    loop = h.ffi.new("ehss_loop_t *")
    h.lib.ehss_loop_init(loop)
    loop.compensator_on = 1
    u = h.lib.ehss_loop_step(loop, 100_500, 100_000, 15000, 25000, 0)
    assert cmd["UCmd"] == u != 0
    assert cmd["UDemand"] == loop.u_demand_q15
    assert cmd["SensorAlive"] == 0 and cmd["Fault"] == 0
    assert h.task.steps == 1 and h.task.rx_ok == 3 and h.task.rx_rejected == 0


def test_compensator_bit_is_used(h: Harness) -> None:
    h.push("setpoint", h.setpoint(100_500, comp=0))
    off = h.command(h.period(100_000))["UCmd"]
    h.push("setpoint", h.setpoint(100_500, comp=1))
    on = h.command(h.period(100_000))["UCmd"]
    assert off != on


def test_bad_frames_rejected_and_counted(h: Harness) -> None:
    sp = h.setpoint(100_000)
    h.push("setpoint", sp)
    assert h.push("setpoint", sp) == []                          # repeated counter
    flipped = bytearray(h.setpoint(100_000))
    flipped[3] ^= 0x04
    h.push("setpoint", bytes(flipped))                           # CRC
    h.push("setpoint", h.setpoint(100_000)[:6])                  # wrong length
    s, p = h.sensors(100_000)
    h.push("sensor", s)
    bad_p = bytearray(p)
    bad_p[7] ^= 0x80
    assert h.push("position", bytes(bad_p)) == []                # no step on a bad frame
    assert h.task.rx_rejected == 4 and h.task.steps == 0
    assert h.push("position", p) != []                           # the good one still steps
    assert h.task.steps == 1 and h.task.rx_rejected == 4


def test_unpaired_position_does_not_step(h: Harness) -> None:
    h.push("setpoint", h.setpoint(100_000))
    s, _ = h.sensors(100_000)
    _, p = h.sensors(100_000)       # the next period's position: counters differ
    h.push("sensor", s)
    assert h.push("position", p) == []
    assert h.task.rx_unpaired == 1 and h.task.steps == 0


def test_setpoint_timeout_latches_fault_and_rearm(h: Harness, bench_cfg: Config) -> None:
    h.push("setpoint", h.setpoint(100_500))
    n = bench_cfg.can.timeout_periods
    for _ in range(n):
        assert h.command(h.period(100_000))["Fault"] == 0
    cmd = h.command(h.period(100_000))
    assert cmd["Fault"] == 1 and cmd["UCmd"] == 0
    assert h.task.fault == protocol.FAULT_SETPOINT_TIMEOUT
    assert h.lib.ehss_shim_fault_output() == 1
    h.push("setpoint", h.setpoint(100_500, enable=0))            # re-arm
    assert h.task.fault == 0
    h.push("setpoint", h.setpoint(100_500, enable=1))
    cmd = h.command(h.period(100_000))
    assert cmd["Fault"] == 0 and cmd["UCmd"] != 0


def test_sensor_timeout_by_tick(h: Harness, bench_cfg: Config) -> None:
    h.push("setpoint", h.setpoint(100_500))
    h.command(h.period(100_000))
    for _ in range(bench_cfg.can.timeout_periods):
        h.lib.ehss_task_tick(h.task)
    assert h.task.fault == 0 and h.pop() == []
    h.lib.ehss_task_tick(h.task)
    out = h.pop()
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT
    assert h.command(out)["Fault"] == 1
    status = [d for i, d in out if i == h.codec.id("status")]
    assert h.codec.decode(h.codec.id("status"), status[0], scaling=False)["FaultCode"] == 4


def test_loop_fault_latches(h: Harness, bench_cfg: Config) -> None:
    h.push("setpoint", h.setpoint(100_500))
    margin = int(bench_cfg.controller.p1_margin_pa / bench_cfg.sensors.pressure.lsb_pa)
    cmd = h.command(h.period(100_000, p1=25000 + margin + 10, ps=25000))
    assert cmd["Fault"] == 1 and cmd["UCmd"] == 0 and h.task.fault == 3
    assert h.command(h.period(100_000))["Fault"] == 1      # latched


def test_status_every_period(h: Harness, bench_cfg: Config) -> None:
    every = round(bench_cfg.can.status.period_s / bench_cfg.controller.sample_period_s)
    h.push("setpoint", h.setpoint(100_000))
    n_status = 0
    for _ in range(every * 2):
        h.push("setpoint", h.setpoint(100_000))
        out = h.period(100_000)
        n_status += sum(1 for i, _ in out if i == h.codec.id("status"))
    assert n_status == 2


def test_other_ids_ignored(h: Harness) -> None:
    buf = h.ffi.from_buffer("uint8_t[]", bytes(8))
    h.lib.ehss_shim_push_rx(0x7FF, 8, buf)
    h.lib.ehss_task_poll(h.task)
    assert h.task.rx_ignored == 1 and h.task.rx_rejected == 0 and h.pop() == []


def test_lockstep_pair_waits_for_its_setpoint(h: Harness) -> None:
    """In lockstep a pair that overtakes its setpoint waits for it (same alive counter)."""
    h.task.lockstep = 1
    assert h.push("setpoint", h.codec.encode_raw(
        "setpoint", {"PositionRef": 100_000, "Enable": 1, "CompensatorOn": 1}, alive=0)) == []
    assert h.command(h.period(100_000))["UCmd"] == 0          # pair 0 with setpoint 0
    assert h.period(100_000) == []                            # pair 1 before setpoint 1
    assert h.task.have_pending == 1 and h.task.steps == 1
    out = h.push("setpoint", h.codec.encode_raw(
        "setpoint", {"PositionRef": 100_500, "Enable": 1, "CompensatorOn": 1}, alive=1))
    cmd = h.command(out)
    assert cmd["SensorAlive"] == 1 and cmd["UCmd"] > 0        # used setpoint 1, not 0
    assert h.task.steps == 2 and h.task.have_pending == 0


def _status(h: Harness, frames: list[tuple[int, bytes]]) -> dict[str, Any]:
    st = [d for i, d in frames if i == h.codec.id("status")]
    assert len(st) == 1, frames
    return h.codec.decode(h.codec.id("status"), st[0], scaling=False)


def test_sensor_timeout_before_the_first_pair(h: Harness, bench_cfg: Config) -> None:
    """No sensor pair at all after the first setpoint is a sensor timeout too."""
    for _ in range(3):
        h.lib.ehss_task_tick(h.task)              # nothing started: nothing goes stale
    h.push("setpoint", h.setpoint(100_500))
    for _ in range(bench_cfg.can.timeout_periods):
        h.lib.ehss_task_tick(h.task)
    assert h.task.fault == 0 and h.pop() == []
    h.lib.ehss_task_tick(h.task)
    out = h.pop()
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT and h.task.steps == 0
    assert h.command(out)["Fault"] == 1 and h.command(out)["UCmd"] == 0
    assert _status(h, out)["FaultCode"] == protocol.FAULT_SENSOR_TIMEOUT


def test_enable_0_does_not_rearm_while_sensors_are_missing(h: Harness,
                                                           bench_cfg: Config) -> None:
    n = bench_cfg.can.timeout_periods
    h.push("setpoint", h.setpoint(100_500))
    h.command(h.period(100_000))
    for _ in range(n + 1):
        h.lib.ehss_task_tick(h.task)
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT
    h.pop()
    h.push("setpoint", h.setpoint(100_500, enable=0))            # sensors still missing
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT
    assert h.lib.ehss_shim_fault_output() == 1
    h.push("setpoint", h.setpoint(100_500, enable=1))
    cmd = h.command(h.period(100_000))                            # sensors back: still latched
    assert cmd["Fault"] == 1 and cmd["UCmd"] == 0
    h.push("setpoint", h.setpoint(100_500, enable=0))            # now it re-arms
    assert h.task.fault == 0
    h.push("setpoint", h.setpoint(100_500, enable=1))
    assert h.command(h.period(100_000))["UCmd"] != 0
    for _ in range(n + 1):                                       # and fires again
        h.lib.ehss_task_tick(h.task)
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT and h.command(h.pop())["Fault"] == 1


def test_stale_sensor_pair_rejected_and_loop_not_run(h: Harness) -> None:
    """Counter 5 then 4 (one period old) is a jump of 14: rejected, no step on it."""
    h.push("setpoint", h.setpoint(100_500))
    h.alive = 5
    h.command(h.period(100_000))
    h.alive = 4
    assert h.period(100_000) == []
    assert h.task.steps == 1 and h.task.rx_rejected == 2 and h.task.rx_lost == 0
    h.alive = 6                                                   # the real next pair
    assert h.command(h.period(100_000))["SensorAlive"] == 6
    assert h.task.steps == 2 and h.task.rx_lost == 0


def test_far_counter_jump_rejected(h: Harness, bench_cfg: Config) -> None:
    h.push("setpoint", h.setpoint(100_500))
    h.command(h.period(100_000))                                  # counter 0
    h.alive = bench_cfg.can.max_delta_counter + 1                 # a step of max + 1
    assert h.period(100_000) == [] and h.task.steps == 1 and h.task.rx_rejected == 2
    assert h.command(h.period(100_000))["SensorAlive"] == h.alive - 1   # follows the jump
    assert h.task.steps == 2 and h.task.rx_lost == 0
    h.alive += bench_cfg.can.max_delta_counter - 1                # a step of max: frames lost
    assert h.command(h.period(100_000))["SensorAlive"] == h.alive - 1
    assert h.task.steps == 3 and h.task.rx_lost == 2 * (bench_cfg.can.max_delta_counter - 1)


def test_supply_loss_latches_6_and_commands_0(h: Harness, bench_cfg: Config) -> None:
    from ehss.codegen.dbc import supply_min_counts
    low = supply_min_counts(bench_cfg) - 1
    h.push("setpoint", h.setpoint(100_500, enable=0))
    assert h.command(h.period(100_000, ps=low))["Fault"] == 0     # disabled: no fault
    h.push("setpoint", h.setpoint(100_500))
    assert h.command(h.period(100_000, ps=low + 1))["UCmd"] != 0  # at the minimum: runs
    cmd = h.command(h.period(100_000, p1=0, ps=0))                # the pump stopped
    assert cmd["Fault"] == 1 and cmd["UCmd"] == 0
    assert h.task.fault == protocol.FAULT_SUPPLY_LOSS
    every = round(bench_cfg.can.status.period_s / bench_cfg.controller.sample_period_s)
    while True:
        out = h.period(100_000)
        if any(i == h.codec.id("status") for i, _ in out):
            break
        assert h.command(out)["Fault"] == 1 and h.task.steps <= every
    assert _status(h, out)["FaultCode"] == protocol.FAULT_SUPPLY_LOSS
    h.push("setpoint", h.setpoint(100_500, enable=0))             # re-arm with supply back
    h.push("setpoint", h.setpoint(100_500))
    assert h.command(h.period(100_000))["Fault"] == 0


def _lockstep_setpoint(h: Harness, alive: int, ref: int = 100_500) -> list[tuple[int, bytes]]:
    return h.push("setpoint", h.codec.encode_raw(
        "setpoint", {"PositionRef": ref, "Enable": 1, "CompensatorOn": 1}, alive=alive))


def test_lockstep_watchdog_fires_when_the_plant_stops(h: Harness, bench_cfg: Config) -> None:
    """In lockstep the host's setpoints are the clock: a plant that stops is a timeout."""
    n = bench_cfg.can.timeout_periods
    h.task.lockstep = 1
    for k in range(3 * n):                  # every peer alive: no fault, one command each
        assert _lockstep_setpoint(h, k % 15) == []
        h.lib.ehss_task_tick(h.task)        # does nothing in lockstep
        assert h.command(h.period(100_000))["Fault"] == 0
    assert h.task.fault == 0 and h.task.steps == 3 * n
    for j in range(n):                      # the plant stops; the host goes on
        assert _lockstep_setpoint(h, (3 * n + j) % 15) == []
    out = _lockstep_setpoint(h, (4 * n) % 15)
    assert h.task.fault == protocol.FAULT_SENSOR_TIMEOUT
    assert h.command(out)["Fault"] == 1 and _status(h, out)["FaultCode"] == 4


def test_lockstep_watchdog_fires_when_the_host_stops(h: Harness, bench_cfg: Config) -> None:
    n = bench_cfg.can.timeout_periods
    h.task.lockstep = 1
    _lockstep_setpoint(h, 0)
    assert h.command(h.period(100_000))["Fault"] == 0
    waited = 0
    while True:                             # pairs keep coming, setpoints do not
        out = h.period(100_000)
        if out:
            break
        waited += 1
        assert waited <= n + 1
    cmd = h.command(out)
    assert cmd["Fault"] == 1 and cmd["UCmd"] == 0
    assert h.task.fault == protocol.FAULT_SETPOINT_TIMEOUT
    assert h.command(h.period(100_000))["Fault"] == 1          # answered at once from now on


# -- the same watchdogs in the native node (firmware/linux/main.c, --stdio records) -----------

def _native(bench_cfg: Config, *args: str) -> subprocess.Popen[bytes]:
    exe = build_native_node(generated_dir(bench_cfg))
    return subprocess.Popen([str(exe), "--stdio", "--no-rt", *args], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _records(codec: protocol.Codec, key: str, frames: list[bytes]) -> bytes:
    return b"".join(REC.pack(codec.id(key), len(f), f) for f in frames)


def _frames(raw: bytes) -> list[tuple[int, bytes]]:
    out = []
    for i in range(0, len(raw) - len(raw) % REC.size, REC.size):
        fid, n, data = REC.unpack(raw[i:i + REC.size])
        out.append((fid, data[:n]))
    return out


def test_native_node_lockstep_watchdog_fires_when_the_plant_stops(h: Harness,
                                                                   bench_cfg: Config) -> None:
    n = bench_cfg.can.timeout_periods
    # the first setpoint starts the watchdog, each further one is a period
    sps = [h.codec.encode_raw("setpoint", {"PositionRef": 100_500, "Enable": 1}, alive=k % 15)
           for k in range(n + 2)]
    p = _native(bench_cfg, "--lockstep")
    out, err = p.communicate(_records(h.codec, "setpoint", sps[:-1]), timeout=30)
    assert p.returncode == 0 and _frames(out) == [], err        # n periods: no fault yet
    p = _native(bench_cfg, "--lockstep")
    out, err = p.communicate(_records(h.codec, "setpoint", sps), timeout=30)
    frames = _frames(out)
    assert h.command(frames)["Fault"] == 1 and _status(h, frames)["FaultCode"] == 4
    assert json.loads(err.decode().splitlines()[-1])["fault"] == 4


def test_native_node_sensor_timeout_before_the_first_pair(h: Harness,
                                                          bench_cfg: Config) -> None:
    """Free-running: a setpoint and then no sensor pair; the node's timer latches fault 4."""
    p = _native(bench_cfg)
    try:
        assert p.stdin is not None and p.stdout is not None
        p.stdin.write(_records(h.codec, "setpoint", [h.setpoint(100_500)]))
        p.stdin.flush()
        raw = b""
        deadline = time.monotonic() + 20.0
        while len(_frames(raw)) < 2 and time.monotonic() < deadline:
            ready, _, _ = select.select([p.stdout], [], [], 0.5)
            if ready:
                raw += os.read(p.stdout.fileno(), 4096)
        frames = _frames(raw)
        assert h.command(frames)["Fault"] == 1 and _status(h, frames)["FaultCode"] == 4
    finally:
        _, err = p.communicate(b"", timeout=30)
    assert json.loads(err.decode().splitlines()[-1])["fault"] == 4


def test_task_keeps_the_oil_temperature_of_the_pair_it_steps_on(h: Harness) -> None:
    """oil_temp_dc is OilTemp in 0.1 degC (raw - 400) of the last pair a step ran on; a pair
    rejected for an OilTemp out of range runs no step and leaves it as it was."""
    assert h.task.oil_temp_dc == 0
    h.push("setpoint", h.setpoint(100_500))
    h.command(h.period(100_000, oil=0))
    assert h.task.oil_temp_dc == -400                       # -40 degC
    h.command(h.period(100_000, oil=1900))
    assert h.task.oil_temp_dc == 1500                       # 150 degC
    h.command(h.period(100_000, oil=634))
    assert h.task.oil_temp_dc == 234 and h.task.steps == 3  # 23.4 degC
    s, p = h.sensors(100_000)
    sig = next(x for x in h.codec.specs["position"].signals if x.name == "OilTemp")
    bad = bytearray(p)
    field = ((1 << sig.length) - 1) << sig.start
    word = (int.from_bytes(bad, "little") & ~field) | (1901 << sig.start)   # 150.1 degC
    bad[:] = word.to_bytes(8, "little")
    e2e.e2e_protect(bad, h.codec.data_id("position"), bad[1] & 0x0F)
    assert h.push("sensor", s) == [] and h.push("position", bytes(bad)) == []
    assert h.task.rx_rejected == 1 and h.task.steps == 3 and h.task.oil_temp_dc == 234


def test_lockstep_parked_pair_steps_with_its_own_oil_temperature(h: Harness) -> None:
    h.task.lockstep = 1
    assert h.period(100_000, oil=700) == []                   # pair 0 before setpoint 0
    assert h.task.have_pending == 1 and h.task.oil_temp_dc == 0
    h.command(h.push("setpoint", h.codec.encode_raw(
        "setpoint", {"PositionRef": 100_000, "Enable": 1, "CompensatorOn": 1}, alive=0)))
    assert h.task.oil_temp_dc == 300 and h.task.steps == 1    # 30 degC, pair 0's
