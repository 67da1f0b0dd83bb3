"""``ehss hil`` with ``can.profile = "cia408"``: the host as the CANopen master
(hil/rig/canopen_master.py), the PDO plant (hil/rig/pdo_plant.py) and the CANopen device on
python-can's virtual bus. A lockstep run equals the ehss profile's number for number; the
master refuses a device whose identity is not the config's; the option and the config agree or
the command says so; the profile's fault kinds each end as their plan says."""

from __future__ import annotations

import dataclasses
import itertools
import time
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.cli.main import main
from ehss.codegen.cache import generated_dir
from ehss.config.errors import EhssError
from ehss.hil.native.plant_faults import Injection
from ehss.hil.rig.can_bus import parse_bus
from ehss.hil.rig.canopen_faults import CANOPEN_FAULT_KINDS, judge
from ehss.hil.rig.canopen_master import CanopenMaster
from ehss.hil.rig.canopen_node import CanopenPythonNode
from ehss.hil.rig.fault_campaign import run_campaign
from ehss.hil.rig.hil_result import HilResult
from ehss.hil.rig.hil_run import run_hil
from ehss.hil.sim.records import LOOP_COLUMNS
from ehss.hil.sim.scenarios import Scenario, load

from .conftest import CONFIGS, EXAMPLES

CIA408 = EXAMPLES / "bench-cia408.toml"

_bus = itertools.count()


def _profile(cfg: config.Config, profile: str) -> config.Config:
    return cfg.replace(can=dataclasses.replace(cfg.can, profile=profile))


@pytest.fixture(scope="module")
def co_cfg(bench_cfg: config.Config) -> config.Config:
    return _profile(bench_cfg, "cia408")


@pytest.fixture(scope="module")
def short(bench_cfg: config.Config) -> Scenario:
    return load("sine-heavy-load", bench_cfg.cylinder.stroke).with_(settle_s=0.03, periods=0.08)


def _run(cfg: config.Config, sc: Scenario, out: Path, *, compensator: bool = True,
         inject: tuple[Injection, ...] = (), node: str = "python",
         plant: str = "python") -> HilResult:
    return run_hil(cfg, sc, bus=f"virtual:cia408-{next(_bus)}", out_dir=out,
                   compensator=compensator, inject=inject, node=node, plant=plant)


@pytest.mark.parametrize("compensator, node, plant", [
    (True, "python", "python"), (False, "python", "python"), (True, "native", "python"),
    (True, "python", "native"), (False, "native", "native")])
def test_lockstep_equals_the_ehss_profile_bit_for_bit(bench_cfg: config.Config,
                                                      co_cfg: config.Config, short: Scenario,
                                                      tmp_path: Path, compensator: bool,
                                                      node: str, plant: str) -> None:
    ehss = _run(bench_cfg, short, tmp_path / "ehss", compensator=compensator).record
    co = _run(co_cfg, short, tmp_path / "co", compensator=compensator, node=node,
              plant=plant).record
    assert ehss.summary["profile"] == "ehss" and co.summary["profile"] == "cia408"
    assert co.summary["complete"] and co.summary["faults"] == []
    assert len(co.columns["t_s"]) == len(ehss.columns["t_s"]) > 100
    for k in LOOP_COLUMNS:
        assert np.array_equal(co.columns[k], ehss.columns[k], equal_nan=True), k
    u = co.columns["u_cmd"]
    assert np.ptp(u) > 0.05 and len(np.unique(u)) > 50      # a loop that moved the valve
    assert co.summary["canopen"]["identity"]["revision"] == co_cfg.can.identity.revision
    assert co.summary["canopen"]["device"]["state"] == "ACTIVE"


