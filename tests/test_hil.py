"""HIL over CAN on the host: python-can's virtual bus (plant as a thread), udp_multicast (plant
as its own process), both controller nodes; logs, accounting, bad frames, lost peers, CLI."""

from __future__ import annotations

import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import can as pycan

from ehss.codegen import dbc, e2e
from ehss.codegen.qformat import Q15_ONE
from ehss.cli.main import main
from ehss import config
from ehss.config import Config, from_dict, to_dict
from ehss.config.resources import package_dir
from ehss.config.errors import EhssError
from ehss.hil.rig import hil_run as hil
from ehss.hil.sim import scenarios
from ehss.hil.rig.can_bus import default_bus, parse_bus
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.records import REALTIME_CONTRACT_KEYS, REALTIME_KEYS, Record
from ehss.hil.sim.sensors import quantise
from ehss.codegen.cache import generated_dir

from .conftest import missing_tool, run_until_a_peer_dies
from .per_edge_and_schedule_configs import write_config

EXAMPLES = package_dir("ehss.examples")

CAN_KEYS = ("scenario", "compensator", "controller", "bus", "node", "max_abs_error_mm",
            "rms_error_mm", "dp_min_mpa", "dp_max_mpa", "frames_sent", "frames_received",
            "frames_rejected", "deadline_misses", "latency_us_p50", "latency_us_p99", "faults",
            "periods_expected", "periods_recorded", "complete", "interrupted", "peer_lost",
            "fault_codes", "host_rejected", "plant_rejected", "controller_rejected",
            "frames_sent_by", "injections")


@pytest.fixture(scope="module")
def heavy(bench_cfg: Config) -> scenarios.Scenario:
    return scenarios.load("sine-heavy-load", bench_cfg.cylinder.stroke)


@pytest.fixture(scope="module")
def short(heavy: scenarios.Scenario) -> scenarios.Scenario:
    return heavy.with_(periods=0.2, settle_s=0.2)


@pytest.fixture(scope="module")
def sim_heavy(bench_cfg: Config, heavy: scenarios.Scenario) -> dict[bool, Record]:
    return {c: simulate(bench_cfg, heavy, controller="fixed", compensator=c)
            for c in (False, True)}


@pytest.fixture(scope="module")
def sim_short(bench_cfg: Config, short: scenarios.Scenario) -> Record:
    return simulate(bench_cfg, short, controller="fixed", compensator=True)


@pytest.fixture(scope="module")
def python_both(bench_cfg: Config, heavy: scenarios.Scenario,
                tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[hil.HilResult]]:
    out = tmp_path_factory.mktemp("hil-python")
    return out, hil.run_many(bench_cfg, heavy, (False, True), bus="virtual:test-hil-py",
                             node="python", out_dir=out)


def _same_as_sim(r: hil.HilResult, ref: Record) -> None:
    s = r.record.summary
    want = ref.summary["max_abs_error_mm"]
    assert abs(s["max_abs_error_mm"] - want) <= 0.01 * want
    # stronger than 1 %: the CAN path changes no command at all
    assert np.array_equal(r.record.columns["u_cmd"], ref.columns["u_cmd"])
    # the oil temperature is the plant's, to the signal's 0.1 degC
    assert r.record.columns["oil_temp_c"].tolist() == [
        dbc.oil_temp_c(dbc.oil_temp_raw(t)) for t in ref.columns["oil_temp_c"]]
    assert s["frames_rejected"] == 0
    assert s["frames_sent"] == s["frames_received"] + s["frames_rejected"]
    assert s["faults"] == [] and s["fault_codes"] == []
    assert s["complete"] and s["periods_recorded"] == s["periods_expected"] == len(
        ref.columns["u_cmd"])
    assert s["host_rejected"] == dict.fromkeys(("length", "crc", "sequence", "range",
                                                "unknown_id"), 0)


def test_python_node_lockstep_equals_simulation(python_both: Any,
                                                sim_heavy: dict[bool, Record]) -> None:
    _, results = python_both
    for r in results:
        _same_as_sim(r, sim_heavy[r.record.compensator])
    off, on = (r.record.summary["max_abs_error_mm"] for r in results)
    assert on < off          # the compensator helps over CAN as in the simulation


