"""The plant as a CAN peer that never trusts the bus (ehss.hil.native.plant_faults, plant_node,
hil/plant_*.c): each injected fault on the wire as documented, in lockstep bit for bit the same
from the Python and the native plant; the valve's command timeout to its fail-safe opening;
rejected frames counted by reason and a flood that loses no good frame; SIGTERM ends a plant
process with its result. A scripted controller on python-can's virtual bus drives the plant in
this process (the native plant bridged through stdin/stdout, as in a run)."""

from __future__ import annotations

import dataclasses
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import can as pycan
import pytest

from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.codegen.e2e import (E2E_BAD_CRC, E2E_BAD_LENGTH, E2E_BAD_RANGE, E2E_OK, E2E_REPEATED,
                              e2e_protect, next_alive)
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec
from ehss.config.resources import package_dir
from ehss.hil.native import build as native_build, params_file
from ehss.hil.sim import scenarios
from ehss.hil.rig.can_bus import open_bus, parse_bus
from ehss.hil.sim.plant import XV, Plant
from ehss.hil.rig.controller_nodes import make_node
from ehss.hil.native.plant_faults import (PLANT_FAULT_KINDS, REJECT_REASONS, Injection, check_for,
                                   cli_arg, from_spec, unanswered)
from ehss.hil.rig.plant_peer import PlantPeer

from .conftest import missing_tool

PLANTS = ("python", "native")
TIMEOUT_PERIODS = 3
FAILSAFE = -0.25
U = 3277                 # the scripted controller's command, Q15 (about 0.1)
P = 5                    # the period every fault is injected at


@pytest.fixture(scope="module")
def cfg(bench_cfg: Config) -> Config:
    return dataclasses.replace(bench_cfg, plant=dataclasses.replace(
        bench_cfg.plant, command_timeout_periods=TIMEOUT_PERIODS, failsafe_opening=FAILSAFE))


@pytest.fixture(scope="module")
def sc(cfg: Config) -> scenarios.Scenario:
    return scenarios.load("sine-heavy-load", cfg.cylinder.stroke)


class Controller:
    """A scripted controller and host on the plant's bus: setpoints out, the sensor pair in,
    checked as the control task checks it, and a command for every pair it accepts."""

    def __init__(self, cfg: Config, channel: str) -> None:
        self.codec = Codec(cfg)
        self.ids = {k: self.codec.id(k) for k in ("sensor", "position", "setpoint", "command")}
        self.bus = open_bus(parse_bus(f"virtual:{channel}"))
        self.rx = {k: self.codec.receiver(k) for k in ("sensor", "position")}

    def send(self, key: str, data: bytes) -> None:
        self.bus.send(pycan.Message(arbitration_id=self.ids[key], data=data,
                                    is_extended_id=False))

    def setpoint(self, alive: int) -> None:
        self.send("setpoint", self.codec.encode_raw(
            "setpoint", {"PositionRef": 100_000, "Enable": 1, "CompensatorOn": 1}, alive=alive))

    def command(self, answers: int) -> None:
        self.send("command", self.codec.encode_raw(
            "command", {"UCmd": U, "UDemand": U, "SensorAlive": answers}))

    def pair(self, timeout: float = 5.0) -> dict[str, bytes]:
        got: dict[str, bytes] = {}
        deadline = time.monotonic() + timeout
        while len(got) < 2 and time.monotonic() < deadline:
            m = self.bus.recv(0.05)
            for key in ("sensor", "position"):
                if m is not None and m.arbitration_id == self.ids[key]:
                    got[key] = bytes(m.data)
        return got

    def check(self, got: dict[str, bytes]) -> tuple[int, int]:
        """The E2E results of the pair (sensor, position); a command goes out if both pass."""
        codes = tuple(self.codec.receive(k, self.rx[k], got[k])[0] for k in ("sensor", "position"))
        if codes == (E2E_OK, E2E_OK) and got["sensor"][1] & 0x0F == got["position"][1] & 0x0F:
            self.command(got["sensor"][1] & 0x0F)
        return codes[0], codes[1]


