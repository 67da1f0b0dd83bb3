"""Flow tests and datasheets sampled from the plant's edge laws with known parameters (the
identification's tests, docs/identify.md's examples).

:func:`sample`: every edge of ``cfg``'s plant (its law, parameters and leakage,
:func:`ehss.hil.sim.plant.edge_flow`) at a grid of openings, drops and oil temperatures, with
relative normal noise on the flow. Unlike :func:`ehss.hil.sim.flow_sample.sample_flowtest` it
samples every point of the grid, a closed edge's (its leakage) too. :func:`datasheet`: what a
valve's datasheet gives of the same plant."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from scipy import optimize

from ehss.config import Config
from ehss.codegen.oil import nu_at
from ehss.hil.sim.plant import PlantParams, edge_flow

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
    pp = PlantParams.from_config(cfg)
    rows: list[Row] = []
    for edge in edges:
        for t in (temps_c if temps_c is not None else (None,)):
            if t is not None and not cfg.plant.nu:
                pp.nu = float(nu_at(cfg.oil, t))
            for s in spool:
                for dp in drops_pa:
                    q = float(edge_flow(pp, edge.lower(), SPOOL_SIGN[edge] * s, dp))
                    q_meas = max(q * (1.0 + noise * rng.standard_normal()), 0.0)
                    rows.append((edge, SPOOL_SIGN[edge] * s, dp, q_meas, t))
    return rows


# a datasheet's flow-against-signal curve: the signal in the path's opening direction
SIGNALS = (0.01, 0.02, 0.03, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)


def _series(f_in: Any, f_out: Any, dp: float) -> tuple[float, float]:
    """(flow, drop across the first edge) of two edges in series under the total drop dp:
    the drop that passes the same flow through both (the first edge's flow grows with its
    drop, the second's falls)."""
    def gap(d1: float) -> float:
        return float(f_in(d1)) - float(f_out(dp - d1))
    if dp <= 0.0:
        return 0.0, 0.0
    d1 = optimize.brentq(gap, 0.0, dp, xtol=1e-9 * dp)
    return float(f_in(d1)), d1


def datasheet(cfg: Config, *, rated_drop_pa: float = 3.5e6, signals: Sequence[float] = SIGNALS,
              leak_drop_pa: float | None = None, noise: float = 0.01,
              seed: int = 0) -> list[Row]:
    """A datasheet's rows of the plant of ``cfg`` (docs/flowtest.md, "A datasheet"): the
    rated flow of each edge at full opening and ``rated_drop_pa``, the flow-against-signal
    curves PA-BT and PB-AT at the valve drop 2 ``rated_drop_pa`` (the series flow of the
    plant's two edges, whatever they are), and the null leakage PT at ``leak_drop_pa``
    (default the supply pressure; A and B blocked: each chamber at the pressure where its two
    edges pass the same flow), each flow times (1 + noise N(0, 1))."""
    rng = np.random.default_rng(seed)
    pp = PlantParams.from_config(cfg)

    def q(edge: str, s: float) -> Any:
        return lambda dp: edge_flow(pp, edge.lower(), s, dp)

    def noisy(v: float) -> float:
        return max(v * (1.0 + noise * rng.standard_normal()), 0.0)

    rows: list[Row] = [(e, SPOOL_SIGN[e], rated_drop_pa, noisy(float(q(e, SPOOL_SIGN[e])(
        rated_drop_pa))), None) for e in ("PA", "AT", "PB", "BT")]
    for path, (e_in, e_out), sign in (("PA-BT", ("PA", "BT"), 1.0), ("PB-AT", ("PB", "AT"),
                                                                      -1.0)):
        for u in signals:
            flow, _ = _series(q(e_in, sign * u), q(e_out, sign * u), 2.0 * rated_drop_pa)
            rows.append((path, sign * u, 2.0 * rated_drop_pa, noisy(flow), None))
    ps = pp.P_S - pp.P_R if leak_drop_pa is None else leak_drop_pa
    leak = sum(_series(q(e_in, 0.0), q(e_out, 0.0), ps)[0]
               for e_in, e_out in (("PA", "AT"), ("PB", "BT")))
    rows.append(("PT", 0.0, ps, noisy(leak), None))
    return rows
