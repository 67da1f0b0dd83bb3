"""The plant's valve as something other than the compensator's model (docs/plant.md): per-edge
laws and parameters, the measured flow map (law table), the oil temperature profile, and the
steady flow-test sampler with the example flow test it made."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.config import flowtest
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.codegen.model import edge_opening, orifice_flow, orifice_flow_pcr, plant_orifice
from ehss.codegen.oil import nu_at
from ehss.examples import make_flowtest
from ehss.hil.sim import plant as hp
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.flow_sample import OPEN_MIN, sample_flowtest
from ehss.hil.sim.flow_table import EdgeGrid, grid_from_points, load_grids
from ehss.hil.sim.plant import Plant, PlantParams, edge_flow

from .conftest import EXAMPLES

EDGES = ("pa", "at", "pb", "bt")


def _plant(cfg: Config, **kw: object) -> Config:
    return cfg.replace(plant=dataclasses.replace(cfg.plant, **kw))


def _edge(cfg: Config, name: str, **kw: object) -> Config:
    return _plant(cfg, **{name: dataclasses.replace(getattr(cfg.plant, name), **kw)})


@pytest.fixture(scope="module")
def mixed_cfg(bench_cfg: Config) -> Config:
    """Every edge different: P->A paper with its own C_dt, A->T pcr, P->B overlapped with a
    leak, B->T paper with its own R_c and underlap."""
    cfg = _edge(bench_cfg, "pa", C_dt=0.66)
    cfg = _edge(cfg, "at", law="pcr", C_dt=0.58, p_cr_pa=0.35e6)
    cfg = _edge(cfg, "pb", underlap=-0.01, leakage_m3_s_pa=2e-13)
    return _edge(cfg, "bt", R_c=90.0, underlap=0.03)


# -- per-edge laws --------------------------------------------------------------------------

@pytest.mark.parametrize("lap", ["rounded", "sharp"])
def test_each_edge_meters_by_its_own_law_and_parameters(mixed_cfg: Config, lap: str) -> None:
    """valve_flows is the sum of the four edges, each computed here from the model's functions
    with that edge's parameters (and w, L, rho of the plant)."""
    cfg = _plant(mixed_cfg, underlap_edges=lap)
    pp = PlantParams.from_config(cfg)
    o = plant_orifice(cfg, "pb")            # the plant's own C_dt and R_c
    sharp = lap == "sharp"
    ps, pr = pp.P_S, pp.P_R
    for s in (-0.7, -0.012, 0.0, 0.004, 0.3, 1.0):
        p1, p2 = 2.2e6, 1.1e6
        x = {e: float(edge_opening(sg * s, lp, sharp)) * o.L for e, sg, lp in
             (("pa", 1, 0.02), ("at", -1, 0.02), ("pb", -1, -0.01), ("bt", 1, 0.03))}
        pa = dataclasses.replace(o, C_dt=0.66)
        at = dataclasses.replace(o, C_dt=0.58)
        bt = dataclasses.replace(o, R_c=90.0)
        q_pa = float(orifice_flow(pa, x["pa"], ps - p1))
        q_at = float(orifice_flow_pcr(at, 0.35e6, x["at"], p1 - pr))
        q_pb = float(orifice_flow(o, x["pb"], ps - p2)) + 2e-13 * (ps - p2)
        q_bt = float(orifice_flow(bt, x["bt"], p2 - pr))
        leak = pp.Cl * (p1 - p2)
        qa, qb = hp.valve_flows(pp, s * o.L, p1, p2)
        assert float(qa) == pytest.approx(q_pa - q_at - leak, rel=1e-12, abs=1e-18)
        assert float(qb) == pytest.approx(q_pb - q_bt + leak, rel=1e-12, abs=1e-18)