def lockstep(cfg: Config, sc: scenarios.Scenario, plant: str, inject: tuple[Injection, ...],
             n: int, tmp_path: Path, name: str, *, stop_at: int | None = None,
             peer_timeout_s: float = 5.0) -> tuple[list[Any], dict[str, Any]]:
    """n lockstep periods against the scripted controller, which numbers its setpoints as the
    plant numbers its pairs (with the counter jumps injected) and does not wait for a pair the
    plant sends none of (sensor stall); it falls silent from period ``stop_at`` on. The frames
    of each period and the plant's result."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    ctl = Controller(cfg, f"{name}-{plant}")
    try:
        peer = PlantPeer(cfg, sc, parse_bus(f"virtual:{name}-{plant}"), "lockstep", n, 0.0,
                         peer_timeout_s, tmp_path, plant=plant, inject=inject)
    except BaseException:
        ctl.bus.shutdown()
        raise
    stall = min((i.period for i in inject if i.kind == "sensor-stall"), default=None)
    frames: list[Any] = []
    a = 0
    try:
        for k in range(n if stop_at is None else stop_at):
            a = (a + 5 * sum(1 for i in inject if i.kind == "counter-jump" and i.period == k)) % 15
            ctl.setpoint(a)
            if stall is not None and k >= stall:
                frames.append(None)
            else:
                got = ctl.pair()
                assert len(got) == 2, f"period {k}: no sensor pair from the {plant} plant"
                frames.append((got, ctl.check(got)))
            a = next_alive(a)
        res = peer.finish(timeout=30.0)
    finally:
        peer.kill()
        ctl.bus.shutdown()
    return frames, res


@pytest.mark.parametrize("kind", PLANT_FAULT_KINDS)
def test_each_fault_in_lockstep_on_the_wire_and_the_same_from_both_plants(
        cfg: Config, sc: scenarios.Scenario, kind: str, tmp_path: Path) -> None:
    n = 14
    inject = (Injection(kind, P),)
    runs = {plant: lockstep(cfg, sc, plant, inject, n, tmp_path / plant, f"lk-{kind}")
            for plant in PLANTS}
    (pf, pr), (nf, nr) = runs["python"], runs["native"]
    assert pf == nf                        # every frame byte and every E2E verdict
    assert pr["state"] == nr["state"]      # the plant bit for bit
    for key in ("steps", "periods_without_command", "command_timeouts", "failsafe_since_period",
                "failsafe_periods", "injections_applied", "rejected_by_reason",
                "commands_accepted", "commands_lost", "setpoints_accepted", "error"):
        assert pr[key] == nr[key], key
    res, frames = pr, pf
    assert res["error"] is None and res["steps"] == n and res["terminated"] is False
    assert res["injections_applied"] == [{"kind": kind, "period": P}]
    ok = [k for k, f in enumerate(frames) if f is not None and f[1] == (E2E_OK, E2E_OK)]
    refused = unanswered(cfg, inject, n)     # the plant's own view of the controller's checks
    assert ok == [k for k in range(n) if k not in refused]
    assert res["periods_without_command"] == len(refused)
    assert res["commands_accepted"] == len(ok)
    before, at = frames[P - 1], frames[P]
    if kind == "sensor-stall":
        assert frames[P:] == [None] * (n - P) and refused == list(range(P, n))
        assert res["command_timeouts"] == 1
        assert res["failsafe_since_period"] == P + TIMEOUT_PERIODS - 1
        assert res["failsafe_periods"] == n - P - TIMEOUT_PERIODS + 1
        return
    assert at is not None
    sensor, position = at[0]["sensor"], at[0]["position"]
    expect = {"bad-crc": (E2E_BAD_CRC, E2E_OK), "short-frame": (E2E_BAD_LENGTH, E2E_OK),
              "out-of-range": (E2E_BAD_RANGE, E2E_OK), "repeated-counter":
              (E2E_REPEATED, E2E_REPEATED), "stale-frame": (E2E_REPEATED, E2E_REPEATED),
              "supply-loss": (E2E_OK, E2E_OK)}
    if kind in expect:
        assert at[1] == expect[kind]
        assert refused == ([] if kind == "supply-loss" else [P])
    else:   # counter-jump: refused or not as the config's largest accepted counter step says
        assert refused == ([] if at[1] == (E2E_OK, E2E_OK) else [P])
    assert res["command_timeouts"] == 0 and res["failsafe_since_period"] is None
    if kind == "short-frame":
        assert len(sensor) == 7
    if kind == "repeated-counter":
        assert sensor[1] & 0x0F == position[1] & 0x0F == before[0]["sensor"][1] & 0x0F
    if kind == "stale-frame":
        assert at[0] == before[0]
    if kind == "counter-jump":
        assert sensor[1] & 0x0F == ((before[0]["sensor"][1] & 0x0F) + 6) % 15
        assert frames[P + 1][1] == (E2E_OK, E2E_OK)       # followed again from the next pair
    if kind == "supply-loss":
        codec = Codec(cfg)
        ps = [codec.decode(codec.id("sensor"), f[0]["sensor"], scaling=False)["P_S"]
              for f in frames]
        pr_raw = codec.decode(codec.id("position"), at[0]["position"], scaling=False)["P_R"]
        assert ps[P:] == [pr_raw] * (n - P) and min(ps[:P]) > pr_raw


@pytest.mark.parametrize("kind", PLANT_FAULT_KINDS)
def test_the_control_task_answers_every_pair_but_the_faulted_ones(
        cfg: Config, sc: scenarios.Scenario, kind: str, tmp_path: Path) -> None:
    """With the real control task (the Python controller node in lockstep) in place of the
    scripted one: it rejects what the plant faulted and answers every other pair, so a host that
    numbers its setpoints as the plant does and does not wait for the commands that
    unanswered says will not come runs through; the plant reports the periods without a
    command and, after the stall, its fail-safe."""
    n = 20
    inject = (Injection(kind, P),)
    spec = parse_bus(f"virtual:task-{kind}")
    codec = Codec(cfg)
    ids = {k: codec.id(k) for k in ("sensor", "position", "setpoint", "command")}
    bus = open_bus(spec)
    ctrl = make_node("python", cfg, generated_dir(cfg), spec, compensator=True, lockstep=True)
    ctrl.start()
    peer = PlantPeer(cfg, sc, spec, "lockstep", n, 0.0, 5.0, tmp_path, inject=inject)
    stall = P if kind == "sensor-stall" else n
    refused = unanswered(cfg, inject, n)
    commands = 0
    a = 0
    try:
        for k in range(n):
            a = (a + (5 if kind == "counter-jump" and k == P else 0)) % 15
            bus.send(pycan.Message(arbitration_id=ids["setpoint"], data=codec.encode_raw(
                "setpoint", {"PositionRef": 100_000, "Enable": 1, "CompensatorOn": 1},
                alive=a), is_extended_id=False))
            want = ({"sensor", "position"} if k < stall else set()) | (
                {"command"} if k not in refused else set())
            got: set[str] = set()
            while not want <= got:
                m = bus.recv(5.0)
                assert m is not None, f"period {k}: no {want - got}"
                got |= {key for key in ("sensor", "position", "command")
                        if m.arbitration_id == ids[key]}
                commands += m.arbitration_id == ids["command"]
            a = next_alive(a)
        res = peer.finish(timeout=30.0)
    finally:
        peer.kill()
        node = ctrl.stop()
        bus.shutdown()
    assert res["error"] is None and res["steps"] == n
    assert commands == res["commands_accepted"] == n - len(refused)
    assert res["periods_without_command"] == len(refused)
    if kind in ("bad-crc", "short-frame", "out-of-range"):
        assert refused == [P] and node["rx_rejected"] == 1
    if kind in ("repeated-counter", "stale-frame"):
        assert refused == [P] and node["rx_rejected"] == 2
    if kind == "supply-loss":
        assert refused == []
    assert res["failsafe_since_period"] == (P + TIMEOUT_PERIODS - 1 if kind == "sensor-stall"
                                            else None)


@pytest.mark.parametrize("plant", PLANTS)
def test_a_silent_peer_in_lockstep_ends_with_the_valve_at_its_failsafe_opening(
        cfg: Config, sc: scenarios.Scenario, plant: str, tmp_path: Path) -> None:
    """The controller falls silent at period 8: after the peer timeout the plant simulates that
    silence (0.3 s, 300 periods) without a command, its valve going to the fail-safe opening
    after the command timeout, and ends with a lost peer that says so."""
    frames, res = lockstep(cfg, sc, plant, (), 1000, tmp_path, "lk-silent", stop_at=8,
                           peer_timeout_s=0.3)
    assert len(frames) == 8
    assert res["steps"] == 8 and "peer lost" in res["error"] and "fail-safe" in res["error"]
    T = cfg.controller.sample_period_s
    assert res["silence_periods"] == int(0.3 / T)
    assert res["failsafe_since_period"] == 8 + TIMEOUT_PERIODS - 1
    assert res["command_timeouts"] == 1
    assert res["failsafe_periods"] == res["silence_periods"] - TIMEOUT_PERIODS + 1
    xv = res["state"][XV] / Plant(cfg).params.L
    assert abs(xv - FAILSAFE) < 1e-3, xv                  # the spool settled there


def test_the_silent_peer_leaves_both_plants_in_the_same_state(
        cfg: Config, sc: scenarios.Scenario, tmp_path: Path) -> None:
    states = [lockstep(cfg, sc, plant, (), 600, tmp_path / plant, "lk-silent-eq", stop_at=4,
                       peer_timeout_s=0.2)[1]["state"] for plant in PLANTS]
    assert states[0] == states[1]


@pytest.mark.parametrize("plant", PLANTS)
def test_a_flood_of_bad_and_foreign_frames_loses_no_good_frame(
        cfg: Config, sc: scenarios.Scenario, plant: str, tmp_path: Path) -> None:
    """Between the sensor pair and its command, 40 frames of each bad kind: commands with a bad
    CRC, a wrong length, a value out of range, a stale counter; setpoints with a bad CRC;
    foreign identifiers. Each is rejected and counted by reason, none enters the plant's store
    of waiting frames, and the good command after them is taken."""
    n, burst = 6, 40
    ctl = Controller(cfg, f"flood-{plant}")
    codec = ctl.codec
    peer = PlantPeer(cfg, sc, parse_bus(f"virtual:flood-{plant}"), "lockstep", n, 0.0, 5.0,
                     tmp_path, plant=plant)
    try:
        for k in range(n):
            ctl.setpoint(k)
            got = ctl.pair()
            assert len(got) == 2
            if k == 2:
                good = codec.encode_raw("command", {"UCmd": U, "SensorAlive": k}, alive=14)
                bad_crc = bytes([good[0] ^ 0x5A]) + good[1:]
                word = int.from_bytes(good, "little")
                sig = next(s for s in codec.specs["command"].signals if s.name == "SensorAlive")
                high = word | (0xF << sig.start)            # SensorAlive 15: out of range
                bad_range = bytes(e2e_protect(bytearray(high.to_bytes(8, "little")),
                                              codec.data_id("command"), 13))
                sp = codec.encode_raw("setpoint", {"PositionRef": 1}, alive=k + 1)
                for _ in range(burst):
                    ctl.send("command", bad_crc)
                    ctl.send("command", good[:5])
                    ctl.send("command", bad_range)
                    ctl.send("setpoint", bytes([sp[0] ^ 0x01]) + sp[1:])
                    ctl.bus.send(pycan.Message(arbitration_id=0x7A5, data=b"\x00" * 8,
                                               is_extended_id=False))
            ctl.check(got)
        res = peer.finish(timeout=30.0)
    finally:
        peer.kill()
        ctl.bus.shutdown()
    assert res["error"] is None and res["steps"] == n
    assert res["commands_accepted"] == n and res["pending_dropped"] == 0
    rj = res["rejected_by_reason"]
    assert set(rj) == set(REJECT_REASONS)
    assert rj["crc"] == 2 * burst and rj["length"] == burst and rj["range"] == burst
    # the native plant's bridge (and on SocketCAN the kernel's filter) never hands it
    # foreign identifiers
    assert rj["unknown_id"] == (burst if plant == "python" else 0)
    assert res["commands_rejected"] == 3 * burst
    assert res["periods_without_command"] == 0


@pytest.mark.parametrize("plant", PLANTS)
def test_lockstep_pairs_setpoints_by_counter_and_bounds_their_store(
        cfg: Config, sc: scenarios.Scenario, plant: str, tmp_path: Path) -> None:
    """While the plant waits for command 0: 20 valid setpoints of the next periods (kept for
    their own period, the store bounded: beyond 16 the oldest are dropped and counted), this
    period's setpoint again and an older one (stale: refused as "sequence"), then the next
    period's. The plant takes the setpoint of its own counter in each period."""
    n = 3
    ctl = Controller(cfg, f"store-{plant}")
    try:
        peer = PlantPeer(cfg, sc, parse_bus(f"virtual:store-{plant}"), "lockstep", n, 0.0, 5.0,
                         tmp_path, plant=plant)
    except BaseException:
        ctl.bus.shutdown()
        raise
    try:
        ctl.setpoint(0)
        got = ctl.pair()
        for i in range(20):
            ctl.setpoint(2 + i % 6)          # 2..7 periods ahead
        ctl.setpoint(0)                      # this period's again
        ctl.setpoint(10)                     # five periods behind
        ctl.setpoint(1)                      # the next period's, after them all
        ctl.check(got)
        for _ in range(2):                   # periods 1 and 2 run on setpoints from the store
            got = ctl.pair()
            assert len(got) == 2
            ctl.check(got)
        res = peer.finish(timeout=30.0)
    finally:
        peer.kill()
        ctl.bus.shutdown()
    assert res["error"] is None and res["steps"] == n, res["error"]
    assert res["pending_dropped"] == 21 - 16
    assert res["rejected_by_reason"]["sequence"] == 2
    assert res["setpoints_accepted"] == n and res["commands_accepted"] == n


