"""Any python-can interface: bus specs with options, python-can's own configuration
when --bus is not given, a missing driver in one line; the CAN log in python-can's formats with
each frame's direction as the host sees it."""

from __future__ import annotations

import collections
import json
from pathlib import Path

import can as pycan
import pytest

from ehss.cli.main import main
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec
from ehss.hil.rig import hil_run as hil
from ehss.hil.sim import scenarios
from ehss.hil.rig.can_bus import (BusSpec, configured_bus, default_bus, open_bus, parse_bus,
                              with_bitrate)
from ehss.hil.rig.can_log import LOG_FORMATS, CanLog, HostDirection

CAN_ENV = ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG")


@pytest.fixture
def can_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A HOME of its own and no CAN_* variables: python-can's configuration is only what the
    test writes (~/can.conf there, or the environment)."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    for k in CAN_ENV:
        monkeypatch.delenv(k, raising=False)
    return home


def _can_conf(home: Path, **keys: str) -> None:
    (home / "can.conf").write_text("[default]\n" + "".join(f"{k} = {v}\n"
                                                           for k, v in keys.items()))


def test_spec_with_options_prints_back_as_itself() -> None:
    bs = parse_bus("pcan:PCAN_USBBUS1,bitrate=500000,fd=true,state=ACTIVE")
    assert (bs.interface, bs.channel) == ("pcan", "PCAN_USBBUS1")
    assert bs.kwargs() == {"bitrate": 500000, "fd": True, "state": "ACTIVE"}
    assert parse_bus(str(bs)) == bs and str(bs).startswith("pcan:PCAN_USBBUS1,bitrate=500000")
    assert not bs.in_process and parse_bus("virtual:x").in_process
    # every interface python-can knows is accepted
    for iface in pycan.interfaces.VALID_INTERFACES:
        assert parse_bus(f"{iface}:1").interface == iface


@pytest.mark.parametrize("bad,msg", [
    ("pcann:PCAN_USBBUS1", "unknown interface 'pcann'; allowed: INTERFACE:CHANNEL"),
    ("pcan:X,bitrate", "option 'bitrate' is not key=value"),
    ("pcan:X,bitrate=fast", "bitrate=fast is not a whole number"),
    ("pcan:X,bitrate=1,bitrate=2", "option 'bitrate' given twice"),
    ("virtual:x,receive_own_messages=true", "option 'receive_own_messages' is not allowed"),
    ("pcan:X,a b=1", "is not key=value"),
])
def test_bad_specs_name_what_is_allowed(bad: str, msg: str) -> None:
    with pytest.raises(EhssError, match=msg) as e:
        parse_bus(bad)
    assert "\n" not in str(e.value)


def test_unknown_interface_lists_every_valid_one() -> None:
    with pytest.raises(EhssError) as e:
        parse_bus("nope:0")
    assert all(i in str(e.value) for i in pycan.interfaces.VALID_INTERFACES)


def test_bitrate_follows_the_config() -> None:
    assert with_bitrate(parse_bus("kvaser:0"), 250_000).kwargs() == {"bitrate": 250_000}
    # interfaces whose bit rate the bus does not set stay as given
    assert with_bitrate(parse_bus("virtual:x"), 250_000) == parse_bus("virtual:x")
    assert with_bitrate(parse_bus("pcan:X,bitrate=250000"), 250_000).option("bitrate") == "250000"
    with pytest.raises(EhssError, match="bitrate=125000 differs from the config's "
                                        "firmware.can_bitrate 250000"):
        with_bitrate(parse_bus("pcan:X,bitrate=125000"), 250_000)


