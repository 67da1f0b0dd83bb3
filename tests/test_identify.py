"""ehss identify: the fit recovers known parameters within their intervals, resists outliers,
refuses data that cannot identify a parameter and malformed flow tests, and writes a
FITTED.toml that loads, carries the data's sha256 and simulates the fitted valve."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.config import flowtest
from ehss.config import Config, PlantEdge
from ehss.codegen.design import design
from ehss.config.errors import EhssError
from ehss.codegen.model import plant_edges
from ehss.identify import edge_law, fit, synthetic
from ehss.identify.fitted import write_fitted

from .conftest import CONFIGS, ROOT

# known parameters, none of them the config's: an underlap, two laps, an overlap, leakages
TRUTH = {"pa": PlantEdge(C_dt=0.70, R_c=250.0, underlap=0.015, leakage_m3_s_pa=2e-14),
         "at": PlantEdge(C_dt=0.66, R_c=120.0, underlap=0.025, leakage_m3_s_pa=0.0),
         "pb": PlantEdge(C_dt=0.58, R_c=300.0, underlap=-0.01, leakage_m3_s_pa=5e-14),
         "bt": PlantEdge(C_dt=0.62, R_c=170.0, underlap=0.02, leakage_m3_s_pa=1e-14)}
# the seeds of the coverage test: fixed, so the test is deterministic; chosen as 0..N-1
SEEDS = range(10)
COVERAGE_MIN = 0.90     # of the 95 % intervals over all seeds, edges and parameters


def _truth_cfg(cfg: Config, **plant: object) -> Config:
    return cfg.replace(plant=dataclasses.replace(cfg.plant, **TRUTH, **plant))  # type: ignore[arg-type]


def _truth_values(edge: str) -> dict[str, float]:
    t = TRUTH[edge.lower()]
    return {"C_dt": t.C_dt, "R_c": t.R_c, "underlap": t.underlap,
            "leakage": t.leakage_m3_s_pa}


def _test(tmp_path: Path, rows: list[synthetic.Row], name: str = "ft.csv") -> flowtest.FlowTest:
    path = tmp_path / name
    flowtest.write(path, rows)
    return flowtest.read(path)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ehss", *args], capture_output=True,
                          text=True, cwd=ROOT)


@pytest.mark.parametrize("shape", ["rounded", "sharp"])
def test_parameters_recovered_within_their_intervals(tmp_path: Path, bench_cfg: Config,
                                                     shape: str) -> None:
    """1 % noise, ten fixed seeds: at least 90 % of the 160 intervals (95 % ones) hold the
    truth, and each is narrow (an interval wide enough to hold anything would pass the
    count), and the fit's errors are what the intervals say, not far beyond them."""
    cfg = bench_cfg.replace(plant=dataclasses.replace(bench_cfg.plant, underlap_edges=shape))
    truth_cfg = _truth_cfg(cfg)
    held, total = 0, 0
    for seed in SEEDS:
        ident = fit.identify(_test(tmp_path, synthetic.sample(truth_cfg, seed=seed)), cfg)
        assert set(ident.edges) == {"PA", "AT", "PB", "BT"}
        for edge, f in ident.edges.items():
            for name, true in _truth_values(edge).items():
                e = f.estimates[name]
                half = (e.high - e.low) / 2
                held += e.low <= true <= e.high
                total += 1
                assert abs(e.value - true) <= 3 * max(half, 1e-18), (seed, edge, name)
            assert (f.estimates["C_dt"].high - f.estimates["C_dt"].low) / 2 < 0.02 * 0.7
            assert f.estimates["R_c"].high / f.estimates["R_c"].low < 1.1
            assert f.estimates["underlap"].high - f.estimates["underlap"].low < 0.002
            assert 0.005 < f.sigma < 0.015    # the noise was 1 %
    assert held >= COVERAGE_MIN * total, f"{held} of {total} intervals hold the truth"


