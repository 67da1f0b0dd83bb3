"""Over real SocketCAN (vcan0, in the VM tier): each node in lockstep equals the simulation
without CAN, no frame is rejected or lost, the log decodes against the DBC, and can-utils
(cansend/candump) talks to the native node with our frames. The native plant with the native
node: lockstep equal to the simulation, and a real-time run that completes with its histogram
percentiles in summary.json (the VM is emulated: no timing is asserted). The CAN FD example
(vcan0 at mtu 72): both plants with both nodes in lockstep, equal to the simulation, every
frame on the bus CAN FD."""

from __future__ import annotations

import json
import shutil
import subprocess
import time

import numpy as np
import pytest

from ehss.codegen import dbc, e2e, protocol
from ehss.codegen.qformat import Q15_ONE
from ehss.config.resources import example_config
from ehss.config import load
from ehss.hil.rig import hil_run as hil
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.codegen.cache import generated_dir
from ehss.hil.rig.controller_nodes import build_native_node

from .conftest import BUS, IFACE, need_vcan

CONFIG = example_config()

pytestmark = pytest.mark.vcan


@pytest.fixture(scope="module", autouse=True)
def _vcan_is_there():
    need_vcan()


@pytest.fixture(scope="module")
def cfg():
    return load(CONFIG)


@pytest.fixture(scope="module")
def reference(cfg, short):
    return simulate(cfg, short, controller="fixed", compensator=True)


@pytest.mark.parametrize("node", ["python", "native"])
def test_lockstep_over_vcan_equals_simulation(cfg, short, reference, node, tmp_path):
    r = hil.run_hil(cfg, short, bus=BUS, node=node, compensator=True, out_dir=tmp_path)
    s = r.record.summary
    ref = reference.summary["max_abs_error_mm"]
    assert s["bus"] == BUS and s["node"] == node
    assert abs(s["max_abs_error_mm"] - ref) <= 0.01 * ref
    assert np.array_equal(r.record.columns["u_cmd"], reference.columns["u_cmd"])
    assert s["frames_rejected"] == 0
    assert s["frames_sent"] == s["frames_received"] + s["frames_rejected"]
    # the candump log decodes against the generated DBC and holds every command
    db = dbc.load_dbc_file(generated_dir(cfg) / "ehss.dbc")
    import can as pycan
    cmds = [db.decode_message(m.arbitration_id, m.data, scaling=False)["UCmd"]
            for m in pycan.LogReader(str(r.log_path)) if m.arbitration_id == cfg.can.command.id]
    n = len(r.record.columns["u_cmd"])
    assert np.array_equal(np.asarray(cmds[-n:]) / Q15_ONE, r.record.columns["u_cmd"])
    # SocketCAN calls every frame of this host sent; the log gives the host's directions
    dirs = {(m.arbitration_id, m.is_rx) for m in pycan.LogReader(str(r.log_path))}
    assert {rx for fid, rx in dirs if fid == cfg.can.setpoint.id} == {False}
    assert {rx for fid, rx in dirs if fid != cfg.can.setpoint.id} == {True}


def test_native_plant_lockstep_over_vcan_equals_simulation(reference, ehss_native_lockstep):
    s = ehss_native_lockstep.record.summary
    assert s["plant"] == "native" and s["frames_rejected"] == 0
    assert s["frames_sent"] == s["frames_received"]
    assert np.array_equal(ehss_native_lockstep.record.columns["u_cmd"],
                          reference.columns["u_cmd"])


