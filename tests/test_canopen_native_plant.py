"""The native plant in a CANopen run (``can.profile = "cia408"``, hil/native/plant_canopen.c):
in lockstep with the CANopen node (python or native) and a lean master on python-can's virtual
bus, it sends the device's sensor PDOs (RPDO2, RPDO3 as the generated dictionary boots them)
and takes the valve command from TPDO1, one period per SYNC. Checked against the Python plant
and the generated loop: every sensor PDO is the Python plant's measurement packed by
:func:`~ehss.hil.native.plant_pdos.sensor_pdo`, every valve command is the loop's on those
counts, and the final state is the Python plant's bit for bit. Also: the layout it is given,
and the mappings and modes it refuses."""

from __future__ import annotations

import dataclasses
import struct
import subprocess
import time
from pathlib import Path

import can
import canopen
import pytest

from ehss import config
from ehss.codegen.cache import generated_dir
from ehss.config.errors import EhssError
from ehss.hil.native.build import build_canopen_plant
from ehss.hil.native.params_file import params_text
from ehss.hil.native.plant_pdos import pdo_layout, sensor_pdo
from ehss.hil.rig.can_bus import parse_bus
from ehss.hil.rig.canopen_node import build_canopen_python_node
from ehss.hil.rig.controller_nodes import make_node
from ehss.hil.rig.native_plant_peer import NativePlant
from ehss.hil.sim import scenarios
from ehss.hil.sim.plant import Plant
from ehss.hil.sim.sensors import sense

NODE = 16
PERIODS = 40


@pytest.fixture(scope="module")
def co_cfg(bench_cfg: config.Config) -> config.Config:
    return bench_cfg.replace(can=dataclasses.replace(bench_cfg.can, profile="cia408",
                                                     node_id=NODE))


@pytest.fixture(scope="module")
def heavy(co_cfg: config.Config) -> scenarios.Scenario:
    return scenarios.load("sine-heavy-load", co_cfg.cylinder.stroke)


def test_the_layout_is_the_boot_mapping(co_cfg: config.Config) -> None:
    lay = pdo_layout(co_cfg)
    assert (lay.sync_cob, lay.setpoint_cob, lay.command_cob, lay.command_at) == \
        (0x080, 0x200 + NODE, 0x180 + NODE, 2)
    assert lay.sensors == (
        (0x300 + NODE, ("pressure_a", "pressure_b", "pressure_supply", "pressure_tank")),
        (0x400 + NODE, ("position_actual", "oil_temperature")))
    assert lay.fields()[4:] == [0x310, 1 + 2 * 8 + 3 * 64 + 4 * 512, 0x410, 5 + 6 * 8, 0, 0]


def _with_map(cfg: config.Config, key: str, names: str) -> config.Config:
    pdo = dataclasses.replace(cfg.can.pdo, **{key: dataclasses.replace(
        getattr(cfg.can.pdo, key), map=names)})
    return cfg.replace(can=dataclasses.replace(cfg.can, pdo=pdo))


@pytest.mark.parametrize("key, names, msg", [
    ("rpdo1", "control_word position_setpoint pressure_a", "can.pdo.rpdo1.map"),
    ("rpdo1", "control_word", "maps position_setpoint"),
    ("tpdo1", "status_word fault_code", "maps valve_command"),
])
def test_a_mapping_the_plant_cannot_serve_is_refused(co_cfg: config.Config, key: str,
                                                     names: str, msg: str) -> None:
    with pytest.raises(EhssError, match=msg):
        pdo_layout(_with_map(co_cfg, key, names))


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_builds_without_a_warning(cc: str) -> None:
    """(the build fails on any compiler output: the strict flags, -Werror)"""
    assert build_canopen_plant(cc=cc).is_file()


@pytest.mark.parametrize("which, msg", [
    ("ehss profile", "CO_SYNC_COB, CO_SETPOINT_COB, CO_COMMAND_COB: got 0"),
    ("real time", "MODE: got 1"),
    ("sensor map", "CO_SENSOR_MAP_*: allowed: codes 1..6"),
    ("sensor cob", "CO_SENSOR_COB_*: allowed: an identifier the plant does not receive"),
    ("offset", "got 6.5; allowed: a whole byte offset 0..6"),
])
def test_the_executable_refuses_a_parameter_file_without_its_pdos(
        bench_cfg: config.Config, co_cfg: config.Config, which: str, msg: str,
        tmp_path: Path) -> None:
    cfg = bench_cfg if which == "ehss profile" else co_cfg
    text = params_text(cfg, None, mode="realtime" if which == "real time" else "lockstep",
                       periods=5, peer_timeout_s=1.0)
    edit = {"sensor map": ("# CO_SENSOR_MAP_2", f"{7 + 5 * 8}.0"),     # code 7 is none
            "sensor cob": ("# CO_SENSOR_COB_1", "128.0"),                # SYNC's identifier
            "offset": ("# CO_COMMAND_AT", "6.5")}.get(which)
    if edit is not None:
        text = "\n".join(f"{edit[1]}  {edit[0]}" if line.endswith(edit[0]) else line
                         for line in text.splitlines()) + "\n"
    params = tmp_path / "p.txt"
    params.write_text(text)
    r = subprocess.run([str(build_canopen_plant()), "--params", str(params), "--result",
                        str(tmp_path / "r.json"), "--stdio"], stdin=subprocess.DEVNULL,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and msg in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "r.json").exists()


