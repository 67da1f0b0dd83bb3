"""Over real SocketCAN (vcan0, in the VM tier): ``ehss hil`` with examples/bench-cia408.toml in
lockstep, the host as the CANopen master, the native CANopen node and the native PDO plant on
vcan0 with sockets of their own (firmware/linux/ehss_port_canopen.c, hil/native/
plant_canopen.c). The run is the tier's short scenario cut to its settling and the first
0.1 s of the sine; its run.csv equals, column for column, the first rows of the ehss profile's
run of the same bench over vcan0 (tests/vm/conftest.py: native node and plant) written by the
same writer. ``ehss decode`` of the run folder reads can.log with the run's ehss.dbc: every
period's set-point and sensor RPDOs, its SYNC and the device's TPDOs, with the values of the
record, and no EMCY."""

from __future__ import annotations

import io
import json
import tomllib
from contextlib import redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehss.cli.main import main
from ehss.codegen.qformat import Q15_ONE
from ehss.config import Config, load
from ehss.config.resources import example_config
from ehss.hil.rig.hil_result import HilResult
from ehss.hil.sim.outputs import write_csv
from ehss.hil.sim.records import LOOP_COLUMNS
from ehss.hil.sim.scenarios import SCENARIO_DIR, Scenario
from ehss.hil.sim.sensors import quantise

from .conftest import BUS, need_vcan

CONFIG = example_config("bench-cia408.toml")
PERIODS = 0.05          # of the sine: 0.1 s after the settling, 301 control periods in all
PDOS = ("CO_RPDO1", "CO_RPDO2", "CO_RPDO3", "CO_SYNC", "CO_TPDO1", "CO_TPDO2")

pytestmark = pytest.mark.vcan


@dataclass
class CoRun:
    """The CiA 408 run: its folder, ``ehss --json hil``'s document, the decoded frames."""

    cfg: Config
    sc: Scenario
    out: Path
    rc: int
    doc: dict[str, Any]
    decode_rc: int
    frames: list[dict[str, Any]]


def _scenario_file(sc: Scenario, path: Path) -> Path:
    """``sc``'s bundled file with its settling and PERIODS periods (TOML values as JSON's)."""
    data = tomllib.loads((SCENARIO_DIR / f"{sc.name}.toml").read_text())
    data |= {"periods": PERIODS, "settle_s": sc.settle_s}
    path.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in data.items()))
    return path


def _ehss(args: list[str]) -> tuple[int, str]:
    """``ehss ARGS`` in this process (Python's start in the VM costs most of a minute)."""
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(args)
    return rc, buf.getvalue()


@pytest.fixture(scope="module")
def co(short: Scenario, tmp_path_factory: pytest.TempPathFactory) -> CoRun:
    need_vcan()
    tmp = tmp_path_factory.mktemp("cia408-hil")
    scen = _scenario_file(short, tmp / "sine-start.toml")
    out = tmp / "run"
    rc, text = _ehss(["--json", "hil", str(scen), "--config", str(CONFIG), "--bus", BUS,
                      "--node", "native", "--plant", "native", "--compensator", "on",
                      "--no-plots", "-o", str(out)])
    doc = json.loads(text) if text.strip() else {}
    drc, lines = _ehss(["--json", "decode", str(out)])
    frames = [json.loads(ln) for ln in lines.splitlines() if ln.strip()]
    cfg = load(CONFIG)
    return CoRun(cfg, short.with_(periods=PERIODS), out, rc, doc, drc, frames)


def test_the_cia408_run_equals_the_ehss_profiles_column_for_column(
        co: CoRun, ehss_native_lockstep: HilResult, tmp_path: Path) -> None:
    assert co.rc == 0
    (s,) = co.doc["runs"]
    assert (s["profile"], s["bus"], s["node"], s["plant"]) == ("cia408", BUS, "native",
                                                                "native")
    assert s["complete"] and s["faults"] == [] and s["frames_rejected"] == 0
    ident = co.cfg.can.identity
    assert s["canopen"]["identity"] == {"vendor_id": ident.vendor_id,
                                        "product_code": ident.product_code,
                                        "revision": ident.revision, "serial": ident.serial}
    assert s["canopen"]["device"]["state"] == "ACTIVE" and s["canopen"]["emcy"] == []
    ehss = ehss_native_lockstep.record
    assert ehss.summary["profile"] == "ehss" and ehss.summary["complete"]
    n = round(co.sc.duration_s / co.cfg.controller.sample_period_s) + 1
    assert s["periods_recorded"] == n < len(ehss.columns["t_s"])
    # the same run's start: the ehss profile's first n rows, through the same CSV writer
    write_csv(tmp_path / "ehss.csv", {k: ehss.columns[k][:n] for k in LOOP_COLUMNS})
    assert (co.out / "run.csv").read_bytes() == (tmp_path / "ehss.csv").read_bytes()
    u = ehss.columns["u_cmd"][:n]
    assert np.ptp(u) > 0.01 and len(np.unique(u)) > 20      # a loop that moved the valve


def _signals(co: CoRun, name: str) -> list[dict[str, Any]]:
    return [f["signals"] for f in co.frames if f["name"] == name]


def test_the_runs_can_log_decodes_with_its_dbc(co: CoRun,
                                               ehss_native_lockstep: HilResult) -> None:
    """Every frame of every period is in can.log, in order, with the record's values."""
    assert co.decode_rc == 0
    T = co.cfg.controller.sample_period_s
    settle = round(co.sc.settle_s / T)
    total = settle + round(co.sc.duration_s / T) + 1
    names = [f["name"] for f in co.frames]
    assert {k: names.count(k) for k in PDOS} == {k: total for k in PDOS}
    assert "CO_EMCY" not in names and names.count("CO_NMT") == 2   # reset, start
    pdo_names = [nm for nm in names if nm in PDOS]
    assert pdo_names == list(PDOS) * total              # each period: RPDOs, SYNC, TPDOs
    rows = slice(settle, total)                         # the recorded periods
    ehss = ehss_native_lockstep.record.columns
    n = total - settle
    x = co.cfg.sensors.position
    rpdo1 = _signals(co, "CO_RPDO1")
    assert {s["ControlWord"] for s in rpdo1} == {0x7}                     # D H M: ACTIVE
    assert [s["PositionSetpoint"] for s in rpdo1[rows]] == \
        [quantise(r, x.lsb_m, x.max_counts) for r in ehss["ref_m"][:n]]
    assert np.array_equal([s["PositionActual"] * x.lsb_m for s in _signals(co, "CO_RPDO3")
                           [rows]], ehss["pos_m"][:n])
    tpdo1 = _signals(co, "CO_TPDO1")
    assert {(s["StatusWord"] & 0xF, s["FaultCode"]) for s in tpdo1} == {(0xF, 0)}
    assert np.array_equal([s["ValveCommand"] for s in tpdo1[rows]],
                          np.round(ehss["u_cmd"][:n] * Q15_ONE))
    assert {s["ErrorRegister"] for s in _signals(co, "CO_TPDO2")} == {0}
