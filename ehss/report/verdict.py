"""The report's first section: what its reader decides on.

* the verdict: each check that ran (the generated C against the double model, each group of
  closed-loop runs and its faults, the firmware aims) with its result, and PASS where every
  one passed, FAIL where one failed;
* the bench's figures: each run's errors and pressures (beside the paper's numbers only where
  the run is the paper's experiment, :func:`ehss.hil.sim.paper.is_papers_run`), and the bench's
  physical data from its config;
* what the compensator does on this bench (:mod:`ehss.report.compensator`);
* the plots of the runs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

from ehss.config import Config
from ehss.hil.sim.paper import PAPER_MAX_ERROR_MM

from .compensator import effects, in_words
from .content import SECTIONS, RunGroup, Section, Table, cell, plots_of


@dataclass(frozen=True)
class Check:
    """One line of the verdict: what was checked, PASS / FAIL / "not run", the figures."""

    what: str
    result: str
    figures: str


def _mm(v: Any) -> str:
    return f"{v:.3g} mm" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"


def _label(s: Mapping[str, Any]) -> str:
    comp = s.get("compensator")
    return "compensator " + ("on" if comp is True else "off" if comp is False else cell(comp))


def _error(s: Mapping[str, Any]) -> Any:
    """The error a run is judged by: after the start-up where the run has that, else the max."""
    v = s.get("max_abs_error_after_startup_mm")
    return s.get("max_abs_error_mm") if v is None else v


def _faults(s: Mapping[str, Any]) -> list[str]:
    faults = s.get("faults")
    if not isinstance(faults, list):
        return []
    return [" ".join(str(f.get(k)) for k in ("node", "name") if f.get(k) is not None)
            + (f" at period {f['period']}" if f.get("period") is not None else "")
            if isinstance(f, dict) else cell(f) for f in faults]


def run_check(g: RunGroup) -> Check:
    """A group of runs: faulted or not, and the error with the compensator off and on."""
    by = {s.get("compensator"): s for s in g.summaries}
    errs = ", ".join(f"{_label(s).removeprefix('compensator ')} {_mm(_error(s))}"
                     for s in g.summaries)
    figures = f"max error (after the start-up where recorded): {errs}"
    off, on = _error(by.get(False, {})), _error(by.get(True, {}))
    if isinstance(off, (int, float)) and isinstance(on, (int, float)) and off > 0:
        figures += f"; on / off {on / off:.2f}"
    faults = [f for s in g.summaries for f in _faults(s)]
    incomplete = [s for s in g.summaries if s.get("complete") is False]
    if faults:
        return Check(f"closed loop: {g.title}", "FAIL", f"{figures}; faults: {'; '.join(faults)}")
    if incomplete:
        return Check(f"closed loop: {g.title}", "FAIL", f"{figures}; a run is incomplete")
    return Check(f"closed loop: {g.title}", "PASS", f"{figures}; no fault")


def aims_check(goals: Sequence[str] | None, why_not: str) -> Check:
    """The firmware aims (ehss bench's lines: "...: met (...)", "...: NOT met (...)")."""
    if goals is None:
        return Check("firmware aims", "not run", why_not)
    measured = [g for g in goals if "not measured" not in g]
    missed = [g.split(":")[0] for g in measured if ": NOT met" in g]
    figures = f"{len(measured) - len(missed)} of {len(measured)} met"
    if missed:
        return Check("firmware aims", "FAIL", f"{figures}; not met: {'; '.join(missed)}")
    return Check("firmware aims", "PASS", figures)


def overall(checks: Sequence[Check]) -> str:
    """FAIL if a check failed, PASS if all that ran passed (and one did), else nothing."""
    results = {c.result for c in checks}
    if "FAIL" in results:
        return "FAIL"
    return "PASS" if "PASS" in results else ""


def figures_table(groups: Sequence[RunGroup]) -> Table:
    """One row per run: its errors and pressure ranges; the paper's number beside the runs
    that are the paper's experiment."""
    papers = any(g.papers for g in groups)
    header = ("runs", "run", "max error", "after start-up", "rms error", "valve drop MPa",
              "P_1 MPa", *(("paper max error",) if papers else ()))

    def num(v: Any) -> str:
        return f"{v:.3g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"

    def span(s: Mapping[str, Any], lo: str, hi: str) -> str:
        return f"{num(s.get(lo))} to {num(s.get(hi))}" if s.get(lo) is not None else "-"

    rows = []
    for g in groups:
        for i, s in enumerate(g.summaries):
            comp = s.get("compensator")
            paper = (_mm(PAPER_MAX_ERROR_MM[comp]) if g.papers and isinstance(comp, bool)
                     else "-")
            rows.append((g.title if i == 0 else "", _label(s), _mm(s.get("max_abs_error_mm")),
                         _mm(s.get("max_abs_error_after_startup_mm")),
                         _mm(s.get("rms_error_mm")), span(s, "dp_min_mpa", "dp_max_mpa"),
                         span(s, "p1_min_mpa", "p1_max_mpa"), *((paper,) if papers else ())))
    note = ("the paper's numbers are shown for its own bench and scenario only" if papers else
            "this bench's own figures (the paper's numbers are for the paper's bench and "
            "scenario only)")
    return Table("The closed-loop figures of the runs", header, rows, note)


def bench_table(cfg: Config) -> Table:
    """The bench's physical data, grouped as an engineer reads a data sheet."""
    s, c, v, o, k = cfg.supply, cfg.cylinder, cfg.valve, cfg.oil, cfg.controller
    ps = cfg.sensors.pressure
    rows = [
        ("supply", f"P_S {s.P_S / 1e6:g} MPa, tank P_R {s.P_R / 1e6:g} MPa"),
        ("cylinder", f"bore {c.bore_diameter * 1e3:g} mm, rod {c.rod * 1e3:g} mm, stroke "
                     f"{c.stroke * 1e3:g} mm (areas {c.area_a * 1e4:.3g} / {c.area_b * 1e4:.3g} "
                     "cm^2)"),
        ("valve", f"port width {v.w * 1e3:g} mm, max opening {v.L * 1e3:g} mm, C_dt {v.C_dt:g}, "
                  f"R_c {v.R_c:g}"),
        ("oil", f"density {o.rho:g} kg/m^3, at {o.temperature_c:g} degC"),
        ("pressure sensors", f"{ps.lsb_pa:g} Pa per count, full scale "
                             f"{ps.lsb_pa * ps.max_counts / 1e6:g} MPa"),
        ("loop", f"period {k.sample_period_s * 1e3:g} ms, K_p {k.K_p:g} 1/m, "
                 f"delta_min {k.delta_min:g}, compensator {'on' if k.compensator else 'off'} "
                 "at start-up"),
    ]
    return Table(f"The bench: {cfg.name}", ("", ""), rows)


def compensator_table(cfg: Config) -> tuple[Table, list[str]]:
    """What the compensator does on this bench, per edge, and a sentence for each."""
    eff = effects(cfg)
    rows = [(e.edge.upper(), f"{100 * e.laminar_share:.1f} %",
             f"{e.correction[0]:.2f}x to {e.correction[1]:.2f}x",
             f"{e.load_factor[0]:.2f}x to {e.load_factor[1]:.2f}x",
             f"{e.laminar_median:.2f}x, at most {e.laminar_factor[1]:.2f}x",
             f"{100 * e.saturated_share:.1f} %") for e in eff]
    table = Table("What the compensator does on this bench (demanded opening 0..100 %, drop "
                  "delta_min..P_S - P_R)",
                  ("edge", "laminar flow (Re < R_c)", "correction u''/u",
                   "load-pressure factor", "laminar factor, typical", "saturated"), rows,
                  "correction = load-pressure factor x laminar factor (docs/report.md)")
    if all(replace(e, edge=eff[0].edge) == eff[0] for e in eff):
        return table, [in_words(eff[0], "Both edges")]
    return table, [in_words(e) for e in eff]


def headline(checks: Sequence[Check], groups: Sequence[RunGroup]) -> str:
    """The verdict in a sentence or two: how many checks passed, and the first group's error
    with the compensator off and on."""
    ran = [c for c in checks if c.result != "not run"]
    failed = [c.what for c in ran if c.result == "FAIL"]
    text = (f"FAIL: {'; '.join(failed)}." if failed else
            f"PASS: every check that ran passed ({len(ran)} of {len(checks)} ran)." if ran else
            "Nothing was checked.")
    by = {s.get("compensator"): s for s in groups[0].summaries} if groups else {}
    off, on = _error(by.get(False, {})), _error(by.get(True, {}))
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (off, on)) and off:
        text += (f" With the compensator the largest position error is {_mm(on)}, without it "
                 f"{_mm(off)} ({on / off:.2f}x; {groups[0].title}).")
    return text


def verdict_section(*, checks: Sequence[Check], groups: Sequence[RunGroup],
                    cfg: Config | None, why_no_config: str = "") -> Section:
    """The first section of the page (see the module docstring)."""
    sec = Section("verdict", SECTIONS["verdict"], verdict=overall(checks),
                  lead=[headline(checks, groups)])
    sec.tables.append(Table("What was checked", ("check", "result", "figures"),
                            [(c.what, c.result, c.figures) for c in checks]))
    if groups:
        sec.tables.append(figures_table(groups))
    if cfg is not None:
        sec.tables.append(bench_table(cfg))
        table, words = compensator_table(cfg)
        sec.tables.append(table)
        sec.lead += words
    elif why_no_config:
        sec.note = why_no_config
    sec.plots, left_out = plots_of(groups)
    sec.note = " ".join(filter(None, (sec.note, left_out)))
    return sec