@pytest.mark.parametrize("plant", PLANTS)
def test_every_fault_in_real_time(cfg: Config, sc: scenarios.Scenario, plant: str,
                                  tmp_path: Path) -> None:
    """One real-time run with every kind, 20 periods apart, the controller answering each pair
    it accepts: each fault on the wire, in order (a native plant that woke too late skips a
    period, so they are found by what they are, not by their index), then the sensor stall and
    the valve's fail-safe after the command timeout."""
    kinds = [k for k in PLANT_FAULT_KINDS if k != "sensor-stall"] + ["sensor-stall"]
    inject = tuple(Injection(k, 20 + 20 * i) for i, k in enumerate(kinds))
    T = cfg.controller.sample_period_s
    periods = inject[-1].period + 60
    codec = Codec(cfg)
    ctl = Controller(cfg, f"rt-{plant}")
    try:
        peer = PlantPeer(cfg, sc, parse_bus(f"virtual:rt-{plant}"), "realtime", 0, periods * T,
                         5.0, tmp_path, plant=plant, inject=inject)
    except BaseException:
        ctl.bus.shutdown()
        raise
    seen: list[tuple[dict[str, bytes], tuple[int, int]]] = []
    try:
        while got := ctl.pair(timeout=1.0):      # until the stall
            assert len(got) == 2, got
            seen.append((got, ctl.check(got)))
        res = peer.finish(timeout=30.0)
    finally:
        peer.kill()
        ctl.bus.shutdown()
    assert res["error"] is None, res["error"]
    events, supply = [], None
    for (prev, _), (got, codes) in zip(seen, seen[1:]):
        step = ((got["sensor"][1] & 0x0F) - (prev["sensor"][1] & 0x0F)) % 15
        if codes == (E2E_REPEATED, E2E_REPEATED):
            events.append("stale-frame" if got == prev else "repeated-counter")
        elif step == 6:                 # accepted or not as the config's counter rules say
            events.append("counter-jump")
        elif codes[0] != E2E_OK:
            events.append({E2E_BAD_CRC: "bad-crc", E2E_BAD_LENGTH: "short-frame",
                           E2E_BAD_RANGE: "out-of-range"}[codes[0]])
        if codes[0] == E2E_OK:
            ps = codec.decode(codec.id("sensor"), got["sensor"], scaling=False)["P_S"]
            if supply is not None and ps < supply:
                events.append("supply-loss")
            supply = ps
    assert events == kinds[:-1]
    applied = {d["kind"]: d["period"] for d in res["injections_applied"]}
    assert sorted(applied) == sorted(kinds)
    assert all(applied[i.kind] >= i.period for i in inject)   # a skipped period's: the next
    # the stall's 60 periods: the command timeout, then the spool settles at the fail-safe
    assert res["command_timeouts"] >= 1 and res["failsafe_periods"] >= 1
    assert abs(res["state"][XV] / Plant(cfg).params.L - FAILSAFE) < 1e-2


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
@pytest.mark.parametrize("plant", PLANTS)
def test_a_signal_ends_a_plant_process_with_its_result(cfg: Config, sc: scenarios.Scenario,
                                                       plant: str, sig: signal.Signals,
                                                       tmp_path: Path) -> None:
    """A plant waiting in lockstep (nobody sends it a setpoint) gets SIGTERM or SIGINT: it ends
    at once, writes its result with "terminated": true and closes its bus."""
    bus = (f"udp_multicast:239.74.163.{11 + int(sig)}" if plant == "python"
           else f"virtual:signal-{int(sig)}")
    try:
        peer = PlantPeer(cfg, sc, parse_bus(bus), "lockstep", 100, 0.0, 600.0, tmp_path,
                         plant=plant)
    except EhssError as e:
        if "cannot open" in str(e):
            missing_tool(f"no multicast here: {e}")
        raise
    proc = peer.proc if plant == "python" else peer.native.proc   # type: ignore[union-attr]
    assert proc is not None
    time.sleep(0.3)
    proc.send_signal(sig)
    proc.wait(timeout=30.0)                 # at once, not after the 600 s peer timeout
    res = peer.finish(timeout=5.0)
    assert proc.returncode == 5, (proc.returncode, res)
    assert res["terminated"] is True and res["steps"] == 0
    assert "stopped" in res["error"]


