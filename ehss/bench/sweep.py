"""Benchmark of ``ehss sweep``: cases per second on 1 and 2 local Dask workers, the sweep's
overhead per case against a plain loop, and the wall time of a 1,000-case sweep.

The cases are the three-period ``sine-heavy-load`` with the plant's C_dt and the extend relief
drawn (:data:`VARY`), compensator off and on each. The plain loop runs the same cases' two
closed-loop runs in this process and nothing else, in C end to end as a sweep's cases do
(:func:`ehss.hil.sim.loop_in_c.simulate_sine_c`), and once more stepped period by period from
Python (:func:`ehss.hil.sim.loop_stepped.simulate`, as ``ehss sim`` runs), for the gain of the C
loop; a sweep's rate is counted from the moment its cluster is up (the cluster's start is shown
apart) and includes the batches' Parquet files. Not a test: nothing is asserted.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from ehss.config import Config
from ehss.config.tables import table
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.loop_in_c import simulate_sine_c
from ehss.hil.sim.controllers import FixedController
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.sweep.cases import case_inputs
from ehss.sweep.runner import Sweep

from .result import Result

VARY = ("plant.c_dt=uniform(0.5,0.75)", "scenario.relief_extend_pa=uniform(2e6,3.5e6)")
SCALING_CASES = 200
PYTHON_CASES = 40       # the Python-stepped loop runs the first of them (it is 4-5x slower)
LONG_CASES = 1000
AIM_PER_MINUTE = 1000


def _plain_loop(sweep: Sweep, n: int, *, python: bool) -> float:
    """Wall seconds of the first n cases' runs in a plain loop: the C loop, or the
    Python-stepped one."""
    job = sweep.job
    ctrl = FixedController(sweep.cfg) if python else None    # both built before the clock
    simulate_sine_c(sweep.cfg, sweep.cfg, sweep.scenario, False)
    t0 = time.perf_counter()
    for values in sweep.cases[:n]:
        cfg, sc = case_inputs(job, values)
        for comp in (False, True):
            if ctrl is not None:
                simulate(cfg, sc, compensator=comp, ctrl=ctrl)
            else:
                simulate_sine_c(sweep.cfg, cfg, sc, comp)
    return time.perf_counter() - t0


def _on_dask(sweep: Sweep, workers: int) -> dict[str, Any]:
    """A sweep's cluster start and its run from then on (s), into a scratch folder."""
    marks: dict[str, float] = {}

    def up(_workers: int, _batch: int) -> None:
        marks["up"] = time.perf_counter()

    with tempfile.TemporaryDirectory() as tmp:
        sweep.start(Path(tmp), ["ehss", "bench"], resume=False)
        t0 = time.perf_counter()
        sweep.run(Path(tmp), workers=workers, on_start=up)
        t1 = time.perf_counter()
    run_s = t1 - marks["up"]
    return {"workers": workers, "cases": len(sweep.cases), "cluster_start_s": marks["up"] - t0,
            "run_s": run_s, "cases_per_s": len(sweep.cases) / run_s}


def bench(cfg: Config) -> Result:
    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    small = Sweep.plan(cfg, sc, VARY, SCALING_CASES, 1)
    plain_s = _plain_loop(small, SCALING_CASES, python=False)
    python_s = _plain_loop(small, PYTHON_CASES, python=True)
    one, two = _on_dask(small, 1), _on_dask(small, 2)
    long = _on_dask(Sweep.plan(cfg, sc, VARY, LONG_CASES, 1), 2)
    plain_rate = SCALING_CASES / plain_s
    overhead_ms = (1.0 / one["cases_per_s"] - 1.0 / plain_rate) * 1e3
    # on the long sweep: a worker's time per case less the plain loop's
    long_overhead_ms = (long["workers"] / long["cases_per_s"] - 1.0 / plain_rate) * 1e3
    data = {"scenario": sc.name, "vary": list(VARY), "plain_loop_cases_per_s": plain_rate,
            "python_loop_cases_per_s": PYTHON_CASES / python_s,
            "c_loop_over_python_loop": plain_rate / (PYTHON_CASES / python_s),
            "one_worker": one, "two_workers": two, "scaling_2_over_1":
            two["cases_per_s"] / one["cases_per_s"], "overhead_ms_per_case": overhead_ms,
            "long_overhead_ms_per_case_per_worker": long_overhead_ms,
            "long": {**long, "wall_s": long["cluster_start_s"] + long["run_s"],
                     "cases_per_minute": long["cases_per_s"] * 60.0},
            "aim_cases_per_minute": AIM_PER_MINUTE}
    rows = [("plain loop, this process, Python-stepped (ehss sim)", PYTHON_CASES, "-",
             f"{python_s:.1f}", f"{PYTHON_CASES / python_s:.2f}"),
            ("plain loop, this process, C end to end", SCALING_CASES, "-", f"{plain_s:.1f}",
             f"{plain_rate:.2f}")]
    rows += [(f"sweep, {r['workers']} local worker{'s' * (r['workers'] > 1)}", r["cases"],
              f"{r['cluster_start_s']:.1f}", f"{r['run_s']:.1f}", f"{r['cases_per_s']:.2f}")
             for r in (one, two, long)]
    return Result(data, [
        table(("run", "cases", "cluster start, s", "run, s", "cases/s"), rows,
              title=f"ehss sweep on {sc.name} ({sc.periods:g} periods, compensator off and on "
                    "per case)"),
        table(("figure", "value"), [
            ("C loop / Python-stepped loop, cases per second",
             f"{data['c_loop_over_python_loop']:.2f}"),
            ("scaling, 2 workers / 1", f"{data['scaling_2_over_1']:.2f}"),
            (f"sweep overhead per case vs the plain loop (1 worker, {SCALING_CASES} cases)",
             f"{overhead_ms:.1f} ms"),
            (f"the same, per worker's case ({LONG_CASES} cases, 2 workers)",
             f"{long_overhead_ms:.1f} ms"),
            (f"{LONG_CASES}-case sweep, 2 workers, wall", f"{data['long']['wall_s']:.0f} s"),
            ("cases per minute (2 workers)", f"{data['long']['cases_per_minute']:.0f} "
                                             f"(aim {AIM_PER_MINUTE})")],
              title="sweep rates (a shared machine's numbers vary with its load)")])
