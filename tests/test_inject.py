"""`ehss hil --inject`: parsing (bad items are one line and exit 2), the host's checks of every
frame it hears, and the host-side kinds on the virtual bus (floods leave a lockstep run equal to
the simulation; deaths end the run with exit 1 and the partial outputs)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import can as pycan
import numpy as np
import pytest

from ehss.cli.main import main
from ehss.config import Config
from ehss.codegen.e2e import e2e_crc, e2e_protect
from ehss.config.errors import EhssError
from ehss.hil.rig import hil_run as hil
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.rig.inject import FAULT_KINDS, FLOOD_FRAMES, HOST_FAULT_KINDS, parse_injections
from ehss.hil.native.plant_faults import PLANT_FAULT_KINDS, Injection
from ehss.hil.rig.plant_on_bus import PeerLost
from ehss.hil.sim.records import Record


@pytest.fixture(scope="module")
def short(bench_cfg: Config) -> scenarios.Scenario:
    return scenarios.load("sine-heavy-load", bench_cfg.cylinder.stroke).with_(periods=0.2,
                                                                               settle_s=0.2)


@pytest.fixture(scope="module")
def sim_short(bench_cfg: Config, short: scenarios.Scenario) -> Record:
    return simulate(bench_cfg, short, controller="fixed", compensator=True)


def test_parse_injections() -> None:
    assert parse_injections("bad-crc@10,plant-death@300") == (
        Injection("bad-crc", 10), Injection("plant-death", 300))
    assert set(FAULT_KINDS) == set(PLANT_FAULT_KINDS) | set(HOST_FAULT_KINDS)
    for bad, what in (("bad-crc", "'bad-crc'"), ("crc@3", "'crc@3'"), ("bad-crc@x", "'x'"),
                      ("bad-crc@-1", "'-1'"), ("bad-crc@1.5", "'1.5'"), ("", "''")):
        with pytest.raises(argparse.ArgumentTypeError, match=what):
            parse_injections(bad)


@pytest.mark.parametrize("inject,msg", [
    ("frobnicate@3", "argument --inject: got 'frobnicate@3'; allowed: KIND@PERIOD with KIND "
                     "one of bad-crc, repeated-counter"),
    ("bad-crc@3,stall@4", "got 'stall@4'"),
    ("bad-crc@soon", "PERIOD 'soon'; allowed: an integer >= 0"),
    ("bad-crc@9999999", "--inject: got bad-crc@9999999; allowed: a period 0..1400"),
    ("setpoint-loss@200", "allowed: only with --mode realtime"),
])
def test_cli_bad_inject_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str],
                                               inject: str, msg: str, tmp_path: Path) -> None:
    assert main(["hil", "sine-heavy-load", "--bus", "virtual:inject-cli", "--compensator", "on",
                 "--periods", "0.2", "--inject", inject, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "can.log").exists()        # refused before anything ran


def _raw_frame(cfg: Config, key: str, values: dict[str, int], alive: int) -> bytes:
    """A protected frame with the raw values as given (no saturation: may be out of range)."""
    from ehss.codegen.protocol import Codec
    codec = Codec(cfg)
    word = 0
    for s in codec.specs[key].signals:
        if s.name in values:
            word |= (values[s.name] & ((1 << s.length) - 1)) << s.start
    return bytes(e2e_protect(bytearray(word.to_bytes(8, "little")), codec.data_id(key), alive))


def test_host_rejects_every_bad_frame_by_reason_and_records_none(
        bench_cfg: Config, short: scenarios.Scenario, sim_short: Record, tmp_path: Path) -> None:
    """Frames from a stranger on the bus, each wrong in one way (the filing session's 7-byte
    sensor frame ended the run in a DecodeError, a bad-CRC command landed in run.csv): each is
    rejected and counted under its reason, the run goes on equal to the simulation."""
    bus_name = "virtual:inject-stranger"
    ids = {k: getattr(bench_cfg.can, k).id for k in ("sensor", "position", "command")}
    counter_15 = bytearray(8)
    counter_15[1] = 0x0F
    counter_15[0] = e2e_crc(bench_cfg.can.position.data_id, counter_15)
    good_cmd = _raw_frame(bench_cfg, "command", {"SensorAlive": 7, "UCmd": 30000}, alive=3)
    frames = [
        (ids["sensor"], _raw_frame(bench_cfg, "sensor", {"P_1": 100}, alive=5)[:7]),  # length
        (ids["command"], bytes([good_cmd[0] ^ 0x5A]) + good_cmd[1:]),                  # crc
        (ids["sensor"], _raw_frame(bench_cfg, "sensor", {"P_1": 65535}, alive=5)),     # range
        (ids["position"], bytes(counter_15)),                       # invalid counter: sequence
        (0x7A5, bytes(8)),                                                             # unknown
    ]
    sent = []

    def hook(host: Any, plant: Any, node: Any) -> None:
        stranger = pycan.Bus(interface="virtual", channel=bus_name.split(":")[1])
        orig = host.send_setpoint

        def send(ref: float, alive: int | None = None) -> None:
            orig(ref, alive=alive)
            if host.period == 250 and not sent:
                for fid, data in frames:
                    stranger.send(pycan.Message(arbitration_id=fid, data=data,
                                                is_extended_id=False))
                    sent.append(fid)
                stranger.shutdown()

        host.send_setpoint = send

    r = hil.run_hil(bench_cfg, short, bus=bus_name, node="python", compensator=True,
                    out_dir=tmp_path, fault_hook=hook)
    s = r.record.summary
    assert len(sent) == len(frames)
    assert s["host_rejected"] == {"length": 1, "crc": 1, "range": 1, "sequence": 1,
                                  "unknown_id": 1}
    assert s["controller_rejected"] == 3          # its own: the sensor and position frames
    assert s["complete"] and s["periods_recorded"] == s["periods_expected"]
    assert s["faults"] == []
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])


@pytest.mark.parametrize("node", ["python", "native"])
@pytest.mark.parametrize("kind", ["flood-bad", "flood-unknown"])
def test_floods_leave_a_lockstep_run_unchanged(bench_cfg: Config, short: scenarios.Scenario,
                                               sim_short: Record, tmp_path: Path, node: str,
                                               kind: str) -> None:
    r = hil.run_hil(bench_cfg, short, bus=f"virtual:inject-{kind}-{node}", node=node,
                    compensator=True, out_dir=tmp_path, inject=(Injection(kind, 300),))
    s = r.record.summary
    assert s["injected_at"] == {kind: 300}
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])
    assert s["complete"] and s["faults"] == [] and s["frames_lost"] == 0
    bad = FLOOD_FRAMES if kind == "flood-bad" else 0
    assert s["frames_bad_sent"] == bad and s["controller_rejected"] == bad
    assert s["frames_unknown_sent"] == FLOOD_FRAMES - bad
    assert s["frames_sent"] == s["frames_received"] + s["frames_rejected"]
    logged = [m.arbitration_id for m in pycan.LogReader(str(r.log_path))]
    ours = {getattr(bench_cfg.can, k).id for k in ("sensor", "position", "setpoint", "command",
                                                   "status")}
    assert sum(1 for i in logged if i not in ours) == FLOOD_FRAMES - bad


def test_controller_death_in_lockstep_ends_the_run_with_its_partial_record(
        bench_cfg: Config, short: scenarios.Scenario, sim_short: Record, tmp_path: Path) -> None:
    with pytest.raises(PeerLost, match="controller killed at period 260 .injected.") as ei:
        hil.run_hil(bench_cfg, short, bus="virtual:inject-ctrl-death", node="native",
                    compensator=True, out_dir=tmp_path,
                    inject=(Injection("controller-death", 260),))
    r = ei.value.result            # type: ignore[attr-defined]
    s = r.record.summary
    assert not s["complete"] and s["peer_lost"] and s["interrupted"] is None
    assert {"node": "controller", "code": None, "name": "died (injected controller-death)",
            "period": 260} in s["faults"]
    # the 60 periods recorded before it are the simulation's
    assert s["periods_recorded"] == 60
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"][:60])


def test_cli_plant_death_exits_1_and_writes_the_outputs_marked_incomplete(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc = main(["hil", "sine-heavy-load", "--bus", "virtual:inject-cli-death", "--compensator",
               "on", "--periods", "0.2", "--no-plots", "--inject", "plant-death@1100",
               "-o", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 1, err
    assert "plant killed at period 1100 (injected)" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["complete"] is False and s["periods_recorded"] == 100
    assert s["periods_expected"] == 401
    assert any(f["node"] == "plant" and f["name"].startswith("died") for f in s["faults"])
    assert (tmp_path / "run.csv").read_text().count("\n") == 101     # header + 100 rows
    assert not list(tmp_path.glob("ehss-hil-*"))                      # no temporary folder


def test_run_hil_refuses_an_injection_past_the_run(bench_cfg: Config,
                                                   short: scenarios.Scenario,
                                                   tmp_path: Path) -> None:
    with pytest.raises(EhssError, match="allowed: a period 0..600"):
        hil.run_hil(bench_cfg, short, bus="virtual:inject-past", out_dir=tmp_path,
                    inject=(Injection("flood-bad", 601),))
