"""The native plant (hil/native/plant_main.c, ehss.hil.native.build) on the host: lockstep equal to
the Python plant bit for bit with both controller nodes, real time with its histograms in
summary.json, a dead controller ends the run, hostile parameter files and arguments refused
with one line; the CAN transport and the real-time set-up it shares with the native node
(firmware/linux) written once. No timing is asserted anywhere."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import time
from pathlib import Path
from typing import Any

import can as pycan
import numpy as np
import pytest

from ehss.cli.main import main
from ehss.codegen.cache import generated_dir
from ehss import config
from ehss.config import flowtest
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.resources import package_dir
from ehss.firmware.sources import LINUX, linux_sources
from ehss.hil.rig import hil_run as hil
from ehss.hil.native import build as native_build, params_file, result_file, standalone
from ehss.hil.sim import scenarios
from ehss.hil.rig.controller_nodes import build_native_node
from ehss.hil.sim.plant_layout import PARAMS, STATE
from ehss.hil.sim.records import LOOP_COLUMNS

from .conftest import EXAMPLES, run_until_a_peer_dies

PCT = ("p50", "p99", "p99_9", "max")


@pytest.fixture(scope="module")
def heavy(bench_cfg: Config) -> scenarios.Scenario:
    # settle, then one whole sine period: both flow directions, the load's relief valves open
    return scenarios.load("sine-heavy-load", bench_cfg.cylinder.stroke).with_(periods=1.0)


@pytest.fixture(scope="module")
def short(heavy: scenarios.Scenario) -> scenarios.Scenario:
    return heavy.with_(periods=0.2, settle_s=0.2)


@pytest.fixture(scope="module")
def exe(bench_cfg: Config) -> Path:
    return native_build.build_native_plant(generated_dir(bench_cfg))


def test_the_packaged_fields_header_is_current() -> None:
    """plant_params_fields.h, the C reader's field list, is exactly what the Python writer's
    field list writes (`python -m ehss.hil.native.params_file` rewrites it)."""
    assert params_file.header_path().read_text() == params_file.header_text()
    assert params_file.main(["--check"]) == 0


def test_the_fields_header_compiled_gives_the_writers_layout(tmp_path: Path) -> None:
    """Compiled, every EHSS_PF_ field is the index of the number params_text writes for it,
    and the magic word and version are the writer's."""
    fixed = len(PARAMS) + len(STATE)
    names = ([("PARAMS", 0), ("STATE", len(PARAMS))]
             + [(f, fixed + i) for i, f in enumerate(params_file.TAIL_FIELDS)]
             + [("COUNT", len(params_file.FILE_FIELDS))])
    assert params_file.FILE_FIELDS[fixed:] == params_file.TAIL_FIELDS
    src = tmp_path / "fields.c"
    src.write_text('#include <stdio.h>\n#include "plant_params_fields.h"\nint main(void) {\n'
                   '    printf("%s %d\\n", EHSS_PF_MAGIC, EHSS_PF_VERSION);\n'
                   + "".join(f'    printf("{n} %d\\n", (int)EHSS_PF_{n});\n' for n, _ in names)
                   + "    return 0;\n}\n")
    exe = tmp_path / "fields"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror",
                    "-I", str(params_file.header_path().parent),
                    "-I", str(package_dir("ehss.hil.sim")), str(src), "-o", str(exe)],
                   check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    assert [tuple(ln.split()) for ln in out.splitlines()] == (
        [(params_file.MAGIC, str(params_file.VERSION))] + [(n, str(i)) for n, i in names])


