"""The fit validated by replaying the logged command (docs/identify.md, "The replay"): the
command of each record drives a plant open loop, period by period, as a system-identification
toolbox's compare does, and its position and chamber pressures are set against the record's.

The plant is the simulated bench (:class:`ehss.hil.sim.plant.Plant`) of a config, under the
load of the run's scenario (its relief settings and force), started at the record's first
position and pressures with the spool at rest at the first command. The figures of each
record and plant: the rms and largest error of the position (mm), the rms errors of P_1 and
P_2 (MPa), and the fit, 100 (1 - |y - y_model| / |y - mean(y)|) in %, of each (100: exact; 0:
no better than the mean). The position integrates the flow error open loop, so it drifts
where the flows are wrong: that is the figure that says most.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ehss.config import Config
from ehss.hil.sim.plant import Plant
from ehss.hil.sim.scenarios import Scenario

from .run_data import RunData

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Prediction:
    """A plant's position and chamber pressures at each period of a record."""

    y: Array
    p1: Array
    p2: Array


def replay(cfg: Config, sc: Scenario, r: RunData) -> Prediction:
    """The plant of ``cfg`` under the load of ``sc`` driven by the record's command."""
    plant = Plant(cfg, sc)
    plant.reset(y=float(r.y[0]), p1=float(r.p1[0]), p2=float(r.p2[0]),
                xv=float(r.u_cmd[0]) * plant.params.L)
    T = cfg.controller.sample_period_s
    out = np.empty((r.n, 3))
    for k in range(r.n):
        m = plant.measure()
        out[k] = (m.position, m.p1, m.p2)
        if k < r.n - 1:
            plant.step(float(r.u_cmd[k]), T)
    return Prediction(y=out[:, 0], p1=out[:, 1], p2=out[:, 2])


def _fit_pct(y: Array, model: Array) -> float:
    spread = float(np.linalg.norm(y - np.mean(y)))
    return 100.0 * (1.0 - float(np.linalg.norm(y - model)) / spread) if spread > 0 else 0.0


def figures(r: RunData, p: Prediction) -> dict[str, Any]:
    """The compare figures of one record and plant (module docstring)."""
    e = (p.y - r.y) * 1e3
    return {"position_rms_mm": float(np.sqrt(np.mean(e * e))),
            "position_max_mm": float(np.max(np.abs(e))),
            "position_fit_pct": _fit_pct(r.y, p.y),
            "p1_rms_mpa": float(np.sqrt(np.mean((p.p1 - r.p1) ** 2)) / 1e6),
            "p2_rms_mpa": float(np.sqrt(np.mean((p.p2 - r.p2) ** 2)) / 1e6),
            "p1_fit_pct": _fit_pct(r.p1, p.p1), "p2_fit_pct": _fit_pct(r.p2, p.p2)}
