"""ehss identify --run: the valve's edges fitted to closed-loop records of an axis whose plant
differs from the config by known amounts (C_dt, R_c, the underlap, the law), from ehss sim run
folders and from the CAN log of an ehss hil run over python-can's virtual bus; the replay of
the logged command through the fitted plant predicts the record far better than the config's
plant; bad run folders are one line, exit 2, nothing written."""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import pytest

from ehss import config
from ehss.cli.main import main

from .conftest import CONFIGS

# two loads: heavy pushes P_1 up while extending, pull pushes P_2 up while retracting; under
# one load alone some edges see too narrow a span of drops to identify their R_c
SCENARIOS = {"heavy": (3.45e6, 0.6e6), "pull": (1.2e6, 2.8e6)}
SINE = """kind = "sine"
amplitude_m = 5e-3
frequency_hz = 0.5
center_m = 0.1
periods = 1.0
settle_s = 0.2
relief_extend_pa = {0}
relief_retract_pa = {1}
"""
# the axis: every edge other than the config's (c_dt 0.61, r_c 170, underlap 0.02, paper)
PAPER = {"law": "paper", "c_dt": 0.66, "r_c": 120.0, "underlap": 0.01}
PCR = {"law": "pcr", "c_dt": 0.64, "p_cr_pa": 0.3e6, "underlap": 0.015}


def _truth(folder: Path, edge: dict[str, Any]) -> Path:
    lines = [CONFIGS["bench"].read_text()]
    for e in ("pa", "at", "pb", "bt"):
        lines.append(f"\n[plant.{e}]\n" + "".join(f"{k} = {v!r}\n" for k, v in edge.items()))
    p = folder / "truth.toml"
    p.write_text("".join(lines).replace("'", '"'))
    config.load(p)
    return p