def test_the_master_refuses_a_device_of_another_identity(co_cfg: config.Config) -> None:
    gen = generated_dir(co_cfg)
    ch = f"virtual:cia408-{next(_bus)}"
    device = CanopenPythonNode(co_cfg, gen, parse_bus(ch))
    other = co_cfg.replace(can=dataclasses.replace(
        co_cfg.can, identity=dataclasses.replace(co_cfg.can.identity, vendor_id=0x1234)))
    master = CanopenMaster(other, gen, parse_bus(ch), timeout_s=3.0)
    device.start()
    try:
        with pytest.raises(EhssError, match=r"can\.identity\.vendor_id: .*0x00001234"):
            master.boot(compensator=True)
    finally:
        master.close()
        device.stop()


@pytest.mark.parametrize("args, fragment", [
    (["--profile", "ehss"], "--profile: got 'ehss' but the config's can.profile is 'cia408'"),
    (["--plant", "native", "--inject", "setpoint-late@5"],
     "--inject: with --plant native and can.profile = \"cia408\""),
    (["--mode", "realtime"], "--mode: got 'realtime' with can.profile = \"cia408\""),
    (["--inject", "bad-crc@5"], "--inject: got bad-crc@5 with can.profile = \"cia408\""),
])
def test_what_the_profile_cannot_run_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                 args: list[str], fragment: str) -> None:
    out = tmp_path / "out"
    rc = main(["hil", "sine-heavy-load", "--config", str(CIA408), "--bus",
               "virtual:cia408-cli", "-o", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment in err[0]
    assert not out.exists() or not any(out.rglob("*.csv"))


def test_the_ehss_config_refuses_the_cia408_option(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    rc = main(["hil", "sine-heavy-load", "--config", str(CONFIGS["bench"]), "--profile",
               "cia408", "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "'cia408'" in err[0] and "'ehss'" in err[0]


@pytest.mark.parametrize("kind", CANOPEN_FAULT_KINDS)
def test_each_fault_kind_ends_as_its_plan_says(co_cfg: config.Config, short: Scenario,
                                               tmp_path: Path, kind: str) -> None:
    at = 40
    t0 = time.monotonic()
    r = _run(co_cfg, short, tmp_path, inject=(Injection(kind, at),)).record
    row = judge(kind, r.summary, at, co_cfg.can.timeout_periods)
    assert row["ok"], (row["why"], time.monotonic() - t0)
    if kind == "sdo-read-only":
        assert row["device_state"] == "ACTIVE" and r.summary["complete"]
        assert np.all(r.columns["fault"] == 0)
    else:
        assert row["device_state"] == "FAULT_DISABLED"
        # from the safe state on, every period's valve command is 0 and the code latched
        n_settle = int(round(short.settle_s / co_cfg.controller.sample_period_s))
        safe = r.summary["canopen"]["safe_period"] - n_settle
        assert np.all(r.columns["u_cmd"][safe:] == 0) and np.all(r.columns["fault"][safe:] > 0)
        assert np.all(r.columns["fault"][:max(at - n_settle, 0)] == 0)


def test_the_campaign_tabulates_the_emcy_and_the_408_state(co_cfg: config.Config,
                                                           bench_cfg: config.Config,
                                                           tmp_path: Path) -> None:
    sc = load("sine-heavy-load", bench_cfg.cylinder.stroke)
    (o,) = run_campaign(co_cfg, sc, bus=None, nodes=("python",), out_dir=tmp_path,
                        kinds=("wrong-pdo-length",))
    assert o.ok, o.why
    assert (o.emcy, o.device_state, o.expected) == ("0x8210 0x8251", "FAULT_DISABLED",
                                                    "5 setpoint timeout")
    assert o.periods_to_safe == o.detectable_after == co_cfg.can.timeout_periods
    assert (tmp_path / "campaign.csv").read_text().splitlines()[0].endswith("emcy,device_state")
    with pytest.raises(EhssError, match="--kind: got 'bad-crc' with can.profile"):
        run_campaign(co_cfg, sc, bus=None, nodes=("python",), out_dir=tmp_path,
                     kinds=("bad-crc",))
