"""ehss tune: the hydraulic natural frequency over the stroke and its worst position, the
damping, the loop's velocity gain, the rule's gain, the closed-loop check of candidates, the
tuned config; and ehss sweep varying the controller's gain."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from ehss import config
from ehss.cli.main import main
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.hil.sim.plant import PlantParams
from ehss.sweep.cases import Job, controller_config, run_case
from ehss.sweep.spec import parse_vary
from ehss.hil.sim import scenarios
from ehss.tune import check, rule
from ehss.tune.hydraulics import hydraulics
from ehss.tune.tuned import write_tuned


def test_worst_position_is_where_the_oil_spring_is_softest(any_cfg: Config) -> None:
    h = hydraulics(any_cfg)
    pp = PlantParams.from_config(any_cfg)
    # d/dy (A1^2/V1 + A2^2/V2) = 0 where V1 / V2 = (A1 / A2)^(3/2)
    v1, v2, _, _ = pp.volumes(h.y_worst_m)
    assert v1 / v2 == pytest.approx((pp.A1 / pp.A2) ** 1.5, rel=0.02)
    for y in (0.0, 0.3 * pp.stroke, pp.stroke):
        assert pp.natural_frequency(y) >= h.w_h
    assert h.w_h_max > h.w_h


def test_velocity_gain_is_the_compensated_flow_gain(bench_cfg: Config) -> None:
    h = hydraulics(bench_cfg)
    v, s = bench_cfg.valve, bench_cfg.supply
    k_e = v.C_dt * v.w * math.sqrt((s.P_S - s.P_R) / bench_cfg.oil.rho)
    area = math.pi / 4.0 * bench_cfg.cylinder.bore ** 2
    assert h.k_v(450.0) == pytest.approx(450.0 * k_e * v.L / area, rel=1e-9)
    assert h.k_p(h.k_v(123.0)) == pytest.approx(123.0)


def test_damping_grows_with_friction(bench_cfg: Config) -> None:
    more = bench_cfg.replace(plant=dataclasses.replace(bench_cfg.plant, viscous_n_s_m=20000.0))
    assert hydraulics(more).zeta_h > 2.0 * hydraulics(bench_cfg).zeta_h > 0.0


def test_recommended_gain_is_the_rule_rounded_down(any_cfg: Config) -> None:
    h = hydraulics(any_cfg)
    exact = h.k_p(min(h.w_h, h.w_v) / 3.0)
    rec = rule.recommended_k_p(h)
    assert 0.9 * exact < rec <= exact
    assert rule.rule_margin(h, rec) >= 1.0 > rule.rule_margin(h, 1.2 * exact)


def test_check_passes_a_tame_gain_and_fails_a_wild_one(bench_cfg: Config,
                                                        tmp_path: Path) -> None:
    h = hydraulics(bench_cfg)
    rec = rule.recommended_k_p(h)
    step = check.step_scenario(bench_cfg, h, rec, h.k_v(450.0))
    assert step.kind == "step" and abs(step.from_m - h.y_worst_m) < 1e-3
    tame = check.run_candidate(bench_cfg, h, 450.0, "config", step, None)
    wild = check.run_candidate(bench_cfg, h, 2.0 * rec, "", step, None)
    assert tame.passes and tame.step["overshoot_pct"] < check.MAX_OVERSHOOT_PCT
    assert not wild.passes and wild.step["overshoot_pct"] > check.MAX_OVERSHOOT_PCT
    assert check.chosen([tame, wild]) is tame
    out = write_tuned(tmp_path / "tuned.toml", bench_cfg, h, tame)
    tuned = config.load(out)
    assert tuned.controller.K_p == 450.0 and tuned.cylinder == bench_cfg.cylinder
    assert out.read_text().startswith("# tuned by ehss")


def test_cli_tune_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    from .conftest import CONFIGS

    out = tmp_path / "tuned.toml"
    out.write_text("keep me")
    assert main(["tune", str(CONFIGS["bench"]), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exists" in err[0] and "--force" in err[0]
    assert out.read_text() == "keep me"
    assert main(["tune", str(CONFIGS["bench"]), "--force"]) == 2
    assert main(["tune", str(CONFIGS["bench"]), "--scenario", "flow-map"]) == 2


def test_sweep_varies_the_gain_one_controller_per_value(bench_cfg: Config) -> None:
    sc = scenarios.load("sine-heavy-load", 0.2).with_(periods=0.5, settle_s=0.2)
    v = parse_vary("controller.k_p_per_m=choice(450,900)", bench_cfg, sc)
    assert v.key == "controller.k_p_per_m" and v.args == (450.0, 900.0)
    for bad, word in (("controller.k_p_per_m=normal(450,10)", "grid"),
                      ("controller.sample_period_s=choice(1e-3)", "may not vary"),
                      ("valve.c_dt=pct(5)", "controller.k_p_per_m")):
        with pytest.raises(EhssError, match=word):
            parse_vary(bad, bench_cfg, sc)
    job = Job.of(bench_cfg, sc)
    a = controller_config(job, {"controller.k_p_per_m": 900.0})
    assert a is controller_config(job, {"controller.k_p_per_m": 900.0})   # cached
    assert a.controller.K_p == 900.0
    assert controller_config(job, {}).controller.K_p == 450.0
    rows = [run_case(job, i, {"controller.k_p_per_m": k}) for i, k in enumerate((450.0, 900.0))]
    assert all(r["status"] == "ok" for r in rows)
    assert rows[1]["err_max_mm_on"] < 0.8 * rows[0]["err_max_mm_on"]
