"""ehss identify on flow tests and datasheets: the fit recovers known parameters within their
intervals, chooses the edge model the data were made with, holds known values and those the
data cannot identify, resists outliers, refuses malformed files, and writes a FITTED.toml that
keeps the input's text, loads, carries the data's sha256 and simulates the fitted valve."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.config import flowtest
from ehss.config import Config, PlantEdge
from ehss.cli.main import main
from ehss.codegen.design import design
from ehss.config.errors import DeprecatedKeyWarning, EhssError
from ehss.codegen.model import plant_edges
from ehss.identify import edge_law, fit, holds, synthetic
from ehss.identify.fitted import fitted_text, head_lines, write_text
from ehss.report.content import Section, assemble
from ehss.report.identification import identification_section
from ehss.report.page import render_page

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
    return flowtest.read(path, datasheet=True)


def _paper(test: flowtest.FlowTest, cfg: Config, **kw: object) -> fit.Identification:
    """The fit with the config's model only (law paper, the config's edge shape): the tests
    of the fit itself, apart from the choice of the model."""
    return fit.identify(test, cfg, laws=("paper",), shapes=(cfg.plant.underlap_edges,),
                        **kw)  # type: ignore[arg-type]


def _write_fitted(path: Path, ident: fit.Identification, test: flowtest.FlowTest,
                  source: Path | None = None) -> Path:
    head = head_lines(f"the flow test {test.path.name}", test.sha256, "flowtest_sha256",
                      ident.edges, "test")
    text = fitted_text(ident.config, ident.source, head,
                       None if source is None else source.read_text())
    return write_text(path, text)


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
        ident = _paper(_test(tmp_path, synthetic.sample(truth_cfg, seed=seed)), cfg)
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
    ident = _paper(_test(tmp_path, synthetic.sample(_truth_cfg(bench_cfg), seed=3)),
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
    ident = _paper(_test(tmp_path, rows), oil_cfg)
    r_c = ident.edges["PA"].estimates["R_c"]
    assert r_c.low <= TRUTH["pa"].R_c <= r_c.high
    blind = _test(tmp_path, [(e, s, dp, q, None) for e, s, dp, q, _ in rows], "blind.csv")
    wrong = _paper(blind, oil_cfg).edges["PA"]
    assert not wrong.estimates["R_c"].low <= TRUTH["pa"].R_c <= wrong.estimates["R_c"].high
    assert wrong.rms > 3 * ident.edges["PA"].rms


def test_outliers_do_not_move_the_fit(tmp_path: Path, bench_cfg: Config) -> None:
    """Four of 60 points 25 % off: the estimates stay within the intervals of the clean fit
    and those four, only those, are flagged."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=2)
    clean = _paper(_test(tmp_path, rows), bench_cfg).edges["PA"]
    big = np.argsort([-r[3] for r in rows])[[0, 5, 10, 15]]
    bad = [(e, s, dp, q * (1.25 if i in big else 1.0), t)
           for i, (e, s, dp, q, t) in enumerate(rows)]
    dirty = _paper(_test(tmp_path, bad, "bad.csv"), bench_cfg).edges["PA"]
    for name, e in clean.estimates.items():
        assert e.low <= dirty.estimates[name].value <= e.high, name
    assert sorted(np.flatnonzero(dirty.outliers)) == sorted(big)