@pytest.mark.parametrize("node", ["python", "native"])
def test_lockstep_native_plant_is_the_python_plant_bit_for_bit(
        bench_cfg: Config, heavy: scenarios.Scenario, node: str, tmp_path: Path) -> None:
    """Both plants run the same C inner loop (plant_core.c, the same flags, no FMA contraction)
    from the same initial state and parameters, and quantise the same doubles the same way
    (round half to even): the bound is zero, every run.csv byte and every bit of the final
    state are equal."""
    runs = {}
    for plant in ("python", "native"):
        out = tmp_path / plant
        (r,) = hil.run_many(bench_cfg, heavy, (True,), bus=f"virtual:test-np-{node}-{plant}",
                            node=node, plant=plant, out_dir=out, plots=False)
        runs[plant] = (out, r)
    (po, pr), (no, nr) = runs["python"], runs["native"]
    assert (po / "run.csv").read_bytes() == (no / "run.csv").read_bytes()
    for k in LOOP_COLUMNS:
        assert np.array_equal(pr.record.columns[k], nr.record.columns[k], equal_nan=True), k
    assert pr.plant["state"] == nr.plant["state"]          # floats compared exactly
    assert nr.plant["plant"] == "native" and pr.plant["plant"] == "python"
    ps, ns = (json.loads((d / "summary.json").read_text()) for d in (po, no))
    assert ns["plant"] == "native" and ns["steps"] == ps["steps"]
    for k in ("max_abs_error_mm", "rms_error_mm", "dp_min_mpa", "dp_max_mpa", "faults"):
        assert ns[k] == ps[k], k
    assert ns["frames_rejected"] == 0
    assert ns["frames_sent"] == ns["frames_received"] + ns["frames_rejected"]
    assert nr.plant["commands_accepted"] == ns["steps"]


def test_lockstep_native_plant_runs_the_laws_table_and_warm_up_bit_for_bit(
        tmp_path: Path) -> None:
    """Per-edge laws (pcr, table, an overlap with a leak), a Walther oil warming over the run:
    the native plant reads the same parameters and table and updates the viscosity as the
    Python plant does, so the runs are equal bit for bit, and the oil did warm."""
    cfg = config.load(EXAMPLES / "warm-oil.toml")
    p = cfg.plant
    cfg = cfg.replace(plant=dataclasses.replace(
        p, flow_table=str(EXAMPLES / "flowtest.csv"),
        at=dataclasses.replace(p.at, law="pcr", C_dt=0.58),
        pb=dataclasses.replace(p.pb, underlap=-0.005, leakage_m3_s_pa=1e-13),
        bt=dataclasses.replace(p.bt, law="table")))
    sc = scenarios.load("warm-up", cfg.cylinder.stroke).with_(periods=0.4, settle_s=0.2)
    runs = {}
    for plant in ("python", "native"):
        out = tmp_path / plant
        (r,) = hil.run_many(cfg, sc, (True,), bus=f"virtual:test-np-laws-{plant}",
                            node="python", plant=plant, out_dir=out, plots=False)
        runs[plant] = (out, r)
    (po, pr), (no, nr) = runs["python"], runs["native"]
    assert (po / "run.csv").read_bytes() == (no / "run.csv").read_bytes()
    assert pr.plant["state"] == nr.plant["state"]
    temp = nr.plant["state"][STATE.index("temp_c")]
    assert 50.0 < temp <= 60.0                   # warmed from 20 degC over the run


def test_realtime_native_plant_writes_histogram_percentiles(
        bench_cfg: Config, short: scenarios.Scenario, tmp_path: Path) -> None:
    (r,) = hil.run_many(bench_cfg, short, (True,), bus="virtual:test-np-rt", node="native",
                        plant="native", mode="realtime", out_dir=tmp_path, plots=False)
    s = json.loads((tmp_path / "summary.json").read_text())
    T = bench_cfg.controller.sample_period_s
    periods = round(short.settle_s / T) + round(short.duration_s / T) + 1
    assert s["mode"] == "realtime" and s["plant"] == "native"
    assert s["steps"] + s["overruns"] == periods            # each period served or skipped
    assert s["deadline_misses"] >= s["overruns"]
    for key in ("latency_us", "wakeup_late_us"):
        vals = [s[f"{key}_{q}"] for q in PCT]
        assert all(isinstance(v, float) for v in vals), (key, vals)
        assert vals == sorted(vals)                           # p50 <= p99 <= p99.9 <= max
    assert s["latency_us_p50"] is not None and s["latency_us_p99"] is not None
    assert s["plant_rt"]["sched"] in ("fifo", "other")
    h = r.plant["hist"]
    assert h["latency"]["n"] == sum(c for _, c in h["latency"]["bins"]) + h["latency"][
        "overflow"]
    assert h["wakeup_late"]["n"] == s["steps"]
    # the node ran the same real-time set-up (a notch below the plant where granted)
    rt = r.node["rt"]
    assert rt["sched"] in ("fifo", "other") and rt["cpu"] is None
    assert rt["priority"] == (40 if rt["sched"] == "fifo" else 0)


