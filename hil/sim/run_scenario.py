"""``ehss sim``'s entry point: a scenario run without CAN for each compensator setting, written.

:func:`run_many` simulates the scenario (:func:`ehss.hil.sim.loop_stepped.simulate`) once per
compensator setting with one controller, and writes the runs with
:func:`ehss.hil.sim.outputs.write_outputs` (CSV, summary.json, plots).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from ehss.config import Config

from .loop_stepped import simulate
from .controllers import make_controller
from .outputs import write_outputs
from .records import Record
from .scenarios import Scenario


def run_many(cfg: Config, scenario: Scenario, compensators: Sequence[bool], *,
             controller: str = "fixed", out_dir: str | Path,
             plots: bool = True) -> tuple[list[Record], dict[str, Any]]:
    """One run per compensator setting (the same controller instance), then their outputs;
    returns the records and what :func:`~ehss.hil.sim.outputs.write_outputs` returned."""
    ctrl = make_controller(cfg, controller)
    recs = [simulate(cfg, scenario, compensator=c, ctrl=ctrl) for c in compensators]
    return recs, write_outputs(out_dir, recs, cfg=cfg, plots=plots)
