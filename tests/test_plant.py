"""Physics of the simulated plant (ehss.hil.sim.plant): conservation, the valve, drift, stiffness,
limits, the fixed-step integrator, and the C inner loop against the numpy reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.codegen.model import orifice_flow, plant_orifice
from ehss.hil.sim import plant as hp
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.plant import Plant


def _with_plant(cfg: Config, **kw: object) -> Config:
    return cfg.replace(plant=dataclasses.replace(cfg.plant, **kw))


def _chamber_oil(pl: Plant) -> tuple[float, float]:
    """V_i exp(P_i / beta) from the *pressures* the plant reports and its position."""
    pp = pl.params
    p1, p2, _, _ = pl.pressures()
    v1, v2, _, _ = pp.volumes(pl.state[hp.Y])
    return v1 * math.exp(p1 / pp.beta), v2 * math.exp(p2 / pp.beta)


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_volume_balance(bench_cfg: Config, backend: str) -> None:
    """Integrated net flow into each chamber = its volume change + compression (1e-6 rel)."""
    sc = scenarios.load("sine-heavy-load")
    pl = Plant(bench_cfg, sc, backend=backend)
    o1, o2 = _chamber_oil(pl)
    q0 = pl.state[[hp.QA, hp.QB]].copy()
    y0 = pl.state[hp.Y]
    for k in range(300):
        pl.step(0.15 + 0.3 * math.sin(2 * math.pi * 5 * k * 1e-3), 1e-3)
        p1, p2, _, _ = pl.pressures()
        assert p1 > 0 and p2 > 0  # not cavitating: the balance is then exact
    n1, n2 = _chamber_oil(pl)
    qa, qb = pl.state[[hp.QA, hp.QB]] - q0
    assert abs(pl.state[hp.Y] - y0) > 1e-4  # it did move
    pp = pl.params
    dy = pl.state[hp.Y] - y0
    for q, before, after, dv in ((qa, o1, n1, pp.A1 * dy), (qb, o2, n2, -pp.A2 * dy)):
        assert abs(q) > 1e-6
        assert abs(q - (after - before)) <= 1e-6 * abs(q)
        # and the volume change is the bulk of it (compression is a correction)
        assert abs(dv - q) < 0.2 * abs(q)


@pytest.mark.parametrize("edges", ["rounded", "sharp"])
@pytest.mark.parametrize("u", [-0.6, -0.05, 0.0, 0.01, 0.3, 1.0])
def test_held_pressure_flow_equals_orifice_model(bench_cfg: Config, u: float,
                                                 edges: str) -> None:
    """Chambers so large that their pressures stay put: the flow the plant integrates over a
    window equals ehss.codegen.model.orifice_flow on the four edges at those pressures."""
    cfg = _with_plant(bench_cfg, hose_volume_m3=50.0, mass_kg=1e6, underlap_edges=edges,
                      load_bore_m=0.0)
    pl = Plant(cfg)
    p1, p2 = 3.1e6, 1.2e6
    pl.reset(y=0.1, p1=p1, p2=p2, xv=u * cfg.valve.L)
    pl.step(u, 0.2)  # let the spool settle on the command
    q0 = pl.state[[hp.QA, hp.QB]].copy()
    q1, q2, _, _ = pl.pressures()
    pl.step(u, 0.05)
    qa, qb = (pl.state[[hp.QA, hp.QB]] - q0) / 0.05
    o = plant_orifice(cfg, "pa")
    U, L = cfg.plant.underlap, cfg.valve.L
    if edges == "sharp":
        x_pa, x_at = max(u + U, 0.0) * L, max(U - u, 0.0) * L
    else:
        x_pa = (math.hypot(u, U) + u) * L / 2
        x_at = (math.hypot(u, U) - u) * L / 2
    ps, pr = cfg.supply.P_S, cfg.supply.P_R
    leak = cfg.plant.leakage_m3_s_pa * (q1 - q2)
    exp_a = float(orifice_flow(o, x_pa, ps - q1) - orifice_flow(o, x_at, q1 - pr)) - leak
    exp_b = float(orifice_flow(o, x_at, ps - q2) - orifice_flow(o, x_pa, q2 - pr)) + leak
    assert abs(q1 - p1) < 2e3 and abs(q2 - p2) < 2e3  # held
    assert qa == pytest.approx(exp_a, rel=1e-4, abs=1e-12)
    assert qb == pytest.approx(exp_b, rel=1e-4, abs=1e-12)


def test_zero_underlap_is_the_paper_orifice(bench_cfg: Config) -> None:
    cfg = _with_plant(bench_cfg, underlap=0.0, leakage_m3_s_pa=0.0)
    pp = hp.PlantParams.from_config(cfg)
    o = plant_orifice(cfg, "pa")
    for u in (0.05, 0.4):
        qa, qb = hp.valve_flows(pp, u * o.L, 2.0e6, 1.0e6)
        assert qa == pytest.approx(float(orifice_flow(o, u * o.L, pp.P_S - 2.0e6)), rel=1e-12)
        assert qb == pytest.approx(-float(orifice_flow(o, u * o.L, 1.0e6 - pp.P_R)), rel=1e-12)


def _closed_valve_drift(cfg: Config) -> tuple[float, float, float]:
    """Drift (m) over 1 s after 0.5 s of settling, valve closed, 500 N pushing the rod in;
    returns (drift, leaked volume into A over that second, compression change of A)."""
    pl = Plant(cfg)
    pl.set_load(force_n=500.0)
    a1, a2 = cfg.cylinder.area_a, cfg.cylinder.area_b
    p1 = 2.0e6
    pl.reset(y=0.1, p1=p1, p2=(p1 * a1 - 500.0 - cfg.plant.load_charge_pa
                               * (pl.params.AL1 - pl.params.AL2)) / a2)
    pl.step(0.0, 0.5)
    y0, qa0 = pl.state[hp.Y], pl.state[hp.QA]
    p10 = pl.pressures()[0]
    pl.step(0.0, 1.0)
    pp = pl.params
    v1a, v1b = pp.volumes(y0)[0], pp.volumes(pl.state[hp.Y])[0]
    comp = v1b * math.expm1(pl.pressures()[0] / pp.beta) - v1a * math.expm1(p10 / pp.beta)
    return pl.state[hp.Y] - y0, pl.state[hp.QA] - qa0, comp


def test_closed_valve_drifts_only_by_leakage(bench_cfg: Config) -> None:
    base = _with_plant(bench_cfg, underlap=0.0)
    drift0, leak0, _ = _closed_valve_drift(base.replace(
        plant=dataclasses.replace(base.plant, leakage_m3_s_pa=0.0)))
    assert abs(drift0) < 1e-8 and leak0 == 0.0
    drift, leaked, comp = _closed_valve_drift(base.replace(
        plant=dataclasses.replace(base.plant, leakage_m3_s_pa=1e-12)))
    assert abs(drift) > 1e-6  # leakage does make it creep
    # every bit of the motion is the leaked oil (less the oil that compression took)
    assert bench_cfg.cylinder.area_a * drift == pytest.approx(leaked - comp, rel=1e-6)


@pytest.mark.parametrize("y", [0.04, 0.1, 0.17])
def test_natural_frequency(bench_cfg: Config, y: float) -> None:
    """Valve closed, no load, no friction: the piston rings at sqrt(beta/M (A1^2/V1 +
    A2^2/V2)) (sqrt(4 beta A^2/(M V)) for a centred symmetric cylinder), within 10 %."""
    cfg = _with_plant(bench_cfg, underlap=0.0, leakage_m3_s_pa=0.0, viscous_n_s_m=0.0,
                      coulomb_n=0.0, load_bore_m=0.0, step_s=1e-5)
    pl = Plant(cfg)
    a1, a2 = cfg.cylinder.area_a, cfg.cylinder.area_b
    pl.reset(y=y, v=1e-3, p1=2.0e6, p2=2.0e6 * a1 / a2)
    ys = []
    for _ in range(400):
        pl.step(0.0, 1e-4)
        ys.append(pl.state[hp.Y])
    d = np.asarray(ys) - np.mean(ys)
    crossings = np.nonzero(np.diff(np.signbit(d)))[0]
    # linear interpolation of the crossing times
    tc = [(i + d[i] / (d[i] - d[i + 1])) * 1e-4 for i in crossings]
    period = 2.0 * (tc[-1] - tc[0]) / (len(tc) - 1)
    w_sim = 2.0 * math.pi / period
    w_theory = pl.params.natural_frequency(y)
    v1, v2, _, _ = pl.params.volumes(y)
    assert w_theory == pytest.approx(math.sqrt(cfg.oil.bulk_modulus / cfg.plant.mass_kg
                                               * (a1 ** 2 / v1 + a2 ** 2 / v2)))
    assert len(tc) >= 6
    assert abs(w_sim / w_theory - 1.0) < 0.10


def test_pressures_stay_between_zero_and_supply_without_load(bench_cfg: Config) -> None:
    cfg = _with_plant(bench_cfg, load_bore_m=0.0)
    pl = Plant(cfg)
    pmin, pmax = math.inf, -math.inf
    for k in range(2000):
        pl.step(0.8 * math.copysign(1.0, math.sin(2 * math.pi * 3 * k * 1e-3)), 1e-3)
        p1, p2, _, _ = pl.pressures()
        pmin, pmax = min(pmin, p1, p2), max(pmax, p1, p2)
    assert pmin >= 0.0
    assert pmax <= cfg.supply.P_S * (1 + 1e-6)
    assert pmax > 0.5 * cfg.supply.P_S  # the valve did load the chambers


def test_overrunning_load_drives_pressure_above_supply_and_cavitates(bench_cfg: Config) -> None:
    """A load pulling the rod out faster than the valve lets oil in: the rod chamber is pumped
    above P_S (it is the load that drives it) and the piston chamber cavitates, never < 0."""
    cfg = _with_plant(bench_cfg, load_bore_m=0.0)
    pl = Plant(cfg)
    pl.set_load(force_n=-12000.0)
    p1s, p2s = [], []
    for _ in range(300):
        pl.step(0.05, 1e-3)
        p1, p2, _, _ = pl.pressures()
        p1s.append(p1)
        p2s.append(p2)
    assert min(p1s) == 0.0 and min(p2s) >= 0.0
    assert max(p2s) > 1.5 * cfg.supply.P_S


@pytest.mark.parametrize("lap", ["rounded", "sharp"])
def test_c_inner_loop_matches_numpy_reference(bench_cfg: Config, lap: str) -> None:
    cfg = _with_plant(bench_cfg, underlap_edges=lap)
    sc = scenarios.load("sine-heavy-load")
    rng = np.random.default_rng(3)
    pc, pn = Plant(cfg, sc, backend="c"), Plant(cfg, sc, backend="numpy")
    # derivatives at random (physical) states
    mod = hp._c_lib()
    for _ in range(20):
        x = pn.state.copy()
        x[hp.XV] = rng.uniform(-1, 1) * cfg.valve.L
        x[hp.VV] = rng.normal() * 0.1
        x[hp.Y] = rng.uniform(0.0, cfg.cylinder.stroke)
        x[hp.V] = rng.normal() * 0.02
        v = pn.params.volumes(x[hp.Y])
        for i, idx in enumerate((hp.M1, hp.M2, hp.ML1, hp.ML2)):
            x[idx] = hp.oil_for_pressure(rng.uniform(-1e6, 6e6), v[i], pn.params.beta)
        u = float(rng.uniform(-1, 1))
        ref = hp.derivatives(pn.params, x, u)
        out = mod.ffi.new("double[]", hp.NSTATE)
        mod.lib.ehss_plant_derivatives(mod.ffi.new("double[]", pn.params.vector()),
                                       mod.ffi.new("double[]", 1),
                                       mod.ffi.new("double[]", x.tolist()), u, out)
        got = np.array(list(out))
        assert np.allclose(got, ref, rtol=1e-12, atol=1e-300)
    # and a closed-loop-like trajectory
    for k in range(300):
        u = 0.4 * math.sin(2 * math.pi * 2 * k * 1e-3)
        pc.step(u, 1e-3)
        pn.step(u, 1e-3)
    assert np.allclose(pc.state, pn.state, rtol=1e-9, atol=1e-15)


def test_step_halving_changes_sine_max_error_by_less_than_1_percent(bench_cfg: Config) -> None:
    """The integrator at the configured step is converged on the sine scenario."""
    sc = scenarios.load("sine-heavy-load").with_(periods=2.0)
    h = bench_cfg.plant.step_s
    for comp in (False, True):
        e1 = simulate(bench_cfg, sc, controller="double", compensator=comp,
                          step_s=h).summary["max_abs_error_mm"]
        e2 = simulate(bench_cfg, sc, controller="double", compensator=comp,
                          step_s=h / 2).summary["max_abs_error_mm"]
        assert abs(e1 - e2) < 0.01 * e2


def test_plant_api_rejects_bad_input(bench_cfg: Config) -> None:
    with pytest.raises(EhssError, match="backend"):
        Plant(bench_cfg, backend="fortran")
    with pytest.raises(EhssError, match="dt"):
        Plant(bench_cfg).step(0.1, 0.0)
    with pytest.raises(EhssError, match="load_rod_m"):
        Plant(_with_plant(bench_cfg, load_rod_m=0.06))


def test_measure_reports_supply_and_position(bench_cfg: Config) -> None:
    pl = Plant(bench_cfg, scenarios.load("sine-heavy-load"))
    m = pl.measure()
    assert m.ps == bench_cfg.supply.P_S and m.pr == bench_cfg.supply.P_R
    assert m.position == pytest.approx(0.1)
    pl.step(0.2, 0.05)
    assert pl.t == pytest.approx(0.05)
    assert pl.measure().position > 0.1  # opened to extend, it extends
