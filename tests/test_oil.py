"""Oil viscosity: the Walther law (ASTM D341) through two points or through an ISO VG grade and
its viscosity index (ASTM D2270), against published values; the fixed law; bad inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ehss.codegen import oil
from ehss.config import Oil, Viscosity
from ehss.config.errors import ConfigError

CST = 1e-6


def _points(t1_c: float, nu1_cst: float, t2_c: float, nu2_cst: float) -> Oil:
    return Oil(rho=870.0, viscosity=Viscosity(law="walther", t1_c=t1_c, nu1_m2_s=nu1_cst * CST,
                                              t2_c=t2_c, nu2_m2_s=nu2_cst * CST))


def _grade(iso_vg: float, vi: float, **kw: float) -> Oil:
    return Oil(rho=870.0, viscosity=Viscosity(law="walther", iso_vg=iso_vg,
                                              viscosity_index=vi, **kw))


# ASTM D2270-10, 5.1.4 (procedure A) and 6.1.4 (1) (procedure B): the standard's own worked
# examples, (U = nu at 40 degC, Y = nu at 100 degC, VI unrounded, VI as reported), as reproduced
# at dgaequipment.com/astm-d2270-for-calculating-viscosity-index-from-kinematic-viscosity-at-40-
# and-10-2791.html and -2793.html. In B the standard rounds H to 28.97 (28.975 interpolated)
# before taking logarithms, hence its 156.37 where the unrounded H gives 156.42.
D2270_EXAMPLES = [(73.30, 8.86, 92.43, 92), (22.83, 5.05, 156.37, 156)]


@pytest.mark.parametrize("u,y,vi,reported", D2270_EXAMPLES, ids=["procedure A", "procedure B"])
def test_viscosity_index_reproduces_the_d2270_worked_examples(u: float, y: float, vi: float,
                                                              reported: int) -> None:
    assert round(oil.vi_of(u, y)) == reported
    assert oil.vi_of(u, y) == pytest.approx(vi, abs=0.06)
    # the inversion gives the example's 100 degC viscosity to its two published decimals
    assert round(oil.kv100_from_vi(u, vi), 2) == y


def test_walther_reproduces_published_d341_examples() -> None:
    # olezol.com/viscosity-temperature-extrapolation-astm-d341, example 1: an SAE 140 gear oil
    # of 404 mm^2/s at 40 degC and 28 mm^2/s at 100 degC has 132.126 mm^2/s at 60 degC.
    assert oil.nu_at(_points(40.0, 404.0, 100.0, 28.0), 60.0) / CST == pytest.approx(
        132.126, abs=0.0005)
    # the same page, example 2: an ISO VG 68 oil measured (ASTM D445) at 68 mm^2/s at 40 degC
    # and 14.85 mm^2/s at 80 degC has 8.8 mm^2/s at 100 degC and viscosity index 102.
    vg68 = _points(40.0, 68.0, 80.0, 14.85)
    kv100 = oil.nu_at(vg68, 100.0) / CST
    assert round(kv100, 1) == 8.8
    assert round(oil.vi_of(68.0, round(kv100, 1))) == 102


def test_a_vg_grade_and_index_give_the_measured_viscosity_of_that_oil() -> None:
    # The VG 68 oil above from its grade and its reported index alone: the 80 degC viscosity
    # it was measured at, 14.85 mm^2/s, lies between those of the indices that round to 102.
    at_80 = [oil.nu_at(_grade(68.0, vi), 80.0) / CST for vi in (101.5, 102.5)]
    assert at_80[0] < 14.85 < at_80[1]
    assert oil.nu_at(_grade(68.0, 102.0), 80.0) / CST == pytest.approx(14.85, rel=0.005)


@pytest.mark.parametrize("iso_vg", [10.0, 32.0, 46.0, 68.0, 220.0, 1000.0, 3200.0])
@pytest.mark.parametrize("vi", [0.5, 40.0, 95.0, 100.0, 105.0, 150.0, 250.0])
def test_the_grade_law_goes_through_the_grade_and_the_100_degc_viscosity_of_its_index(
        iso_vg: float, vi: float) -> None:
    g = _grade(iso_vg, vi)
    t1, nu1, t2, nu2 = oil.viscosity_points(g)
    assert (t1, nu1, t2) == (40.0, iso_vg * CST, 100.0)
    assert 2.0 <= nu2 / CST < iso_vg
    assert oil.vi_of(iso_vg, nu2 / CST) == pytest.approx(vi, abs=1e-6)
    assert oil.nu_at(g, 40.0) == pytest.approx(iso_vg * CST, rel=1e-9)
    assert oil.nu_at(g, 100.0) == pytest.approx(nu2, rel=1e-9)


def test_both_d2270_procedures_and_the_quadratics_above_70() -> None:
    kv = {vi: oil.kv100_from_vi(46.0, vi) for vi in (50.0, 100.0, 150.0)}
    # a higher index is a flatter line: more viscosity left at 100 degC for the same grade
    assert kv[50.0] < kv[100.0] < kv[150.0]
    # the two procedures meet at VI = 100 (U = H)
    assert oil.vi_of(46.0, kv[100.0]) == pytest.approx(100.0, abs=1e-9)
    assert oil.vi_of(46.0, kv[100.0] * (1 - 1e-6)) < 100.0 < oil.vi_of(46.0, kv[100.0] * (1 + 1e-6))
    # a VG 3200 oil of index 100 lies beyond Table 1 (Y > 70 mm^2/s), on the quadratics
    big = oil.kv100_from_vi(3200.0, 100.0)
    h = (0.1684 * big + 11.85) * big - 97.0
    assert big > 70.0 and h == pytest.approx(3200.0, rel=1e-9)


def test_vg_46_index_100_loses_a_factor_of_six_and_a_half_between_20_and_60_degc() -> None:
    # the figure docs/oil.md quotes for the warm-up (lambda ~ 1/nu)
    g = _grade(46.0, 100.0)
    assert oil.nu_at(g, 20.0) / oil.nu_at(g, 60.0) == pytest.approx(6.54, abs=0.005)


@pytest.mark.parametrize("pts", [(40.0, 46.0, 100.0, 6.8), (-20.0, 2000.0, 20.0, 120.0),
                                 (100.0, 3.0, 40.0, 15.0), (50.0, 1.2, 120.0, 0.4)])
def test_the_two_point_law_reproduces_its_points_and_falls_between_them(
        pts: tuple[float, float, float, float]) -> None:
    t1, nu1, t2, nu2 = pts
    o = _points(*pts)
    assert oil.nu_at(o, t1) == pytest.approx(nu1 * CST, rel=1e-9)
    assert oil.nu_at(o, t2) == pytest.approx(nu2 * CST, rel=1e-9)
    ts = np.linspace(min(t1, t2) - 30.0, max(t1, t2) + 30.0, 50)
    nus = oil.nu_at(o, ts)
    assert nus.shape == ts.shape and np.all(np.diff(nus) < 0.0)
    assert oil.nu_at(o, float(ts[10])) == pytest.approx(nus[10], rel=1e-13)


def test_the_fixed_law_is_constant() -> None:
    o = Oil(rho=850.0, nu=6e-5, temperature_c=25.0)
    assert oil.nu_at(o, -40.0) == oil.nu_at(o, 150.0) == oil.design_nu(o) == 6e-5
    arr = oil.nu_at(o, np.array([0.0, 40.0, 90.0]))
    assert arr.shape == (3,) and np.all(arr == 6e-5)


def test_the_design_viscosity_is_the_law_at_the_oil_temperature() -> None:
    g = dataclasses.replace(_grade(46.0, 100.0), temperature_c=60.0)
    assert oil.design_nu(g) == oil.nu_at(g, 60.0)
    assert 20e-6 < oil.design_nu(g) < 21e-6


@pytest.mark.parametrize("iso_vg,vi,fragment", [
    (5.0, 100.0, "allowed for this grade: 276.7 <= viscosity_index < 1646"),
    (46.0, 900.0, "which no oil has"),
    (7.0, 50.0, "allowed for this grade: 62.12 <= viscosity_index"),
])
def test_an_index_no_oil_of_the_grade_has_names_the_index_and_what_is_allowed(
        iso_vg: float, vi: float, fragment: str) -> None:
    with pytest.raises(ConfigError) as e:
        oil.nu_at(_grade(iso_vg, vi), 40.0)
    assert e.value.key == "oil.viscosity.viscosity_index"
    assert fragment in str(e.value)
    lo, hi = (float(x) for x in str(e.value).split("this grade: ")[1].split(", or")[0]
              .split(" <= viscosity_index < "))
    assert not lo <= vi < hi
    # the bounds it names are the bounds: just inside them, the grade has an oil
    for inside in (lo * (1 + 1e-3) if lo > 0 else lo + 1e-3, hi * (1 - 1e-3)):
        assert 2.0 <= oil.kv100_from_vi(iso_vg, inside) < iso_vg


def test_no_index_below_the_d2270_range() -> None:
    assert oil.vi_of(46.0, 2.0) < 0.0
    with pytest.raises(ValueError, match="below ASTM D2270's 2"):
        oil.vi_of(46.0, 1.99)


def test_a_grade_at_or_below_2_has_no_index() -> None:
    with pytest.raises(ConfigError) as e:
        oil.viscosity_points(_grade(2.0, 100.0))
    assert e.value.key == "oil.viscosity.iso_vg" and "above 2" in str(e.value)


@pytest.mark.parametrize("name,value", [("t1_c", 50.0), ("t2_c", 80.0)])
def test_a_grade_with_other_point_temperatures_is_refused(name: str, value: float) -> None:
    with pytest.raises(ConfigError) as e:
        oil.viscosity_points(_grade(46.0, 100.0, **{name: value}))
    assert e.value.key == f"oil.viscosity.{name}"
    assert "fix the points at 40 and 100 degC" in str(e.value)


def test_a_point_where_the_walther_law_is_undefined_is_refused() -> None:
    # Z = nu + 0.7 + exp(...) <= 1: log10(log10(Z)) has no value
    with pytest.raises(ConfigError) as e:
        oil.nu_at(_points(40.0, 2.0, 100.0, 0.1), 60.0)
    assert e.value.key == "oil.viscosity.nu2_m2_s"
    assert "allowed: above 1.153e-07 m^2/s" in str(e.value)
    assert oil._z(oil.WALTHER_NU_MIN_CST) == pytest.approx(1.0, abs=1e-12)
    assert oil.nu_at(_points(40.0, 2.0, 100.0, 0.116), 100.0) == pytest.approx(0.116 * CST)


def test_a_bench_config_with_the_grade_law_designs_at_the_law_viscosity() -> None:
    import copy
    import tomllib

    from ehss import config
    from ehss.codegen import design

    from .conftest import CONFIGS
    d = tomllib.loads(CONFIGS["bench"].read_text())
    d = copy.deepcopy(d)
    del d["oil"]["nu_m2_s"]
    d["oil"]["temperature_c"] = 50.0
    d["oil"]["viscosity"] = {"law": "walther", "iso_vg": 46.0, "viscosity_index": 100.0}
    cfg = config.from_dict(d)
    assert oil.design_nu(cfg.oil) == oil.nu_at(_grade(46.0, 100.0), 50.0)
    assert design.design(cfg) is not None


def test_no_viscosity_is_nan_over_the_config_temperature_range() -> None:
    ts = np.linspace(-40.0, 150.0, 191)
    for o in (_grade(10.0, 95.0), _grade(46.0, 100.0), _grade(1000.0, 160.0),
              _points(40.0, 2.0, 100.0, 0.8)):
        nus = oil.nu_at(o, ts)
        assert np.all(np.isfinite(nus)) and np.all(nus > 0.0) and not math.isnan(nus[0])