def test_injections_are_checked() -> None:
    assert from_spec([{"kind": "bad-crc", "period": 3}]) == (Injection("bad-crc", 3),)
    for bad in ({"kind": "melt", "period": 3}, {"kind": "bad-crc", "period": -1},
                {"kind": "bad-crc", "period": 2.5}, {"kind": "bad-crc", "period": True},
                {"kind": "stale-frame", "period": 0}, {"kind": "bad-crc"},
                {"kind": "bad-crc", "period": 1, "extra": 0}):
        with pytest.raises(EhssError) as e:
            from_spec([bad])
        assert "\n" not in str(e.value) and "allowed" in str(e.value)
    assert cli_arg((Injection("bad-crc", 3), Injection("supply-loss", 40))) == (
        "bad-crc@3,supply-loss@40")


def test_out_of_range_needs_room_in_the_p_s_field(bench_cfg: Config, alt_cfg: Config,
                                                  tmp_path: Path) -> None:
    """alt-21mpa's 12-bit pressure field holds 0..4095, all of it the declared range: the
    fault cannot be made, and both the Python side and the executable say so."""
    check_for(bench_cfg, (Injection("out-of-range", 3),))
    with pytest.raises(EhssError, match="fills its 12 bits"):
        check_for(alt_cfg, (Injection("out-of-range", 3),))
    r = run_exe(alt_cfg, ["--inject", "out-of-range@3"], tmp_path)
    assert r.returncode == 2 and "fills its 12 bits" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert run_exe(bench_cfg, ["--inject", "out-of-range@3"], tmp_path).returncode == 0