def test_native_node_lockstep_equals_simulation(bench_cfg: Config, heavy: scenarios.Scenario,
                                                sim_heavy: dict[bool, Record],
                                                tmp_path: Path) -> None:
    r = hil.run_hil(bench_cfg, heavy, bus="virtual:test-hil-native", node="native",
                    compensator=True, out_dir=tmp_path)
    _same_as_sim(r, sim_heavy[True])
    assert r.node["exit_status"] == 0 and r.node["steps"] == r.record.summary["steps"]


def test_outputs_summary_keys_csv_plots(python_both: Any) -> None:
    out, _ = python_both
    top = json.loads((out / "summary.json").read_text())
    assert len(top["runs"]) == 2
    for run in top["runs"]:
        assert all(k in run for k in CAN_KEYS)
        # lockstep: the real-time figures are null (the contract's three) or not there
        assert [run[k] for k in REALTIME_CONTRACT_KEYS] == [None, None, None]
        assert not (set(REALTIME_KEYS) - set(REALTIME_CONTRACT_KEYS)) & set(run)
        assert run["bus"] == "virtual:test-hil-py" and run["node"] == "python"
        assert run["controller"] == "fixed"
    for d in ("comp-on", "comp-off"):
        assert (out / d / "can.log").stat().st_size > 0
        assert (out / d / "run.csv").exists()
    assert list(out.glob("*.png"))


def test_log_decodes_with_dbc_and_matches_csv(python_both: Any, bench_cfg: Config) -> None:
    out, results = python_both
    db = dbc.load_dbc_file(generated_dir(bench_cfg) / "ehss.dbc")
    ids = {m.name: m.frame_id for m in db.messages}
    msgs = list(pycan.LogReader(str(out / "comp-on" / "can.log")))
    setpoints = [db.decode_message(m.arbitration_id, m.data) for m in msgs
                 if m.arbitration_id == ids["EHSS_Setpoint"]]
    commands = [db.decode_message(m.arbitration_id, m.data, scaling=False) for m in msgs
                if m.arbitration_id == ids["EHSS_Command"]]
    with (out / "comp-on" / "run.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    n = len(rows)
    summ = results[1].record.summary
    assert len(setpoints) == len(commands) == summ["steps"]
    lsb = bench_cfg.sensors.position.lsb_m
    for sp, cmd, row in zip(setpoints[-n:], commands[-n:], rows):
        want_ref = quantise(float(row["ref_m"]), lsb, bench_cfg.sensors.position.max_counts)
        assert round(sp["PositionRef"] * 1e-6 / lsb) == want_ref          # um in the DBC
        assert str(sp["CompensatorOn"]) == str(sp["Enable"]) == "On"      # value tables
        assert cmd["UCmd"] / Q15_ONE == pytest.approx(float(row["u_cmd"]), abs=1e-8)
    # every logged frame is a frame of the DBC with a valid E2E CRC
    rx = {m.frame_id: m.dbc.attributes["EHSS_E2EDataID"].value for m in db.messages}
    for m in msgs:
        assert e2e.e2e_crc(rx[m.arbitration_id], bytes(m.data)) == m.data[0]


def test_bad_frames_are_rejected_and_counted(bench_cfg: Config, short: scenarios.Scenario,
                                             sim_short: Record, tmp_path: Path) -> None:
    """A repeated counter, a flipped bit and a wrong length, on setpoint and sensor frames:
    each rejected by its receiver and counted, and the run is unchanged."""
    injected = []

    def hook(host: Any, plant: Any, node: Any) -> None:
        orig = host.send_setpoint
        codec = host.codec

        def send(ref: float, alive: int | None = None) -> None:
            orig(ref, alive=alive)
            if len(injected) or alive != 7:
                return
            good = codec.encode_raw("setpoint", {"PositionRef": 100_000, "Enable": 1,
                                                 "CompensatorOn": 1}, alive=alive)
            flipped = bytearray(good)
            flipped[4] ^= 0x01
            sensor = bytearray(codec.encode_raw("sensor", {"P_1": 1, "P_2": 2, "P_S": 3},
                                                alive=3))
            sensor[2] ^= 0x80
            for fid, data in ((codec.id("setpoint"), good),            # repeated counter
                              (codec.id("setpoint"), bytes(flipped)),  # CRC
                              (codec.id("setpoint"), good[:5]),        # length
                              (codec.id("sensor"), bytes(sensor))):    # CRC
                host.bus.send(pycan.Message(arbitration_id=fid, data=data,
                                            is_extended_id=False))
                host.sent += 1
                injected.append(fid)

        host.send_setpoint = send

    r = hil.run_hil(bench_cfg, short, bus="virtual:test-hil-bad", node="python",
                    compensator=True, out_dir=tmp_path, fault_hook=hook)
    s = r.record.summary
    assert len(injected) == 4
    assert s["frames_rejected"] == 4 == r.node["rx_rejected"]
    assert s["frames_sent"] == s["frames_received"] + s["frames_rejected"]
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])


