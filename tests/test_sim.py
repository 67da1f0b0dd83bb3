"""The rig without CAN (ehss.hil.sim.loop_stepped, ehss.hil.sim.outputs): the paper's experiments
reproduced, the fixed-point controller against the double model, model mismatch, outputs and
the `ehss sim` command."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from ehss.cli import main as cli
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.controllers import make_controller
from ehss.hil.sim.outputs import write_outputs
from ehss.hil.sim.records import Record

SUMMARY_KEYS = {"scenario", "compensator", "controller", "bus", "node", "max_abs_error_mm",
                "rms_error_mm", "dp_min_mpa", "dp_max_mpa"}

CONTROLLER = "fixed"


@pytest.fixture(scope="module")
def sine_runs(bench_cfg: Config) -> dict[tuple[str, bool], Record]:
    sc = scenarios.load("sine-heavy-load")
    kinds = ["double", "fixed"]
    return {(k, c): simulate(bench_cfg, sc, controller=k, compensator=c)
            for k in kinds for c in (False, True)}


def test_sine_compensator_cuts_the_max_error(sine_runs: dict) -> None:
    on = sine_runs[(CONTROLLER, True)].summary["max_abs_error_mm"]
    off = sine_runs[(CONTROLLER, False)].summary["max_abs_error_mm"]
    assert on <= 0.6 * off
    assert off > 0.1  # the load does hurt the loop without the compensator


def test_sine_p1_swings_like_the_paper(sine_runs: dict) -> None:
    for comp in (False, True):
        s = sine_runs[(CONTROLLER, comp)].summary
        # paper: P_1 from about 2 to 4.2 MPa
        assert 1.6 <= s["p1_min_mpa"] <= 2.4
        assert 3.8 <= s["p1_max_mpa"] <= 4.6


def test_sine_tracks_the_reference(sine_runs: dict) -> None:
    cols = sine_runs[(CONTROLLER, True)].columns
    assert np.ptp(cols["pos_m"]) == pytest.approx(np.ptp(cols["ref_m"]), rel=0.1)
    assert np.all(cols["p1_pa"] >= 0) and np.all(cols["p2_pa"] >= 0)


def test_error_after_startup_leaves_out_the_transient(sine_runs: dict) -> None:
    """The max error of the compensated run is the start-up transient; after the start-up
    (a quarter period) the error is periodic, so its max is that of the last period alone."""
    sc = scenarios.load("sine-heavy-load")
    for comp in (False, True):
        rec = sine_runs[(CONTROLLER, comp)]
        s, t, err = rec.summary, rec.columns["t_s"], np.abs(rec.columns["err_m"]) * 1e3
        assert s["startup_s"] == pytest.approx(0.25 / sc.frequency_hz)
        after = s["max_abs_error_after_startup_mm"]
        last = err[t >= sc.duration_s - 1.0 / sc.frequency_hz].max()
        assert after == pytest.approx(last, rel=0.01)
        assert s["rms_error_after_startup_mm"] <= s["rms_error_mm"] * 1.05
    on = sine_runs[(CONTROLLER, True)].summary
    assert on["max_abs_error_after_startup_mm"] < 0.85 * on["max_abs_error_mm"]


def test_fixed_point_matches_double_controller(sine_runs: dict) -> None:
    for comp in (False, True):
        f = sine_runs[("fixed", comp)].summary["max_abs_error_mm"]
        d = sine_runs[("double", comp)].summary["max_abs_error_mm"]
        assert abs(f - d) <= 0.02 * d


def test_mismatched_plant_still_benefits(bench_cfg: Config) -> None:
    """The plant's R_c and nu 30 % off the controller's: the compensator still wins."""
    sc = scenarios.load("sine-heavy-load").with_(periods=2.0)
    for rc, nu in ((1.3, 1.3), (0.7, 0.7), (1.3, 0.7)):
        cfg = bench_cfg.replace(plant=dataclasses.replace(
            bench_cfg.plant, R_c=bench_cfg.valve.R_c * rc, nu=bench_cfg.oil.nu * nu))
        ctrl = make_controller(cfg, CONTROLLER)
        off = simulate(cfg, sc, ctrl=ctrl, compensator=False).summary
        on = simulate(cfg, sc, ctrl=ctrl, compensator=True).summary
        assert on["max_abs_error_mm"] < off["max_abs_error_mm"]


def test_flow_compensated_within_20_percent(bench_cfg: Config) -> None:
    sc = scenarios.load("flow-compensated").with_(
        inputs=(-0.15, -0.08, -0.04, 0.04, 0.08, 0.15), dps_pa=(0.5e6, 1.0e6, 2.0e6, 4.0e6))
    rec = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=True)
    c = rec.columns
    assert np.allclose(c["dp_pa"], c["dp_target_pa"], rtol=0.02)  # the bench held the drop
    assert np.all(np.abs(c["q_m3_s"] - c["q_expected_m3_s"]) <= 0.2 * np.abs(c["q_expected_m3_s"]))
    off = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=False).columns
    # without it the laminar valve misses the expected flow badly at low drops
    low = off["dp_target_pa"] == 0.5e6
    assert np.all(np.abs(off["q_m3_s"][low]) < 0.5 * np.abs(off["q_expected_m3_s"][low]))


def test_dp_sweep_compensated_flat_uncompensated_falls(bench_cfg: Config) -> None:
    sc = scenarios.load("dp-sweep")
    on = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=True).columns
    off = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=False).columns
    assert set(on["u_demand"].tolist()) == {0.05}
    sel = (on["dp_target_pa"] >= 0.5e6) & (on["dp_target_pa"] <= 4e6)
    q = on["q_m3_s"][sel]
    assert q.max() - q.min() <= 0.05 * q.max()
    qo = off["q_m3_s"]
    q4 = qo[off["dp_target_pa"] == 4e6][0]
    q05 = qo[off["dp_target_pa"] == 0.5e6][0]
    assert q05 < 0.7 * q4
    # and the compensator opened the valve further as the drop fell (paper Fig. 8)
    order = np.argsort(on["dp_target_pa"])
    assert np.all(np.diff(on["u_cmd"][order]) < 0)


def test_flow_map_cd_falls_at_low_drop(bench_cfg: Config) -> None:
    sc = scenarios.load("flow-map").with_(inputs=(-0.1, 0.05, 0.15), dps_pa=(0.5e6, 3.0e6))
    c = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=False).columns
    for u in (-0.1, 0.05, 0.15):
        lo = c["cd"][(c["u_demand"] == u) & (c["dp_target_pa"] == 0.5e6)][0]
        hi = c["cd"][(c["u_demand"] == u) & (c["dp_target_pa"] == 3.0e6)][0]
        assert 0 < lo < hi < bench_cfg.valve.C_dt
    # flow sign follows the input
    assert np.all(np.sign(c["q_m3_s"]) == np.sign(c["u_demand"]))


def test_compensated_cd_is_the_valves_at_the_commanded_opening(bench_cfg: Config) -> None:
    """With the compensator on the valve opens further than demanded; its C_d, at the opening
    commanded, stays below C_dt and near the orifice law's (the plant's underlap adds a little
    flow the law has not)."""
    sc = scenarios.load("flow-map").with_(inputs=(-0.15, -0.05, 0.05, 0.15),
                                          dps_pa=(0.5e6, 3.0e6))
    c = simulate(bench_cfg, sc, controller=CONTROLLER, compensator=True).columns
    assert np.all(np.abs(c["u_cmd"]) > np.abs(c["u_demand"]))
    assert np.all(c["cd"] <= bench_cfg.valve.C_dt)
    assert np.allclose(c["cd"], c["cd_model"], rtol=0.1)


def test_write_outputs_for_both_settings(bench_cfg: Config, tmp_path: Path,
                                         sine_runs: dict) -> None:
    recs = [sine_runs[(CONTROLLER, False)], sine_runs[(CONTROLLER, True)]]
    info = write_outputs(tmp_path, recs, cfg=bench_cfg)
    top = json.loads((tmp_path / "summary.json").read_text())
    assert [r["compensator"] for r in top["runs"]] == [False, True]
    for sub in ("comp-off", "comp-on"):
        s = json.loads((tmp_path / sub / "summary.json").read_text())
        assert SUMMARY_KEYS <= set(s)
        assert s["controller"] == CONTROLLER and s["bus"] is None and s["node"] is None
        header = (tmp_path / sub / "run.csv").read_text().splitlines()[0].split(",")
        assert {"t_s", "ref_m", "pos_m", "err_m", "p1_pa", "p2_pa"} <= set(header)
    names = {Path(p).name for p in info["plots"]}
    assert names == {"position.png", "error.png", "pressures.png"}
    for p in info["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_sim_runs_and_writes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = tmp_path / "quick.toml"
    sc.write_text('kind = "steady"\ninputs = [0.05, -0.05]\ndps_pa = [1e6, 3e6]\n'
                  'center_m = 0.1\nhold_s = 0.4\nmeasure_s = 0.1\n')
    out = tmp_path / "out"
    rc = cli.main(["sim", str(sc), "--compensator", "on", "--controller", CONTROLLER,
                   "-o", str(out)])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(s) and s["scenario"] == "quick" and s["compensator"] is True
    assert 0.9 < s["dp_min_mpa"] < 1.1 and 2.9 < s["dp_max_mpa"] < 3.1
    assert {p.name for p in out.glob("*.png")} == {"flow.png", "cd.png", "flow_error.png"}


@pytest.mark.parametrize("argv, words", [
    (["sim", "no-such-scenario"], ["no-such-scenario", "sine-heavy-load", "dp-sweep"]),
    (["sim", "dp-sweep", "--compensator", "maybe"], ["--compensator", "'on', 'off', 'both'"]),
    (["sim", "dp-sweep", "--controller", "analog"], ["--controller", "'fixed', 'double'"]),
    (["sim", "dp-sweep", "--config", "/nonexistent.toml"], ["/nonexistent.toml"]),
    (["sim"], ["SCENARIO"]),
])
def test_cli_sim_bad_input_is_one_line_exit_2(argv: list[str], words: list[str],
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    for w in words:
        assert w in err


@pytest.mark.parametrize("text, words", [
    ('kind = "ramp"\n', ["kind", "'sine'", "'steady'"]),
    ('kind = "sine"\namplitude_m = 5e-3\nfrequency_hz = 0.5\nperiods = 1\ncenter_m = 0.1\n'
     'colour = 3\n', ["colour", "unknown key"]),
    ('kind = "sine"\namplitude_m = 5e-3\nperiods = 1\ncenter_m = 0.1\n', ["frequency_hz",
                                                                          "missing"]),
    ('kind = "sine"\namplitude_m = 5e-3\nfrequency_hz = -1\nperiods = 1\ncenter_m = 0.1\n',
     ["frequency_hz", "> 0"]),
    ('kind = "sine"\namplitude_m = 0.5\nfrequency_hz = 1\nperiods = 1\ncenter_m = 0.1\n',
     ["stroke"]),
    ('kind = "steady"\ninputs = [1.5]\ndps_pa = [1e6]\ncenter_m = 0.1\n', ["inputs", "1.5"]),
    ('kind = "steady"\ninputs = [0.1]\ndps_pa = []\ncenter_m = 0.1\n', ["dps_pa"]),
])
def test_bad_scenarios_are_named(tmp_path: Path, text: str, words: list[str]) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(EhssError) as e:
        scenarios.load(str(p), stroke_m=0.2)
    for w in words:
        assert w in str(e.value)


def test_all_named_scenarios_load() -> None:
    assert set(scenarios.available()) >= {"flow-map", "flow-compensated", "dp-sweep",
                                          "sine-heavy-load"}
    for name in scenarios.available():
        assert scenarios.load(name, stroke_m=0.2).name == name


def test_scenarios_of_a_kind() -> None:
    for kind in ("sine", "steady"):
        named = scenarios.available(kind)
        assert named and named == [n for n in scenarios.available()
                                   if scenarios.load(n, stroke_m=0.2).kind == kind]
