"""The loop step around the compensator: the P_1 bound from the cylinder's force balance and its
persistence, the velocity feedforward, and what a drop below delta_min commands; the design's
integers, the generated C at the boundary values and bit for bit against the golden model."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehss import config
from ehss.codegen import design, golden, loop_design, model
from ehss.codegen.build import Flavor
from ehss.config import from_dict, to_dict
from ehss.config.errors import DesignError

from .conftest import EXAMPLES, host_for
from .test_ctrl_c import ForcedHost, loop_series

AXIS = EXAMPLES / "axis-16mpa.toml"


def variant(cfg: config.Config, **keys: Any) -> config.Config:
    """cfg with some keys changed ("section.key" written as section__key)."""
    doc = to_dict(cfg)
    for k, v in keys.items():
        sec, name = k.split("__")
        doc[sec][name] = v
    return from_dict(doc)


@pytest.fixture(scope="module")
def axis_cfg() -> config.Config:
    return config.load(AXIS)


@pytest.fixture(scope="module", params=["bench", "axis", "axis-edges"])
def ff_cfg(request: pytest.FixtureRequest, bench_cfg: config.Config,
           axis_cfg: config.Config) -> config.Config:
    """The bench and the 16 MPa axis with the feedforward on; the axis once more with an A->T
    edge of its own C_dt (so each direction has its own gain)."""
    base = bench_cfg if request.param == "bench" else axis_cfg
    if request.param == "axis-edges":
        base = variant(base, valve__at={"c_dt": 0.55})
    return variant(base, controller__feedforward=True)


# --------------------------------------------------------------------------------------------
# The P_1 bound


def test_the_bound_allows_every_static_state_of_a_load_in_range(axis_cfg: config.Config
                                                                 ) -> None:
    """The 16 MPa axis (examples/axis-16mpa.toml) without a declared force: retracting under
    42 kN (inside P_S A_a), the A chamber holds (F + A_b P_2) / A_a with P_2 up to P_S,
    24.3 MPa, above P_S = 16 MPa; the bound at every supply reading allows it, and the
    pressures a load of P_S A_a can make."""
    d = design.design(axis_cfg)
    pl, cyl, lsb = d.plausibility, axis_cfg.cylinder, axis_cfg.sensors.pressure.lsb_pa
    assert not pl.force_declared and pl.force_n == pytest.approx(16e6 * cyl.area_a)
    ps = np.arange(axis_cfg.sensors.pressure.max_counts + 1)
    for force in (42e3, pl.force_n):
        p1 = np.maximum(ps, (force + cyl.area_b * ps * lsb) / cyl.area_a / lsb)
        assert np.all(np.floor(p1 + 1.0) <= pl.bound(ps))
    assert (42e3 + cyl.area_b * 16e6) / cyl.area_a > 24e6
    assert pl.p1_max_pa == pytest.approx((pl.force_n + cyl.area_b * 16e6) / cyl.area_a)
    assert pl.p2_max_pa == pytest.approx((pl.force_n + cyl.area_a * 16e6) / cyl.area_b)


def test_a_declared_force_sets_the_bound(axis_cfg: config.Config) -> None:
    small = design.design(variant(axis_cfg, cylinder__max_external_force_n=20e3)).plausibility
    big = design.design(axis_cfg).plausibility
    assert small.force_declared and small.force_n == 20e3
    ps = np.arange(0, 4096, 7)
    assert np.all(small.bound(ps) <= big.bound(ps)) and small.bound(2621) < big.bound(2621)
    # with no load at all the bound is the supply's (plus the margin and the rounding)
    none = design.design(variant(axis_cfg, cylinder__max_external_force_n=1.0)).plausibility
    assert none.bound(2621) == 2621 + none.tol_counts


def test_a_bound_above_full_scale_has_no_check(bench_cfg: config.Config) -> None:
    """Where even ps = 0 allows full scale, the C has no P_1 check and never reports it."""
    cfg = variant(bench_cfg, cylinder__max_external_force_n=20e3)   # 10.2 MPa on the bore
    d = design.design(cfg)
    assert not d.plausibility.can_fire
    h = host_for(cfg)
    assert not hasattr(h.new_loop(), "p1_high_steps")
    loop = h.new_loop()
    for _ in range(5):
        h.lib.ehss_loop_step(loop, 100_000, 100_000, d.p_max_counts, 0, 0)
        assert loop.fault == 0


@pytest.mark.parametrize("name", ["bench", "axis"])
def test_the_c_at_the_bound_and_its_persistence(name: str, bench_cfg: config.Config,
                                                axis_cfg: config.Config) -> None:
    """p1 = bound(ps) is plausible, one count more counts toward the fault; the fault comes
    with the p1_implausible_periods-th step in a row, a plausible step or a range fault
    between starts the count again; as the golden model says."""
    cfg = bench_cfg if name == "bench" else axis_cfg
    d = design.design(cfg)
    pl, n = d.plausibility, d.plausibility.periods
    h = host_for(cfg)
    lib = h.lib
    x0 = d.x_max_counts // 2
    for ps in (0, 1, round(cfg.supply.P_S / cfg.sensors.pressure.lsb_pa), d.p_max_counts):
        b = pl.bound(ps)
        if b >= d.p_max_counts:
            continue
        loop = h.new_loop()
        for _ in range(2 * n):
            lib.ehss_loop_step(loop, x0 + 40, x0, b, ps, 0)
            assert loop.fault == 0 and not loop.flags & golden.FLAG_P1_HIGH
        for k in range(1, n):
            assert lib.ehss_loop_step(loop, x0 + 40, x0, b + 1, ps, 0) != 0
            assert loop.fault == 0 and loop.flags & golden.FLAG_P1_HIGH
            assert loop.p1_high_steps == k
        lib.ehss_loop_step(loop, x0 + 40, x0, b, ps, 0)          # plausible: counts again
        assert loop.p1_high_steps == 0
        for _ in range(n - 1):
            lib.ehss_loop_step(loop, x0 + 40, x0, b + 1, ps, 0)
        lib.ehss_loop_step(loop, x0, -1, b + 1, ps, 0)           # a range fault: again
        assert loop.fault == golden.FAULT_POSITION_RANGE and loop.p1_high_steps == 0
        for _ in range(n - 1):
            lib.ehss_loop_step(loop, x0 + 40, x0, b + 1, ps, 0)
            assert loop.fault == 0
        for _ in range(3):   # from the n-th on, every step above the bound is the fault
            assert lib.ehss_loop_step(loop, x0 + 40, x0, b + 1, ps, 0) == 0
            assert loop.fault == golden.FAULT_P1_IMPLAUSIBLE
            assert loop.flags == golden.FLAG_FAULT and loop.p1_high_steps == n


def test_the_persistence_is_the_configs(bench_cfg: config.Config) -> None:
    cfg = variant(bench_cfg, controller__p1_implausible_periods=1)
    d = design.design(cfg)
    h = host_for(cfg)
    loop = h.new_loop()
    h.lib.ehss_loop_step(loop, 1000, 1000, d.plausibility.bound(0) + 1, 0, 0)
    assert loop.fault == golden.FAULT_P1_IMPLAUSIBLE
    assert d.plausibility.reaction_time_s == cfg.controller.sample_period_s


# --------------------------------------------------------------------------------------------
# The feedforward


def test_feedforward_gain_is_the_flow_law_inverted(ff_cfg: config.Config) -> None:
    """G dr Q15 codes pass K_e u L = A_a dr x_lsb / T: the piston at the reference's speed."""
    d = design.design(ff_cfg)
    ff, N = d.feedforward, 32767
    ke = model.compensator_from_config(ff_cfg).K_e
    pos_lsb, T = ff_cfg.sensors.position.lsb_m, ff_cfg.controller.sample_period_s
    flow = ke * (ff.gain_ext / N) * ff_cfg.valve.L
    assert flow == pytest.approx(ff_cfg.cylinder.area_a * pos_lsb / T, rel=1e-12)
    dr = np.arange(-300, 301)
    got = ff.u(dr, d.u_limit_q15)
    want = np.clip(np.sign(dr) * np.floor(np.abs(dr) * np.where(dr < 0, ff.gain_ret,
                                                                ff.gain_ext) + 0.5),
                   -d.u_limit_q15, d.u_limit_q15)
    assert np.array_equal(got, want)
    assert (ff.q_ext == ff.q_ret) == (ff.gain_ext == ff.gain_ret)
    # the double model's feedforward is the same law (to the integer's rounding)
    for k in (1, 7, -7, 40, -40):
        u = model.feedforward_opening(ff_cfg, k * pos_lsb) * N
        assert abs(u - int(ff.u(np.array([k]), d.u_limit_q15)[0])) <= 0.5 + 1e-9