def test_realtime_python_plant_reports_the_new_keys_too(
        bench_cfg: Config, short: scenarios.Scenario, tmp_path: Path) -> None:
    r = hil.run_hil(bench_cfg, short, bus="virtual:test-np-rt-py", node="python",
                    mode="realtime", out_dir=tmp_path)
    s = r.record.summary
    assert s["plant"] == "python" and s["overruns"] is None
    assert s["wakeup_late_us_p99"] is not None and s["latency_us_p99_9"] is not None


# In real time the host and the plant both time the silent node out after the peer timeout;
# whichever notices first names the cause: the node's exit, or the plant's missing commands.
NO_COMMAND = "no EHSS_Command for 1 s"


@pytest.mark.parametrize("node,mode,kill,what", [
    ("native", "lockstep", lambda plant, node: node.proc.kill(), ("native node exited",)),
    ("native", "realtime", lambda plant, node: node.proc.kill(),
     ("native node exited", NO_COMMAND)),
    ("python", "lockstep", lambda plant, node: node._stop.set(), ("lost",)),
    ("python", "realtime", lambda plant, node: node._stop.set(), ("peer lost",)),
    ("python", "lockstep", lambda plant, node: plant.kill(), ("native plant exited",)),
])
def test_dead_peer_ends_a_native_plant_run_with_a_clear_error(
        bench_cfg: Config, short: scenarios.Scenario, tmp_path: Path, node: str, mode: str,
        kill: Any, what: tuple[str, ...]) -> None:
    e = run_until_a_peer_dies(bench_cfg, short, tmp_path, kill,
                              bus=f"virtual:test-np-dead-{node}-{mode}", node=node,
                              plant="native", mode=mode, after_s=0.5)
    assert isinstance(e, EhssError), repr(e)
    assert "lost" in str(e) or "exited" in str(e), str(e)
    assert any(w in str(e) for w in what), str(e)
    assert (tmp_path / "can.log").stat().st_size > 0


def test_cli_bad_plant_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hil", "sine-heavy-load", "--plant", "frobnicate"]) == 2
    err = capsys.readouterr().err
    assert "--plant: invalid choice: 'frobnicate' (choose from 'python', 'native')" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args,msg", [
    (["--plant-cpu", "-1", "--plant", "native"], "--plant-cpu"),
    (["--plant-cpu", "0"], "only with --plant native"),
])
def test_cli_bad_plant_cpu(capsys: pytest.CaptureFixture[str], args: list[str],
                           msg: str) -> None:
    assert main(["hil", "sine-heavy-load", *args]) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1


def _good_lines(cfg: Config) -> list[str]:
    return params_file.params_text(cfg, None, mode="realtime", periods=10,
                                    peer_timeout_s=0.0).splitlines()


