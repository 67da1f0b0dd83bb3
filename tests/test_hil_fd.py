"""The CAN FD set in the loop: examples/fast-0.5ms.toml (0.5 ms, one FD sensor frame) with both
controller nodes and both plants on python-can's virtual bus, lockstep equal to the simulation
bit for bit; the log holds FD frames; `--bus` must agree with the config's CAN FD setting."""

from __future__ import annotations

from pathlib import Path

import can as pycan
import numpy as np
import pytest

from ehss import config
from ehss.cli.main import main
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.hil.rig import hil_run as hil
from ehss.hil.rig.can_bus import for_config, parse_bus, with_can_fd
from ehss.codegen.protocol import Codec
from ehss.hil.rig.inject import FLOOD_FRAMES, parse_injections
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.records import Record

from .conftest import EXAMPLES

FAST = EXAMPLES / "fast-0.5ms.toml"


@pytest.fixture(scope="module")
def fd_cfg() -> Config:
    return config.load(FAST)


@pytest.fixture(scope="module")
def short(fd_cfg: Config) -> scenarios.Scenario:
    return scenarios.load("sine-heavy-load", fd_cfg.cylinder.stroke).with_(periods=0.1,
                                                                           settle_s=0.05)


@pytest.fixture(scope="module")
def sim_short(fd_cfg: Config, short: scenarios.Scenario) -> Record:
    return simulate(fd_cfg, short, controller="fixed", compensator=True)


@pytest.mark.parametrize("plant,node", [("python", "python"), ("python", "native"),
                                        ("native", "python"), ("native", "native")])
def test_fd_lockstep_equals_simulation(fd_cfg: Config, short: scenarios.Scenario,
                                       sim_short: Record, tmp_path: Path, plant: str,
                                       node: str) -> None:
    r = hil.run_hil(fd_cfg, short, bus=f"virtual:fd-{plant}-{node}", node=node, plant=plant,
                    compensator=True, out_dir=tmp_path)
    s = r.record.summary
    assert s["complete"] and s["frames_rejected"] == 0 and not s["faults"]
    assert s["bus"] == f"virtual:fd-{plant}-{node},fd=true"
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])
    # every frame on the bus is CAN FD with the bit-rate switch, at its FD length, and the
    # sensor data come in one frame a period (no EHSS_Position)
    lengths: dict[int, set[int]] = {}
    for msg in pycan.LogReader(str(tmp_path / "can.log")):
        assert msg.is_fd and msg.bitrate_switch, msg
        lengths.setdefault(msg.arbitration_id, set()).add(len(msg.data))
    assert lengths == {0x101: {16}, 0x201: {6}, 0x111: {12}, 0x301: {12}}


def test_sim_and_hil_commands_run_the_fast_axis(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "sine-heavy-load", "--config", str(FAST), "--compensator", "on",
                 "--no-plots", "-o", str(tmp_path / "sim")]) == 0
    assert main(["hil", "sine-heavy-load", "--config", str(FAST), "--bus", "virtual:fd-cli",
                 "--node", "native", "--plant", "native", "--compensator", "on",
                 "--periods", "0.05", "--no-plots", "-o", str(tmp_path / "hil")]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("spec,words", [
    ("virtual:x,fd=false", "fd=false differs from the config's can.fd = true"),
    ("pcan:PCAN_USBBUS1,fd=true,data_bitrate=2000000",
     "data_bitrate=2000000 differs from the config's can.data_bitrate 5000000"),
])
def test_bus_that_disagrees_with_the_config_is_one_line(fd_cfg: Config, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str],
                                                        spec: str, words: str) -> None:
    with pytest.raises(EhssError, match=words):
        for_config(parse_bus(spec), fd_cfg)
    assert main(["hil", "sine-heavy-load", "--config", str(FAST), "--bus", spec,
                 "--periods", "0.05", "-o", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err and not (tmp_path / "run").exists()


def test_bus_spec_follows_the_fd_setting(fd_cfg: Config, bench_cfg: Config) -> None:
    # the adapters that set bit rates get the data bit rate; SocketCAN gets fd=true only
    assert for_config(parse_bus("kvaser:0"), fd_cfg).kwargs() == {
        "bitrate": 1_000_000, "fd": True, "data_bitrate": 5_000_000}
    assert for_config(parse_bus("socketcan:vcan0"), fd_cfg).kwargs() == {"fd": True}
    assert for_config(parse_bus("socketcan:vcan0,fd=true"), fd_cfg).kwargs() == {"fd": True}
    # a classic set: no fd added, and fd=true or a data bit rate are refused
    assert for_config(parse_bus("socketcan:vcan0"), bench_cfg).kwargs() == {}
    for spec in ("virtual:x,fd=true", "kvaser:0,data_bitrate=2000000"):
        with pytest.raises(EhssError, match="differs from the config's can"):
            for_config(parse_bus(spec), bench_cfg)
    with pytest.raises(EhssError, match="fd=maybe differs"):
        with_can_fd(parse_bus("virtual:x,fd=maybe"), True, 0)


@pytest.mark.parametrize("plant", ["python", "native"])
@pytest.mark.parametrize("kind", ["bad-crc", "short-frame", "out-of-range"])
def test_a_frame_fault_on_fd_is_rejected_and_changes_nothing(
        fd_cfg: Config, short: scenarios.Scenario, tmp_path: Path, plant: str,
        kind: str) -> None:
    """A frame fault injected into the one FD sensor frame (E2E profile 5): the controller
    rejects that one frame and latches no fault, and the run completes; the log holds the
    faulted frame (a short one at the next FD length down)."""
    at = 300
    r = hil.run_hil(fd_cfg, short, bus=f"virtual:fd-{kind}-{plant}", plant=plant,
                    compensator=True, out_dir=tmp_path, inject=parse_injections(f"{kind}@{at}"))
    s = r.record.summary
    assert s["complete"] and s["faults"] == [] and s["controller_rejected"] == 1
    sensor = [bytes(m.data) for m in pycan.LogReader(str(tmp_path / "can.log"))
              if m.arbitration_id == fd_cfg.can.sensor.id]
    assert sorted({len(d) for d in sensor}) == ([12, 16] if kind == "short-frame" else [16])
    if kind == "bad-crc":           # the CRC-16 of profile 5 no longer matches its bytes
        codec = Codec(fd_cfg)
        bad = [d for d in sensor if codec.profile.crc(fd_cfg.can.sensor.data_id, d)
               != codec.profile.stored_crc(d)]
        assert len(bad) == 1


@pytest.mark.parametrize("node", ["python", "native"])
def test_a_flood_of_bad_fd_frames_leaves_the_run_unchanged(
        fd_cfg: Config, short: scenarios.Scenario, sim_short: Record, tmp_path: Path,
        node: str) -> None:
    r = hil.run_hil(fd_cfg, short, bus=f"virtual:fd-flood-{node}", node=node,
                    compensator=True, out_dir=tmp_path, inject=parse_injections("flood-bad@300"))
    s = r.record.summary
    assert s["complete"] and s["faults"] == [] and s["frames_lost"] == 0
    assert s["frames_bad_sent"] == s["controller_rejected"] == FLOOD_FRAMES
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])
