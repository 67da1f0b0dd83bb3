"""ehss sweep over a plant whose edges have values of their own (a fitted config): pct of a
plant key scales every edge's value by the same draw, so the cases differ; any other
distribution of such a key is refused, naming the edges' keys."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import tomli_w

from ehss.cli.main import main
from ehss.config import Config, PlantEdge, to_dict
from ehss.codegen.model import plant_edges
from ehss.config.errors import EhssError
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.sweep.cases import Job, case_inputs, run_case
from ehss.sweep.runner import Sweep

OWN = {"pa": 0.70, "at": 0.66, "pb": 0.58, "bt": 0.62}   # every edge's own c_dt


def _fitted(cfg: Config) -> Config:
    edges = {e: PlantEdge(C_dt=c, R_c=150.0, underlap=0.015) for e, c in OWN.items()}
    return cfg.replace(plant=dataclasses.replace(cfg.plant, **edges))  # type: ignore[arg-type]


def test_pct_scales_each_edges_own_value(bench_cfg: Config, short_sine_file: Path) -> None:
    cfg = _fitted(bench_cfg)
    sc = load_scenario(str(short_sine_file), cfg.cylinder.stroke)
    sweep = Sweep.plan(cfg, sc, ["plant.c_dt=pct(15)"], 3, 7)
    job = Job.of(cfg, sc)
    base = bench_cfg.valve.C_dt          # plant.c_dt 0 is valve.c_dt
    factors = []
    for values in sweep.cases:
        case_cfg, _ = case_inputs(job, values)
        f = values["plant.c_dt"] / base
        factors.append(f)
        for edge, c in OWN.items():
            assert plant_edges(case_cfg)[edge].C_dt == pytest.approx(c * f, rel=1e-12)
    assert len(set(factors)) == 3 and all(0.85 <= f <= 1.15 for f in factors)
    rows = [run_case(job, i, v) for i, v in enumerate(sweep.cases[:2])]
    assert all(r["status"] == "ok" for r in rows)
    assert rows[0]["err_max_mm_off"] != rows[1]["err_max_mm_off"]


@pytest.mark.parametrize("vary,keys", [
    ("plant.c_dt=uniform(0.5,0.7)", "plant.pa.c_dt, plant.at.c_dt, plant.pb.c_dt, "
                                    "plant.bt.c_dt"),
    ("plant.r_c=grid(100,200,3)", "plant.pa.r_c"),
    ("plant.law=choice(paper,pcr)", "plant.pa.law"),
])
def test_another_distribution_of_an_overridden_key_is_refused(
        bench_cfg: Config, short_sine_file: Path, tmp_path: Path, vary: str, keys: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _fitted(bench_cfg)
    if "law" in vary:
        cfg = cfg.replace(plant=dataclasses.replace(
            cfg.plant, pa=dataclasses.replace(cfg.plant.pa, law="paper")))
    sc = load_scenario(str(short_sine_file), cfg.cylinder.stroke)
    with pytest.raises(EhssError) as e:
        Sweep.plan(cfg, sc, [vary], 2 if "grid" not in vary else 1, 1)
    msg = str(e.value)
    assert msg.startswith(f"--vary {vary}: the edges' own values ({keys}") and "pct(p)" in msg
    toml = tmp_path / "fitted.toml"
    toml.write_text(tomli_w.dumps(to_dict(cfg)))
    assert main(["sweep", str(short_sine_file), "--config", str(toml), "--vary", vary,
                 "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert keys in err and len(err.strip().splitlines()) == 1
