"""What ``ehss identify`` finds: each edge's estimates with their confidence intervals and
residual statistics, and the fitted config (made by :mod:`.fit`, docs/identify.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ehss.config import Config
from ehss.config.flowtest import EdgePoints

from .edge_law import EdgeData

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter with its 95 % confidence interval."""

    name: str
    value: float
    low: float
    high: float
    unit: str
    significant: bool = True   # False: the leakage, indistinguishable from 0 and set to 0


@dataclass(frozen=True)
class EdgeFit:
    """The fit of one edge ("PA", "AT", "PB", "BT")."""

    edge: str
    estimates: dict[str, Estimate]
    points: EdgePoints
    data: EdgeData            # the points as the law takes them (signed spool, viscosity)
    q_fit: Array              # the fitted flow at each point, m^3/s
    residuals: Array          # relative residuals f_i
    outliers: NDArray[np.bool_]
    sigma: float              # robust estimate of the relative noise
    f_scale: float
    at_limits: tuple[str, ...] = ()   # parameters the data push to a limit of their range

    @property
    def n(self) -> int:
        return len(self.residuals)

    @property
    def rms(self) -> float:
        """rms relative residual of the points not flagged as outliers."""
        inl = self.residuals[~self.outliers]
        return float(np.sqrt(np.mean(inl * inl))) if inl.size else float("nan")

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.residuals)))


@dataclass(frozen=True)
class Identification:
    config: Config            # the input config with the fitted values (see .fitted)
    edges: dict[str, EdgeFit]  # by edge name, only the edges the flow test has points for
    source: Config            # the input config
