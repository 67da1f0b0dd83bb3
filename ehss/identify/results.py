"""What an identification found: per edge the estimates with their confidence intervals and
what held them, the residual statistics, the candidate models and the criterion that chose
among them, and the fitted config (made by :mod:`.fit`, docs/identify.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ehss.config import Config
from ehss.config.flowtest import EdgePoints

from .edge_law import EdgeData

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Estimate:
    """One parameter with its 95 % confidence interval, or the value it was held at."""

    name: str
    value: float
    low: float
    high: float
    unit: str
    significant: bool = True   # False: the leakage, indistinguishable from 0 and set to 0
    held: str = ""             # why it was held ("" when fitted): "--fix", or not identified
    moves: str = ""            # held: how far the free estimates would move were it off

    @property
    def fitted(self) -> bool:
        return not self.held


@dataclass(frozen=True)
class EdgeFit:
    """The fit of one edge ("PA", "AT", "PB", "BT") with one model (law and edge shape)."""

    edge: str
    estimates: dict[str, Estimate]
    points: EdgePoints
    data: EdgeData            # the points as the law takes them (signed spool, viscosity)
    q_fit: Array              # the fitted flow at each point, m^3/s
    residuals: Array          # relative residuals f_i
    outliers: NDArray[np.bool_]
    sigma: float              # robust estimate of the relative noise
    f_scale: float
    bic: float                # the information criterion (lower is better)
    at_limits: tuple[str, ...] = ()   # parameters the data push to a limit of their range

    @property
    def n(self) -> int:
        return len(self.residuals)

    @property
    def law(self) -> str:
        return self.data.law

    @property
    def shape(self) -> str:
        return "sharp" if self.data.sharp else "rounded"

    @property
    def n_free(self) -> int:
        return sum(1 for e in self.estimates.values() if e.fitted and e.significant)

    @property
    def rms(self) -> float:
        """rms relative residual of the points not flagged as outliers."""
        inl = self.residuals[~self.outliers]
        return float(np.sqrt(np.mean(inl * inl))) if inl.size else float("nan")

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.residuals)))


@dataclass(frozen=True)
class Candidate:
    """One model tried on one edge: its fit, or why it could not be fitted."""

    law: str
    shape: str
    fit: EdgeFit | None
    error: str = ""


@dataclass(frozen=True)
class Identification:
    config: Config            # the input config with the fitted values (see .fitted)
    edges: dict[str, EdgeFit]  # by edge name, the chosen model, only the edges with points
    source: Config            # the input config
    candidates: dict[str, list[Candidate]] = field(default_factory=dict)
    # the paper-law fits the compensator's [valve.pa] / [valve.at] take (the chosen fit where
    # its law is paper)
    compensator: dict[str, EdgeFit] = field(default_factory=dict)
    notes: tuple[str, ...] = ()   # held parameters, models not chosen by the data
    shape: str = "rounded"        # the valve's edge shape written (plant.underlap_edges)