def test_a_law_that_does_not_fit_is_reported(tmp_path: Path, bench_cfg: Config) -> None:
    """The flows at the two lowest drops 50 % higher than the paper's law (another law, not
    a few bad readings): the edge is named as a misfit with the share of its points flagged
    (not the noise sigma in its place); the clean data are not."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0)
    assert fit.misfits(_paper(_test(tmp_path, rows), bench_cfg)) == []
    other = [(e, s, dp, q * (1.5 if dp < 0.5e6 else 1.0), t) for e, s, dp, q, t in rows]
    ident = _paper(_test(tmp_path, other, "other.csv"), bench_cfg)
    (line,) = fit.misfits(ident)
    f = ident.edges["PA"]
    k = int(f.outliers.sum())
    assert k > 0.05 * f.n
    assert line.startswith(f"edge PA: {k} of {f.n} points ({100 * k / f.n:.2g} %) beyond 3 "
                           f"sigma (sigma {f.sigma * 100:.2g} %)")
    assert "may not describe this edge" in line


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
    ident = _paper(test, bench_cfg)
    r_c = ident.edges["PA"].estimates["R_c"]
    assert r_c.value == r_c.low == 1.0 < r_c.high < 3.0
    assert ident.edges["PA"].at_limits == ("R_c",)
    assert any(line.startswith("edge PA: R_c ran to the limit 1 ")
               for line in fit.misfits(ident))


@pytest.mark.parametrize("grid,truth,held,hint", [
    # a valve whose laminar part is below the noise where it was measured
    ({"spool": (0.3, 0.5, 0.7, 0.85, 1.0), "drops_pa": (1e6, 2e6, 3e6, 4e6, 5e6)},
     {"R_c": 2.0}, "R_c", "where the flow is laminar"),
    # small openings and low drops only: C_dt and R_c enter as C_dt^2 / R_c there
    ({"spool": (-0.02, 0.0, 0.01, 0.02, 0.03), "drops_pa": (0.05e6, 0.1e6, 0.2e6)},
     {}, "R_c", "where the flow is laminar"),
    # nothing near null
    ({"spool": (0.2, 0.3, 0.5, 0.7, 1.0), "drops_pa": (0.1e6, 0.5e6, 1e6, 3e6)},
     {}, "underlap", "points near null"),
])
def test_a_parameter_the_data_cannot_identify_is_held_with_a_note(
        tmp_path: Path, bench_cfg: Config, grid: dict, truth: dict, held: str,
        hint: str) -> None:
    """Held at the config's value, a note naming it, why, what would identify it and what its
    error would do; the others fitted (their intervals narrow)."""
    t = dataclasses.replace(TRUTH["pa"], **truth)
    cfg = bench_cfg.replace(plant=dataclasses.replace(bench_cfg.plant, pa=t))
    test = _test(tmp_path, synthetic.sample(cfg, edges=("PA",), seed=0, **grid))
    ident = _paper(test, bench_cfg)
    est = ident.edges["PA"].estimates
    config_value = {"R_c": bench_cfg.valve.R_c,
                    "underlap": bench_cfg.plant.underlap}[held]
    assert est[held].value == config_value == est[held].low == est[held].high
    assert est[held].held.startswith("not identified (") and hint in est[held].held
    assert est[held].moves.startswith("were it ")
    (note,) = [n for n in ident.notes if n.startswith(f"edge PA: {held} not identified")]
    assert hint in note and "\n" not in note
    assert est["C_dt"].fitted and est["C_dt"].high < 1.2 * est["C_dt"].low


@pytest.mark.parametrize("rows,fix,msg", [
    ([("PA", s, dp, 1e-5, None) for s in (0.0, 0.5, 1.0) for dp in (1e6, 3e6)], (),
     "6 points; at least 10 are needed to fit 4 parameters"),
    ([("PA", s, dp, 0.0, None) for s in (0.0, 0.5, 1.0) for dp in (1e6, 2e6, 3e6, 4e6)], (),
     "every flow is 0"),
    (None, ("c_dt=0.6", "r_c=170", "underlap=0.02"), "every parameter is held by --fix"),
])
def test_data_that_identify_nothing_are_an_error(tmp_path: Path, bench_cfg: Config,
                                                  rows: list | None, fix: tuple,
                                                  msg: str) -> None:
    if rows is None:
        rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0)
    with pytest.raises(EhssError) as e:
        _paper(_test(tmp_path, rows), bench_cfg, holds=holds.parse(fix))
    assert "edge PA" in str(e.value) and msg in str(e.value) and "\n" not in str(e.value)


def test_fitted_toml_loads_carries_the_sha256_and_simulates_the_fit(
        tmp_path: Path, bench_cfg: Config) -> None:
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"), seed=4)
    test = _test(tmp_path, rows)
    ident = _paper(test, bench_cfg)
    path = _write_fitted(tmp_path / "FITTED.toml", ident, test)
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
    assert cfg.plant.pa.law == cfg.plant.at.law == "paper"
    edges = plant_edges(cfg)
    assert edges["pa"].underlap == pa["underlap"].value
    assert edges["pb"] == plant_edges(bench_cfg)["pb"]      # no data: as it was
    # the plant of FITTED.toml meters what the fit says, at every point
    again = synthetic.sample(cfg, edges=("PA", "AT"), noise=0.0)
    for edge in ("PA", "AT"):
        q = np.array([r[3] for r in again if r[0] == edge])
        np.testing.assert_allclose(q, ident.edges[edge].q_fit, rtol=1e-9, atol=1e-15)


def test_fitted_toml_keeps_the_inputs_comments_order_and_hex(tmp_path: Path,
                                                             bench_cfg: Config) -> None:
    """Every line of the input that holds no fitted value comes through as it was (comments,
    order, 0x identifiers, a deprecated key's spelling); a fitted value keeps its comment; a
    refit replaces the head of the earlier fit."""
    src = tmp_path / "mine.toml"
    src.write_text(CONFIGS["bench"].read_text().replace(
        "c_dt = 0.61             # turbulent discharge coefficient",
        "C_dt = 0.61             # turbulent discharge coefficient")
        + "\n# my CAN set\n[can.sensor]\nid = 0x181   # mine\nperiod_s = 1e-3\n"
          "data_id = 0x0181\n\n[plant]  # my plant\nunderlap = 0.02  # from the drawing\n"
          "\n[plant.pa]\nc_dt = 0.6   # guessed\n")
    with pytest.warns(DeprecatedKeyWarning):
        cfg = config.load(src)
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"), seed=4)
    test = _test(tmp_path, rows)
    ident = _paper(test, cfg)
    out = _write_fitted(tmp_path / "FITTED.toml", ident, test, src)
    text = out.read_text()
    body = text.split("\n", 3)[3]
    changed = [ln for ln in src.read_text().splitlines() if ln not in body.splitlines()]
    assert changed == ["c_dt = 0.6   # guessed"]
    assert f"c_dt = {ident.edges['PA'].estimates['C_dt'].value!r}   # guessed" in body
    assert "id = 0x181   # mine" in body and "C_dt = 0.61" in body
    with pytest.warns(DeprecatedKeyWarning):
        assert config.load(out) == ident.config
    again = _write_fitted(tmp_path / "FITTED2.toml", ident, test, out).read_text()
    assert again.count("# fitted by ehss ") == 1 and again.split("\n", 3)[3] == body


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
    ("edge,spool,dp,q_m3s\n", "line 1, column 3"),
    ("edge,spool,q_m3s\n", "line 1: no column dp_pa"),
    (HEADER + "PA,0.1,1e6\n", "line 2: 3 cells"),
    (HEADER + 'PA,0.1,"1e6"x,1e-5\n', "line 2: not a CSV"),
    (HEADER, "line 2: no points"),
    (HEADER + "PT,0.1,5e6,1e-7\n", "line 2, column spool"),
    (HEADER + "PA-BX,0.1,7e6,1e-5\n", "line 2, column edge"),
])
def test_malformed_csv_names_line_and_column(tmp_path: Path, text: str, where: str,
                                             capsys: pytest.CaptureFixture[str],
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    p = _write_csv(tmp_path, text)
    with pytest.raises(EhssError) as e:
        flowtest.read(p, datasheet=True)
    assert str(e.value).startswith(f"{p}: {where}")
    out = tmp_path / "out" / "FITTED.toml"
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)   # main() sets it
    assert main(["identify", str(p), "-o", str(out)]) == 2
    r = capsys.readouterr()
    assert r.out == "" and r.err.count("\n") == 1 and where in r.err
    assert "Traceback" not in r.err and not out.exists()


def test_a_datasheet_row_is_for_identify_only(tmp_path: Path) -> None:
    """The plant's law table reads flow tests of single edges: a path row is refused there,
    naming what is allowed."""
    p = _write_csv(tmp_path, HEADER + "PA,0.1,1e6,1e-5\nPA-BT,0.5,7e6,1e-4\n")
    with pytest.raises(EhssError) as e:
        flowtest.read(p)
    assert "line 3, column edge" in str(e.value) and "ehss identify only" in str(e.value)
    assert set(flowtest.read(p, datasheet=True).datasheet) == {"PA-BT"}


@pytest.mark.parametrize("args,what", [
    (("--fix", "pa.underlap"), "--fix pa.underlap: expected KEY=VALUE"),
    (("--fix", "px.underlap=0.01"), "unknown key 'px.underlap'"),
    (("--fix", "r_c=0"), "allowed: a number from 1 to 100000"),
    (("--fix", "underlap=nan"), "allowed: a number from -0.5 to 0.5"),
    (("--fix", "r_c=100", "--fix", "r_c=120"), "given twice"),
    (("--law", "turbulent"), "invalid choice"),
    (("--edges", "square"), "invalid choice"),
])
def test_bad_options_are_one_line_and_write_nothing(
        tmp_path: Path, bench_cfg: Config, args: tuple, what: str,
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    csv_path = tmp_path / "ft.csv"
    flowtest.write(csv_path, synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",), seed=0))
    out = tmp_path / "fit" / "FITTED.toml"
    monkeypatch.setattr(warnings, "showwarning", warnings.showwarning)   # main() sets it
    try:
        rc = main(["identify", str(csv_path), *args, "-o", str(out)])
    except SystemExit as e:      # argparse's own errors
        rc = int(e.code or 0)
    err = capsys.readouterr().err
    assert rc == 2 and what in err and err.count("\n") <= 2, err
    assert "Traceback" not in err and not out.exists()


def test_cli_writes_the_fit_its_record_and_its_plots(tmp_path: Path, bench_cfg: Config) -> None:
    """Among the outputs: the flagged rows by CSV line (a reading spoiled on purpose), the
    models compared, and no numpy warning on stderr; without --config, a warning that the
    bundled paper bench is the starting point."""
    csv_path = tmp_path / "ft.csv"
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"), seed=5)
    rows[40] = rows[40][:3] + (rows[40][3] * 1.3, None)
    flowtest.write(csv_path, rows)
    out = tmp_path / "fit" / "FITTED.toml"
    r = _cli("identify", str(csv_path), "--config", str(CONFIGS["bench"]), "-o", str(out),
             "--json", "--edges", "rounded")
    assert r.returncode == 0, r.stderr
    assert "Warning" not in r.stderr and "overflow" not in r.stderr
    doc = json.loads(r.stdout)
    assert set(doc["edges"]) == {"PA", "AT"}
    c_dt = doc["edges"]["PA"]["estimates"]["C_dt"]
    assert c_dt["low"] <= TRUTH["pa"].C_dt <= c_dt["high"]
    (spoiled,) = [f for f in doc["edges"]["PA"]["flagged"] if f["line"] == 42]
    assert spoiled["q_m3s"] == pytest.approx(rows[40][3], rel=1e-5)
    assert spoiled["residual"] == pytest.approx(1 / 1.3 - 1, abs=0.03)
    assert [m["law"] for m in doc["models"]["PA"]] == ["paper", "pcr"]
    assert sum(m["chosen"] for m in doc["models"]["PA"]) == 1
    files = [Path(f) for f in doc["files"]]
    assert files == [out, out.with_name("FITTED.identify.json"),
                     out.with_name("FITTED.residuals.png"), out.with_name("FITTED.flowmap.png")]
    assert json.loads(files[1].read_text()) == doc
    for f in files[2:]:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert config.load(out).valve.pa.C_dt == c_dt["value"]
    # ehss report of FITTED.toml: the identification section, from the record
    sec = identification_section(out, config.load(out))
    assert isinstance(sec, Section) and len(sec.plots) == 2
    html = render_page(assemble("t", {"identification": sec}, {}))
    for word in (doc["data"]["sha256"], "paper", "rounded", "FITTED.residuals.png", "95 % CI",
                 f"{c_dt['value']:.6g}"):
        assert word in html
    edited = out.with_name("EDITED.toml")
    edited.write_text(out.read_text().replace("k_p_per_m = 450.0", "k_p_per_m = 440.0"))
    shutil.copy(files[1], edited.with_name("EDITED.identify.json"))
    why = identification_section(edited, config.load(edited))
    assert isinstance(why, str) and "the config was changed after the fit" in why
    people = _cli("identify", str(csv_path), "-o", str(out), "--law", "paper", "--edges",
                  "rounded", "--force")
    assert people.returncode == 0
    for word in ("C_dt", "R_c", "underlap", "leakage", "95 % CI", "FITTED.flowmap.png",
                 "flagged rows", "models compared"):
        assert word in people.stdout
    assert "no --config: the starting point is the bundled paper bench" in people.stderr


def test_cli_refuses_data_that_identify_nothing_writing_nothing(tmp_path: Path,
                                                                bench_cfg: Config) -> None:
    csv_path = tmp_path / "ft.csv"
    flowtest.write(csv_path, synthetic.sample(_truth_cfg(bench_cfg), edges=("PA",),
                                              spool=(0.2, 0.5, 1.0), drops_pa=(1e6, 2e6),
                                              seed=0))
    out = tmp_path / "fit" / "FITTED.toml"
    r = _cli("identify", str(csv_path), "-o", str(out))
    assert r.returncode == 2 and "6 points; at least 10 are needed" in r.stderr
    assert r.stderr.count("\n") == 1
    assert not out.exists() and not list(out.parent.glob("*"))


# a valve of sharp underlap edges and the paper's law
SHARP = PlantEdge(C_dt=0.66, R_c=120.0, underlap=0.01)
# a valve of the critical-pressure law with a rounded underlap
PCR = PlantEdge(law="pcr", C_dt=0.64, p_cr_pa=0.3e6, underlap=0.015)


def _valve(cfg: Config, edge: PlantEdge, shape: str) -> Config:
    return cfg.replace(plant=dataclasses.replace(cfg.plant, underlap_edges=shape, pa=edge,
                                                 at=edge, pb=edge, bt=edge))


@pytest.mark.parametrize("truth,shape,law,laminar", [(SHARP, "sharp", "paper", "R_c"),
                                                     (PCR, "rounded", "pcr", "p_cr")])
def test_the_data_choose_the_edge_model(tmp_path: Path, bench_cfg: Config, truth: PlantEdge,
                                        shape: str, law: str, laminar: str) -> None:
    """Fitted against the bundled config (paper law, rounded edges), the model the data were
    made with wins on every edge, by a clear margin of the criterion, and its parameters come
    out within 1 % of the truth (2 % for p_cr, 0.0005 for the underlap); FITTED.toml takes it."""
    rows = synthetic.sample(_valve(bench_cfg, truth, shape), edges=("PA", "AT"), seed=1)
    ident = fit.identify(_test(tmp_path, rows), bench_cfg)
    assert ident.shape == shape and ident.config.plant.underlap_edges == shape
    want = {"C_dt": truth.C_dt, laminar: truth.R_c if law == "paper" else truth.p_cr_pa}
    for edge, f in ident.edges.items():
        assert f.law == law and f.shape == shape
        others = [c.fit.bic for c in ident.candidates[edge] if c.fit is not f and c.fit]
        assert min(others) - f.bic > 10.0
        for name, v in want.items():
            assert f.estimates[name].value == pytest.approx(v, rel=0.01 if name == "C_dt"
                                                            else 0.02), (edge, name)
        assert abs(f.estimates["underlap"].value - truth.underlap) < 5e-4
        assert getattr(ident.config.plant, edge.lower()).law == law
    assert fit.misfits(ident) == []


def test_law_and_edges_fix_the_model(tmp_path: Path, bench_cfg: Config) -> None:
    """--law/--edges leave one candidate: on the sharp valve, rounded paper edges are fitted
    as asked, and come out worse than the data's own model (a rounded fit of sharp data
    misfits)."""
    rows = synthetic.sample(_valve(bench_cfg, SHARP, "sharp"), edges=("PA",), seed=1)
    test = _test(tmp_path, rows)
    forced = fit.identify(test, bench_cfg, laws=("paper",), shapes=("rounded",))
    f = forced.edges["PA"]
    assert [(c.law, c.shape) for c in forced.candidates["PA"]] == [("paper", "rounded")]
    assert f.data.model == "paper, rounded"
    free = fit.identify(test, bench_cfg, laws=("paper",))
    assert free.edges["PA"].rms < f.rms / 3


def test_fix_holds_a_value_and_the_rest_is_fitted_around_it(tmp_path: Path,
                                                           bench_cfg: Config) -> None:
    """A flow test from 1 % to 100 % opening (no point near null): with the datasheet's
    underlap held by --fix, the others come out at the truth; a value for one edge wins over
    one for every edge."""
    rows = synthetic.sample(_truth_cfg(bench_cfg), edges=("PA", "AT"), seed=2,
                            spool=(0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0))
    h = holds.parse(["underlap=0.025", "pa.underlap=0.015"])
    ident = _paper(_test(tmp_path, rows), bench_cfg, holds=h)
    for edge in ("PA", "AT"):
        est = ident.edges[edge].estimates
        assert est["underlap"].value == _truth_values(edge)["underlap"]
        assert est["underlap"].held == "--fix" and est["underlap"].moves
        for name in ("C_dt", "R_c"):
            e = est[name]
            assert e.fitted and e.low <= _truth_values(edge)[name] <= e.high, (edge, name)
    assert any(n.startswith("edge PA: underlap held at 0.015 (--fix)") for n in ident.notes)


def test_a_datasheet_is_fitted_with_the_laminar_parameter_held(tmp_path: Path,
                                                               bench_cfg: Config) -> None:
    """Rated flows at 3.5 MPa, the flow-against-signal curves at a 7 MPa valve drop, the null
    leakage: R_c is held (a note says why), the law is the config's, and no numpy warning
    escapes; with the true R_c held by --fix, C_dt and the underlap come out at the truth."""
    truth = _valve(bench_cfg, SHARP, "sharp")
    test = _test(tmp_path, synthetic.datasheet(truth, seed=1), "datasheet.csv")
    assert set(test.datasheet) == {"PA-BT", "PB-AT", "PT"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")        # no numpy warning, an overflow least of all
        ident = fit.identify(test, bench_cfg, shapes=("sharp",))
    for edge, f in ident.edges.items():
        r_c = f.estimates["R_c"]
        assert r_c.value == bench_cfg.valve.R_c and r_c.held.startswith("not identified")
        assert "at drops a factor 2 apart" in r_c.held and f.law == "paper"
    assert any("cannot choose between the laws" in n for n in ident.notes)
    known = fit.identify(test, bench_cfg, shapes=("sharp",), holds=holds.parse(["r_c=120"]))
    for edge, f in known.edges.items():
        assert f.estimates["C_dt"].value == pytest.approx(SHARP.C_dt, rel=0.01), edge
        assert abs(f.estimates["underlap"].value - SHARP.underlap) < 5e-4, edge
        assert f.n == 14 and set(f.points.sources) == {"", "PT", "PA-BT" if edge in
                                                       ("PA", "BT") else "PB-AT"}


@pytest.mark.parametrize("law", edge_law.LAWS)
@pytest.mark.parametrize("sharp", [False, True])
def test_the_jacobian_is_the_laws_derivative(law: str, sharp: bool) -> None:
    rng = np.random.default_rng(0)
    d = edge_law.EdgeData(s=rng.uniform(-0.1, 1.0, 50), dp=rng.uniform(-1e6, 5e6, 50),
                          nu=np.full(50, 6e-5), w=9.23e-3, L=5e-4, rho=850.0, sharp=sharp,
                          law=law)
    z = edge_law.to_z(0.65, 150.0 if law == "paper" else 0.3e6, 0.02, 3e-14)
    J = edge_law.jacobian(d, z)
    for k in range(4):
        h = 1e-6 * max(1.0, abs(z[k]))
        up, dn = z.copy(), z.copy()
        up[k] += h
        dn[k] -= h
        num = (edge_law.flow(d, up) - edge_law.flow(d, dn)) / (2 * h)
        np.testing.assert_allclose(J[:, k], num, rtol=1e-4, atol=1e-12 * np.max(np.abs(num)))
