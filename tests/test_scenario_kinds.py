"""Scenarios for any axis: step, move and profile references, spring and force-profile loads,
their validation (one line naming the key, exit 2), their figures, and the controller's faults
in every run's record (flags and latched fault per period, faults and fault_share, exit 1)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from ehss.cli.main import main
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.hil.rig import hil_run as hil
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.move_plan import plan
from ehss.hil.sim.plant import Plant
from ehss.hil.sim.records import LOOP_COLUMNS, step_figures

STEP = 'kind = "step"\nfrom_m = 0.1\nto_m = 0.1005\nstep_at_s = 0.02\nduration_s = 0.15\n' \
       'settle_s = 0.1\n'
# a fast sine whose pushing load, from 0.1 s of the recorded run on, drives P_1 past the
# supply: the plausibility fault (the load of tests/test_closed_loop_c.py)
PUSHING = dict(amplitude_m=20e-3, frequency_hz=4.0, periods=2.0, settle_s=0.2,
               relief_extend_pa=6.0e6, relief_retract_pa=0.2e6)
PUSH_CSV = "t_s,force_n\n0,0\n0.1,0\n0.12,30000\n"


def _write(tmp_path: Path, text: str, name: str = "sc.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_step_reference_and_start(tmp_path: Path) -> None:
    sc = scenarios.load(str(_write(tmp_path, STEP)), stroke_m=0.2)
    assert (sc.kind, sc.start_m, sc.duration_s) == ("step", 0.1, 0.15)
    assert sc.reference(-0.05) == sc.reference(0.019) == 0.1
    assert sc.reference(0.02) == sc.reference(0.1) == 0.1005


@pytest.mark.parametrize("text, words", [
    (STEP.replace("step_at_s = 0.02", "step_at_s = 0.2"), ["step_at_s", "duration_s"]),
    (STEP.replace("to_m = 0.1005", "to_m = 0.1"), ["to_m"]),
    (STEP.replace("to_m = 0.1005", "to_m = 0.3"), ["from_m/to_m", "stroke"]),
    (STEP + "amplitude_m = 0.01\n", ["amplitude_m", "unknown key"]),
    (STEP.replace("duration_s = 0.15\n", ""), ["duration_s", "missing"]),
    (STEP + "spring_n_m = -5.0\n", ["spring_n_m", ">= 0"]),
    ('kind = "move"\npositions_m = [0.1]\nvelocity_m_s = 0.1\nacceleration_m_s2 = 1\n',
     ["positions_m", "2.."]),
    ('kind = "move"\npositions_m = [0.1, 0.15]\nvelocity_m_s = 0.1\nacceleration_m_s2 = 1\n'
     'repeat = 0\n', ["repeat", "1..1000"]),
    ('kind = "move"\npositions_m = [0.1, 0.25]\nvelocity_m_s = 0.1\nacceleration_m_s2 = 1\n',
     ["positions_m", "stroke"]),
    ('kind = "move"\npositions_m = [0.1, 0.15]\nvelocity_m_s = 0\nacceleration_m_s2 = 1\n',
     ["velocity_m_s", "> 0"]),
    ('kind = "ramp"\n', ["kind", "'step'", "'move'", "'profile'"]),
])
def test_bad_scenarios_name_the_key(tmp_path: Path, text: str, words: list[str]) -> None:
    with pytest.raises(EhssError) as e:
        scenarios.load(str(_write(tmp_path, text)), stroke_m=0.2)
    for w in words:
        assert w in str(e.value)


@pytest.mark.parametrize("csv_text, words", [
    ("t,ref\n0,0.1\n1,0.1\n", ["header", "t_s,ref_m[,force_n]"]),
    ("t_s,ref_m\n0,0.1\n", ["at least 2"]),
    ("t_s,ref_m\n0,0.1\n0,0.11\n", ["line 3", "t_s", "strictly increasing"]),
    ("t_s,ref_m\n0,0.1\n1,nan\n", ["line 3", "ref_m", "finite"]),
    ("t_s,ref_m\n0,0.1\n1,0.1,5\n", ["line 3", "3 values"]),
    ("t_s,ref_m\n0,0.1\n1,0.5\n", ["ref_m", "stroke"]),
    (b"t_s,ref_m\n0,\xff\n", ["not UTF-8"]),
])
def test_bad_profile_files_name_line_and_column(tmp_path: Path, csv_text: str | bytes,
                                                words: list[str]) -> None:
    p = tmp_path / "prof.csv"
    if isinstance(csv_text, bytes):
        p.write_bytes(csv_text)
    else:
        p.write_text(csv_text)
    with pytest.raises(EhssError) as e:
        scenarios.load(str(_write(tmp_path, 'kind = "profile"\nprofile_file = "prof.csv"\n')),
                       stroke_m=0.2)
    for w in words:
        assert w in str(e.value)


def test_profile_interpolates_and_carries_its_force(tmp_path: Path) -> None:
    (tmp_path / "prof.csv").write_text("# recorded\nt_s,ref_m,force_n\n10,0.1,0\n10.5,0.12,100\n"
                                       "11,0.11,-50\n")
    sc = scenarios.load(str(_write(tmp_path, 'kind = "profile"\nprofile_file = "prof.csv"\n')),
                        stroke_m=0.2)
    assert sc.duration_s == pytest.approx(1.0) and sc.start_m == 0.1
    assert sc.reference(0.25) == pytest.approx(0.11)
    assert sc.reference(0.75) == pytest.approx(0.115)
    assert sc.reference(5.0) == pytest.approx(0.11)          # held after the last row
    assert sc.force_at(0.25, 0.1) == pytest.approx(50.0)
    assert sc.varying_load


def test_loads_add_up(tmp_path: Path) -> None:
    (tmp_path / "f.csv").write_text("t_s,force_n\n0,0\n1,1000\n")
    sc = scenarios.load(str(_write(tmp_path, STEP + 'force_n = 10.0\nspring_n_m = 2e4\n'
                                   'force_profile = "f.csv"\n')), stroke_m=0.2)
    assert sc.force_at(0.5, 0.101) == pytest.approx(10.0 + 2e4 * 0.001 + 500.0)
    # the plant takes the force at the start of each period from position and recorded time
    plant = Plant(_bench(), sc)
    plant.step(0.0, 1e-3)
    assert plant.params.F_ext == pytest.approx(10.0 + 2e4 * (0.1 - 0.1) + 0.0)


def _bench() -> Config:
    from ehss import config

    from .conftest import CONFIGS
    return config.load(CONFIGS["bench"])


@pytest.mark.parametrize("jerk", [math.inf, 20.0])
def test_moves_keep_their_limits_and_reach_their_points(jerk: float) -> None:
    v, a = 0.05, 0.5
    p = plan([0.05, 0.15, 0.148, 0.1], velocity=v, acceleration=a, jerk=jerk, dwell_s=0.2,
             repeat=2)
    assert len(p.moves) == 7
    dt = 1e-4
    t = np.arange(0.0, p.duration + dt, dt)
    y = np.array([p.position(x) for x in t])
    vel = np.diff(y) / dt
    acc = np.diff(vel) / dt
    assert np.max(np.abs(vel)) <= v * (1 + 1e-6)
    assert np.max(np.abs(acc)) <= a * 1.01
    if math.isfinite(jerk):
        assert np.max(np.abs(np.diff(acc) / dt)) <= jerk * 1.05
    for m in p.moves:
        assert p.position(m.t_end) == pytest.approx(m.end_m, abs=1e-12)
        assert p.position(m.t_end + 0.5 * m.dwell_s) == pytest.approx(m.end_m, abs=1e-12)
    # the 2 mm move is too short to reach the speed limit
    short = p.moves[1]
    assert short.cruise_s == 0.0 and short.ramp.v < v


def test_step_figures_of_a_first_order_response() -> None:
    sc = scenarios.Scenario(name="s", kind="step", from_m=0.1, to_m=0.11, step_at_s=0.0,
                            length_s=1.0)
    tau = 0.05
    t = np.arange(0.0, 1.0, 1e-4)
    pos = 0.11 - 0.01 * np.exp(-t / tau)
    f = step_figures(sc, {"t_s": t, "pos_m": pos})
    assert f["overshoot_pct"] == 0.0
    assert f["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=2e-4)
    assert f["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=2e-4)
    assert f["steady_state_error_mm"] == pytest.approx(0.0, abs=1e-6)
    over = 0.11 + 0.002 * np.exp(-t / tau) - 0.012 * np.exp(-2 * t / tau)
    assert step_figures(sc, {"t_s": t, "pos_m": over})["overshoot_pct"] > 0.0


def test_a_step_run_records_its_figures(bench_cfg: Config, tmp_path: Path) -> None:
    sc = scenarios.load(str(_write(tmp_path, STEP)), stroke_m=0.2)
    rec = simulate(bench_cfg, sc, controller="fixed", compensator=True)
    s = rec.summary
    assert list(rec.columns) == list(LOOP_COLUMNS)
    assert s["faults"] == [] and s["fault_share"] == 0.0
    assert s["rise_time_s"] is not None and s["settling_time_s"] is not None
    assert abs(s["steady_state_error_mm"]) < 0.02
    assert rec.columns["pos_m"][-1] == pytest.approx(0.1005, abs=2e-5)


def test_a_fault_latches_and_is_in_the_record(bench_cfg: Config) -> None:
    sc = scenarios.load("sine-heavy-load", 0.2).with_(
        **PUSHING, load_t_s=(0.0, 0.1, 0.12), load_force_n=(0.0, 0.0, 30000.0))
    rec = simulate(bench_cfg, sc, controller="fixed", compensator=True)
    (f,) = rec.summary["faults"]
    assert (f["node"], f["code"], f["name"]) == ("controller", 3, "P_1 implausible")
    n_settle = round(sc.settle_s / bench_cfg.controller.sample_period_s)
    first = int(np.argmax(rec.columns["fault"] != 0))
    assert first > 0 and f["period"] == first + n_settle
    # latched: from its first period on, every command is 0 with the fault flag and code
    assert np.all(rec.columns["fault"][first:] == 3) and np.all(rec.columns["fault"][:first] == 0)
    assert np.all(rec.columns["u_cmd"][first:] == 0.0)
    assert np.all(rec.columns["flags"][first:].astype(int) & 8)
    assert rec.summary["fault_share"] == pytest.approx(1.0 - first / len(rec.columns["t_s"]))


def test_cli_sim_exits_1_naming_the_fault_and_its_period(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "push.csv").write_text(PUSH_CSV)
    text = "kind = \"sine\"\ncenter_m = 0.1\nforce_profile = \"push.csv\"\n" + "".join(
        f"{k} = {v}\n" for k, v in PUSHING.items())
    rc = main(["sim", str(_write(tmp_path, text)), "--compensator", "on", "--no-plots",
               "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    (line,) = err
    assert "P_1 implausible (code 3) from period" in line
    summ = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert f"period {summ['faults'][0]['period']}" in line
    with (tmp_path / "out" / "run.csv").open() as fh:
        assert next(csv.reader(fh))[-2:] == ["flags", "fault"]


def test_cli_bad_scenario_is_one_line_exit_2(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["sim", str(_write(tmp_path, STEP + "jerk_m_s3 = 5\n")), "--no-plots"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "jerk_m_s3: unknown key" in err[0]


def test_cli_scenarios_lists_the_bundled_ones(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    names = {s["name"]: s for s in doc["scenarios"]}
    assert {"sine-heavy-load", "flow-map", "step-10mm", "pick-and-place"} <= set(names)
    assert names["step-10mm"]["kind"] == "step" and names["pick-and-place"]["kind"] == "move"
    assert all(s["description"] for s in doc["scenarios"])


def test_hil_runs_a_step_as_the_simulation(bench_cfg: Config, tmp_path: Path) -> None:
    # lockstep over CAN is the loop without CAN, for the new kinds too; the flags and the
    # fault come from the command frames
    sc = scenarios.load(str(_write(tmp_path, STEP.replace("0.15", "0.05"))), stroke_m=0.2)
    want = simulate(bench_cfg, sc, controller="fixed", compensator=True)
    r = hil.run_hil(bench_cfg, sc, bus="virtual:test-step-hil", node="python",
                    compensator=True, out_dir=tmp_path / "run")
    assert r.record.summary["complete"] and r.record.summary["faults"] == []
    for k in ("ref_m", "u_demand", "u_cmd", "flags", "fault"):   # (positions: counts)
        assert np.array_equal(r.record.columns[k], want.columns[k]), k
    assert r.record.summary["overshoot_pct"] == want.summary["overshoot_pct"]


def test_sweep_and_native_plant_refuse_what_they_cannot_run(bench_cfg: Config,
                                                             tmp_path: Path) -> None:
    from ehss.hil.sim.loop_in_c import simulate_sine_c
    from ehss.sweep.runner import Sweep

    step = scenarios.load(str(_write(tmp_path, STEP)), stroke_m=0.2)
    spring = scenarios.load("sine-heavy-load", 0.2).with_(spring_n_m=1e4)
    for sc in (step, spring):
        with pytest.raises(EhssError, match="allowed: a sine scenario with a constant load"):
            Sweep.plan(bench_cfg, sc, [], 1, 0)
        with pytest.raises(EhssError, match="kind 'sine' without spring_n_m"):
            simulate_sine_c(bench_cfg, bench_cfg, sc, True)
    with pytest.raises(EhssError, match="--plant python"):
        hil.run_hil(bench_cfg, spring, bus="virtual:x", plant="native", out_dir=tmp_path)