def test_native_plant_realtime_over_vcan_writes_histograms(cfg, short, tmp_path):
    """Native plant and native node over vcan0 in real time (raw CAN sockets both): the run
    completes and summary.json holds the percentiles of the plant's histograms."""
    (r,) = hil.run_many(cfg, short, (True,), bus=BUS, node="native", plant="native",
                        mode="realtime", out_dir=tmp_path, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    T = cfg.controller.sample_period_s
    periods = round(short.settle_s / T) + round(short.duration_s / T) + 1
    assert s["mode"] == "realtime" and s["plant"] == "native" and s["bus"] == BUS
    assert s["steps"] + s["overruns"] == periods
    for key in ("latency_us", "wakeup_late_us"):
        vals = [s[f"{key}_{q}"] for q in ("p50", "p99", "p99_9", "max")]
        assert all(isinstance(v, float) for v in vals), (key, vals)
        assert vals == sorted(vals)
    assert s["plant_rt"]["sched"] in ("fifo", "other")
    assert r.plant["commands_accepted"] > 0 and r.plant["tx_failed"] == 0


def _hexframe(fid: int, data: bytes) -> str:
    return f"{fid:03X}#{data.hex().upper()}"


def test_can_utils_talk_to_native_node(cfg, tmp_path):
    """cansend a setpoint and a sensor pair; candump captures the node's command; the capture
    decodes against our DBC and carries a valid E2E CRC and the answered sensor counter."""
    for tool in ("cansend", "candump"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} not installed (Debian's can-utils; `make test` installs it)")
    gen = generated_dir(cfg)
    exe = build_native_node(gen)
    codec = protocol.Codec(cfg)
    # lockstep: the pair is used with the setpoint of the same alive counter (7 here)
    node = subprocess.Popen([str(exe), "--can", IFACE, "--lockstep"], stderr=subprocess.PIPE,
                            text=True)
    cap = tmp_path / "candump.log"
    dump = subprocess.Popen(["candump", "-L", "-n", "1",
                             f"{IFACE},{cfg.can.command.id:03X}:7FF"], stdout=cap.open("w"))
    try:
        assert "ready" in (node.stderr.readline() if node.stderr else "")
        time.sleep(0.5)
        x = cfg.sensors.position
        ref = int(0.1005 / x.lsb_m)
        pos = int(0.1 / x.lsb_m)
        frames = [
            (cfg.can.setpoint.id, codec.encode_raw("setpoint", {"PositionRef": ref, "Enable": 1,
                                                                "CompensatorOn": 1}, alive=7)),
            (cfg.can.sensor.id, codec.encode_raw("sensor", {"P_1": 15000, "P_2": 10000,
                                                            "P_S": 25000}, alive=7)),
            (codec.id("position"), codec.encode_raw("position", {"Position": pos, "P_R": 0},
                                                    alive=7)),
        ]
        for fid, data in frames:
            subprocess.run(["cansend", IFACE, _hexframe(fid, data)], check=True)
        try:
            dump.wait(timeout=30)          # -n 1: candump exits after the first command
        except subprocess.TimeoutExpired:
            pass
    finally:
        if dump.poll() is None:
            dump.terminate()
            dump.wait(timeout=10)
        node.terminate()
        node.wait(timeout=10)
    lines = [ln for ln in cap.read_text().splitlines() if ln.strip()]
    assert lines, "candump captured no command"
    # candump -L: "(time) vcan0 111#HEX"
    fid_s, hexdata = lines[0].split()[2].split("#")
    data = bytes.fromhex(hexdata)
    db = dbc.load_dbc_file(gen / "ehss.dbc")
    dec = db.decode_message(int(fid_s, 16), data, scaling=False, decode_choices=False)
    assert protocol.E2EReceiver(cfg.can.command.data_id).check(data) == e2e.E2E_OK
    assert dec["SensorAlive"] == 7 and dec["Fault"] == 0
    assert dec["UCmd"] > 0 and dec["UDemand"] > 0      # reference ahead of position: extend


def test_a_frame_fault_and_a_dead_peer_over_vcan(cfg, short, tmp_path):
    """The fault campaign's subset for the VM, in lockstep over vcan0 with the native node: a
    flood of bad sensor frames (bad CRC, one byte short) changes no command and each is
    rejected; the node killed mid-run ends the run with its partial record, the simulation's
    so far, and the death among the faults. Both logs hold every frame the run sent."""
    from ehss.hil.rig.fault_campaign import log_counts
    from ehss.hil.rig.inject import FLOOD_FRAMES
    from ehss.hil.native.plant_faults import Injection
    from ehss.hil.rig.plant_on_bus import PeerLost

    ids = {k: getattr(cfg.can, k).id for k in ("sensor", "position", "setpoint", "command",
                                               "status")}
    short = short.with_(periods=0.05)      # 301 periods in all: Python in the VM is slow
    reference = simulate(cfg, short, controller="fixed", compensator=True)
    r = hil.run_hil(cfg, short, bus=BUS, node="native", compensator=True,
                    out_dir=tmp_path / "flood", inject=(Injection("flood-bad", 250),))
    s = r.record.summary
    assert np.array_equal(r.record.columns["u_cmd"], reference.columns["u_cmd"])
    assert s["complete"] and s["faults"] == []
    assert s["frames_bad_sent"] == FLOOD_FRAMES == s["controller_rejected"]
    assert log_counts(r, ids) == (True, "")

    with pytest.raises(PeerLost, match="controller killed at period 260") as ei:
        hil.run_hil(cfg, short, bus=BUS, node="native", compensator=True,
                    out_dir=tmp_path / "death", inject=(Injection("controller-death", 260),))
    r = ei.value.result
    s = r.record.summary
    n_settle = round(short.settle_s / cfg.controller.sample_period_s)
    assert not s["complete"] and s["periods_recorded"] == 260 - n_settle
    assert np.array_equal(r.record.columns["u_cmd"],
                          reference.columns["u_cmd"][:260 - n_settle])
    assert any(f["node"] == "controller" and f["name"].startswith("died") for f in s["faults"])
    assert log_counts(r, ids) == (True, "")


FD_CONFIG = example_config("fast-0.5ms.toml")


@pytest.fixture(scope="module")
def fd_cfg():
    return load(FD_CONFIG)


@pytest.fixture(scope="module")
def fd_short(fd_cfg):
    return scenarios.load("sine-heavy-load", fd_cfg.cylinder.stroke).with_(periods=0.1,
                                                                          settle_s=0.05)


@pytest.mark.parametrize("plant,node", [("python", "python"), ("python", "native"),
                                        ("native", "python"), ("native", "native")])
def test_fd_lockstep_over_vcan_equals_simulation(fd_cfg, fd_short, plant, node, tmp_path):
    import can as pycan
    with open(f"/sys/class/net/{IFACE}/mtu") as fh:
        assert fh.read().strip() == "72", "the VM creates the interface at the CAN FD mtu"
    reference = simulate(fd_cfg, fd_short, controller="fixed", compensator=True)
    r = hil.run_hil(fd_cfg, fd_short, bus=BUS, node=node, plant=plant, compensator=True,
                    out_dir=tmp_path)
    s = r.record.summary
    assert s["bus"] == f"{BUS},fd=true" and s["frames_rejected"] == 0
    assert s["frames_sent"] == s["frames_received"]
    assert np.array_equal(r.record.columns["u_cmd"], reference.columns["u_cmd"])
    msgs = list(pycan.LogReader(str(r.log_path)))
    assert msgs and all(m.is_fd and m.bitrate_switch for m in msgs)
    assert {len(m.data) for m in msgs if m.arbitration_id == fd_cfg.can.sensor.id} == {16}