def _bad_files(cfg: Config) -> dict[str, str]:
    good = _good_lines(cfg)
    n = len(good) - 1
    fixed = len(PARAMS) + len(STATE)
    period = 1 + fixed + params_file.TAIL_FIELDS.index("PERIOD_S")
    sub = 1 + fixed + params_file.TAIL_FIELDS.index("SUBSTEPS")
    mode = 1 + fixed + params_file.TAIL_FIELDS.index("MODE")
    v = params_file.VERSION
    tail = {f: 1 + fixed + i for i, f in enumerate(params_file.TAIL_FIELDS)}
    param = {f: 1 + i for i, f in enumerate(PARAMS)}

    def edit(i: int, text: str, *more: tuple[int, str]) -> str:
        lines = list(good)
        for j, t in ((i, text), *more):
            lines[j] = t
        return "\n".join(lines) + "\n"

    return {
        "empty": "",
        "bad magic": "\n".join(["ehss-params 1 %d" % n, *good[1:]]) + "\n",
        "wrong version": "\n".join([f"ehss-plant-params {v + 1} {n}", *good[1:]]) + "\n",
        "wrong count": "\n".join([f"ehss-plant-params {v} {n - 1}", *good[1:-1]]) + "\n",
        "one number short": "\n".join(good[:-1]) + "\n",
        "one number too many": "\n".join([*good, "1.0"]) + "\n",
        "nan": edit(5, "nan"),
        "inf": edit(5, "inf"),
        "overflow": edit(5, "1e999"),
        "garbage": edit(3, "0.5x"),
        "two numbers": edit(3, "0.5 0.5"),
        "blank line": edit(3, ""),
        "comment only": edit(3, "# nothing"),
        "long line": edit(3, "1" + " " * 300),
        "zero density": edit(1 + 3, "0.0"),
        "negative period": edit(period, "-0.001"),
        "fractional substeps": edit(sub, "2.5"),
        "mode 7": edit(mode, "7.0"),
        "no command timeout": edit(tail["COMMAND_TIMEOUT_PERIODS"], "0"),
        "fractional command timeout": edit(tail["COMMAND_TIMEOUT_PERIODS"], "2.5"),
        "fail-safe beyond full opening": edit(tail["FAILSAFE_OPENING"], "1.5"),
        "P_S field too wide": edit(tail["PS_BITS"], "17"),
        "P_S field past the frame": edit(tail["PS_START_BIT"], "60"),
        "binary": "\x00\x01\x02" * 50,
        "embedded NUL": edit(3, "0.5\x00junk"),
        "NUL line": edit(3, "\x00"),
        "edge law 3": edit(param["at_law"], "3.0"),
        "pcr edge without p_cr": edit(param["bt_law"], "1.0", (param["bt_p_cr"], "0.0")),
        "paper edge without R_c": edit(param["pa_R_c"], "0.0"),
        "table edge without a table": edit(param["pb_law"], "2.0"),
        "table length not as counted": edit(tail["TABLE_N"], "3.0"),
        "viscosity law 2": edit(param["nu_walther"], "2.0"),
        "zero viscosity": edit(param["nu"], "0.0"),
        "oil at 900 degC": edit(1 + len(PARAMS) + STATE.index("temp_c"), "900.0"),
    }


def _table_file(cfg: Config, **edits: str) -> str:
    """The parameter file of a plant whose P->A edge is a table, with lines replaced."""
    lines = _good_lines(cfg)
    for where, text in edits.items():
        lines[int(where[1:])] = text
    return "\n".join(lines) + "\n"


