"""Fixed-point design: the overflow proof, the square root, the integer form's algebra."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ehss import config
from ehss.codegen import design, golden, model, narrow
from ehss.config.errors import DesignError
from ehss.codegen.generate import generate
from ehss.codegen.qformat import U32_MAX


def test_every_intermediate_fits_its_type(any_design: design.Design) -> None:
    for r in any_design.intermediates:
        assert 0 <= r.lo <= r.hi <= r.limit, r.name


def test_ranges_hold_inside_the_domain(any_design: design.Design) -> None:
    """Random points of the input space stay inside the proven [lo, hi] of each quantity."""
    d = any_design
    consts = d.constants(d.design.edges[0])
    rng = np.random.default_rng(7)
    rows = {r.name: r for r in d.intermediates}
    names = {"P": "P", "AD": "A*D", "W": "W", "Y": "Y", "S": "S", "den": "den", "M": "M",
             "KA": "kp_q*A", "K2A": "k2_q*A", "K0D": "k0_q*D", "K3AD": "k3_q*AD"}
    for _ in range(3000):
        A = int(rng.integers(1, 32768))
        D = int(rng.integers(d.d_min, d.d_cap + 1))
        v = design._eval(consts, A, D)
        for k, name in names.items():
            assert rows[name].lo <= v[k] <= rows[name].hi, (name, A, D)


def test_integer_form_is_the_stable_form(any_cfg: config.Config) -> None:
    """(P + sqrt(A W)) / D, in reals, is N u'' of the stable form (docs/math.md)."""
    d = design.design(any_cfg)
    A = np.arange(1, 32768, 97, dtype=np.float64)[:, None]
    D = np.linspace(d.d_min, d.d_cap, 37)[None, :]
    kP, dn, mu, N = d.design.edges[0].kp_counts, d.dn_counts, d.mu, 32767.0
    W = kP * kP * A + kP * 2 * mu * N * D + dn / 2 * A * D
    U = (kP * A + np.sqrt(A * W)) / D
    ref = model.compensate_unsat(d.params, A / N, D / dn) * N
    assert np.max(np.abs(U / ref - 1)) < 1e-12


def test_isqrt_within_its_bound(any_design: design.Design) -> None:
    """Over its domain 0 < y < 2^62 the root is within the design's relative bound."""
    rng = np.random.default_rng(3)
    top = design.Y_LIMIT
    ys = [1, 2, 3, 4, 2 ** 32 - 1, 2 ** 32, 2 ** 61, top]
    ys += [(1 << k) + o for k in range(0, 62) for o in (-1, 0, 1) if 0 < (1 << k) + o <= top]
    ys += [(1 << k) - (1 << (k - 31)) for k in range(32, 63, 2)]   # x = 2^32 - 1 after shifts
    ys += [int(v) for v in rng.integers(1, top, 200000, dtype=np.uint64)]
    ys += [int(v) >> int(s) for v, s in zip(rng.integers(1, top, 50000, dtype=np.uint64),
                                            rng.integers(0, 60, 50000))]
    ys = [y for y in ys if 0 < y <= top]
    got = golden.isqrt(np.array(ys, dtype=np.uint64), any_design.seeds).astype(np.float64)
    true = np.sqrt(np.array(ys, dtype=np.float64))
    eta = any_design.isqrt_rel_error
    assert np.all(got <= true * (1 + eta) + 1e-6)
    assert np.all(got >= true * (1 - eta) - 1)
    assert got.max() <= U32_MAX


def test_seed_table_lines_are_accurate() -> None:
    t = design.seed_table()
    assert len(t) == design.SEED_COUNT == 48
    assert max(e >> 16 for e in t) <= 1 << 15          # seeds at most 2.0 in UQ2.14
    assert max(e & 0xFFFF for e in t) * 65535 < 1 << 26  # S f < 2^26
    assert design.seed_rel_error(t) < 2 ** -12
    assert design.isqrt_rel_error_bound(t) < 1e-7


def test_error_bound_is_near_correct_rounding(any_design: design.Design) -> None:
    assert 0.5 < any_design.error_bound_lsb < 0.52


def test_effective_delta_min_is_whole_counts(any_design: design.Design) -> None:
    d = any_design
    assert d.d_min == math.ceil(d.delta_min * d.dn_counts - 1e-9)
    assert d.params.delta_min == d.delta_min