@pytest.mark.parametrize("node,kill,what", [
    ("python", lambda plant, node: node._stop.set(), "lost"),
    ("native", lambda plant, node: node.proc.kill(), "native node exited"),
    ("python", lambda plant, node: plant.node.stop_event.set(), "plant"),
])
def test_lost_peer_ends_run_with_clear_error_and_keeps_log(
        bench_cfg: Config, short: scenarios.Scenario, tmp_path: Path, node: str, kill: Any,
        what: str) -> None:
    e = run_until_a_peer_dies(bench_cfg, short, tmp_path, kill, bus=f"virtual:test-lost-{node}",
                              node=node, after_s=0.3)
    assert isinstance(e, EhssError), repr(e)
    assert what in str(e) and "log" in str(e)
    log = tmp_path / "can.log"
    assert log.exists() and log.stat().st_size > 0
    assert len(list(pycan.LogReader(str(log)))) > 100
    # the run so far, marked incomplete, its end among the faults
    s = e.result.record.summary           # type: ignore[union-attr]
    assert not s["complete"] and s["peer_lost"] == str(e) and s["interrupted"] is None
    assert s["periods_recorded"] < s["periods_expected"]
    assert {"node": "host", "code": None, "name": str(e)}.items() <= s["faults"][-1].items()


def test_udp_multicast_plant_in_its_own_process(bench_cfg: Config, short: scenarios.Scenario,
                                                sim_short: Record, tmp_path: Path) -> None:
    try:
        r = hil.run_hil(bench_cfg, short, bus="udp_multicast:239.74.163.9", node="native",
                        compensator=True, out_dir=tmp_path)
    except EhssError as e:
        if "cannot open" in str(e):
            missing_tool(f"no multicast here: {e}")
        raise
    assert np.array_equal(r.record.columns["u_cmd"], sim_short.columns["u_cmd"])
    s = r.record.summary
    assert s["frames_rejected"] == 0
    assert s["frames_sent"] == s["frames_received"]


