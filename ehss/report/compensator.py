"""What the compensator does on a bench: where its flow is laminar, and how far it corrects.

Over the envelope the compensator works in (a demanded opening u in (0, 1] and a normalised drop
delta = dp / (P_S - P_R) in [delta_min, 1], :data:`GRID` x :data:`GRID` points spaced evenly in
both) the commanded opening is u'' = u f, and the correction f splits into two factors
(docs/math.md, "The compensator in real numbers"):

* the load-pressure factor 1 / sqrt(2 delta): what a purely turbulent orifice (C_d = C_dt)
  needs to pass the expected flow K_e u L at a drop other than the no-load one (each edge drops
  half of P_S - P_R without a load: factor 1 there);
* the laminar factor f sqrt(2 delta) (>= 1): what the laminar-turbulent transition adds on
  top, large where the edge's Reynolds number is small (small openings, small drops, viscous
  oil).

The flow is called laminar where the edge's Reynolds number at the commanded opening is below
its critical one (Re < R_c, where C_d < C_dt / sqrt 2). Where that share is below
:data:`MOSTLY_TURBULENT` the compensator is mostly a load-pressure correction (a large valve on
a high supply); on the paper's bench the laminar factor matters at small openings and drops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ehss.codegen.model import (COMPENSATED_EDGES, compensate_unsat, compensator_from_config,
                                orifice_flow)
from ehss.config import Config

GRID = 201   # points along u and along delta
MOSTLY_TURBULENT = 0.10   # laminar share below which the correction is called load-pressure


@dataclass(frozen=True)
class EdgeEffect:
    """One compensated edge over the envelope."""

    edge: str
    laminar_share: float          # share of the envelope with Re < R_c at the commanded opening
    saturated_share: float        # share where u'' > 1 (the valve cannot open far enough)
    correction: tuple[float, float]      # min, max of f = u'' / u, where not saturated
    load_factor: tuple[float, float]     # min, max of 1 / sqrt(2 delta)
    laminar_factor: tuple[float, float]  # min, max of f sqrt(2 delta), where not saturated
    laminar_median: float                # its median over the envelope, where not saturated


def edge_effect(cfg: Config, edge: str) -> EdgeEffect:
    """The compensator of ``edge`` ("pa" or "at") on the envelope of ``cfg``."""
    p = compensator_from_config(cfg, edge=edge)
    u = np.linspace(0.0, 1.0, GRID)[1:]
    delta = np.linspace(p.delta_min, 1.0, GRID)
    uu, dd = np.meshgrid(u, delta)
    f = compensate_unsat(p, uu, dd) / uu
    inside = uu * f <= 1.0
    o = p.orifice
    x = np.minimum(uu * f, 1.0) * o.L                      # the commanded opening (m)
    q = orifice_flow(o, x, dd * p.dp_nominal)
    reynolds = 2.0 * q / (o.nu * (o.w + x))
    load = 1.0 / np.sqrt(2.0 * dd)
    lam = f * np.sqrt(2.0 * dd)

    def span(a: np.ndarray) -> tuple[float, float]:
        v = a[inside]
        return (float(v.min()), float(v.max())) if v.size else (float("nan"), float("nan"))

    return EdgeEffect(edge=edge, laminar_share=float(np.mean(reynolds < o.R_c)),
                      saturated_share=float(np.mean(~inside)), correction=span(f),
                      load_factor=(float(load.min()), float(load.max())),
                      laminar_factor=span(lam),
                      laminar_median=float(np.median(lam[inside])) if inside.any() else 1.0)


def effects(cfg: Config) -> list[EdgeEffect]:
    """Both compensated edges (P->A for u >= 0, A->T for u < 0)."""
    return [edge_effect(cfg, e) for e in COMPENSATED_EDGES]


def in_words(e: EdgeEffect, who: str = "") -> str:
    """One sentence for the reader: which of the two factors the correction mostly is (``who``:
    the edge's name unless given)."""
    share = f"{100 * e.laminar_share:.1f} %"
    typical = f"{100 * (e.laminar_median - 1):.0f} %"
    lo, hi = e.load_factor
    if e.laminar_share < MOSTLY_TURBULENT:
        kind = (f"mostly a load-pressure correction: the flow is laminar in {share} of the "
                f"envelope, the laminar factor typically adds {typical} (at most "
                f"{e.laminar_factor[1]:.2f}x, at the smallest openings and drops), the "
                f"load-pressure factor spans {lo:.2f}x-{hi:.2f}x")
    else:
        kind = (f"a laminar-flow correction as well as a load-pressure one: the flow is "
                f"laminar in {share} of the envelope, the laminar factor typically adds "
                f"{typical} and reaches {e.laminar_factor[1]:.2f}x, the load-pressure factor "
                f"spans {lo:.2f}x-{hi:.2f}x")
    return f"{who or 'Edge ' + e.edge.upper()}: the compensator is {kind}."
