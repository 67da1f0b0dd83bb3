"""Benchmark of the controller for a PLC: the operations per call of the generated Structured
Text, counted by the ST evaluator (:mod:`ehss.codegen.st_runtime`) on the vectors of
`ehss verify --st` (the evaluator's own speed is not a product figure and is not reported)."""

from __future__ import annotations

from ehss.codegen.design import design
from ehss.codegen.render import render_plc
from ehss.codegen.st_parse import parse, require_tools
from ehss.codegen.st_verify import check_compensator, check_loop
from ehss.config import Config
from ehss.config.tables import table

from .result import Result

N_VECTORS = 20_000
LANES = 200


def bench(cfg: Config) -> Result:
    require_tools()
    d = design(cfg)
    tree = parse(render_plc(d)["ehss_ctrl.st"])
    _checks, comp = check_compensator(d, tree, None, N_VECTORS, 1)
    _checks, loop = check_loop(d, tree, None, LANES, N_VECTORS // LANES, 2)
    rows = [comp, loop]
    data = {"config": cfg.name, "vectors": N_VECTORS,
            "ops_per_call": {o.block: {"min": o.min, "mean": o.mean, "max": o.max}
                             for o in rows}}
    return Result(data, [table(
        ("block", "min", "mean", "max"),
        [(o.block, o.min, f"{o.mean:.1f}", o.max) for o in rows],
        title=f"Structured Text operations per call (ehss_ctrl.st, {cfg.name}; "
              f"{N_VECTORS:,} random calls each, the compensator's edge table included; "
              "an operation: an operator, conversion, array read, assignment, input passed, "
              "call or condition tested)")])
