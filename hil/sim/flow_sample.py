"""A steady flow test of the simulated valve: the rows an engineer's flow-test rig would record
(:mod:`ehss.config.flowtest`'s CSV), from the plant's edge laws directly.

:func:`sample_flowtest` gives, for every oil temperature, edge, spool position and drop, the
steady flow through that edge (:func:`ehss.hil.sim.plant.edge_flow`: its law, its parameters and
its leakage, at the plant's viscosity at that temperature) for the edges that are open there,
with seeded relative Gaussian measurement noise. An edge of law paper or pcr counts as open
where its opening is at least :data:`OPEN_MIN` of x_max (a rounded underlap never closes
fully; below that its flow is of the order of a leak); an edge of law table where the spool
position lies within its measured range.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ehss.config import PLANT_EDGES, Config
from ehss.config.errors import EhssError
from ehss.codegen.model import edge_opening
from ehss.codegen.oil import nu_at

from .plant import OPENS_WITH_S, PlantParams, edge_flow
from .plant_layout import LAWS

OPEN_MIN = 1e-3          # fraction of x_max: an edge opened less is not measured

Row = tuple[str, float, float, float, float | None]


def _is_open(pp: PlantParams, edge: str, s: float) -> bool:
    e = pp.edges[edge]
    if LAWS[int(e.law)] == "table":
        g = pp.grids[edge]
        return bool(g.spool[0] <= s <= g.spool[-1])
    return float(edge_opening(OPENS_WITH_S[edge] * s, e.underlap, bool(pp.lap_sharp))) >= OPEN_MIN


def sample_flowtest(cfg: Config, *, spools: Sequence[float], dps_pa: Sequence[float],
                    temps_c: Sequence[float] | None = None, noise: float = 0.0,
                    seed: int = 0) -> list[Row]:
    """Rows (edge, spool, dp_pa, q_m3s, temp_c) for :func:`ehss.config.flowtest.write`: each
    temperature (None: the config's oil.temperature_c, and temp_c None in the rows), each edge
    (PA, AT, PB, BT), each spool position (fraction of x_max, -1..1) at which it is open, each
    drop (Pa, > 0). ``noise`` is the relative standard deviation of the flow's measurement error
    (``numpy.random.default_rng(seed)``, one draw per row in this order); a flow that the
    noise would make negative is recorded as 0."""
    if not 0.0 <= noise < 1.0:
        raise EhssError(f"flow-test noise: got {noise!r}; allowed: 0 <= noise < 1")
    bad_s = [s for s in spools if not -1.0 <= s <= 1.0]
    if bad_s or not spools:
        raise EhssError(f"flow-test spool positions: got {bad_s[0] if bad_s else 'none'!r}; "
                        "allowed: one or more from -1 to 1")
    bad_dp = [dp for dp in dps_pa if not dp > 0.0]
    if bad_dp or not dps_pa:
        raise EhssError(f"flow-test drops: got {bad_dp[0] if bad_dp else 'none'!r}; allowed: "
                        "one or more above 0 Pa")
    pp = PlantParams.from_config(cfg)
    rng = np.random.default_rng(seed)
    rows: list[Row] = []
    dps = np.asarray(dps_pa, dtype=np.float64)
    for temp in (None,) if temps_c is None else temps_c:
        if pp.nu_walther:
            pp.nu = float(nu_at(cfg.oil, cfg.oil.temperature_c if temp is None else temp))
        for edge in PLANT_EDGES:
            for s in spools:
                if not _is_open(pp, edge, s):
                    continue
                q = edge_flow(pp, edge, np.full(len(dps), float(s)), dps)
                q = np.maximum(q * (1.0 + noise * rng.standard_normal(len(dps))), 0.0)
                rows.extend((edge.upper(), float(s), float(dp), float(qq), temp)
                            for dp, qq in zip(dps, q))
    return rows
