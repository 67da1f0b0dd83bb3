"""The generated C through cffi (gcc and clang, strict warnings) against the models: the host's
own arithmetic and the ARMv6-M one (EHSS_NARROW_ARITH 1) forced on the host."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.codegen import design, golden, verify
from ehss.codegen.build import STRICT_FLAGS, Flavor
from ehss.codegen.cache import generated_dir
from ehss.codegen.qformat import Q15_ONE, TOL_BACK_TO_BACK_LSB

from .conftest import host_for
from .issue10_configs import write_config
from .san_check import ForcedHost

COMPILERS = ["gcc", "clang"]


@pytest.mark.parametrize("cc", COMPILERS)
def test_back_to_back_over_the_whole_envelope(any_cfg: config.Config, cc: str) -> None:
    """Every u code x pressures from 0 to full scale (inversions included): within 1 LSB of the
    double model where it is inside (-1, 1), exactly +-32767 where it is not, and equal to the
    golden model everywhere."""
    d = design.design(any_cfg)
    h = host_for(any_cfg, Flavor(cc=cc))
    r = verify.envelope(d, h.compensate)
    assert r.vectors >= 65536 * 64
    assert r.inside > 0.5 * r.vectors and r.saturated_share > 0.0
    assert r.max_err_lsb <= TOL_BACK_TO_BACK_LSB
    assert r.max_err_lsb <= d.error_bound_lsb
    assert r.sat_mismatches == 0
    assert r.golden_mismatches == 0


def _edge_table(d: design.Design) -> list[tuple[str, int, int, int, int]]:
    pmax = d.p_max_counts
    ps = min(pmax, round(d.supply_pa / d.pressure_lsb_pa))
    pr = min(pmax, round(d.tank_pa / d.pressure_lsb_pa))
    mid = (ps + pr) // 2
    rows = []
    for u in (0, 1, -1, 2, -2, 16384, -16384, 32766, -32766, 32767, -32767, -32768):
        rows += [
            (f"u={u} at half supply", u, mid, ps, pr),
            (f"u={u} dp=0", u, ps if u >= 0 else pr, ps, pr),
            (f"u={u} dp<0 (inversion)", u, min(pmax, ps + 40) if u >= 0 else 0, ps,
             min(pmax, pr + 40)),
            (f"u={u} dp=D_min", u, ps - d.d_min if u >= 0 else pr + d.d_min, ps, pr),
            (f"u={u} sensors at 0", u, 0, 0, 0),
            (f"u={u} sensors at full scale", u, pmax, pmax, pmax),
            (f"u={u} full drop", u, 0 if u >= 0 else pmax, pmax, 0),
        ]
    return rows


def test_edge_table(any_cfg: config.Config) -> None:
    d = design.design(any_cfg)
    h = host_for(any_cfg)
    rows = _edge_table(d)
    u, p1, ps, pr = (np.array([r[i] for r in rows]) for i in range(1, 5))
    c = h.compensate(u, p1, ps, pr)
    g = golden.compensate(d, u, p1, ps, pr)
    ref = verify.double_reference(d, u, p1, ps, pr)
    for (label, *_), ci, gi, ri in zip(rows, c, g, ref):
        assert ci == gi, label
        assert -Q15_ONE <= ci <= Q15_ONE, label
        if abs(ri) < Q15_ONE:
            assert abs(ci - ri) <= TOL_BACK_TO_BACK_LSB, (label, ci, ri)
        else:
            assert ci == np.sign(ri) * Q15_ONE, (label, ci, ri)
    by = {r[0]: ci for r, ci in zip(rows, c)}
    assert all(by[f"u=0 {k}"] == 0 for k in ("at half supply", "dp=0", "sensors at 0"))
    assert by["u=-32768 at half supply"] == by["u=-32767 at half supply"]
    # an inversion is clamped like a zero drop: the compensator saturates large demands there
    assert by["u=32767 dp<0 (inversion)"] == by["u=32767 dp=0"] == Q15_ONE
    assert by["u=1 dp<0 (inversion)"] == by["u=1 dp=0"]
    assert by["u=1 at half supply"] >= 1


def _random_vectors(n: int, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    u = rng.integers(-32768, 32768, n)
    p = [rng.integers(0, 65536, n) for _ in range(3)]
    return (u, *p)


def test_c_equals_golden_on_a_million_vectors(any_cfg: config.Config) -> None:
    """Over the whole input types (pressures beyond the sensor range included)."""
    d = design.design(any_cfg)
    u, p1, ps, pr = _random_vectors(1_000_000, 11)
    assert np.array_equal(host_for(any_cfg).compensate(u, p1, ps, pr),
                          golden.compensate(d, u, p1, ps, pr))


def test_monotone_in_u(any_cfg: config.Config) -> None:
    """At fixed pressures the command never decreases as the demand increases."""
    d = design.design(any_cfg)
    h = host_for(any_cfg)
    grid = verify.pressure_grid(d, n_p1=24)
    u = verify.ALL_U
    for ps in grid.ps:
        for pr in grid.pr:
            for p1 in grid.p1:
                out = h.compensate(u, p1, ps, pr)
                assert np.all(np.diff(out) >= 0), (p1, ps, pr)


def test_loop_equals_golden_as_a_time_series(any_cfg: config.Config) -> None:
    d = design.design(any_cfg)
    h = host_for(any_cfg)
    rng = np.random.default_rng(5)
    n = 300_000
    xmax, pmax = d.x_max_counts, d.p_max_counts
    ref = rng.integers(-50, xmax + 50, n)
    pos = np.clip(ref + rng.integers(-20000, 20000, n), -10, xmax + 10)
    p1 = rng.integers(0, min(65535, pmax + 20) + 1, n)
    ps = rng.integers(0, min(65535, pmax + 20) + 1, n)
    pr = rng.integers(0, min(65535, pmax + 20) + 1, n)
    on = rng.integers(0, 2, n)
    loop = h.new_loop()
    got = h.loop_run(loop, on, ref, pos, p1, ps, pr)
    want = golden.loop_step_vec(d, on, ref, pos, p1, ps, pr)
    for k in want:
        assert np.array_equal(got[k], want[k]), k
    assert loop.steps == n
    # every fault kind and every flag occurs in this run, so the comparison covered them
    assert set(np.unique(got["fault"])) >= {golden.FAULT_NONE, golden.FAULT_PRESSURE_RANGE,
                                            golden.FAULT_POSITION_RANGE,
                                            golden.FAULT_P1_IMPLAUSIBLE} - (
        {golden.FAULT_PRESSURE_RANGE} if pmax == 65535 else set())
    for f in (golden.FLAG_P_SAT, golden.FLAG_COMP_SAT, golden.FLAG_DP_CLAMPED, golden.FLAG_FAULT):
        assert np.any(got["flags"] & f), f


def test_p_loop_and_runtime_switch(bench_cfg: config.Config) -> None:
    d = design.design(bench_cfg)
    h = host_for(bench_cfg)
    lib, ffi = h.lib, h.ffi
    loop = ffi.new("ehss_loop_t *")
    lib.ehss_loop_init(loop)
    assert loop.compensator_on == int(bench_cfg.controller.compensator)
    ps, pr, p1 = 25000, 0, 15000
    x0 = 100000
    err = 30  # counts
    u_expected = round(bench_cfg.controller.K_p * bench_cfg.sensors.position.lsb_m * err * 32767)
    loop.compensator_on = 0
    u_off = lib.ehss_loop_step(loop, x0 + err, x0, p1, ps, pr)
    assert u_off == loop.u_demand_q15 == u_expected
    loop.compensator_on = 1
    u_on = lib.ehss_loop_step(loop, x0 + err, x0, p1, ps, pr)
    assert loop.u_demand_q15 == u_expected and u_on == lib.ehss_compensate(u_expected, p1, ps, pr)
    assert u_on > u_off  # 2 MPa of 5: the laminar drop needs a wider opening
    assert lib.ehss_loop_step(loop, x0 - err, x0, p1, ps, pr) == lib.ehss_compensate(
        -u_expected, p1, ps, pr)
    # a huge error saturates at u_limit, flagged
    lib.ehss_loop_step(loop, d.x_max_counts, 0, p1, ps, pr)
    assert loop.u_demand_q15 == d.u_limit_q15 and loop.flags & golden.FLAG_P_SAT
    # sensor faults force 0 and name the fault
    for args, fault in (((x0, x0, d.p_max_counts + 1, ps, pr), golden.FAULT_PRESSURE_RANGE),
                        ((x0, -1, p1, ps, pr), golden.FAULT_POSITION_RANGE),
                        ((x0 + 9999, x0, ps + d.p1_margin_counts + 1, ps, pr),
                         golden.FAULT_P1_IMPLAUSIBLE)):
        assert lib.ehss_loop_step(loop, *args) == 0
        assert loop.fault == fault and loop.flags == golden.FLAG_FAULT
    assert loop.steps == 7


@pytest.mark.parametrize("cc", COMPILERS)
@pytest.mark.parametrize("extra", [[], ["-DEHSS_PORTABLE_CLZ"], ["-O0"], ["-Os"], ["-O3"],
                                   ["-DEHSS_NARROW_ARITH=1"], ["-DEHSS_NARROW_ARITH=1", "-O0"],
                                   ["-DEHSS_NARROW_ARITH=1", "-Os"],
                                   ["-DEHSS_NARROW_ARITH=1", "-O3"]])
def test_strict_compile(any_cfg: config.Config, cc: str, extra: list[str],
                        tmp_path: Path) -> None:
    gen = generated_dir(any_cfg)
    r = subprocess.run([cc, *STRICT_FLAGS, "-Wcast-align", "-Wundef", "-Wstrict-prototypes",
                        "-Wmissing-prototypes", "-O2", *extra, "-c", str(gen / "ehss_ctrl.c"),
                        "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_no_float_libm_or_heap(any_cfg: config.Config) -> None:
    import re
    gen = generated_dir(any_cfg)
    text = (gen / "ehss_ctrl.c").read_text() + (gen / "ehss_ctrl.h").read_text()
    code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    for word in ("float", "double", "malloc", "free", "math.h", "sqrt", "/ 2.0", "%"):
        assert not re.search(r"\b" + re.escape(word) + r"\b", code), word
    includes = {line for line in code.splitlines() if line.startswith("#include")}
    assert includes == {"#include <stdint.h>", '#include "ehss_ctrl.h"'}
    # one division in the whole file (the narrow path has none), and no mutable file-scope
    # state: only the constant tables (the root's seeds; the narrow path's byte clz and
    # reciprocal lines; the compensator's constant sets)
    assert len(re.findall(r"[^/*]/[^/*]", code)) == 1
    statics = [line for line in code.splitlines() if line.startswith("static ")
               and "(" not in line]
    names = {re.match(r"static const (uint8_t|uint32_t|ehss_comp_set_t) (\w+)\[", line).group(2)
             for line in statics}
    assert len(statics) == 4 and names == {"ehss_rsqrt_seed", "ehss_clz8", "ehss_recip",
                                           "ehss_comp_table"}
    assert "volatile" not in code


def test_portable_clz_matches(bench_cfg: config.Config, tmp_path: Path) -> None:
    """The fallback for compilers without __builtin_clz gives the same results."""
    from ehss.codegen.build import HARNESS, build
    gen = generated_dir(bench_cfg)
    src = tmp_path / "ehss_ctrl.c"
    src.write_text("#define EHSS_PORTABLE_CLZ 1\n" + (gen / "ehss_ctrl.c").read_text())
    (tmp_path / "ehss_ctrl.h").write_text((gen / "ehss_ctrl.h").read_text())
    mod = build([src, HARNESS / "ehss_batch.c"], [tmp_path / "ehss_ctrl.h",
                                                 HARNESS / "ehss_batch.h"])
    u, p1, ps, pr = _random_vectors(200_000, 17)
    n = len(u)
    out = np.zeros(n, dtype=np.int16)
    arrs = [np.ascontiguousarray(a.astype(t)) for a, t in
            ((u, np.int16), (p1, np.uint16), (ps, np.uint16), (pr, np.uint16))]
    ptr = [mod.ffi.cast(f"{t} *", mod.ffi.from_buffer(a)) for a, t in
           zip(arrs, ("int16_t", "uint16_t", "uint16_t", "uint16_t"))]
    mod.lib.ehss_compensate_batch(*ptr, mod.ffi.cast("int16_t *", mod.ffi.from_buffer(out)), n)
    assert np.array_equal(out.astype(np.int64),
                          golden.compensate(design.design(bench_cfg), u, p1, ps, pr))


def test_cffi_rejects_out_of_type_arguments(bench_cfg: config.Config) -> None:
    lib = host_for(bench_cfg).lib
    assert lib.ehss_compensate(-32768, 65535, 0, 0) == -lib.ehss_compensate(32767, 0, 65535, 0)
    for args in ((32768, 0, 0, 0), (0, -1, 0, 0), (0, 0, 65536, 0)):
        with pytest.raises(OverflowError):
            lib.ehss_compensate(*args)


# --------------------------------------------------------------------------------------------
# The ARMv6-M arithmetic (EHSS_NARROW_ARITH 1) on the host: the same results for every input


_forced: dict[tuple[str, str], ForcedHost] = {}


def forced_for(cfg: config.Config, cc: str = "gcc") -> ForcedHost:
    key = (config.config_sha256(cfg), cc)
    if key not in _forced:
        _forced[key] = ForcedHost(cfg, Flavor(cc=cc), narrow=1)
    return _forced[key]


@pytest.mark.parametrize("cc", COMPILERS)
def test_narrow_path_equals_golden_on_a_million_vectors(any_cfg: config.Config,
                                                        cc: str) -> None:
    d = design.design(any_cfg)
    h = forced_for(any_cfg, cc)
    u, p1, ps, pr = _random_vectors(1_000_000, 11)
    assert np.array_equal(h.compensate(u, p1, ps, pr), golden.compensate(d, u, p1, ps, pr))
    rows = _edge_table(d)
    u, p1, ps, pr = (np.array([r[i] for r in rows]) for i in range(1, 5))
    got, want = h.compensate(u, p1, ps, pr), host_for(any_cfg).compensate(u, p1, ps, pr)
    for (label, *_), gi, wi in zip(rows, got, want):
        assert gi == wi, label


def test_narrow_path_over_every_drop(any_cfg: config.Config) -> None:
    """Every D of the design at the demands where the terms and the division are largest and
    smallest, and every demand at the two ends of the drop clamp: the narrow path equals the
    host's own arithmetic (this config's whole (A, D) space was also checked exhaustively when
    the path was written: no pair differs)."""
    d = design.design(any_cfg)
    h, w = forced_for(any_cfg), host_for(any_cfg)
    D = np.arange(d.d_min, d.d_cap + 1)
    for a in (1, 2, 181, 4096, 16383, 23170, 32766, 32767):
        got = h.compensate(np.full(len(D), a), 0, D, 0)
        assert np.array_equal(got, w.compensate(np.full(len(D), a), 0, D, 0)), a
    A = np.arange(-32768, 32768)
    for dd in (d.d_min, d.d_min + 1, (d.d_min + d.d_cap) // 2, d.d_cap - 1, d.d_cap):
        assert np.array_equal(h.compensate(A, 0, dd, 0), w.compensate(A, 0, dd, 0)), dd


def test_narrow_loop_equals_golden(any_cfg: config.Config) -> None:
    d = design.design(any_cfg)
    h = forced_for(any_cfg, "clang")
    rng = np.random.default_rng(8)
    n = 200_000
    xmax, pmax = d.x_max_counts, d.p_max_counts
    ref = rng.integers(-50, xmax + 50, n)
    pos = np.clip(ref + rng.integers(-20000, 20000, n), -10, xmax + 10)
    p1, ps, pr = (rng.integers(0, min(65535, pmax + 20) + 1, n) for _ in range(3))
    on = rng.integers(0, 2, n)
    got = h.loop_run(h.new_loop(), on, ref, pos, p1, ps, pr)
    want = golden.loop_step_vec(d, on, ref, pos, p1, ps, pr)
    for k in want:
        assert np.array_equal(got[k], want[k]), k


def test_narrow_path_is_the_default_only_for_thumb1(any_cfg: config.Config,
                                                    tmp_path: Path) -> None:
    """EHSS_NARROW_ARITH defaults to 1 only for Thumb-1 code; a -D chooses either path."""
    gen = generated_dir(any_cfg)
    probe = tmp_path / "probe.c"
    probe.write_text('#include "ehss_ctrl.h"\nint ehss_probe(void);\n'
                     "int ehss_probe(void) { return EHSS_NARROW_ARITH; }\n")

    def value(cmd: list[str]) -> str:
        r = subprocess.run([*cmd, "-E", "-dM", f"-I{gen}", str(probe)], capture_output=True,
                           text=True, check=True)
        line = next(ln for ln in r.stdout.splitlines()
                    if ln.startswith("#define EHSS_NARROW_ARITH "))
        return line.split()[-1]

    arm = ["arm-none-eabi-gcc", "-mthumb"]
    assert value(["gcc"]) == "0"
    assert value([*arm, "-mcpu=cortex-m0plus"]) == "1"
    for cpu in ("cortex-m3", "cortex-m4", "cortex-m7"):
        assert value([*arm, f"-mcpu={cpu}"]) == "0", cpu
    assert value(["gcc", "-DEHSS_NARROW_ARITH=1"]) == "1"
    assert value([*arm, "-mcpu=cortex-m0plus", "-DEHSS_NARROW_ARITH=0"]) == "0"


# --------------------------------------------------------------------------------------------
# Issue 10: per-edge constants and the oil-temperature schedule


@pytest.fixture(scope="module")
def edge_cfg(tmp_path_factory: pytest.TempPathFactory) -> config.Config:
    """The bench with P->A and A->T of different C_dt and R_c."""
    return write_config(tmp_path_factory.mktemp("cfg"), "per_edge", scheduled=False,
                        per_edge=True)


@pytest.fixture(scope="module")
def sched_cfg(tmp_path_factory: pytest.TempPathFactory) -> config.Config:
    """The bench with a Walther oil (46 mm^2/s at 40 degC, 6.8 at 100), both edges different,
    and the schedule over 20..60 degC (81 sets)."""
    return write_config(tmp_path_factory.mktemp("cfg"), "scheduled", scheduled=True,
                        per_edge=True)


def _mirror_vectors(d: design.Design, n: int, seed: int) -> tuple[np.ndarray, ...]:
    """Demands of both signs at pressures that give both edges the same drop: pr = 0 and
    p1 = ps / 2 (so any difference between +u and -u comes from the edges' constants)."""
    rng = np.random.default_rng(seed)
    a = rng.integers(1, 32768, n)
    ps = 2 * rng.integers(d.d_min, d.p_max_counts // 2 + 1, n)
    return a, ps // 2, ps, np.zeros(n, dtype=np.int64)


def test_per_edge_constants_give_each_edge_its_own_command(edge_cfg: config.Config) -> None:
    """At the same drop on both edges, +u and -u differ by the edges' parameters: each side
    equals the double model of its own edge within the bound (and the golden model bit for
    bit), and the two sides' commands differ."""
    d = design.design(edge_cfg)
    pa, at = d.design.edges
    assert pa.kp_q != at.kp_q and pa.params.orifice.C_dt == 0.66 and at.params.orifice.R_c == 210
    h = host_for(edge_cfg)
    a, p1, ps, pr = _mirror_vectors(d, 200_000, 21)
    up, un = h.compensate(a, p1, ps, pr), h.compensate(-a, p1, ps, pr)
    assert np.array_equal(up, golden.compensate(d, a, p1, ps, pr))
    assert np.array_equal(un, golden.compensate(d, -a, p1, ps, pr))
    assert np.mean(up != -un) > 0.5
    for u, c in ((a, up), (-a, un)):
        ref = verify.double_reference(d, u, p1, ps, pr)
        inside = np.abs(ref) < Q15_ONE
        assert np.max(np.abs(c - ref)[inside]) <= d.error_bound_lsb
    # the other edge's model is not within the bound: the sides really use their own edges
    swapped = design.CompSet(temp_c=d.design.temp_c, nu=d.design.nu, edges=(at, pa))
    ref = verify.double_reference(d, a, p1, ps, pr, swapped)
    assert np.max(np.abs(up - ref)[np.abs(ref) < Q15_ONE]) > 10.0
    rep = verify.envelope(d, h.compensate, verify.pressure_grid(d, n_p1=16))
    assert rep.ok and rep.max_err_lsb <= d.error_bound_lsb, rep.table()


def test_schedule_c_equals_golden_at_every_temperature(sched_cfg: config.Config) -> None:
    """ehss_compensate_with(ehss_comp_for_temp(t)) equals the golden model at temperatures
    across (and beyond) the table, both edges; ehss_compensate is the design set's."""
    d = design.design(sched_cfg)
    assert d.schedule.count == 81 and d.design.temp_c == 40.0
    h = host_for(sched_cfg)
    u, p1, ps, pr = _random_vectors(100_000, 17)
    seen = set()
    for t in (-32768, -400, 199, 200, 202, 203, 333, 400, 597, 600, 601, 1500, 32767):
        k = golden.comp_for_temp(d, t)
        seen.add(k.temp_c)
        # the nearest entry (a tie, 0.25 degC from two, takes the warmer), clamped
        assert k.temp_c == 20.0 + 0.5 * ((min(max(t, 200), 600) - 200 + 2) // 5), t
        assert np.array_equal(h.compensate(u, p1, ps, pr, oil_temp_dc=t),
                              golden.compensate(d, u, p1, ps, pr, k)), t
    assert seen == {20.0, 20.5, 33.5, 40.0, 59.5, 60.0}
    # the fixed-temperature contract: ehss_compensate = the set at oil.temperature_c
    assert np.array_equal(h.compensate(u, p1, ps, pr),
                          h.compensate(u, p1, ps, pr, oil_temp_dc=400))
    # the cold and the warm set differ (the laminar part scales with nu)
    assert np.mean(h.compensate(u, p1, ps, pr, oil_temp_dc=200)
                   != h.compensate(u, p1, ps, pr, oil_temp_dc=600)) > 0.3


def test_schedule_back_to_back_at_every_table_entry(sched_cfg: config.Config) -> None:
    """Every table entry against the double model at its temperature (both edges), all
    65536 u codes at a few drops, within the design's bound (the worst set's)."""
    d = design.design(sched_cfg)
    h = host_for(sched_cfg)
    pmax = d.p_max_counts
    table = verify.Grid(p1=np.array([0, pmax // 5, pmax // 3, pmax // 2]),
                        ps=np.array([min(pmax, round(d.supply_pa / d.pressure_lsb_pa))]),
                        pr=np.array([0]), text="coarse")
    rep = verify.envelope(d, h.compensate, verify.pressure_grid(d, n_p1=8), table_grid=table)
    assert len(rep.temperatures_c) == 82
    assert rep.ok and rep.max_err_lsb <= d.error_bound_lsb <= 0.51, rep.table()


def test_schedule_loop_follows_the_oil_temperature(sched_cfg: config.Config) -> None:
    """ehss_loop_init takes the design set; ehss_loop_set_oil_temp another; the steps equal the
    golden model's with that temperature."""
    d = design.design(sched_cfg)
    for h in (host_for(sched_cfg), forced_for(sched_cfg)):
        rng = np.random.default_rng(4)
        n = 50_000
        xmax = d.x_max_counts
        ref = rng.integers(0, xmax + 1, n)
        pos = np.clip(ref + rng.integers(-20000, 20000, n), 0, xmax)
        p1, ps, pr = (rng.integers(0, d.p_max_counts + 1, n) for _ in range(3))
        on = np.ones(n, dtype=np.int64)
        loop = h.new_loop()
        for t in (None, 215, 580):
            if t is not None:
                h.lib.ehss_loop_set_oil_temp(loop, t)
            got = h.loop_run(loop, on, ref, pos, p1, ps, pr)
            want = golden.loop_step_vec(d, on, ref, pos, p1, ps, pr, oil_temp_dc=t)
            for key in want:
                assert np.array_equal(got[key], want[key]), (t, key)


@pytest.mark.parametrize("cc", COMPILERS)
def test_schedule_narrow_path_equals_golden(sched_cfg: config.Config, cc: str) -> None:
    """The narrow path with the sets' constants read at run time: bit for bit the golden
    model at the table's ends, the design and between."""
    d = design.design(sched_cfg)
    h = forced_for(sched_cfg, cc)
    u, p1, ps, pr = _random_vectors(200_000, 19)
    for t in (200, 400, 455, 600):
        k = golden.comp_for_temp(d, t)
        assert np.array_equal(h.compensate(u, p1, ps, pr, oil_temp_dc=t),
                              golden.compensate(d, u, p1, ps, pr, k)), t


def test_sim_controllers_follow_the_oil_temperature(sched_cfg: config.Config) -> None:
    """The simulator's wrappers: after set_oil_temp the fixed controller compensates with the
    table's set for that temperature (the golden model's, bit for bit), and the double model
    at that temperature is within the design's bound of it (25 degC is on the table, so the
    set is exactly that temperature's); the command differs from the design temperature's."""
    from ehss.hil.sim.controllers import DoubleController, FixedController
    from ehss.hil.sim.sensors import Counts

    d = design.design(sched_cfg)
    fx, db = FixedController(sched_cfg), DoubleController(sched_cfg)
    c = Counts(p1=20000, p2=0, ps=25000, pr=0, position=0)
    before = [fx.compensate(u, c) for u in (0.05, -0.05)]
    fx.set_oil_temp(25.0)
    db.set_oil_temp(25.0)
    k = golden.comp_for_temp(d, 250)
    for u in (0.05, -0.05, 0.3, -0.3):
        uq = round(u * Q15_ONE)
        want = int(golden.compensate(d, uq, c.p1, c.ps, c.pr, k))
        assert fx.compensate(u, c) * Q15_ONE == pytest.approx(want, abs=1e-9)
        assert abs(db.compensate(uq / Q15_ONE, c) * Q15_ONE - want) <= d.error_bound_lsb
    assert [fx.compensate(u, c) for u in (0.05, -0.05)] != before