def test_an_overlapped_edge_passes_only_its_leak_at_null(mixed_cfg: Config) -> None:
    pp = PlantParams.from_config(mixed_cfg)
    for s in (0.0, -0.009):                       # P->B overlapped by 0.01: closed
        assert float(edge_flow(pp, "pb", s, 3e6)) == pytest.approx(2e-13 * 3e6, rel=1e-12)
    assert float(edge_flow(pp, "pb", -0.05, 3e6)) > 3 * 2e-13 * 3e6    # past the overlap
    assert float(edge_flow(pp, "pb", 0.0, -3e6)) == pytest.approx(-2e-13 * 3e6, rel=1e-12)


def test_plant_overrides_w_l_rho_reach_every_edge(bench_cfg: Config) -> None:
    """The critical-pressure law is proportional to w x / sqrt(rho): doubling w and L and
    raising rho scales every edge's flow by 4 sqrt(850/900) exactly."""
    base = _plant(bench_cfg, law="pcr")
    cfg = _plant(base, w=2 * bench_cfg.valve.w, L=2 * bench_cfg.valve.L, rho=900.0)
    pp, p0 = PlantParams.from_config(cfg), PlantParams.from_config(base)
    assert (pp.w, pp.L, pp.rho) == (2 * p0.w, 2 * p0.L, 900.0)
    for e in EDGES:
        s = 1.0 if e in ("pa", "bt") else -1.0
        ratio = float(edge_flow(pp, e, s, 4e6) / edge_flow(p0, e, s, 4e6))
        assert ratio == pytest.approx(4.0 * math.sqrt(850.0 / 900.0), rel=1e-12)


@pytest.mark.parametrize("lap", ["rounded", "sharp"])
def test_c_inner_loop_runs_the_same_laws(mixed_cfg: Config, dense_table: Path,
                                         lap: str) -> None:
    """Paper, pcr and table edges (and an overlap) in C against the numpy reference: the
    derivatives at random states and a trajectory, as tests/test_plant.py does for paper."""
    cfg = _edge(_plant(mixed_cfg, underlap_edges=lap, flow_table=str(dense_table)), "bt",
                law="table")
    sc = scenarios.load("sine-heavy-load")
    pc, pn = Plant(cfg, sc, backend="c"), Plant(cfg, sc, backend="numpy")
    assert len(pn.params.table) > 0
    mod = hp._c_lib()
    rng = np.random.default_rng(5)
    table = mod.ffi.new("double[]", pn.params.table.tolist())
    for _ in range(30):
        x = pn.state.copy()
        x[hp.XV] = rng.uniform(-1, 1) * cfg.valve.L
        x[hp.Y] = rng.uniform(0.0, cfg.cylinder.stroke)
        v = pn.params.volumes(x[hp.Y])
        for i, idx in enumerate((hp.M1, hp.M2, hp.ML1, hp.ML2)):
            x[idx] = hp.oil_for_pressure(rng.uniform(-1e6, 6e6), v[i], pn.params.beta)
        u = float(rng.uniform(-1, 1))
        out = mod.ffi.new("double[]", hp.NSTATE)
        mod.lib.ehss_plant_derivatives(mod.ffi.new("double[]", pn.params.vector()), table,
                                       mod.ffi.new("double[]", x.tolist()), u, out)
        assert np.allclose(list(out), hp.derivatives(pn.params, x, u), rtol=1e-12, atol=1e-300)
    for k in range(300):
        u = 0.4 * math.sin(2 * math.pi * 2 * k * 1e-3)
        pc.step(u, 1e-3)
        pn.step(u, 1e-3)
    assert np.allclose(pc.state, pn.state, rtol=1e-9, atol=1e-15)


# -- the law table --------------------------------------------------------------------------