def test_manifest_has_the_fixed_keys(any_cfg: config.Config) -> None:
    m = json.loads(generate(any_cfg)["manifest.json"])
    for k in ("generator_version", "config_sha256", "pressure_lsb_pa", "position_lsb_m",
              "nominal_supply_drop_pa", "delta_min", "lambda", "mu", "error_bound_lsb", "can"):
        assert k in m, k
    assert m["config_sha256"] == config.config_sha256(any_cfg)
    assert m["nominal_supply_drop_pa"] == any_cfg.supply.P_S - any_cfg.supply.P_R
    assert {r["name"] for r in m["proof"]} >= {"P", "W", "Y", "S", "num"}
    assert all(r["hi"] <= r["limit"] for r in m["proof"])


def test_a_radicand_beyond_64_bits_is_refused(bench_cfg: config.Config) -> None:
    """A laminar-dominated valve (huge viscosity) makes the mu term dominate: no design."""
    oil = config.Oil(rho=850.0, nu=5.0, bulk_modulus=1.4e9)
    with pytest.raises(DesignError) as e:
        design.design(bench_cfg.replace(oil=oil))
    assert "64 bits" in str(e.value) or "does not fit" in str(e.value)
    assert e.value.key == "oil.nu_m2_s"   # the key to change: lambda is ~1/nu


# --------------------------------------------------------------------------------------------
# The narrow path (ARMv6-M): statements from 16-bit digits, their proof, the division


def _wide_Y(d: design.Design, A: np.ndarray, D: np.ndarray,
            k: design.EdgeConstants | None = None) -> tuple[np.ndarray, np.ndarray]:
    c = {n: np.uint64(v) if isinstance(v, int) else v
         for n, v in d.constants(k or d.design.edges[0]).items()}
    P = (c["kp_q"] * A) >> c["kp_shift"]
    Y = A * design.w_terms(c, A, D, A * D)
    return P, Y