def test_feedforward_c_equals_golden_as_a_time_series(ff_cfg: config.Config) -> None:
    d = design.design(ff_cfg)
    on, ref, pos, p1, ps, pr = loop_series(d, 200_000, 13)
    for h in (host_for(ff_cfg), ForcedHost(ff_cfg, Flavor(cc="clang"), narrow=1)):
        loop = h.new_loop()
        got = h.loop_run(loop, on, ref, pos, p1, ps, pr)
        want = golden.loop_step_vec(d, on, ref, pos, p1, ps, pr)
        for k in ("u_cmd", "u_demand", "flags", "fault", "dp"):
            assert np.array_equal(got[k], want[k]), k
    # the comparison covered feedforward in both directions, held and not, and faults
    assert np.any(want["u_ff"] > 0) and np.any(want["u_ff"] < 0)
    assert np.any(np.abs(want["u_ff"]) == d.u_limit_q15)
    assert np.any(want["fault"] == golden.FAULT_P1_IMPLAUSIBLE)


def test_feedforward_c_at_its_boundaries(ff_cfg: config.Config) -> None:
    """No feedforward in the first step or after a fault; the largest reference change the
    sensor can show is held at u_limit; P term + feedforward saturates exactly."""
    d = design.design(ff_cfg)
    h = host_for(ff_cfg)
    lib, x, lim = h.lib, d.x_max_counts, d.u_limit_q15
    loop = h.new_loop()
    lib.ehss_loop_step(loop, x, x, 0, 0, 0)                      # first step: none
    assert loop.u_ff_q15 == 0 and loop.ref_valid == 1
    lib.ehss_loop_step(loop, 0, 0, 0, 0, 0)                      # dr = -x_max: held
    assert loop.u_ff_q15 == -lim and loop.u_demand_q15 == -lim
    lib.ehss_loop_step(loop, x, x, 0, 0, 0)                      # dr = +x_max
    assert loop.u_ff_q15 == lim
    g = -int(d.feedforward.u(np.array([-1]), lim)[0])
    lib.ehss_loop_step(loop, x - 1, x, 0, 0, 0)                  # dr = -1, e = -1
    assert g > 0 and loop.u_ff_q15 == -g
    lib.ehss_loop_step(loop, x, -1, 0, 0, 0)                     # a fault
    assert loop.fault == golden.FAULT_POSITION_RANGE and loop.ref_valid == 0
    lib.ehss_loop_step(loop, 0, 0, 0, 0, 0)                      # after it: none
    assert loop.u_ff_q15 == 0
    # a large error against the feedforward: the sum, not the P term alone, saturates
    lib.ehss_loop_step(loop, 30, 0, 0, 0, 0)
    p = int(golden.p_term(d, np.array([30]))[0])
    f = int(d.feedforward.u(np.array([30]), lim)[0])
    assert loop.u_demand_q15 == min(p + f, lim)