def test_a_leakage_indistinguishable_from_zero_is_zero(tmp_path: Path,
                                                       bench_cfg: Config) -> None:
    ident = fit.identify(_test(tmp_path, synthetic.sample(_truth_cfg(bench_cfg), seed=3)),
                         bench_cfg)
    at, pb = ident.edges["AT"].estimates["leakage"], ident.edges["PB"].estimates["leakage"]
    assert not at.significant and at.value == 0.0 and at.low == 0.0 < at.high
    assert pb.significant and pb.low > 0.0
    assert ident.config.plant.at.leakage_m3_s_pa == 0.0


def test_oil_temperature_enters_through_the_viscosity(tmp_path: Path,
                                                      bench_cfg: Config) -> None:
    """Points at 20, 40 and 60 degC of a Walther oil: the same R_c at every viscosity. Read as
    if the oil were at 40 degC throughout (no temp_c column), no one R_c fits them: the
    interval misses the truth and the residuals are far larger."""
    d = config.to_dict(bench_cfg)
    d["oil"]["nu_m2_s"] = 0.0
    d["oil"]["viscosity"] = {"law": "walther", "t1_c": 40.0, "nu1_m2_s": 46e-6,
                             "t2_c": 100.0, "nu2_m2_s": 6.8e-6}     # an ISO VG 46 oil
    oil_cfg = config.from_dict(d)
    rows = synthetic.sample(_truth_cfg(oil_cfg), edges=("PA",), temps_c=(20.0, 40.0, 60.0),
                            seed=1)
    ident = fit.identify(_test(tmp_path, rows), oil_cfg)
    r_c = ident.edges["PA"].estimates["R_c"]
    assert r_c.low <= TRUTH["pa"].R_c <= r_c.high
    blind = _test(tmp_path, [(e, s, dp, q, None) for e, s, dp, q, _ in rows], "blind.csv")
    wrong = fit.identify(blind, oil_cfg).edges["PA"]
    assert not wrong.estimates["R_c"].low <= TRUTH["pa"].R_c <= wrong.estimates["R_c"].high
    assert wrong.rms > 3 * ident.edges["PA"].rms


def test_outliers_do_not_move_the_fit(tmp_path: Path, bench_cfg: Config) -> None:
    """Four of 60 points 25 % off: the estimates stay within the intervals of the clean fit
    and those four, only those, are flagged."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=2)
    clean = fit.identify(_test(tmp_path, rows), bench_cfg).edges["PA"]
    big = np.argsort([-r[3] for r in rows])[[0, 5, 10, 15]]
    bad = [(e, s, dp, q * (1.25 if i in big else 1.0), t)
           for i, (e, s, dp, q, t) in enumerate(rows)]
    dirty = fit.identify(_test(tmp_path, bad, "bad.csv"), bench_cfg).edges["PA"]
    for name, e in clean.estimates.items():
        assert e.low <= dirty.estimates[name].value <= e.high, name
    assert sorted(np.flatnonzero(dirty.outliers)) == sorted(big)


def test_a_law_that_does_not_fit_is_reported(tmp_path: Path, bench_cfg: Config) -> None:
    """The flows at the two lowest drops 50 % higher than the paper's law (another law, not
    a few bad readings): a third of the points are flagged and the edge is named as a misfit;
    the clean data are not."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0)
    assert fit.misfits(fit.identify(_test(tmp_path, rows), bench_cfg)) == []
    other = [(e, s, dp, q * (1.5 if dp < 0.5e6 else 1.0), t) for e, s, dp, q, t in rows]
    (line,) = fit.misfits(fit.identify(_test(tmp_path, other, "other.csv"), bench_cfg))
    assert line.startswith("edge PA: ") and "may not describe this edge" in line


