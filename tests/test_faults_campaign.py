"""The fault campaign (`ehss faults`) on the virtual bus, both controller nodes: every kind is
injected into a short run and its outcome judged (fault seen, safe state, log complete, nothing
lost). The real-time kinds run with a 100-period CAN timeout (``rt_cfg``): this machine is
shared, and a Python peer starved for the bench's 20 ms would time out before the injection.
No timing is asserted: the periods to the safe state are printed in the table, and asserted
only for lockstep runs, where periods are exact."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from ehss.cli.main import main
from ehss.config import Config
from ehss.hil.rig import fault_campaign as campaign
from ehss.hil.sim import scenarios
from ehss.hil.rig.inject import FAULT_KINDS, HOST_FAULT_KINDS
from ehss.hil.native.plant_faults import PLANT_FAULT_KINDS

NODES = ("python", "native")


def _by_kind(outcomes: list[campaign.Outcome]) -> dict[tuple[str, str], campaign.Outcome]:
    return {(o.kind, o.node): o for o in outcomes}


def _run(cfg: Config, kinds: tuple[str, ...], out: Path) -> dict[tuple[str, str],
                                                                 campaign.Outcome]:
    sc = scenarios.load("sine-heavy-load", cfg.cylinder.stroke)
    got = _by_kind(campaign.run_campaign(cfg, sc, bus=None, nodes=NODES, out_dir=out,
                                         kinds=kinds))
    assert set(got) == {(k, n) for k in kinds for n in NODES}
    rows = json.loads((out / "campaign.json").read_text())
    assert [(r["kind"], r["node"]) for r in rows] == [(k, n) for k in kinds for n in NODES]
    assert (out / "campaign.csv").read_text().count("\n") == len(rows) + 1
    for o in got.values():
        assert o.log_complete, o
        assert (out / o.kind / o.node / "summary.json").exists()
    return got


def test_every_kind_has_a_plan() -> None:
    assert set(campaign.PLANS) == set(FAULT_KINDS)


@pytest.fixture(scope="module")
def host_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("campaign-host")


@pytest.fixture(scope="module")
def host_kinds(rt_cfg: Config, host_out: Path) -> dict[tuple[str, str], campaign.Outcome]:
    return _run(rt_cfg, HOST_FAULT_KINDS, host_out)


@pytest.mark.parametrize("node", NODES)
def test_floods_change_nothing(host_kinds: dict[tuple[str, str], campaign.Outcome],
                               node: str) -> None:
    for kind, rejected in (("flood-bad", 200), ("flood-unknown", 0)):
        o = host_kinds[(kind, node)]
        assert o.ok and o.fault_seen == "none" and o.nothing_lost, o
        assert o.rejected == rejected, o


@pytest.mark.parametrize("node", NODES)
def test_timeouts_and_deaths_are_seen(host_kinds: dict[tuple[str, str], campaign.Outcome],
                                      host_out: Path, rt_cfg: Config, node: str) -> None:
    sp = host_kinds[("setpoint-loss", node)]
    assert sp.fault_seen == "5 setpoint timeout", sp
    # from the fault on every command is 0: the last 50 periods recorded are well after it
    with (host_out / "setpoint-loss" / node / "run.csv").open() as fh:
        u = [float(row["u_cmd"]) for row in csv.DictReader(fh)]
    assert len(u) > 50 and u[-50:] == [0.0] * 50
    # counted from the last setpoint sent, at or before the injection
    assert sp.detectable_after is not None
    assert 0 < sp.detectable_after <= rt_cfg.can.timeout_periods, sp
    assert sp.periods_to_safe is not None and sp.periods_to_safe > 0, sp
    pd = host_kinds[("plant-death", node)]
    assert pd.fault_seen.startswith("4 sensor timeout") and "plant: died" in pd.fault_seen, pd
    assert pd.periods_to_safe is not None and pd.detectable_after is not None, pd
    cd = host_kinds[("controller-death", node)]
    assert "controller: died" in cd.fault_seen, cd


def test_controller_death_takes_the_plant_to_its_fail_safe(
        host_kinds: dict[tuple[str, str], campaign.Outcome]) -> None:
    """Needs the plant's command timeout (the plant helper's branch)."""
    for node in NODES:
        cd = host_kinds[("controller-death", node)]
        assert "plant: command timeout: fail-safe" in cd.fault_seen, cd
        assert cd.periods_to_safe is not None and cd.detectable_after is not None, cd


def test_plant_kinds(rt_cfg: Config, tmp_path: Path) -> None:
    """Needs the plant's injections (the plant helper's branch) and fault 6 (the faults
    helper's): frame faults are rejected and change nothing; a stalled sensor and a lost
    supply end in their fault codes."""
    got = _run(rt_cfg, PLANT_FAULT_KINDS, tmp_path)
    for node in NODES:
        for kind in ("bad-crc", "repeated-counter", "short-frame", "out-of-range",
                     "stale-frame"):
            o = got[(kind, node)]
            assert o.ok and o.fault_seen == "none" and o.nothing_lost and o.rejected > 0, o
        jump = got[("counter-jump", node)]       # the refused pair, then a new sequence
        assert jump.ok and jump.fault_seen == "none" and jump.nothing_lost, jump
        # the controller's sensor timeout; with no sensors it sends no command after its
        # faulted one, so the valve's command timeout follows (both are safe states)
        assert got[("sensor-stall", node)].fault_seen in (
            "4 sensor timeout", "4 sensor timeout, plant: command timeout: fail-safe")
        supply = got[("supply-loss", node)]
        assert supply.fault_seen == "6 supply loss", supply
        # lockstep: periods are exact, so the goal is no timing here
        assert supply.ok, supply


def test_cli_faults_prints_the_table_and_writes_it(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    assert main(["faults", "--kind", "flood-unknown,flood-bad", "--node", "python", "-o",
                 str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for word in ("kind", "periods to safe", "log complete", "nothing lost", "flood-unknown",
                 "flood-bad", "2 of 2 met their goal"):
        assert word in out, out
    rows = json.loads((tmp_path / "campaign.json").read_text())
    assert [r["ok"] for r in rows] == [True, True]


@pytest.mark.parametrize("args,msg", [
    (["--kind", "bad-crc,meltdown"], "--kind: got 'meltdown'; allowed: bad-crc,"),
    (["--node", "java"], "--node: invalid choice: 'java'"),
    (["--bus", "kvasar:0"], "unknown interface 'kvasar'"),
])
def test_cli_faults_bad_arguments(capsys: pytest.CaptureFixture[str], args: list[str],
                                  msg: str, tmp_path: Path) -> None:
    assert main(["faults", *args, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