def run_exe(cfg: Config, args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """The native plant on no bus for 5 real-time periods with ``args``."""
    exe = native_build.build_native_plant(generated_dir(cfg))
    params = tmp_path / "p.txt"
    params.write_text(params_file.params_text(cfg, None, mode="realtime", periods=5,
                                               peer_timeout_s=0.0))
    (tmp_path / "r").unlink(missing_ok=True)
    return subprocess.run([str(exe), "--params", str(params), "--result", str(tmp_path / "r"),
                           "--no-bus", "--no-rt", *args], capture_output=True, text=True,
                          timeout=30)


def test_native_kinds_are_the_python_kinds() -> None:
    src = (package_dir("ehss.hil.native") / "plant_faults.c").read_text()
    body = src[src.index("kind_names[PF_KINDS] = {"):]
    assert tuple(re.findall(r'"([a-z-]+)"', body[:body.index("};")])) == PLANT_FAULT_KINDS


@pytest.mark.parametrize("value", ["melt@3", "bad-crc", "bad-crc@", "bad-crc@-1", "bad-crc@3x",
                                   "stale-frame@0", "bad-crc@3,", "bad-crc@99999999999",
                                   ",".join(["bad-crc@1"] * 65)])
def test_native_plant_refuses_a_bad_inject_with_one_line(bench_cfg: Config, value: str,
                                                         tmp_path: Path) -> None:
    r = run_exe(bench_cfg, ["--inject", value], tmp_path)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--inject" in lines[0] and "allowed" in lines[0], r.stderr
    assert not (tmp_path / "r").exists()