def _sample_AD(d: design.Design, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = np.concatenate([rng.integers(1, 32768, n), [1, 1, 32767, 32767]]).astype(np.uint64)
    D = np.concatenate([rng.integers(d.d_min, d.d_cap + 1, n),
                        [d.d_min, d.d_cap, d.d_min, d.d_cap]]).astype(np.uint64)
    return A, D


def test_narrow_statements_give_the_wide_values(any_design: design.Design) -> None:
    """P and the radicand's two words, from the narrow statements, equal the wide path's."""
    d = any_design
    A, D = _sample_AD(d, 300_000, 4)
    got = d.narrow.evaluate(A, D, d.constants(d.design.edges[0]))
    P, Y = _wide_Y(d, A, D)
    assert np.array_equal(got["P"], P)
    assert np.array_equal(got["hi"], Y >> np.uint64(32))
    assert np.array_equal(got["lo"], Y & np.uint64(0xFFFFFFFF))


def test_narrow_ranges_hold_and_fit_32_bits(any_design: design.Design) -> None:
    """Every statement's value stays inside its proven range, and no range reaches 2^32."""
    n = any_design.narrow
    A, D = _sample_AD(any_design, 100_000, 5)
    env = {"a": A, "d": D, **narrow.digit_env(any_design.constants(any_design.design.edges[0]))}
    for name, e in (*n.p_stmts, *n.root_stmts):
        v = e.ev(env)
        env[name] = v
        assert e.hi <= U32_MAX and e.lo >= 0, name
        assert int(v.min()) >= e.lo and int(v.max()) <= e.hi, name


@pytest.mark.parametrize("w_pair", ["ad", "d", ""])
def test_narrow_statements_for_every_pairing(bench_cfg: config.Config, w_pair: str) -> None:
    """The three ways the design may group W's terms (the examples use "ad" only): the
    statements give the wide path's W exactly."""
    d0 = design.design(bench_cfg)
    kP = d0.design.edges[0].kp_counts
    consts = design._comp_constants(d0.frac, kP, kP * 2.0 * d0.mu * design.N, d0.dn_counts)
    if w_pair != consts["w_pair"]:
        k2_q, s2 = design._const(kP * kP * 2.0 ** (2 * d0.frac), "kP^2", "k2")
        consts.update(w_pair=w_pair, k2_q=k2_q, k2_shift=s2)
        if w_pair == "d":
            consts.update(k2_q=design.round_half_away(
                kP * kP * 2.0 ** (2 * d0.frac + consts["k0_shift"])), k2_shift=consts["k0_shift"])
    consts.update(design._edge_constants(d0.frac, consts, kP, kP * 2.0 * d0.mu * design.N))
    plan = narrow.narrow_plan(consts, [consts], d0.d_min, d0.d_cap, 1, 1 << 20, 1 << 30)
    A, D = _sample_AD(d0, 100_000, 6)
    got = plan.evaluate(A, D, consts)
    Y = A * design.w_terms(consts, A, D, A * D)
    assert np.array_equal(got["hi"], Y >> np.uint64(32))
    assert np.array_equal(got["lo"], Y & np.uint64(0xFFFFFFFF))


@pytest.mark.parametrize("c,s", [(0x9D40D3EA, 0), (0xFFFFFFFF, 16), (0x80000001, 13),
                                 (0x00012345, 31), (0xC3500000, 32), (0x7654321F, 40)])
def test_narrow_floor_shift(c: int, s: int) -> None:
    """floor(c v / 2^s) from digits, for shifts below, at and beyond a digit and a word."""
    g = narrow.NarrowProgram("t")
    v = narrow.ex_var("v", 0, 0xFFFF)
    x = g.floor_shift(g.kmul(g.kdigits(c, "K"), v), s)
    r = g.to_u32(x) if (c * 0xFFFF) >> s < (1 << 32) else None
    vs = np.arange(0, 0x10000, dtype=np.uint64)
    env = {"v": vs}
    for name, e in g.stmts:
        env[name] = e.ev(env)
    want = (np.uint64(c) * vs) >> np.uint64(s)
    val = sum(xi.ev(env) << np.uint64(16 * i) for i, xi in enumerate(x))
    assert np.array_equal(val, want)
    if r is not None:
        assert np.array_equal(r.ev(env), want)


def _c_division(n: np.ndarray, D: np.ndarray, steps: tuple[int, ...]) -> np.ndarray:
    """ehss_div16 as the C computes it."""
    c = narrow.clz16(D)
    dn = (D << c).astype(np.int64)
    nn = (n << c).astype(np.int64)
    q = ((nn >> 15) * narrow.recip_values(dn)) >> 16
    rem = nn - q * dn
    for s in steps:
        ge = rem >= s * dn
        rem = np.where(ge, rem - s * dn, rem)
        q = np.where(ge, q + s, q)
    return q


def test_narrow_division_is_exact(any_design: design.Design) -> None:
    """For every D of the design, at the largest numerator of the unsaturated path, just below
    and at multiples of D, and at random numerators: ehss_div16 is floor(n / D); the
    reciprocal never overestimates, and its quotient is never more than the generator's bound
    below the true one."""
    d = any_design
    steps = d.narrow.div_steps
    D = np.arange(d.d_min, d.d_cap + 1, dtype=np.int64)
    den = D << d.frac
    nmax = (design.N * den + (den >> 1) - 1) >> d.frac
    rng = np.random.default_rng(9)
    cands = [nmax, nmax - 1, np.zeros_like(D), D - 1, D, (nmax // D) * D - 1,
             (nmax // D) * D, rng.integers(0, nmax + 1)]
    for n in cands:
        n = np.clip(n, 0, nmax)
        assert np.array_equal(_c_division(n, D, steps), n // D)
        c = narrow.clz16(D)
        dn = D << c
        q0 = (((n << c) >> 15) * narrow.recip_values(dn)) >> 16
        assert np.all(q0 <= n // D)
        assert int(np.max(n // D - q0)) <= d.narrow.div_deficiency
    assert sum(steps) >= d.narrow.div_deficiency
    # two steps at most, whatever the config: the table bounds the deficiency for every dn
    assert d.narrow.div_deficiency <= narrow.RECIP_MAX_DEFICIENCY == 3 and len(steps) <= 2


def test_recip_table_is_below_the_reciprocal() -> None:
    table = narrow.recip_table()
    dn = np.arange(1 << 15, 1 << 16, dtype=np.int64)
    R = narrow.recip_values(dn)
    assert len(table) == 1 << narrow.RECIP_BITS == 128 and max(table) < 1 << 32
    # the packed line (S << 24) | T: e - S dn = S 2^24 + (T - S dn) with 0 < T - S dn < 2^24,
    # so the C's low 24 bits of it are T - S dn exactly (no wrap, nothing of S left)
    e = np.asarray(table, dtype=np.int64)[(dn >> 8) - 128]
    T, S = e & 0xFFFFFF, e >> 24
    assert np.all(T - S * dn > 0) and np.all(T - S * dn < 1 << 24)
    assert np.array_equal(R, (T - S * dn) >> narrow.RECIP_EXTRA)
    assert np.all(R * dn <= 1 << 31) and np.all(R > 0) and np.all(R < 1 << 16)
    assert float(np.max(1.0 - R * dn / 2.0 ** 31)) < 2.0 ** -13  # the lines are close


def test_recip_table_needs_two_steps_for_any_config() -> None:
    """For every normalised divisor dn, at the largest numerator any design divides
    (nn < (N + 1/2) dn) and at random ones below it, the reciprocal's quotient is at most 3
    below floor(nn / dn) (two correction steps, 2 and 1, reach it), and never above; the
    closed-form bound the generator uses is not below what happens."""
    dn = np.arange(1 << 15, 1 << 16, dtype=np.int64)
    R = narrow.recip_values(dn)
    nmax = ((2 * design.N + 1) * dn - 1) // 2
    rng = np.random.default_rng(13)
    for nn in (nmax, nmax - 1, nmax - dn, rng.integers(0, nmax + 1), (nmax // dn) * dn - 1):
        q0 = ((nn >> 15) * R) >> 16
        short = nn // dn - q0
        assert int(short.min()) >= 0 and int(short.max()) <= narrow.RECIP_MAX_DEFICIENCY
        assert np.all(short <= narrow._deficiency_bound(nn, dn, R))
    assert int(np.max(narrow._deficiency_bound(nmax, dn, R))) == narrow.RECIP_MAX_DEFICIENCY


# --------------------------------------------------------------------------------------------
# The C literals: every shift count and constant against its C type, named by its config key


@pytest.mark.parametrize("field,value,key", [
    ("k0_shift", 64, "valve.x_max_m"), ("k3_shift", -1, "sensors.pressure.lsb_pa"),
    ("kp_shift", 33, "oil.nu_m2_s"), ("kp_q", 1 << 32, "oil.nu_m2_s"),
    ("kq_q", 0, "controller.k_p_per_m"),
    ("u_limit_q15", 32768, "controller.u_limit"), ("frac", 32, "sensors.pressure.max_counts"),
    ("d_min", 0, "controller.delta_min"),
])
def test_a_literal_beyond_its_c_type_names_its_key(bench_cfg: config.Config, field: str,
                                                   value: int, key: str) -> None:
    import dataclasses
    d = design.design(bench_cfg)
    design.check_literals(d)
    if field == "kp_q":   # a set's constant: the A->T edge of the last set is checked too
        last = d.sets[-1]
        edge = dataclasses.replace(last.edges[1], kp_q=value)
        bad = dataclasses.replace(d, sets=(*d.sets[:-1], dataclasses.replace(
            last, edges=(last.edges[0], edge))))
    else:
        bad = dataclasses.replace(d, **{field: value})
    with pytest.raises(DesignError) as e:
        design.check_literals(bad)
    assert e.value.key == key and str(value) in str(e.value)


@pytest.mark.parametrize("value", [1e-300, 5e-324, 1e300, 0.0, math.inf])
def test_a_constant_needing_an_impossible_shift_is_refused(value: float) -> None:
    with pytest.raises(DesignError) as e:
        design._const(value, "kP 2 mu N 2^2F", "k0")
    assert e.value.key == "valve.x_max_m" and "allowed: a shift of 0 to 63" in str(e.value)



# --------------------------------------------------------------------------------------------
# The proof over every constant set (both edges, every temperature of the table)


@pytest.fixture(scope="module")
def sched_design(tmp_path_factory: pytest.TempPathFactory) -> design.Design:
    from .per_edge_and_schedule_configs import write_config
    return design.design(write_config(tmp_path_factory.mktemp("cfg"), "scheduled",
                                      scheduled=True, per_edge=True))


def test_schedule_proof_covers_every_set(sched_design: design.Design) -> None:
    """Every edge of every set, at random points of the input space and at the domain's
    corners, stays inside the proven ranges, which fit their types; the sets really differ
    (the laminar term scales with nu: kP is ~6 times larger cold than warm)."""
    d = sched_design
    assert d.schedule.count == 81 and len(d.sets) == 81
    kps = [e.kp_counts for k in d.sets for e in k.edges]
    assert max(kps) / min(kps) > 5.0
    rows = {r.name: r for r in d.intermediates}
    assert all(0 <= r.lo <= r.hi <= r.limit for r in d.intermediates)
    names = {"P": "P", "AD": "A*D", "W": "W", "Y": "Y", "S": "S", "M": "M",
             "KA": "kp_q*A", "K2A": "k2_q*A", "K0D": "k0_q*D", "K3AD": "k3_q*AD"}
    rng = np.random.default_rng(12)
    for k in d.sets:
        for e in k.edges:
            c = d.constants(e)
            pts = [(1, d.d_min), (design.N, d.d_cap)] + [
                (int(rng.integers(1, 32768)), int(rng.integers(d.d_min, d.d_cap + 1)))
                for _ in range(40)]
            for A, D in pts:
                v = design._eval(c, A, D)
                for key, name in names.items():
                    assert rows[name].lo <= v[key] <= rows[name].hi, (k.temp_c, name, A, D)
    # the extremes are reached: the smallest constants at (1, D_min), the largest at the top
    lo = min(d.constants(e)["kp_q"] for k in d.sets for e in k.edges)
    assert rows["kp_q*A"].lo == lo and rows["kp_q*A"].hi == design.N * max(
        e.kp_q for k in d.sets for e in k.edges)


def test_schedule_error_bound_is_the_worst_set(sched_design: design.Design) -> None:
    d = sched_design
    bounds = [e.error_bound_lsb for k in d.sets for e in k.edges]
    assert d.error_bound_lsb == max(bounds) and 0.5 < min(bounds) <= max(bounds) < 0.51
    # the warm sets have the smallest constants (fewest bits): still >= 28 bits each
    assert min(e.kp_q for k in d.sets for e in k.edges) >= 1 << 28


def test_schedule_index_is_the_nearest_entry(sched_design: design.Design) -> None:
    """The C's multiply-shift index, for every int16 temperature, is the nearest entry of the
    clamped temperature (ties to the warmer)."""
    sch = sched_design.schedule
    t = np.arange(-32768, 32768, dtype=np.int64)
    c = np.clip(t, sch.min_dc, sch.max_dc)
    want = np.floor((c - sch.min_dc) / sch.step_dc + 0.5).astype(np.int64)
    got = sch.index(t)
    assert np.array_equal(got, want) and got.min() == 0 and got.max() == sch.count - 1


@pytest.mark.parametrize("field,value,msg", [
    ("oil_temp_step_c", 0.7, "divides the range"), ("oil_temp_min_c", 20.05, "0.1 degC")])
def test_a_schedule_off_the_grid_is_refused(bench_cfg: config.Config, field: str, value: float,
                                            msg: str) -> None:
    import dataclasses
    c = dataclasses.replace(bench_cfg.controller, oil_temp_schedule=True, **{field: value})
    with pytest.raises(DesignError) as e:
        design.schedule_for(bench_cfg.replace(controller=c))
    assert e.value.key == f"controller.{field}" and msg in str(e.value)


def test_a_refusal_names_the_edge_or_the_cold_end_that_needs_it(
        bench_cfg: config.Config, sched_design: design.Design) -> None:
    """The largest kP sets the shifts: a design that cannot fit it names the key that made
    it, the A->T edge's own r_c, or the schedule's coldest temperature."""
    import dataclasses
    v = bench_cfg.valve
    bad_edge = bench_cfg.replace(valve=dataclasses.replace(
        v, at=dataclasses.replace(v.at, R_c=45000.0)))
    design.design(bench_cfg.replace(valve=dataclasses.replace(
        v, pa=dataclasses.replace(v.pa, R_c=180.0))))       # a modest override designs
    with pytest.raises(DesignError) as e:
        design.design(bad_edge)
    assert e.value.key == "valve.at.r_c"
    oil = dataclasses.replace(bench_cfg.oil, nu=0.0, viscosity=config.Viscosity(
        law="walther", nu1_m2_s=46e-6, t1_c=40.0, nu2_m2_s=6.8e-6, t2_c=100.0))
    c = dataclasses.replace(bench_cfg.controller, oil_temp_schedule=True,
                            oil_temp_min_c=-40.0, oil_temp_step_c=1.0)
    with pytest.raises(DesignError) as e:
        design.design(bench_cfg.replace(oil=oil, controller=c))
    assert e.value.key == "controller.oil_temp_min_c"
