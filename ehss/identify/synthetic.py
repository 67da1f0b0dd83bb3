"""Flow tests sampled from the plant's paper law with known parameters (the identification's
tests, docs/identify.md's example): every edge of ``cfg``'s plant (:func:`ehss.codegen.model.
plant_edges`, :func:`~ehss.codegen.model.plant_orifice`) at a grid of openings, drops and oil
temperatures, with relative normal noise on the flow."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ehss.config import Config
from ehss.codegen.model import edge_opening, orifice_flow, plant_edges, plant_orifice

from .edge_law import SPOOL_SIGN

# the edge's own opening direction, fraction of x_max: both sides of null, then out to full
SPOOL = (-0.04, -0.02, -0.01, 0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0)
DROPS_PA = (0.1e6, 0.3e6, 1e6, 2e6, 4e6)

Row = tuple[str, float, float, float, float | None]


def sample(cfg: Config, *, edges: Sequence[str] = ("PA", "AT", "PB", "BT"),
           spool: Sequence[float] = SPOOL, drops_pa: Sequence[float] = DROPS_PA,
           temps_c: Sequence[float] | None = None, noise: float = 0.01,
           seed: int = 0) -> list[Row]:
    """Rows (edge, spool, dp_pa, q_m3s, temp_c or None) of the plant of ``cfg``: for each edge
    and each point of the grid (``spool`` in the edge's opening direction; without
    ``temps_c`` the oil at ``oil.temperature_c``), the flow times (1 + noise N(0, 1))."""
    rng = np.random.default_rng(seed)
    params = plant_edges(cfg)
    sharp = cfg.plant.underlap_edges == "sharp"
    rows: list[Row] = []
    for edge in edges:
        e = params[edge.lower()]
        for t in (temps_c if temps_c is not None else (None,)):
            o = plant_orifice(cfg, edge.lower(), t)
            for s in spool:
                x = o.L * float(edge_opening(s, e.underlap, sharp))
                for dp in drops_pa:
                    q = float(orifice_flow(o, x, dp)) + e.leakage * dp
                    q_meas = max(q * (1.0 + noise * rng.standard_normal()), 0.0)
                    rows.append((edge, SPOOL_SIGN[edge] * s, dp, q_meas, t))
    return rows
