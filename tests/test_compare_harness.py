"""The comparison harness (ehss.bench.compare) on what needs no identification: the paper-law
plants with the compensator off and with Table 1's, in the short runs. The comparison itself
(the identified compensator at least as good as Table 1's on every plant) is
tests/test_compare.py."""

from __future__ import annotations

import dataclasses
import re

import pytest

from ehss.bench import compare
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.codegen.model import compensator_from_config, plant_edges
from ehss.config.tables import plain

CASES = {c.name: c for c in compare.CASES}


@pytest.fixture(scope="module")
def rows(bench_cfg: Config) -> dict[tuple[str, str], compare.Row]:
    out = compare.compare(bench_cfg, cases=[CASES[n] for n in compare.PAPER_LAW_CASES],
                          settings=("none", "Table 1"), quick=True)
    return {(r.case, r.compensator): r for r in out}


def test_table1_compensator_on_the_papers_plant(rows: dict) -> None:
    """The plant is the compensator's model: the flow within the paper's 20 % and the sine's
    error after the start-up well below the uncompensated one."""
    off, on = rows[("paper", "none")], rows[("paper", "Table 1")]
    assert on.flow_error_max_abs_pct <= 20.0
    assert off.flow_error_min_pct < -50.0      # the laminar valve at low drops
    assert on.sine_max_after_startup_mm < 0.6 * off.sine_max_after_startup_mm
    assert on.sine_rms_after_startup_mm < off.sine_rms_after_startup_mm


def test_a_plant_off_the_model_shows_in_the_table1_flow_error(rows: dict) -> None:
    """C_dt 20 % lower and R_c twice Table 1's in the plant: the Table 1 compensator now
    misses the expected flow, all of it short, and the sine error grows."""
    paper, off_model = rows[("paper", "Table 1")], rows[("paper-off", "Table 1")]
    assert off_model.flow_error_max_pct < -20.0
    assert off_model.sine_max_after_startup_mm > 1.5 * paper.sine_max_after_startup_mm


def test_plant_cases_change_only_the_plant(bench_cfg: Config) -> None:
    edges = plant_edges(compare.plant_config(CASES["paper-off"], bench_cfg))
    for e in edges.values():
        assert (e.C_dt, e.R_c) == (pytest.approx(0.8 * bench_cfg.valve.C_dt),
                                   pytest.approx(2.0 * bench_cfg.valve.R_c))
    assert {e.law for e in plant_edges(compare.plant_config(CASES["pcr"], bench_cfg)).values()
            } == {"pcr"}
    table = compare.plant_config(CASES["table"], bench_cfg)
    assert table.plant.flow_table.endswith("flowtest.csv") and table.plant.law == "table"
    for case in ("paper-off", "pcr", "table"):
        cfg = compare.plant_config(CASES[case], bench_cfg)
        assert (cfg.valve, cfg.oil, cfg.controller) == (bench_cfg.valve, bench_cfg.oil,
                                                        bench_cfg.controller)


def test_a_fitted_compensator_replaces_the_valve_not_the_plant(bench_cfg: Config) -> None:
    case = CASES["paper-off"]
    plant_cfg = compare.plant_config(case, bench_cfg)
    v = plant_cfg.valve
    fitted = plant_cfg.replace(valve=dataclasses.replace(
        v, pa=dataclasses.replace(v.pa, C_dt=0.5), at=dataclasses.replace(v.at, R_c=300.0)))
    cfg, on = compare.controller_config(case, plant_cfg, "identified", fitted)
    assert on and plant_edges(cfg) == plant_edges(plant_cfg)
    assert compensator_from_config(cfg, edge="pa").orifice.C_dt == 0.5
    assert compensator_from_config(cfg, edge="at").orifice.R_c == 300.0
    # a fitted valve whose overall C_dt moved would move the plant ("as the valve's") too
    moved = plant_cfg.replace(valve=dataclasses.replace(v, C_dt=0.5))
    with pytest.raises(EhssError, match="would change the simulated plant"):
        compare.controller_config(CASES["paper"], compare.plant_config(CASES["paper"],
                                                                       bench_cfg),
                                  "identified", moved)
    with pytest.raises(EhssError, match="'none', 'Table 1', 'identified'"):
        compare.controller_config(case, plant_cfg, "Table 2")


def test_the_table_has_a_row_per_case_and_setting(rows: dict) -> None:
    text = plain(compare.rows_table(list(rows.values()), title="t"))
    cells = [re.split(r"\s{2,}", ln.strip()) for ln in text.splitlines()]
    for r in rows.values():
        row = [c for c in cells if c[:2] == [r.plant, r.compensator]]
        assert len(row) == 1
        assert row[0][-1] == f"{r.flow_error_min_pct:+.1f} .. {r.flow_error_max_pct:+.1f}"