def test_feedforward_off_is_the_loop_without_it(bench_cfg: config.Config) -> None:
    d = design.design(bench_cfg)
    assert not d.feedforward.on and not hasattr(host_for(bench_cfg).new_loop(), "u_ff_q15")


def test_a_feedforward_below_one_lsb_is_refused(bench_cfg: config.Config) -> None:
    """A 1 mm bore behind a wide valve, read in 1 nm counts over 255 nm: no reference change
    the sensor can show gives 1 LSB of opening (the design refuses it, naming the key)."""
    import dataclasses

    cfg = variant(bench_cfg, controller__feedforward=True)
    tiny = cfg.replace(
        cylinder=dataclasses.replace(cfg.cylinder, bore=1e-3, rod=5e-4),
        sensors=dataclasses.replace(cfg.sensors, position=dataclasses.replace(
            cfg.sensors.position, lsb_m=1e-9, max_counts=255)))
    with pytest.raises(DesignError) as e:
        loop_design.feedforward(tiny, 32767)
    assert e.value.key == "controller.feedforward" and "1 LSB" in str(e.value)
    assert not loop_design.feedforward(variant(bench_cfg), 32767).on


# --------------------------------------------------------------------------------------------
# A drop below delta_min, zero or reversed


def test_a_small_or_reversed_drop_commands_the_opening_for_delta_min(
        axis_cfg: config.Config) -> None:
    """Every drop from -full scale to D_min gives exactly the command for D_min, with the
    demand's sign; above D_min the command does not grow with the drop."""
    d = design.design(axis_cfg)
    h = host_for(axis_cfg)
    pmax, dmin = d.p_max_counts, d.d_min
    u = np.array([1, 100, 3000, 32767])
    for sign in (1, -1):
        # the active drop: ps - p1 for u >= 0, p1 - pr for u < 0
        drops = np.arange(-pmax, dmin + 1, 37)
        if sign > 0:
            p1, ps, pr = np.full(drops.shape, pmax // 2), pmax // 2 + drops, 0
            ok = ps >= 0
        else:
            p1, ps, pr = np.full(drops.shape, pmax // 2), 0, pmax // 2 - drops
            ok = (pr >= 0) & (pr <= 65535)
        for a in u:
            got = h.compensate(sign * a, p1[ok], ps if np.ndim(ps) == 0 else ps[ok],
                               pr if np.ndim(pr) == 0 else pr[ok])
            at_min = int(golden.compensate(d, sign * a, dmin if sign < 0 else 0,
                                           dmin if sign > 0 else 0, 0))
            assert np.all(got == at_min) and np.sign(at_min) == sign
    facts = golden.small_drop_facts(d)
    assert facts["pa"]["saturating_demand_q15"] > 1
    assert golden.compensate(d, facts["pa"]["saturating_demand_q15"], 0, dmin, 0) == 32767
    assert golden.compensate(d, facts["pa"]["saturating_demand_q15"] - 1, 0, dmin, 0) < 32767


# --------------------------------------------------------------------------------------------
# The overrunning load in closed loop


def test_an_overrunning_load_is_no_fault_in_ehss_sim(axis_cfg: config.Config,
                                                     tmp_path: Path) -> None:
    """examples/axis-16mpa-overrun.toml: retracting under 42 kN the load drives the piston
    and P_1 rises above P_S; the generated loop reports no fault in any period, and the
    compensator, then the feedforward, shrink the error (ehss sim exits 0 on it)."""
    from ehss.cli.main import main
    from ehss.hil.sim.loop_in_c import simulate_sine_c
    from ehss.hil.sim.scenarios import load

    scenario = EXAMPLES / "axis-16mpa-overrun.toml"
    assert main(["sim", str(scenario), "--config", str(AXIS), "--compensator", "on",
                 "-o", str(tmp_path)]) == 0
    sc = load(str(scenario), axis_cfg.cylinder.stroke)
    err = {}
    for cfg, ff in ((axis_cfg, False), (variant(axis_cfg, controller__feedforward=True), True)):
        for comp in (False, True):
            run = simulate_sine_c(cfg, cfg, sc, comp)
            assert not run.faults.any() and not (run.flags & golden.FLAG_P1_HIGH).any()
            assert run.record.summary["p1_max_mpa"] > cfg.supply.P_S / 1e6
            err[comp, ff] = run.record.summary["max_abs_error_after_startup_mm"]
    assert err[True, False] < err[False, False] and err[True, True] < err[True, False]