def _run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, dict[str, Any], str]:
    with warnings.catch_warnings():
        rc = main(["--json", *argv])
    out = capsys.readouterr()
    return rc, (json.loads(out.out) if rc == 0 else {}), out.err


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The axis of PAPER in ehss sim run folders under both loads, and of PCR under the heavy
    load in a sim folder and under the pull load over CAN (ehss hil, lockstep, virtual bus)."""
    root = tmp_path_factory.mktemp("idrun")
    out: dict[str, Path] = {}
    for name, load in SCENARIOS.items():
        (root / f"{name}.toml").write_text(SINE.format(*load))
    for law, edge in (("paper", PAPER), ("pcr", PCR)):
        d = root / law
        d.mkdir()
        truth = _truth(d, edge)
        for name in SCENARIOS:
            if law == "pcr" and name == "pull":
                argv = ["hil", str(root / f"{name}.toml"), "--bus", f"virtual:id-{law}",
                        "--mode", "lockstep"]
            else:
                argv = ["sim", str(root / f"{name}.toml")]
            folder = d / f"{argv[0]}-{name}"
            with warnings.catch_warnings():
                assert main([*argv, "--config", str(truth), "--compensator", "on", "-o",
                             str(folder), "--no-plots", "-q"]) == 0
            out[f"{law}-{argv[0]}-{name}"] = folder
    return out


def _recovered(doc: dict[str, Any], truth: dict[str, Any]) -> None:
    laminar = "R_c" if truth["law"] == "paper" else "p_cr"
    want = {"C_dt": (truth["c_dt"], 0.01),
            laminar: (truth.get("r_c", truth.get("p_cr_pa")), 0.03)}
    for edge, e in doc["edges"].items():
        assert e["law"] == truth["law"] and e["shape"] == "rounded", edge
        est = e["estimates"]
        for name, (v, rel) in want.items():
            assert est[name]["value"] == pytest.approx(v, rel=rel), (edge, name)
            assert not est[name]["held"]
        assert abs(est["underlap"]["value"] - truth["underlap"]) < 1e-3, edge


def test_sim_folders_recover_the_axis_and_the_replay_beats_the_config(
        runs: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fit" / "FITTED.toml"
    rc, doc, err = _run(capsys, ["identify", "--run", str(runs["paper-sim-heavy"]), "--run",
                                 str(runs["paper-sim-pull"]), "--config", str(CONFIGS["bench"]),
                                 "-o", str(out)])
    assert rc == 0, err
    _recovered(doc, PAPER)
    assert doc["data"]["kind"] == "run" and doc["misfits"] == []
    cmp = doc["run"]["compare"]
    for folder in ("paper/sim-heavy", "paper/sim-pull"):
        (fitted,) = [v for k, v in cmp.items() if k.startswith("fitted: ") and folder in k]
        (unfitted,) = [v for k, v in cmp.items() if k.startswith("config: ") and folder in k]
        assert fitted["position_rms_mm"] < 0.1 * unfitted["position_rms_mm"]
        assert fitted["p1_rms_mpa"] < 0.3 * unfitted["p1_rms_mpa"]
        assert fitted["position_fit_pct"] > 95.0 > unfitted["position_fit_pct"]
    cfg = config.load(out)
    assert cfg.plant.pa.C_dt == doc["edges"]["PA"]["estimates"]["C_dt"]["value"]
    assert [Path(f).name for f in doc["files"]] == [
        "FITTED.toml", "FITTED.identify.json", "FITTED.residuals.png", "FITTED.compare.png"]
    assert out.read_text().startswith("# fitted by ehss ")


def test_a_hil_can_log_recovers_another_law(runs: dict[str, Path], tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """The CAN log (can.log with the run's ehss.dbc: 200 Pa and 1 um sensors) beside a sim
    folder: the law pcr chosen, its parameters recovered; each record weighed by its noise."""
    log = runs["pcr-hil-pull"] / "can.log"
    assert log.is_file() and (runs["pcr-hil-pull"] / "ehss.dbc").is_file()
    out = tmp_path / "fit" / "FITTED.toml"
    rc, doc, err = _run(capsys, ["identify", "--run", str(runs["pcr-sim-heavy"]), "--run",
                                 str(log), "--config", str(CONFIGS["bench"]), "-o", str(out)])
    assert rc == 0, err
    _recovered(doc, PCR)
    assert str(log) in doc["run"]["records"]
    (fitted,) = [v for k, v in doc["run"]["compare"].items() if k == f"fitted: {log}"]
    (unfitted,) = [v for k, v in doc["run"]["compare"].items() if k == f"config: {log}"]
    assert fitted["position_rms_mm"] < 0.1 * unfitted["position_rms_mm"]
    assert config.load(out).plant.pb.law == "pcr"


@pytest.mark.parametrize("what,argv,msg", [
    ("missing", ["--run", "{tmp}/nowhere"], "--run {tmp}/nowhere: no such folder"),
    ("empty", ["--run", "{tmp}/empty"], "neither run.csv (ehss sim, hil) nor a CAN log"),
    ("no scenario", ["--run", "{tmp}/run.csv.copy/run.csv"], "give --scenario"),
    ("bad log", ["--run", "{tmp}/can.log", "--scenario", "sine-heavy-load"],
     "not a readable CAN log"),
    ("both", ["{tmp}/ft.csv", "--run", "{tmp}/empty"], "one of them"),
    ("window", ["{tmp}/ft.csv", "--window", "5"], "--scenario and --window go with --run"),
])
def test_bad_runs_are_one_line_and_write_nothing(runs: dict[str, Path], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str],
                                                 what: str, argv: list[str], msg: str) -> None:
    src = runs["paper-sim-heavy"]
    copy = tmp_path / "run.csv.copy"
    copy.mkdir()
    (copy / "run.csv").write_text((src / "run.csv").read_text())
    (tmp_path / "can.log").write_text("(1.0) vcan0 101#ZZ R\n")
    (tmp_path / "empty").mkdir()
    (tmp_path / "ft.csv").write_text("edge,spool,dp_pa,q_m3s\nPA,0.5,1e6,1e-5\n")
    fill = {"tmp": str(tmp_path)}
    out = tmp_path / "fit" / "FITTED.toml"
    rc, _, err = _run(capsys, ["identify", *(a.format(**fill) for a in argv), "--config",
                               str(CONFIGS["bench"]), "-o", str(out)])
    assert rc == 2 and msg.format(**fill) in err, err
    assert err.count("\n") == 1 and not out.exists()
