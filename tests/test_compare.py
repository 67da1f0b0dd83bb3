"""The compensator against plants that are not its model (ehss.bench.compare): on every plant
case, the paper's law with Table 1 and with other parameters, the critical-pressure law, the
flow map of examples/flowtest.csv and the warm-up, the compensator identified from the plant's
own flow test is at least as good as the Table 1 compensator (short runs: one sine period, 4
inputs x 2 drops). Recovering a paper-law plant's parameters within their intervals is
tests/test_identify.py's.

"At least as good" is the compensated flow error on every case (what a compensator is for), and
the sine error too where the plant's law is the paper's (PAPER_LAW_CASES): on the critical-
pressure law, the flow map and the warming oil the Table 1 compensator over-opens the valve
(flow error up to +184 %), which acts as extra loop gain and makes the sine error smaller than
the identified compensator's, whose axis tracks as designed (about 0.32 mm, the bench's own
figure); docs/bench.md shows both.

"At least as good" allows for what the identification cannot know better than Table 1 where
Table 1 is the truth (the plant "paper law, Table 1"): the fit's own scatter from the flow
test's 1 % noise, 1 percentage point of flow error and 2 % (and one 1 um position count) of
sine error."""

from __future__ import annotations

import pytest

from ehss.bench import compare
from ehss.config import Config

FLOW_TOL_PCT = 1.0
SINE_TOL_REL = 0.02
SINE_TOL_MM = 1e-3     # one count of the bench's position sensor


@pytest.fixture(scope="module")
def rows(bench_cfg: Config) -> dict[tuple[str, str], compare.Row]:
    return {(r.case, r.compensator): r for r in compare.compare(bench_cfg, quick=True)}


@pytest.mark.parametrize("case", [c.name for c in compare.CASES])
def test_identified_flow_at_least_as_good_as_table1(rows: dict, case: str) -> None:
    table1, ident = rows[(case, "Table 1")], rows[(case, "identified")]
    assert ident.flow_error_max_abs_pct <= table1.flow_error_max_abs_pct + FLOW_TOL_PCT


@pytest.mark.parametrize("case", compare.PAPER_LAW_CASES)
def test_on_a_paper_law_plant_the_identified_sine_is_at_least_as_good(rows: dict,
                                                                       case: str) -> None:
    table1, ident = rows[(case, "Table 1")], rows[(case, "identified")]
    assert ident.sine_max_after_startup_mm <= (table1.sine_max_after_startup_mm
                                               * (1 + SINE_TOL_REL) + SINE_TOL_MM)
    assert ident.sine_rms_after_startup_mm <= (table1.sine_rms_after_startup_mm
                                               * (1 + SINE_TOL_REL) + SINE_TOL_MM)


@pytest.mark.parametrize("case", [c.name for c in compare.CASES])
def test_identified_beats_no_compensator(rows: dict, case: str) -> None:
    off, ident = rows[(case, "none")], rows[(case, "identified")]
    assert ident.flow_error_max_abs_pct < off.flow_error_max_abs_pct
    assert ident.sine_max_after_startup_mm < off.sine_max_after_startup_mm


def test_off_the_model_the_identified_compensator_recovers_the_flow(rows: dict) -> None:
    """C_dt -20 % and R_c x2 in a paper-law plant: Table 1's compensator misses the expected
    flow by more than the paper's 20 %; the identified one is within it."""
    assert rows[("paper-off", "Table 1")].flow_error_max_abs_pct > 20.0
    assert rows[("paper-off", "identified")].flow_error_max_abs_pct <= 20.0