def test_a_parameter_pushed_to_its_limit_is_a_warning(tmp_path: Path,
                                                      bench_cfg: Config) -> None:
    """Flows of the paper's law with R_c = 0.2, below the config's range (from 1): the data
    clearly ask for less than 1, which is not data that cannot identify R_c: the fit keeps
    R_c = 1, its interval starting there, and names it among the misfits."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0)
    d = edge_law.EdgeData(s=np.array([r[1] for r in rows]), dp=np.array([r[2] for r in rows]),
                          nu=np.full(len(rows), bench_cfg.oil.nu), w=bench_cfg.valve.w,
                          L=bench_cfg.valve.L, rho=bench_cfg.oil.rho, sharp=False)
    q = edge_law.flow(d, edge_law.to_z(0.7, 0.2, 0.015, 2e-14))
    q *= 1 + 0.01 * np.random.default_rng(0).standard_normal(len(q))
    test = _test(tmp_path, [("PA", s, dp, qi, None) for s, dp, qi in zip(d.s, d.dp, q)])
    ident = fit.identify(test, bench_cfg)
    r_c = ident.edges["PA"].estimates["R_c"]
    assert r_c.value == r_c.low == 1.0 < r_c.high < 3.0
    assert ident.edges["PA"].at_limits == ("R_c",)
    assert any(line.startswith("edge PA: R_c ran to the limit 1 ")
               for line in fit.misfits(ident))


@pytest.mark.parametrize("grid,truth,named,hint", [
    # a valve whose laminar part is below the noise where it was measured
    ({"spool": (0.3, 0.5, 0.7, 0.85, 1.0), "drops_pa": (1e6, 2e6, 3e6, 4e6, 5e6)},
     {"R_c": 2.0}, "R_c is not identified", "where the flow is laminar"),
    # small openings and low drops only: C_dt and R_c enter as C_dt^2 / R_c there
    ({"spool": (-0.02, 0.0, 0.01, 0.02, 0.03), "drops_pa": (0.05e6, 0.1e6, 0.2e6)},
     {}, "C_dt is not identified", "where the flow is turbulent"),
    # nothing near null
    ({"spool": (0.2, 0.3, 0.5, 0.7, 1.0), "drops_pa": (0.1e6, 0.5e6, 1e6, 3e6)},
     {}, "underlap is not identified", "points near null"),
    ({"spool": (0.0, 0.5, 1.0), "drops_pa": (1e6, 3e6)}, {}, "6 points; at least 10",
     "docs/flowtest.md"),
])
def test_data_that_cannot_identify_is_an_error_naming_the_parameter(
        tmp_path: Path, bench_cfg: Config, grid: dict, truth: dict, named: str,
        hint: str) -> None:
    t = dataclasses.replace(TRUTH["pa"], **truth)
    cfg = bench_cfg.replace(plant=dataclasses.replace(bench_cfg.plant, pa=t))
    test = _test(tmp_path, synthetic.sample(cfg, edges=("PA",), seed=0, **grid))
    with pytest.raises(EhssError) as e:
        fit.identify(test, bench_cfg)
    msg = str(e.value)
    assert "edge PA" in msg and named in msg and hint in msg and "\n" not in msg


def test_fitted_toml_loads_carries_the_sha256_and_simulates_the_fit(
        tmp_path: Path, bench_cfg: Config) -> None:
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"), seed=4)
    test = _test(tmp_path, rows)
    ident = fit.identify(test, bench_cfg)
    path = write_fitted(tmp_path / "FITTED.toml", ident, test)
    text = path.read_text()
    sha = hashlib.sha256((tmp_path / "ft.csv").read_bytes()).hexdigest()
    assert f"# flowtest_sha256 {sha}\n" in text.split("\n[")[0]
    assert "ft.csv" in text.splitlines()[0]
    cfg = config.load(path)
    assert cfg == ident.config
    design(cfg)
    pa, at = ident.edges["PA"].estimates, ident.edges["AT"].estimates
    assert (cfg.valve.pa.C_dt, cfg.valve.pa.R_c) == (pa["C_dt"].value, pa["R_c"].value)
    assert (cfg.valve.at.C_dt, cfg.valve.at.R_c) == (at["C_dt"].value, at["R_c"].value)
    assert cfg.plant.law == "paper"
    edges = plant_edges(cfg)
    assert edges["pa"].underlap == pa["underlap"].value
    assert edges["pb"] == plant_edges(bench_cfg)["pb"]      # no data: as it was
    # the plant of FITTED.toml meters what the fit says, at every point
    again = synthetic.sample(cfg, edges=("PA", "AT"), noise=0.0)
    for edge in ("PA", "AT"):
        q = np.array([r[3] for r in again if r[0] == edge])
        np.testing.assert_allclose(q, ident.edges[edge].q_fit, rtol=1e-9, atol=1e-15)


def test_a_file_name_cannot_add_lines_to_fitted_toml(tmp_path: Path,
                                                    bench_cfg: Config) -> None:
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0)
    test = _test(tmp_path, rows, 'x\n[valve]\nc_dt = 0.2\n.csv')
    path = write_fitted(tmp_path / "FITTED.toml", fit.identify(test, bench_cfg), test)
    assert path.read_text().startswith("# fitted by ehss ")
    assert config.load(path).valve.pa.C_dt == pytest.approx(TRUTH["pa"].C_dt, rel=0.02)


def _write_csv(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


HEADER = "edge,spool,dp_pa,q_m3s\n"


@pytest.mark.parametrize("text,where", [
    (HEADER + "PA,0.1,1e6,1e-5\nPX,0.1,1e6,1e-5\n", "line 3, column edge"),
    (HEADER + "PA,0.1,1e6,1e-5\nPA,abc,1e6,1e-5\n", "line 3, column spool"),
    (HEADER + "PA,1.5,1e6,1e-5\n", "line 2, column spool"),
    (HEADER + "PA,0.1,-3,1e-5\n", "line 2, column dp_pa"),
    (HEADER + "PA,0.1,1e6,-1e-5\n", "line 2, column q_m3s"),
    (HEADER + "PA,0.1,1e6,nan\n", "line 2, column q_m3s"),
    ("edge,spool,dp_pa,q_m3s,temp_c\nPA,0.1,1e6,1e-5,\n", "line 2, column temp_c"),
    ("edge,spool,dp,q_m3s\n", "line 1, column 'dp'"),
    ("edge,spool,q_m3s\n", "line 1, column dp_pa"),
    (HEADER + "PA,0.1,1e6\n", "line 2: 3 cells"),
    (HEADER + 'PA,0.1,"1e6"x,1e-5\n', "line 2: not a CSV"),
    (HEADER, "line 2: no points"),
])
def test_malformed_csv_names_line_and_column(tmp_path: Path, text: str, where: str) -> None:
    p = _write_csv(tmp_path, text)
    with pytest.raises(EhssError) as e:
        flowtest.read(p)
    assert str(e.value).startswith(f"{p}: {where}")
    out = tmp_path / "out" / "FITTED.toml"
    r = _cli("identify", str(p), "-o", str(out))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and where in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_writes_the_fit_and_its_plots(tmp_path: Path, bench_cfg: Config) -> None:
    csv_path = tmp_path / "ft.csv"
    flowtest.write(csv_path, synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"),
                                              seed=5))
    out = tmp_path / "fit" / "FITTED.toml"
    r = _cli("identify", str(csv_path), "--config", str(CONFIGS["bench"]), "-o", str(out),
             "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert set(doc["edges"]) == {"PA", "AT"}
    c_dt = doc["edges"]["PA"]["estimates"]["C_dt"]
    assert c_dt["low"] <= TRUTH["pa"].C_dt <= c_dt["high"]
    files = [Path(f) for f in doc["files"]]
    assert files == [out, out.with_name("FITTED.residuals.png"),
                     out.with_name("FITTED.flowmap.png")]
    for f in files[1:]:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert config.load(out).valve.pa.C_dt == c_dt["value"]
    people = _cli("identify", str(csv_path), "-o", str(out))
    assert people.returncode == 0
    for word in ("C_dt", "R_c", "underlap", "leakage", "95 % CI", "FITTED.flowmap.png"):
        assert word in people.stdout


def test_cli_refuses_unidentifiable_data_writing_nothing(tmp_path: Path,
                                                         bench_cfg: Config) -> None:
    csv_path = tmp_path / "ft.csv"
    flowtest.write(csv_path, synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",),
                                              spool=(0.2, 0.5, 1.0), seed=0))
    out = tmp_path / "fit" / "FITTED.toml"
    r = _cli("identify", str(csv_path), "-o", str(out))
    assert r.returncode == 2 and "underlap is not identified" in r.stderr
    assert r.stderr.count("\n") == 1
    assert not out.exists() and not list(out.parent.glob("*"))