@pytest.mark.parametrize("spec,needs", [
    ("pcan:PCAN_USBBUS1", "PCAN-Basic"),
    ("kvaser:0", "Kvaser CANlib"),
    ("gs_usb:0", "python-can[gs-usb]"),
])
def test_missing_driver_is_one_line_naming_what_to_install(
        spec: str, needs: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    with pytest.raises(EhssError, match=f"--bus {spec}: cannot open: .*needs .*") as e:
        open_bus(spec)
    assert needs in str(e.value) and "\n" not in str(e.value)
    assert capsys.readouterr().err == ""          # python-can's own warnings kept quiet
    assert main(["hil", "sine-heavy-load", "--bus", spec, "--periods", "0.2",
                 "--no-plots", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert needs in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_python_can_configuration_names_the_default_bus(
        can_home: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert configured_bus() is None            # nothing configured: today's default
    assert default_bus() in ("socketcan:vcan0", "virtual:ehss")
    _can_conf(can_home, interface="virtual", channel="from-conf", bitrate="500000")
    assert default_bus() == "virtual:from-conf,bitrate=500000"
    _can_conf(can_home, interface="virtual")    # no channel: the rig's virtual channel
    assert default_bus() == "virtual:ehss"
    # the environment comes before the file, as python-can reads them
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    monkeypatch.setenv("CAN_CHANNEL", "239.74.0.9")
    assert configured_bus() == BusSpec("udp_multicast", "239.74.0.9")
    monkeypatch.setenv("CAN_INTERFACE", "pcan")
    monkeypatch.delenv("CAN_CHANNEL")
    with pytest.raises(EhssError, match="names interface 'pcan' but no channel"):
        configured_bus()
    monkeypatch.setenv("CAN_INTERFACE", "pcann")
    with pytest.raises(EhssError, match="unknown interface 'pcann'; allowed: canalystii"):
        configured_bus()
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.setenv("CAN_CONFIG", "{not json")
    _can_conf(can_home)
    with pytest.raises(EhssError, match="python-can's configuration"):
        configured_bus()


def _cli_run(out: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> list[dict]:
    rc = main(["--json", "hil", "sine-heavy-load", "--periods", "0.2", "--compensator", "on",
               "--no-plots", "-o", str(out), *extra])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    runs: list[dict] = json.loads(cap.out)["runs"]
    return runs


def test_hil_without_bus_runs_on_the_configured_interface(
        can_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    # python-can's virtual interface named in its config file: the in-process rig
    _can_conf(can_home, interface="virtual", channel="ehss-from-conf")
    runs = _cli_run(tmp_path / "conf", capsys)
    assert [r["bus"] for r in runs] == ["virtual:ehss-from-conf"]
    assert runs[0]["frames_sent"] > 0 and runs[0]["frames_sent"] == runs[0]["frames_received"]
    # a non-virtual interface from the environment: the plant is a process of its own that
    # reopens the same spec
    (can_home / "can.conf").unlink()
    monkeypatch.setenv("CAN_INTERFACE", "udp_multicast")
    runs = _cli_run(tmp_path / "env", capsys)
    assert runs[0]["bus"].startswith("udp_multicast:239.74.") and runs[0]["frames_sent"] > 0
    # a configured bit rate the controller does not use is refused in one line
    monkeypatch.delenv("CAN_INTERFACE")
    _can_conf(can_home, interface="virtual", channel="x", bitrate="125000")
    assert main(["hil", "sine-heavy-load", "--periods", "0.2", "-o", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "bitrate=125000 differs" in err and len(err.strip().splitlines()) == 1


def test_log_formats_read_back_with_host_directions(bench_cfg: Config, tmp_path: Path) -> None:
    sc = scenarios.load("sine-heavy-load", bench_cfg.cylinder.stroke).with_(periods=0.2,
                                                                            settle_s=0.2)
    codec = Codec(bench_cfg)
    setpoint = codec.id("setpoint")
    frames: dict[str, dict[int, list[bytes]]] = {}
    for fmt in LOG_FORMATS:
        res = hil.run_hil(bench_cfg, sc, bus=f"virtual:test-log-{fmt}", out_dir=tmp_path / fmt,
                          log_format=fmt)
        assert res.log_path == tmp_path / fmt / f"can.{fmt}"
        msgs = list(pycan.LogReader(str(res.log_path)))
        dirs = collections.Counter((m.arbitration_id, m.is_rx) for m in msgs)
        # the host's setpoints are TX, every frame of plant and node RX
        assert dirs[(setpoint, False)] == res.record.summary["steps"]
        assert not any(rx for fid, rx in dirs if fid == setpoint)
        assert all(rx for fid, rx in dirs if fid != setpoint)
        assert {codec.id(k) for k in ("sensor", "position", "command")} <= {f for f, _ in dirs}
        # each sender's frames in its order (senders interleave as the threads ran)
        frames[fmt] = {fid: [bytes(m.data) for m in msgs if m.arbitration_id == fid]
                       for fid, _ in dirs}
    # lockstep runs are deterministic: the three logs hold the same frames
    assert frames["log"] == frames["asc"] == frames["blf"]


def test_direction_is_the_hosts_whatever_the_bus_says(tmp_path: Path) -> None:
    """SocketCAN marks every frame of this host as sent, the virtual bus every one as
    received: the log's direction comes from the identifier alone."""
    got: list[pycan.Message] = []

    class Keep(pycan.Listener):
        def on_message_received(self, msg: pycan.Message) -> None:
            got.append(msg)

    hd = HostDirection(Keep(), host_tx_ids={0x201}, path=Path("can.log"))
    for fid in (0x201, 0x101):
        for rx in (True, False):
            m = pycan.Message(arbitration_id=fid, data=b"\1", is_extended_id=False, is_rx=rx)
            hd.on_message_received(m)
            assert m.is_rx == rx                  # the bus's own message is left alone
    assert [(m.arbitration_id, m.is_rx) for m in got] == [(0x201, False)] * 2 + [(0x101, True)] * 2
    with pytest.raises(EhssError, match="--log-format: got 'csv'; allowed: log, asc, blf"):
        CanLog(open_bus("virtual:test-log-bad"), tmp_path, "csv", {0x201})


def test_cli_log_format_is_one_of_the_writers(capsys: pytest.CaptureFixture[str],
                                              tmp_path: Path) -> None:
    assert main(["hil", "sine-heavy-load", "--log-format", "csv", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--log-format: invalid choice: 'csv'" in err and len(err.strip().splitlines()) == 1