# a dense flow test of the bench (paper law, Table 1): 77 spool positions (every 0.005 up to
# 0.1, where the rounded underlap of 0.02 bends the opening, every 0.05 beyond) x 25 drops
# evenly spaced in sqrt(dp) from 0.02 to 8 MPa; values exact in the CSV's 6 digits
_NEAR = np.concatenate([np.linspace(0.0, 0.1, 21), np.linspace(0.1, 1.0, 19)[1:]])
DENSE_SPOOLS = np.unique(np.round(np.concatenate([-_NEAR, _NEAR]), 6))
DENSE_DPS = np.array([float(f"{d:.4g}") for d in np.linspace(math.sqrt(0.02e6),
                                                            math.sqrt(8e6), 25) ** 2])
CSV_REL = 5e-6        # the CSV's 6 significant digits: relative rounding of a flow


@pytest.fixture(scope="module")
def dense_table(bench_cfg: Config, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("table") / "dense.csv"
    flowtest.write(path, sample_flowtest(bench_cfg, spools=DENSE_SPOOLS.tolist(),
                                         dps_pa=DENSE_DPS.tolist()))
    return path


def _cell_bounds(pp: PlantParams, edge: str, g: EdgeGrid, sub: int = 9) -> np.ndarray:
    """The bilinear interpolation error bound of each cell of g for the plant's own edge law:
    h_s^2/8 max|q_ss| + h_r^2/8 max|q_rr| (q as a function of s and r = sqrt(dp)), the second
    derivatives from differences on a sub x sub sampling of the cell."""
    t = np.linspace(0.0, 1.0, sub)
    hs, hr = np.diff(g.spool), np.diff(g.r)
    s = g.spool[:-1, None, None, None] + hs[:, None, None, None] * t[None, None, :, None]
    r = g.r[None, :-1, None, None] + hr[None, :, None, None] * t[None, None, None, :]
    s, r = np.broadcast_arrays(s, r)
    q = edge_flow(pp, edge, s, r * r)
    d = 1.0 / (sub - 1)
    q_ss = np.abs(np.diff(q, 2, axis=2)) / (d * d)        # per unit cell width squared
    q_rr = np.abs(np.diff(q, 2, axis=3)) / (d * d)
    # the cell's widths are 1 in these units: h^2 / 8 max |q''|
    return q_ss.max(axis=(2, 3)) / 8.0 + q_rr.max(axis=(2, 3)) / 8.0


def test_a_table_sampled_from_the_paper_law_is_the_paper_plant(bench_cfg: Config,
                                                               dense_table: Path) -> None:
    """Within the measured range, every edge of the table plant meters the paper plant's flow
    within the bilinear interpolation error of its cell (computed from the paper law's second
    derivatives) plus the CSV's rounding; at the grid's nodes it is the CSV's value."""
    cfg = _plant(bench_cfg, law="table", flow_table=str(dense_table))
    pt, pp = PlantParams.from_config(cfg), PlantParams.from_config(bench_cfg)
    rng = np.random.default_rng(11)
    q_full = float(edge_flow(pp, "pa", 1.0, 5e6))
    for e in EDGES:
        g = pt.grids[e]
        assert len(g.r) == len(DENSE_DPS) and np.allclose(g.r ** 2, DENSE_DPS, rtol=1e-12)
        bounds = _cell_bounds(pp, e, g)
        s = rng.uniform(g.spool[0], g.spool[-1], 2000)
        dp = rng.uniform(DENSE_DPS[0], DENSE_DPS[-1], 2000)
        i = np.clip(np.searchsorted(g.spool, s, side="right") - 1, 0, len(g.spool) - 2)
        j = np.clip(np.searchsorted(g.r, np.sqrt(dp), side="right") - 1, 0, len(g.r) - 2)
        got, want = edge_flow(pt, e, s, dp), edge_flow(pp, e, s, dp)
        tol = bounds[i, j] + CSV_REL * np.abs(g.q[i + 1, j + 1]) + 1e-15 * q_full
        assert np.all(np.abs(got - want) <= tol), e
        assert np.max(bounds) < 0.005 * q_full      # and the grid is dense: 0.5 % of full flow
        sn, dn = np.meshgrid(g.spool, DENSE_DPS, indexing="ij")
        assert np.allclose(edge_flow(pt, e, sn, dn), edge_flow(pp, e, sn, dn), rtol=CSV_REL,
                           atol=1e-18)


def test_table_plant_closed_loop_is_close_to_the_paper_plant(bench_cfg: Config,
                                                             dense_table: Path) -> None:
    """The sine under heavy load on the table plant against the paper plant: the positions
    differ by at most the position error the flow error can make in the P loop. A flow error
    dQ on each of the two edges the flow passes (meter-in, meter-out) is made up by an opening
    change 2 dQ / K_q, K_q = C_dt w L sqrt(2 dp / rho) the flow per unit opening at the
    smallest active drop of the run, which costs a position error of that opening / K_p."""
    cfg = _plant(bench_cfg, law="table", flow_table=str(dense_table))
    pt, pp = PlantParams.from_config(cfg), PlantParams.from_config(bench_cfg)
    dq = max(float(np.max(_cell_bounds(pp, e, pt.grids[e]))) for e in EDGES)
    sc = scenarios.load("sine-heavy-load").with_(periods=1.5)
    o = plant_orifice(bench_cfg, "pa")
    for comp in (False, True):
        a = simulate(bench_cfg, sc, controller="double", compensator=comp)
        b = simulate(cfg, sc, controller="double", compensator=comp)
        dp_min = a.summary["dp_min_mpa"] * 1e6
        k_q = o.C_dt * o.w * o.L * math.sqrt(2.0 * dp_min / o.rho)
        tol = 2.0 * dq / k_q / bench_cfg.controller.K_p
        diff = np.max(np.abs(a.columns["pos_m"] - b.columns["pos_m"]))
        assert 0.0 < diff <= tol, (comp, diff, tol)
        assert tol < 0.1 * a.summary["max_abs_error_mm"] * 1e-3   # a tight check


def test_table_outside_the_measured_range() -> None:
    """Spool clamped, laminar-linear below the smallest drop, sqrt above the largest, a negative
    drop reverses the flow; C evaluates the same grid with the same arithmetic."""
    g = EdgeGrid(spool=np.array([-0.2, 0.0, 0.5, 1.0]), r=np.sqrt([1e5, 1e6, 4e6]),
                 q=np.array([[0.0, 0.0, 1e-7], [1e-6, 3e-6, 6e-6], [2e-5, 6e-5, 1.2e-4],
                             [4e-5, 1.2e-4, 2.4e-4]]))
    assert float(g.flow(2.0, 1e6)) == float(g.flow(1.0, 1e6)) == 1.2e-4
    assert float(g.flow(-0.5, 4e6)) == 1e-7
    assert float(g.flow(0.5, 2.5e4)) == pytest.approx(2e-5 * 2.5e4 / 1e5, rel=1e-14)
    assert float(g.flow(0.5, 16e6)) == pytest.approx(1.2e-4 * 2.0, rel=1e-14)
    assert float(g.flow(0.5, -16e6)) == -float(g.flow(0.5, 16e6))
    assert float(g.flow(0.25, 1e6)) == pytest.approx(0.5 * (3e-6 + 6e-5), rel=1e-14)
    assert float(g.flow(0.5, 0.0)) == 0.0
    mod = hp._c_lib()
    packed = mod.ffi.new("double[]", [0.0, 0.0, *g.packed().tolist()])
    rng = np.random.default_rng(2)
    for s, dp in zip(rng.uniform(-1.2, 1.2, 300), rng.uniform(-2e7, 2e7, 300)):
        assert mod.lib.ehss_plant_table_flow(packed, 2, s, dp) == float(g.flow(s, dp))


def test_scattered_points_are_interpolated_on_their_triangulation() -> None:
    """Points off a lattice: the grid's nodes lie on the plane through points of a plane."""
    rng = np.random.default_rng(4)
    s, dp = rng.uniform(0, 1, 300), rng.uniform(1e5, 4e6, 300)
    q = 1e-5 * s + 3e-8 * np.sqrt(dp)                  # linear in (s, sqrt(dp))
    g = grid_from_points(s, dp, q, what="test")
    assert 2 <= len(g.spool) <= 128 and 2 <= len(g.r) <= 128
    plane = 1e-5 * g.spool[:, None] + 3e-8 * g.r[None, :]
    assert not np.isnan(g.q).any()
    # inside the hull exact to rounding; the corners outside take the nearest point's flow
    assert np.median(np.abs(g.q - plane)) < 1e-15
    assert np.max(np.abs(g.q - plane)) < 0.1 * np.max(plane)


def test_table_errors_name_the_key_and_the_edge(bench_cfg: Config, tmp_path: Path) -> None:
    path = tmp_path / "pa-only.csv"
    flowtest.write(path, [("PA", s, dp, 1e-6 + s * 1e-5, None)
                          for s in (0.0, 0.5, 1.0) for dp in (1e6, 2e6)])
    cfg = _edge(_plant(bench_cfg, flow_table=str(path)), "at", law="table")
    with pytest.raises(EhssError, match=r"plant\.flow_table: .* no points for edge AT"):
        PlantParams.from_config(cfg)
    one = tmp_path / "one-spool.csv"
    flowtest.write(one, [("PA", 0.5, dp, 1e-6, None) for dp in (1e6, 2e6)])
    with pytest.raises(EhssError, match=r"plant\.flow_table: .*edge PA: points at 1 spool"):
        load_grids(_edge(_plant(bench_cfg, flow_table=str(one)), "pa", law="table"))
    with pytest.raises(EhssError, match=r"plant\.flow_table: cannot read"):
        load_grids(_edge(_plant(bench_cfg, flow_table=str(tmp_path / "nope.csv")), "pa",
                         law="table"))
    # a relative path resolves against the config file's folder
    (tmp_path / "c.toml").write_text((EXAMPLES / "bench.toml").read_text()
                                     + '\n[plant]\nflow_table = "pa-only.csv"\n'
                                     '[plant.pa]\nlaw = "table"\n')
    assert set(load_grids(config.load(tmp_path / "c.toml"))) == {"pa"}


# -- oil temperature ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def warm_cfg() -> Config:
    return config.load(EXAMPLES / "warm-oil.toml")


def test_c_viscosity_is_the_walther_law(warm_cfg: Config) -> None:
    pp = PlantParams.from_config(warm_cfg)
    assert pp.nu_walther == 1.0
    k = hp._c_lib().ffi.new("double[]", pp.vector())
    for t in np.linspace(-20.0, 140.0, 33):
        c = hp._c_lib().lib.ehss_plant_viscosity(k, float(t))
        assert c == pytest.approx(float(nu_at(warm_cfg.oil, float(t))), rel=1e-12)
    assert hp._c_lib().lib.ehss_plant_viscosity(k, 40.0) == pytest.approx(46e-6, rel=1e-9)


@pytest.mark.parametrize("backend", ["c", "numpy"])
def test_the_oil_follows_the_scenarios_profile(warm_cfg: Config, backend: str) -> None:
    sc = scenarios.load("warm-up").with_(periods=0.05, settle_s=0.05)   # 0.15 s, 20 -> 60
    pl = Plant(warm_cfg, sc, backend=backend)
    assert pl.measure().temp_c == 20.0
    for _ in range(75):
        pl.step(0.0, 1e-3)
    assert pl.measure().temp_c == pytest.approx(40.0, abs=1e-9)   # half way: linear
    for _ in range(100):
        pl.step(0.0, 1e-3)
    assert pl.measure().temp_c == 60.0                              # then held at the end
    no_profile = Plant(warm_cfg, scenarios.load("sine-heavy-load"), backend=backend)
    no_profile.step(0.0, 0.1)
    assert no_profile.measure().temp_c == warm_cfg.oil.temperature_c


def test_warm_up_numpy_and_c_agree_and_the_warm_oil_flows_more(warm_cfg: Config) -> None:
    """With a Walther oil the viscosity follows the temperature once per step call, the same in
    C and numpy; warmer (thinner) oil passes more flow at a small opening and drop, where the
    laminar part matters."""
    sc = scenarios.load("warm-up").with_(periods=0.25, settle_s=0.25)
    pc, pn = Plant(warm_cfg, sc, backend="c"), Plant(warm_cfg, sc, backend="numpy")
    for k in range(750):
        u = 0.05 * math.sin(2 * math.pi * 3 * k * 1e-3)
        pc.step(u, 1e-3)
        pn.step(u, 1e-3)
    assert np.allclose(pc.state, pn.state, rtol=1e-9, atol=1e-15)
    cold, warm = PlantParams.from_config(warm_cfg), PlantParams.from_config(warm_cfg)
    cold.nu, warm.nu = nu_at(warm_cfg.oil, 20.0), nu_at(warm_cfg.oil, 60.0)
    assert float(edge_flow(warm, "pa", 0.02, 0.3e6)) > 1.3 * float(edge_flow(cold, "pa", 0.02,
                                                                             0.3e6))


def test_warm_up_only_matters_with_a_walther_oil(bench_cfg: Config, warm_cfg: Config) -> None:
    """On the fixed-viscosity bench warm-up is the plain sine (the temperature is reported but
    changes nothing); on the Walther oil the error falls as the oil thins."""
    sc = scenarios.load("warm-up")
    plain = scenarios.load("sine-heavy-load").with_(periods=sc.periods)
    a = simulate(bench_cfg, sc, controller="double", compensator=False)
    b = simulate(bench_cfg, plain, controller="double", compensator=False)
    assert np.array_equal(a.columns["pos_m"], b.columns["pos_m"])
    w = simulate(warm_cfg, sc, controller="double", compensator=False).columns
    t, e = w["t_s"], np.abs(w["err_m"])
    first, last = e[(t > 0.5) & (t < 2.0)].max(), e[t > sc.duration_s - 1.5].max()
    assert last < 0.8 * first


@pytest.mark.parametrize("text, words", [
    ("oil_temp_end_c = 60.0", ["oil_temp_end_c", "without oil_temp_start_c"]),
    ("oil_temp_start_c = 200.0", ["oil_temp_start_c", "-40 to 150"]),
    ("oil_temp_start_c = 'warm'", ["oil_temp_start_c", "finite number"]),
])
def test_bad_temperature_profiles_are_named(tmp_path: Path, text: str,
                                            words: list[str]) -> None:
    base = (scenarios.SCENARIO_DIR / "sine-heavy-load.toml").read_text()
    p = tmp_path / "bad.toml"
    p.write_text(base + text + "\n")
    with pytest.raises(EhssError) as ei:
        scenarios.load(str(p))
    for w in words:
        assert w in str(ei.value)


def test_a_steady_scenario_takes_no_profile(tmp_path: Path) -> None:
    p = tmp_path / "st.toml"
    p.write_text((scenarios.SCENARIO_DIR / "dp-sweep.toml").read_text()
                 + "oil_temp_start_c = 30.0\n")
    with pytest.raises(EhssError, match="oil_temp_start_c: unknown key"):
        scenarios.load(str(p))


# -- the flow-test sampler ------------------------------------------------------------------

def test_sampler_gives_each_open_edges_steady_flow(mixed_cfg: Config) -> None:
    spools, dps = [-0.5, -0.005, 0.0, 0.2, 1.0], [0.2e6, 3e6]
    rows = sample_flowtest(mixed_cfg, spools=spools, dps_pa=dps)
    pp = PlantParams.from_config(mixed_cfg)
    got = {(e, s, dp): q for e, s, dp, q, t in rows}
    assert all(t is None for *_, t in rows)
    for e in EDGES:
        lap = pp.edges[e].underlap
        for s in spools:
            opening = float(edge_opening(hp.OPENS_WITH_S[e] * s, lap, False))
            for dp in dps:
                key = (e.upper(), s, dp)
                assert (key in got) == (opening >= OPEN_MIN), key
                if key in got:
                    assert got[key] == float(edge_flow(pp, e, s, dp))
    assert ("PB", 0.0, 3e6) not in got          # overlapped: closed at null


def test_sampler_noise_is_seeded_and_relative(bench_cfg: Config, warm_cfg: Config) -> None:
    kw = dict(spools=[0.1, 0.5, 1.0], dps_pa=[1e6, 2e6, 4e6])
    clean = sample_flowtest(bench_cfg, **kw)
    a = sample_flowtest(bench_cfg, **kw, noise=0.02, seed=7)
    assert a == sample_flowtest(bench_cfg, **kw, noise=0.02, seed=7)
    assert a != sample_flowtest(bench_cfg, **kw, noise=0.02, seed=8)
    rel = np.array([r[3] / c[3] - 1.0 for r, c in zip(a, clean)])
    assert 0.01 < np.std(rel) < 0.03 and np.max(np.abs(rel)) < 0.1
    # at temperatures: the viscosity of each, so colder oil passes less at small openings
    hot, cold = (sample_flowtest(warm_cfg, spools=[0.02], dps_pa=[0.3e6], temps_c=[t])
                 for t in (60.0, 20.0))
    assert hot[0][4] == 60.0 and hot[0][3] > 1.3 * cold[0][3]


@pytest.mark.parametrize("kw, word", [
    ({"spools": [1.5], "dps_pa": [1e6]}, "spool"),
    ({"spools": [], "dps_pa": [1e6]}, "spool"),
    ({"spools": [0.5], "dps_pa": [0.0]}, "drops"),
    ({"spools": [0.5], "dps_pa": [1e6], "noise": -0.1}, "noise"),
])
def test_sampler_refuses_bad_input(bench_cfg: Config, kw: dict, word: str) -> None:
    with pytest.raises(EhssError, match=word):
        sample_flowtest(bench_cfg, **kw)


def test_the_example_flow_test_is_what_its_generator_writes(tmp_path: Path) -> None:
    out = tmp_path / "flowtest.csv"
    assert make_flowtest.main([str(out)]) == 0
    assert out.read_bytes() == (EXAMPLES / "flowtest.csv").read_bytes()
    ft = flowtest.read(out)
    assert set(ft.edges) == {"PA", "AT", "PB", "BT"} and not ft.has_temperature
    # the plant it came from is not Table 1's, whose P->A and A->T are alike: at full opening
    # P->A passes 0.66 / 0.58 times A->T's flow (both pcr), to within the noise (1.5 % each)
    pa, at = ft.edges["PA"], ft.edges["AT"]
    for dp in (2e6, 4e6, 5e6):
        q_pa = pa.q_m3s[(pa.spool == 1.0) & (pa.dp_pa == dp)]
        q_at = at.q_m3s[(at.spool == -1.0) & (at.dp_pa == dp)]
        assert float(q_pa[0] / q_at[0]) == pytest.approx(0.66 / 0.58, rel=0.06)
    # and examples/flowtest-table.toml is a plant of that flow map, which meters what the
    # plant it was measured on meters, within the noise
    tab = PlantParams.from_config(config.load(EXAMPLES / "flowtest-table.toml"))
    src = PlantParams.from_config(config.load(EXAMPLES / "flowtest-plant.toml"))
    assert set(tab.grids) == set(EDGES)
    for e, s in (("pa", 0.4), ("at", -0.4), ("pb", -0.4), ("bt", 0.4)):
        assert float(edge_flow(tab, e, s, 2e6)) == pytest.approx(
            float(edge_flow(src, e, s, 2e6)), rel=0.05)