def test_only_lockstep_without_injections(co_cfg: config.Config, heavy: scenarios.Scenario,
                                          tmp_path: Path) -> None:
    with pytest.raises(EhssError, match="allowed: lockstep"):
        NativePlant(co_cfg, heavy, parse_bus("virtual:co-plant-rt"), "realtime", 0, 0.1, 1.0,
                    tmp_path)


@pytest.mark.parametrize("kind", ["python", "native"])
def test_lockstep_with_the_canopen_node(co_cfg: config.Config, heavy: scenarios.Scenario,
                                        kind: str, tmp_path: Path) -> None:
    cfg, gen = co_cfg, generated_dir(co_cfg)
    T = cfg.controller.sample_period_s
    lay = pdo_layout(cfg)
    ch = f"co-native-plant-{kind}"
    device = make_node(kind, cfg, gen, parse_bus(f"virtual:{ch}"),
                       compensator=cfg.controller.compensator, lockstep=True)
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.05
    net.connect(interface="virtual", channel=ch, receive_own_messages=False)
    raw = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    plant = NativePlant(cfg, heavy, parse_bus(f"virtual:{ch}"), "lockstep", PERIODS, 0.0, 5.0,
                        tmp_path)
    sent: list[dict[int, bytes]] = []
    commands: list[int] = []
    refs = [20_000 + 500 * k for k in range(PERIODS)]

    def wait_for(cobs: set[int]) -> dict[int, bytes]:
        got: dict[int, bytes] = {}
        end = time.monotonic() + 5.0
        while set(got) != cobs:
            assert time.monotonic() < end, f"no {sorted(cobs - set(got))} in period {len(sent)}"
            m = raw.recv(0.05)
            if m is not None and m.arbitration_id in cobs:
                got[m.arbitration_id] = bytes(m.data)
        return got

    try:
        device.start()
        node = net.add_node(NODE, str(gen / "ehss.eds"))
        node.sdo.RESPONSE_TIMEOUT = 2.0
        node.nmt.state = "OPERATIONAL"
        node.sdo[0x1006].raw = 0                   # lockstep: no SYNC watchdog on the clock
        for cw in (0x1, 0x3, 0x7):
            node.sdo[0x6040].raw = cw
        assert node.sdo[0x6041].raw & 0xF == 0xF  # ACTIVE
        sensor_cobs = {cob for cob, _ in lay.sensors}
        for ref in refs:
            raw.send(can.Message(arbitration_id=lay.setpoint_cob, is_extended_id=False,
                                 data=struct.pack("<Hi", 0x7, ref)))
            sent.append(wait_for(sensor_cobs))
            raw.send(can.Message(arbitration_id=lay.sync_cob, is_extended_id=False, data=b""))
            tpdo = wait_for({lay.command_cob})[lay.command_cob]
            commands.append(struct.unpack_from("<h", tpdo, lay.command_at)[0])
        res = plant.finish(10.0)
    finally:
        plant.kill()
        stats = device.stop()
        net.disconnect()
        raw.shutdown()
    assert res.get("error") is None, res
    assert (res["steps"], res["commands_accepted"], res["frames_sent"]) == \
        (PERIODS, PERIODS, 2 * PERIODS)
    assert sum(res["rejected_by_reason"].values()) == 0 and stats["fault"] == 0
    assert stats["steps"] == PERIODS

    ref_plant = Plant(cfg, heavy)
    mod = build_canopen_python_node(gen)
    lib, ffi = mod.lib, mod.ffi
    loop = ffi.new("ehss_loop_t *")
    lib.ehss_loop_init(loop)
    for k, (frames, ref) in enumerate(zip(sent, refs)):
        m = ref_plant.measure()
        c = sense(cfg, m.p1, m.p2, m.ps, m.pr, m.position)
        for cob, names in lay.sensors:
            assert frames[cob] == sensor_pdo(names, c, m.temp_c), (k, hex(cob))
        p1, _, ps, pr = struct.unpack("<HHHH", frames[0x300 + NODE])
        pos, temp = struct.unpack("<ih", frames[0x400 + NODE])
        lib.ehss_loop_set_oil_temp(loop, temp)
        assert commands[k] == lib.ehss_loop_step(loop, ref, pos, p1, ps, pr), k
        if k + 1 < PERIODS:
            ref_plant.step(commands[k] / 32767.0, T)
    assert res["state"] == ref_plant.state.tolist()        # floats compared exactly
    assert any(u != 0 for u in commands)