def test_a_plant_process_reads_the_flow_table_beside_its_config(
        short: scenarios.Scenario, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # plant.flow_table is relative to the config file's folder (examples/), not to the
    # working directory; the plant's own process must resolve it the same way
    cfg = config.load(EXAMPLES / "flowtest-table.toml")
    monkeypatch.chdir(tmp_path)
    want = simulate(cfg, short, compensator=True)
    r = hil.run_hil(cfg, short, bus="udp_multicast:239.74.163.10", node="python",
                    compensator=True, out_dir=tmp_path / "run")
    assert r.record.summary["complete"]
    assert np.array_equal(r.record.columns["u_cmd"], want.columns["u_cmd"])


def test_realtime_mode_reports_latency(bench_cfg: Config, short: scenarios.Scenario,
                                       tmp_path: Path) -> None:
    r = hil.run_hil(bench_cfg, short, bus="virtual:test-hil-rt", node="python",
                    compensator=True, mode="realtime", out_dir=tmp_path)
    s = r.record.summary
    T = bench_cfg.controller.sample_period_s
    assert s["mode"] == "realtime"
    assert s["steps"] == round(short.settle_s / T) + round(short.duration_s / T) + 1
    assert s["latency_us_p50"] is not None and s["latency_us_p99"] >= s["latency_us_p50"]
    assert isinstance(s["deadline_misses"], int)
    assert set(REALTIME_KEYS) <= set(s)
    assert len(r.record.columns["u_cmd"]) > 0


def test_bus_specs() -> None:
    assert str(parse_bus("socketcan:vcan0")) == "socketcan:vcan0"
    assert parse_bus("udp_multicast:239.1.2.3").channel == "239.1.2.3"
    # without a group each run has its own: the same within this process, another in the next
    mine = parse_bus("udp_multicast").channel
    assert mine == parse_bus("udp_multicast").channel and mine.startswith("239.74.")
    child = subprocess.run([sys.executable, "-c", "from ehss.hil.rig.can_bus import parse_bus; "
                            "print(parse_bus('udp_multicast').channel)"],
                           capture_output=True, text=True, check=True).stdout.strip()
    assert child.startswith("239.74.") and child != mine
    assert default_bus() in ("socketcan:vcan0", "virtual:ehss")
    for bad in ("", "vcan0", "pcan", "virtual:", "socketcan:a b"):
        with pytest.raises(EhssError, match="allowed"):
            parse_bus(bad)


@pytest.mark.parametrize("args,msg", [
    (["--node", "java"], "--node: invalid choice: 'java' (choose from 'python', 'native')"),
    (["--mode", "fast"], "--mode: invalid choice: 'fast' (choose from 'lockstep', 'realtime')"),
    (["--bus", "kvasar:0"], "unknown interface 'kvasar'"),
    (["--compensator", "maybe"], "--compensator: invalid choice: 'maybe'"),
    (["--periods", "-1"], "--periods: got '-1'; allowed: a number of periods > 0"),
    (["--periods", "inf"], "--periods: got 'inf'; allowed: a number of periods > 0"),
    (["--periods", "nan"], "--periods: got 'nan'"),
    (["--periods", "1e9"], "--periods: got 1000000000; allowed: at most 499.5 periods of "
                           "sine-heavy-load (a period 2 s, after 1 s of settling): a run is at "
                           "most 1000 simulated seconds"),
    (["--peer-timeout", "inf"], "--peer-timeout: got 'inf'"),
    (["--peer-timeout", "0"], "--peer-timeout: got '0'; allowed: seconds > 0 and <= 600"),
])
def test_cli_bad_arguments(capsys: pytest.CaptureFixture[str], args: list[str],
                           msg: str) -> None:
    assert main(["hil", "sine-heavy-load", *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_steady_scenario_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hil", "flow-map", "--bus", "virtual:cli"]) == 2
    assert "allowed: position-loop scenarios" in capsys.readouterr().err


def _children(pid: int) -> set[int]:
    kids: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        kids |= {int(c) for c in (task / "children").read_text().split()}
    return kids


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


@pytest.mark.parametrize("sig,rc", [("SIGTERM", 143), ("SIGINT", 130)])
def test_signal_ends_children_at_once_and_marks_outputs_incomplete(tmp_path: Path, sig: str,
                                                                   rc: int) -> None:
    """`ehss hil` with the native node and the native plant (two child processes), sent a
    signal mid-run: both children are gone when it exits 128 + signal, the log is flushed, the
    summary written with complete false, and no temporary folder is left."""
    import signal as sg
    import time

    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "ehss", "hil", "sine-heavy-load", "--bus",
                             f"virtual:sig-{sig}", "--node", "native", "--plant", "native",
                             "--compensator", "on", "--periods", "5", "--no-plots", "-o",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        kids: set[int] = set()
        deadline = time.monotonic() + 60.0
        while len(kids) < 2 or not (out / "can.log").exists() or \
                (out / "can.log").stat().st_size < 300_000:   # past the 1 s of settling
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.1)
            kids = _children(proc.pid)
        proc.send_signal(getattr(sg, sig))
        _, err = proc.communicate(timeout=20.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == rc, err
    assert f"interrupted by {sig}" in err and "Traceback" not in err
    assert not [k for k in kids if _running(k)], "a child outlived the run"
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] is False and s["interrupted"] == sig
    assert 0 < s["periods_recorded"] < s["periods_expected"]
    assert len(list(pycan.LogReader(str(out / "can.log")))) > 100
    assert not list(out.glob("ehss-hil-*"))


@pytest.mark.parametrize("plant", ["python", "native"])
def test_both_plants_send_the_oil_temperature_rounded_half_to_even(
        bench_cfg: Config, short: scenarios.Scenario, plant: str, tmp_path: Path) -> None:
    """20.25 degC is 202.5 deci-degrees exactly: both plants send 202 (20.2 degC, half to
    even), and run.csv records it in oil_temp_c, the last measured column (the controller's
    flags and fault follow)."""
    d = to_dict(bench_cfg)
    d["oil"]["temperature_c"] = 20.25
    cfg = from_dict(d)
    (r,) = hil.run_many(cfg, short.with_(periods=0.05), (True,),
                        bus=f"virtual:test-hil-oil-{plant}", plant=plant, out_dir=tmp_path,
                        plots=False)
    assert r.record.summary["complete"] and len(r.record.columns["oil_temp_c"]) > 0
    assert set(r.record.columns["oil_temp_c"].tolist()) == {20.2}
    with (tmp_path / "run.csv").open() as fh:
        header = next(csv.reader(fh))
    assert header[-3:] == ["oil_temp_c", "flags", "fault"]
    assert header[:3] == ["t_s", "ref_m", "pos_m"]


@pytest.mark.parametrize("plant", ["python", "native"])
def test_a_scheduled_compensator_over_can_follows_the_warming_oil_as_in_the_simulation(
        plant: str, tmp_path: Path) -> None:
    """The plant sends its oil temperature, the control task sets the compensator's constants
    from it every step: in lockstep the commands equal the simulation's, whose controller is
    given the same temperature, and they differ from those of the design temperature's."""
    cfg = write_config(tmp_path, "scheduled", scheduled=True, per_edge=True)
    sc = scenarios.load("warm-up").with_(periods=0.25, settle_s=0.1, oil_temp_start_c=20.0,
                                         oil_temp_end_c=60.0)
    want = simulate(cfg, sc, controller="fixed", compensator=True)
    fixed = simulate(cfg.replace(controller=dataclasses.replace(
        cfg.controller, oil_temp_schedule=False)), sc, controller="fixed", compensator=True)
    (r,) = hil.run_many(cfg, sc, (True,), bus=f"virtual:test-hil-warm-{plant}", plant=plant,
                        out_dir=tmp_path / "run", plots=False)
    assert r.record.summary["complete"]
    temps = r.record.columns["oil_temp_c"]
    assert temps[0] < 30.0 and temps[-1] > 55.0   # the profile runs over the settling too
    assert np.array_equal(r.record.columns["u_cmd"], want.columns["u_cmd"])
    assert not np.array_equal(want.columns["u_cmd"], fixed.columns["u_cmd"])


@pytest.mark.parametrize("node", ["python", "native"])
def test_an_overrunning_load_with_feedforward_over_can_equals_the_simulation(
        node: str, tmp_path: Path) -> None:
    """The 16 MPa axis of examples/axis-16mpa.toml retracting under 42 kN (P_1 above P_S) with
    controller.feedforward on, lockstep over the virtual bus: no fault on either node, and
    every command the simulation's (the feedforward from the setpoint stream in the node)."""
    doc = to_dict(config.load(EXAMPLES / "axis-16mpa.toml"))
    doc["controller"]["feedforward"] = True
    cfg = from_dict(doc)
    sc = scenarios.load(str(EXAMPLES / "axis-16mpa-overrun.toml"), cfg.cylinder.stroke).with_(
        amplitude_m=0.01, frequency_hz=2.0, periods=0.8, settle_s=0.1)
    ref = simulate(cfg, sc, controller="fixed", compensator=True)
    r = hil.run_hil(cfg, sc, bus=f"virtual:test-hil-overrun-{node}", node=node,
                    compensator=True, out_dir=tmp_path)
    _same_as_sim(r, ref)
    assert float(np.max(r.record.columns["p1_pa"])) > cfg.supply.P_S
