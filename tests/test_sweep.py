"""ehss sweep: cases on a Dask LocalCluster equal the same cases run one by one, --resume runs
only what is missing, bad --vary options are exit 2 naming them, failed and diverged cases are
recorded and the sweep goes on, a faulted case is counted and listed, the same seed draws the
same cases."""

from __future__ import annotations

import json
import re
import shutil
import warnings
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from ehss.cli.main import main
from ehss import config
from ehss.config import Config
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.sweep import cases as sweep_cases
from ehss.sweep import engine as sweep_engine
from ehss.sweep.runner import Sweep
from ehss.sweep.spec import NoEffectWarning, draw_cases, parse_all

from .conftest import CONFIGS, EXAMPLES, SHORT_SINE, SHORT_SINE_VARY
from .per_edge_and_schedule_configs import write_config

VARY = [w for v in SHORT_SINE_VARY for w in ("--vary", v)]


def _timeless(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows without their wall times, NaN as "nan" (so that equal rows compare equal)."""
    return [{k: "nan" if v != v else v for k, v in r.items() if not k.startswith("wall_s")}
            for r in rows]


def _sweep(cfg: Config, short_sine_file: Path, seed: int = 3) -> Sweep:
    sc = load_scenario(str(short_sine_file), cfg.cylinder.stroke)
    return Sweep.plan(cfg, sc, SHORT_SINE_VARY, 2, seed)


def _json_main(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, Any]:
    assert main(["--json", *argv]) == 0
    doc: dict[str, Any] = json.loads(capsys.readouterr().out)
    return doc


def test_dask_sweep_equals_the_cases_one_by_one_and_resumes(
        bench_cfg: Config, short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sweep"
    argv = ["sweep", str(short_sine_file), "--config", str(CONFIGS["bench"]), *VARY, "-n", "2",
            "--seed", "3", "--workers", "2", "-o", str(out), "--no-plots"]
    doc = _json_main(capsys, argv)
    assert doc["ran"] == list(range(6))
    rows = pq.read_table(out / "cases.parquet").to_pylist()
    local = _sweep(bench_cfg, short_sine_file).run(None, local=True)
    assert _timeless(rows) == _timeless(local)
    # the cases of a quarter period failed, named; the others ran, both settings
    failed = [r["index"] for r in rows if r["status"] == "failed"]
    assert failed == [0, 1] and all("scenario.periods" in rows[i]["error"] for i in failed)
    assert doc["summary"]["indices"]["failed"] == failed
    assert all(r["status"] == "ok" and r["err_max_mm_on"] > 0 and r["err_max_mm_off"] > 0
               for r in rows[2:])
    assert sorted(r["index"] for r in rows) == list(range(6))

    # an interrupted sweep: the batches of cases 2.. were never written
    parts = sorted((out / "parts").glob("*.parquet"))
    kept = [p for p in parts if pq.read_table(p)["index"].to_pylist()[0] < 2]
    for p in set(parts) - set(kept):
        p.unlink()
    (out / "cases.parquet").unlink()
    doc = _json_main(capsys, [*argv, "--resume"])
    assert doc["ran"] == [2, 3, 4, 5]
    assert _timeless(pq.read_table(out / "cases.parquet").to_pylist()) == _timeless(rows)

    # a resume with another definition names the difference; no --resume on a sweep folder
    assert main(["sweep", *argv[1:-1], "--no-plots", "--seed", "4", "--resume"]) == 2
    assert "--seed: 3 there, 4 now" in capsys.readouterr().err
    assert main(argv) == 2
    assert "holds a sweep already" in capsys.readouterr().err


def test_a_diverged_case_is_recorded_and_the_sweep_goes_on(
        bench_cfg: Config, short_sine_file: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    real = sweep_cases.simulate_sine_c
    sweep = _sweep(bench_cfg, short_sine_file)
    bad = sweep.cases[3]["scenario.relief_extend_pa"]

    def simulate_sine_c(ctrl_cfg: Config, cfg: Config, sc: Any, comp: bool) -> Any:
        if sc.relief_extend_pa == bad and comp:
            raise FloatingPointError("the plant blew up")
        return real(ctrl_cfg, cfg, sc, comp)

    monkeypatch.setattr(sweep_cases, "simulate_sine_c", simulate_sine_c)
    sweep.start(tmp_path, ["ehss", "sweep"], resume=False)
    rows = sweep.run(tmp_path, local=True)
    summ, _ = sweep.finish(tmp_path, plots=True)
    assert [r["status"] for r in rows] == ["failed", "failed", "ok", "diverged", "ok", "ok"]
    r3 = rows[3]
    assert r3["diverged_on"] and not r3["diverged_off"]
    assert "on: FloatingPointError: the plant blew up" in r3["error"]
    assert r3["err_max_mm_off"] > 0 and r3["err_max_mm_on"] != r3["err_max_mm_on"]  # NaN
    assert summ["indices"]["diverged"] == [3] and summ["counts"]["ok"] == 3
    assert summ["figures"]["err_max_mm"]["on"]["cases"] == 3
    assert summ["figures"]["err_max_mm"]["off"]["cases"] == 4
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "error_bands_scenario_periods.png", "error_bands_scenario_relief_extend_pa.png",
        "error_ratio.png"}


def test_a_faulted_case_is_counted_and_listed(bench_cfg: Config, tmp_path: Path) -> None:
    # a fast sine; pushing 30 kN drives the chamber pressure past the supply's plausibility
    # bound, and the controller's fault forces the valve shut
    fast = tmp_path / "fast.toml"
    fast.write_text(SHORT_SINE.replace("amplitude_m = 5e-3", "amplitude_m = 20e-3")
                    .replace("frequency_hz = 1.0", "frequency_hz = 4.0")
                    .replace("periods = 1", "periods = 2"))
    sc = load_scenario(str(fast), bench_cfg.cylinder.stroke)
    sweep = Sweep.plan(bench_cfg, sc, ["scenario.force_n=grid(0,30000,2)"], 1, 1)
    (tmp_path / "out").mkdir()
    sweep.start(tmp_path / "out", ["ehss", "sweep"], resume=False)
    rows = sweep.run(tmp_path / "out", local=True)
    summ, _ = sweep.finish(tmp_path / "out", plots=False)
    assert [r["status"] for r in rows] == ["ok", "faulted"]
    assert rows[0]["fault_steps_off"] == rows[0]["fault_steps_on"] == 0
    assert rows[1]["fault_steps_off"] > 0 and rows[1]["fault_steps_on"] > 0
    assert summ["counts"]["faulted"] == 1 and summ["indices"]["faulted"] == [1]
    assert summ["figures"]["fault_steps"]["on"]["worst"] == rows[1]["fault_steps_on"]


def test_resume_refuses_a_changed_flow_table(short_sine_file: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    # the config names the table by its path only: its contents are in the definition
    for name in ("flowtest-table.toml", "flowtest.csv"):
        shutil.copy(EXAMPLES / name, tmp_path / name)
    argv = ["sweep", str(short_sine_file), "--config", str(tmp_path / "flowtest-table.toml"),
            "--vary", "plant.mass_kg=pct(10)", "-n", "1", "--no-plots",
            "-o", str(tmp_path / "out")]
    doc = _json_main(capsys, argv)
    assert doc["ran"] == [0] and doc["summary"]["counts"]["ok"] == 1
    csv = tmp_path / "flowtest.csv"
    csv.write_text(csv.read_text() + "\n")
    assert main([*argv, "--resume"]) == 2
    assert "differs in the contents of plant.flow_table (sha256)" in capsys.readouterr().err


def test_a_batch_that_kills_its_workers_ends_the_sweep_resumably(
        bench_cfg: Config, short_sine_file: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # Dask gives up on a batch after it killed `allowed-failures` workers; the workers here are
    # threads of this process (processes=False), so the batch raises as Dask then would
    from types import SimpleNamespace

    from dask.distributed import KilledWorker, LocalCluster
    real = sweep_engine.run_batch

    def run_batch(job: Any, batch: Any) -> Any:
        if batch[0][0] >= 4:
            raise KilledWorker("run_batch", SimpleNamespace(address="tcp://x"), 3)
        return real(job, batch)

    monkeypatch.setattr(sweep_engine, "run_batch", run_batch)
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        argv = ["sweep", str(short_sine_file), "--config", str(CONFIGS["bench"]), *VARY,
                "-n", "2", "--no-plots", "--scheduler", cluster.scheduler_address,
                "-o", str(tmp_path)]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "the batch of cases 4..5 killed every Dask worker that ran it" in err
        assert re.search(r"stopped with [024] of 6 cases finished and kept", err), err
        assert "run again with --resume" in err and len(err.strip().splitlines()) == 1
        assert json.loads((tmp_path / "sweep.json").read_text())["complete"] is False
        monkeypatch.setattr(sweep_engine, "run_batch", real)
        doc = _json_main(capsys, [*argv, "--resume"])
    assert doc["ran"] == [4, 5] and doc["summary"]["cases"] == 6


def test_same_seed_same_cases_grids_form_a_product(bench_cfg: Config,
                                                   short_sine_file: Path) -> None:
    a, b, c = (_sweep(bench_cfg, short_sine_file, seed).cases for seed in (3, 3, 4))
    assert a == b and a != c
    assert [x["scenario.periods"] for x in a] == [0.25, 0.25, 0.75, 0.75, 1.25, 1.25]
    assert len({x["scenario.relief_extend_pa"] for x in a}) == 6
    sc = load_scenario(str(short_sine_file), bench_cfg.cylinder.stroke)
    varies = parse_all(["plant.law=choice(paper,pcr)", "plant.pa.underlap=grid(0,0.02,2)",
                        "plant.mass_kg=pct(10)"], bench_cfg, sc, 5)
    cases = draw_cases(varies, 5, 1)
    assert len(cases) == 10 and {x["plant.law"] for x in cases} == {"paper", "pcr"}
    mass = bench_cfg.plant.mass_kg
    assert all(0.9 * mass <= x["plant.mass_kg"] <= 1.1 * mass for x in cases)


def test_an_oil_temperature_that_changes_nothing_is_a_warning(tmp_path: Path) -> None:
    fixed = config.load(CONFIGS["bench"])           # a fixed viscosity: nothing follows it
    walther = config.load(EXAMPLES / "warm-oil.toml")
    scheduled = write_config(tmp_path, "scheduled", scheduled=True, per_edge=False)
    fixed_plant = config.from_dict({**config.to_dict(walther),
                                    "plant": {**config.to_dict(walther)["plant"],
                                              "nu_m2_s": 46e-6}})
    sc = load_scenario("sine-heavy-load", fixed.cylinder.stroke)
    for cfg in (fixed, fixed_plant):
        with pytest.warns(NoEffectWarning, match=r"--vary oil.temperature=pct\(10\): "
                          "oil.temperature_c changes nothing in these cases"):
            parse_all(["oil.temperature=pct(10)"], cfg, sc, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for cfg in (walther, scheduled):
            parse_all(["oil.temperature=pct(10)"], cfg, sc, 2)
        parse_all(["oil.temperature_c=pct(10)", "oil.viscosity.law=choice(fixed,walther)"],
                  walther, sc, 2)


@pytest.mark.filterwarnings("ignore::ehss.sweep.spec.NoEffectWarning")
@pytest.mark.parametrize("text,key,base", [
    # other spellings of the keys, and pct about the value in effect
    ("plant.C_dt=pct(20)", "plant.c_dt", 0.61),                  # 0: as valve.c_dt
    ("plant.edges.PA.underlap=pct(20)", "plant.pa.underlap", 0.02),  # 0: as plant.underlap
    ("oil.temperature=uniform(20,60)", "oil.temperature_c", 40.0),
    ("scenario.load.relief_extend_pa=pct(10)", "scenario.relief_extend_pa", 3.45e6),
    ("plant.law=choice(paper,pcr,table)", "plant.law", "paper"),
])
def test_keys_in_other_spellings_and_pct_about_the_value_in_effect(
        bench_cfg: Config, text: str, key: str, base: Any) -> None:
    sc = load_scenario("sine-heavy-load", bench_cfg.cylinder.stroke)
    (v,) = parse_all([text], bench_cfg, sc, 4)
    assert (v.key, v.text, v.base) == (key, text, base)
    cases = draw_cases([v], 4, 1)
    assert [list(c) for c in cases] == [[key]] * 4
    if v.dist == "pct":
        assert all(abs(c[key] - base) <= 0.2 * base for c in cases)
        assert len({c[key] for c in cases}) == 4


@pytest.mark.parametrize("vary,fragment", [
    ("plant.bogus=uniform(0,1)", "unknown key 'plant.bogus'"),
    ("valve.c_dt=pct(10)", "valve.* may not vary: the controller is generated once"),
    ("controller.k_p_per_m=uniform(1,2)", "allowed grid(a,b,n) or choice(x,y,...)"),
    ("controller.sample_period_s=choice(1e-3)", "controller key 'controller.sample_period_s' "
     "may not vary"),
    ("scenario.inputs=uniform(0,1)", "unknown scenario key 'scenario.inputs'"),
    ("plant.c_dt=gauss(0.6,0.1)", "unknown distribution 'gauss(0.6,0.1)'"),
    ("plant.c_dt=normal(0.6)", "normal(mu,sigma) takes 2 numbers; got 1"),
    ("plant.c_dt=normal(0.6,-0.1)", "negative width: sigma = -0.1"),
    ("plant.c_dt=uniform(0.7,0.5)", "negative width: b = 0.5 < a = 0.7"),
    ("oil.temperature_c=pct(-5)", "negative width: p = -5"),
    ("oil.viscosity.iso_vg=pct(10)", "pct needs a value to vary about, and "
                                     "oil.viscosity.iso_vg is 0"),
    ("plant.edges.XY.underlap=uniform(0,1)", "its tables: at, bt, pa, pb (plant.TABLE.KEY)"),
    ("plant.c_dt=grid(0.5,0.7,2.5)", "grid size n = 2.5"),
    ("plant.law=uniform(0,1)", "plant.law is a word ('paper'); allowed: choice"),
    ("plant.c_dt=uniform(a,1)", "got 'a'; expected a finite number"),
    ("plant.c_dt=uniform(0.05,0.7)", "plant.c_dt = 0.05 is outside what the key allows; "
                                     "allowed: 0 (as valve.c_dt) or >= 0.1 and <= 1"),
    ("plant.pa=uniform(0,1)", "plant.pa is a table"),
    ("plant.c_dt", "expected KEY=DIST"),
])
def test_bad_vary_is_exit_2_naming_it(vary: str, fragment: str, short_sine_file: Path,
                                      tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    assert main(["sweep", str(short_sine_file), "--vary", vary, "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--vary {vary}: " in err and fragment in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "sweep.json").exists()


def test_only_grids_with_n_and_a_steady_scenario_are_errors(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "sine-heavy-load", "--vary", "plant.pa.underlap=grid(0,0.02,2)",
                 "-n", "3", "-o", str(tmp_path)]) == 2
    assert "-n 3: every --vary is a grid" in capsys.readouterr().err
    assert main(["sweep", "dp-sweep", "--vary", "oil.temperature_c=pct(5)",
                 "-o", str(tmp_path)]) == 2
    assert "allowed: a sine scenario" in capsys.readouterr().err


def test_scheduler_runs_on_an_existing_cluster_and_leaves_it_up(
        short_sine_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        doc = _json_main(capsys, ["sweep", str(short_sine_file), "--vary",
                                  "plant.mass_kg=pct(10)", "-n", "2", "--no-plots",
                                  "--scheduler", cluster.scheduler_address,
                                  "-o", str(tmp_path)])
        assert doc["ran"] == [0, 1] and doc["summary"]["counts"]["ok"] == 2
        with Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 1
    assert main(["sweep", str(short_sine_file), "--vary", "plant.mass_kg=pct(5)",
                 "--scheduler", "tcp://127.0.0.1:1", "-o", str(tmp_path / "x")]) == 2
    assert "--scheduler tcp://127.0.0.1:1: cannot connect" in capsys.readouterr().err