def test_hostile_tables_are_refused_with_one_line(bench_cfg: Config, exe: Path,
                                                  tmp_path: Path) -> None:
    """A table edge's grid is checked before the plant runs: within the table, increasing
    axes, drops above 0."""
    csv = tmp_path / "ft.csv"
    flowtest.write(csv, [("PA", s, dp, 1e-5 * s * dp / 1e6 + 1e-6, None)
                         for s in (0.0, 0.5, 1.0) for dp in (1e6, 2e6, 4e6)])
    cfg = bench_cfg.replace(plant=dataclasses.replace(
        bench_cfg.plant, flow_table=str(csv),
        pa=dataclasses.replace(bench_cfg.plant.pa, law="table")))
    good = _good_lines(cfg)
    t0 = 1 + len(params_file.FILE_FIELDS)           # the table's first line: ns of PA's grid
    assert good[t0].startswith("3.0") and good[t0 + 1].startswith("3.0")
    result = tmp_path / "result.json"
    bad = {"grid past the table": {f"L{t0}": "9.0"},
           "one node": {f"L{t0 + 1}": "1.0"},
           "spool axis not increasing": {f"L{t0 + 3}": "-1.0"},
           "drop axis at 0": {f"L{t0 + 5}": "0.0", f"L{t0 + 6}": "0.5", f"L{t0 + 7}": "0.7"},
           "table_at past the end": {f"L{1 + PARAMS.index('pa_table_at')}": "100.0"}}
    for name, edits in bad.items():
        f = tmp_path / "params.txt"
        f.write_text(_table_file(cfg, **edits))
        r = subprocess.run([str(exe), "--params", str(f), "--result", str(result), "--no-bus"],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, (name, r.returncode, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "parameter file" in lines[0], (name, r.stderr)
    f = tmp_path / "params.txt"
    f.write_text(_table_file(cfg))
    r = subprocess.run([str(exe), "--params", str(f), "--result", str(result), "--no-bus"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr


def test_hostile_parameter_files_are_refused_with_one_line(bench_cfg: Config, exe: Path,
                                                           tmp_path: Path) -> None:
    result = tmp_path / "result.json"
    for name, text in _bad_files(bench_cfg).items():
        f = tmp_path / "params.txt"
        f.write_bytes(text.encode("latin-1"))
        r = subprocess.run([str(exe), "--params", str(f), "--result", str(result), "--no-bus"],
                           capture_output=True, text=True, timeout=30)
        assert r.returncode == 2, (name, r.returncode, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "parameter file" in lines[0], (name, r.stderr)
        assert not result.exists(), name
    missing = subprocess.run([str(exe), "--params", str(tmp_path / "nope"), "--result",
                              str(result), "--no-bus"], capture_output=True, text=True)
    assert missing.returncode == 2 and len(missing.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args", [
    [], ["--params"], ["--frobnicate"], ["--params", "p", "--result", "r"],
    ["--params", "p", "--result", "r", "--stdio", "--no-bus"],
    ["--params", "p", "--result", "r", "--no-bus", "--cpu", "x"],
    ["--params", "p", "--result", "r", "--no-bus", "--priority", "100"],
])
def test_bad_arguments_exit_2_with_one_line(exe: Path, args: list[str]) -> None:
    r = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "usage" in r.stderr


def test_transport_and_realtime_setup_are_written_once() -> None:
    """Socket opening, ID filters, stdio records and the real-time set-up live in
    firmware/linux (linux_sources), linked into both programs; neither has a copy of its own."""
    src, hdr = linux_sources()
    assert [p.name for p in src] == ["ehss_linux_can.c", "ehss_linux_rt.c"]
    assert all(p.is_file() for p in (*src, *hdr))
    own = [package_dir("ehss.hil.native") / n for n in native_build.SOURCES]
    own += [LINUX / n for n in ("ehss_port_linux.c", "main.c", "ehss_port_canopen.c",
                                "main_canopen.c")]
    for p in own:
        text = p.read_text()
        for call in ("socket", "mlockall", "sched_setscheduler", "sched_setaffinity"):
            assert not re.search(rf"\b{call}\s*\(", text), (p.name, call)
        for name in ("CAN_RAW_FILTER", "SIOCGIFINDEX", "PR_SET_TIMERSLACK"):
            assert not re.search(rf"\b{name}\b", text), (p.name, name)


@pytest.mark.parametrize("args", [["--cpu", "x"], ["--cpu", "1024"], ["--priority", "0"],
                                  ["--priority", "100"], ["--cpu"]])
def test_native_node_refuses_bad_realtime_options(bench_cfg: Config, args: list[str]) -> None:
    exe = build_native_node(generated_dir(bench_cfg))
    r = subprocess.run([str(exe), "--stdio", *args], stdin=subprocess.DEVNULL,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "usage" in r.stderr, r.stderr


def test_native_node_no_rt_says_so_and_reports_its_scheduling(bench_cfg: Config) -> None:
    exe = build_native_node(generated_dir(bench_cfg))
    r = subprocess.run([str(exe), "--stdio", "--no-rt"], stdin=subprocess.DEVNULL,
                       capture_output=True, text=True, timeout=30)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 0, r.stderr
    assert lines[0] == "ehss-node: --no-rt: SCHED_OTHER, memory not locked"
    ready, stats = json.loads(lines[1]), json.loads(lines[-1])
    assert ready["ehss_node"] == "ready" and ready["sched"] == "other"
    assert stats["rt"] == {"sched": "other", "priority": 0, "mlock": False, "cpu": -1}


def test_a_good_file_runs_without_a_bus(bench_cfg: Config) -> None:
    """The loop alone (--no-bus): every period served or skipped, the histograms filled."""
    res = standalone.free_run(bench_cfg, 0.2)
    assert res["error"] is None and res["exit_status"] == 0
    assert res["steps"] + res["overruns"] == 200
    assert res["frames_sent"] == 2 * res["steps"]
    assert res["hist"]["wakeup_late"]["n"] == res["steps"]
    assert res["wakeup_late_us_p50"] is not None and res["latency_us_p50"] is None


def test_compute_bench_counts_every_period(bench_cfg: Config) -> None:
    res = standalone.compute_bench(bench_cfg, 1e-4, 500)
    assert res["steps"] == 500 and res["hist"]["compute"]["n"] == 500
    assert res["substeps"] == 1 and res["compute_us_mean"] is not None


def test_hist_percentiles() -> None:
    h = {"n": 1000, "max_ns": 70_400, "bins": [[3, 500], [4, 489], [10, 10], [70, 1]]}
    p = result_file.hist_percentiles(h)
    assert p == {"p50": 4.0, "p99": 11.0, "p99_9": 11.0, "max": 70.4}
    over = {"n": 10, "max_ns": 5_000_000, "bins": [[1, 5]], "overflow": 5}
    assert result_file.hist_percentiles(over) == {"p50": 2.0, "p99": 5000.0, "p99_9": 5000.0,
                                                   "max": 5000.0}
    assert result_file.hist_percentiles({"n": 0, "bins": []})["p50"] is None


@pytest.mark.parametrize("plant", ["python", "native"])
def test_lockstep_keeps_a_setpoint_that_overtakes_the_command(
        bench_cfg: Config, short: scenarios.Scenario, tmp_path: Path, plant: str) -> None:
    """Setpoint k+1 on the bus before command k (another sender, another path): the plant keeps
    it for its next wait instead of dropping it and then waiting for ever."""
    from ehss.codegen.protocol import Codec
    from ehss.hil.rig.can_bus import open_bus, parse_bus
    from ehss.hil.rig.plant_peer import PlantPeer

    spec = parse_bus(f"virtual:test-overtake-{plant}")
    codec = Codec(bench_cfg)
    ids = {k: codec.id(k) for k in ("sensor", "position", "setpoint", "command")}
    me = open_bus(spec)
    peer = PlantPeer(bench_cfg, short, spec, "lockstep", 2, 0.0, 2.0, tmp_path, plant=plant)

    def send(key: str, raw: dict[str, int], alive: int) -> None:
        me.send(pycan.Message(arbitration_id=ids[key], data=codec.encode_raw(key, raw, alive),
                              is_extended_id=False))

    def sensor_pair() -> int:
        got: dict[int, int] = {}
        deadline = time.monotonic() + 5.0
        while len(got) < 2 and time.monotonic() < deadline:
            m = me.recv(0.1)
            if m is not None and m.arbitration_id in (ids["sensor"], ids["position"]):
                got[m.arbitration_id] = m.data[1] & 0x0F
        assert len(got) == 2, f"{plant} plant sent no sensor pair: it lost the setpoint"
        return got[ids["sensor"]]

    setpoint = {"PositionRef": 1000, "Enable": 1, "CompensatorOn": 1}
    try:
        send("setpoint", setpoint, alive=0)
        assert sensor_pair() == 0
        send("setpoint", setpoint, alive=1)                          # overtakes ...
        send("command", {"UCmd": 0, "UDemand": 0, "SensorAlive": 0}, alive=0)   # ... this
        assert sensor_pair() == 1
        send("command", {"UCmd": 0, "UDemand": 0, "SensorAlive": 1}, alive=1)
        res = peer.finish(timeout=10.0)
        assert res.get("steps") == 2, res
    finally:
        peer.kill()
        me.shutdown()
