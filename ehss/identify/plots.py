"""The identification's figures (PNG, matplotlib Agg, the house style of :mod:`ehss.hil.sim.plots`):
the relative residuals against the edge's opening, the flagged points labelled with their CSV
lines, and the flow map: per edge the measured flows against the drop on log-log axes, one
colour per opening, and the chosen law through them, so that the laminar region (slope 1)
and the turbulent one (slope 1/2) show, with the drop where the two meet marked on each
curve. An edge measured at one drop only (a datasheet's curve) is drawn against its opening
instead."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ehss.hil.sim.plots import LPM, curve_style, footer_text  # noqa: E402

from . import edge_law  # noqa: E402
from .results import EdgeFit, Identification  # noqa: E402

MAX_LEVELS = 8        # drop levels drawn in colours; more distinct ones are grouped
MAX_LABELS = 12       # flagged points labelled with their CSV line, per panel
MAX_OPENINGS = 12     # openings drawn as curves on the flow map; more are thinned out


def _levels(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The drop levels of v and each point's level: the distinct values (3 significant digits),
    or MAX_LEVELS groups of equal size when there are more."""
    rounded = np.array([float(f"{x:.3g}") for x in v])
    levels = np.unique(rounded)
    if len(levels) > MAX_LEVELS:
        edges = np.quantile(v, np.linspace(0, 1, MAX_LEVELS + 1))
        idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, MAX_LEVELS - 1)
        levels = np.array([np.median(v[idx == i]) if np.any(idx == i) else edges[i]
                           for i in range(MAX_LEVELS)])
        return levels, idx
    return levels, np.searchsorted(levels, rounded)


def _panels(ident: Identification, height: float) -> tuple[Figure, list[Any]]:
    n = len(ident.edges)
    fig, axs = plt.subplots(n, 1, figsize=(9, height * n), layout="constrained", squeeze=False)
    fig.text(0.0, 0.0, footer_text(ident.config), fontsize=7, color="0.35", ha="left",
             va="top")
    return fig, list(axs[:, 0])


def _legend(ax: Any) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
    ax.grid(True, which="both", alpha=0.3)


def z_of(fit: EdgeFit) -> np.ndarray:
    """The fit's parameter vector (:mod:`.edge_law`)."""
    e = fit.estimates
    return edge_law.to_z(e["C_dt"].value, e[edge_law.LAMINAR[fit.law]].value,
                         e["underlap"].value, e["leakage"].value)


RELATIVE = "(fit - measured) / measured, %"


def residual_figure(ident: Identification, name: str, ylabel: str = RELATIVE) -> Figure:
    fig, axs = _panels(ident, 3.2)
    for ax, (edge, fit) in zip(axs, ident.edges.items()):
        opening = edge_law.opening(fit.data, fit.estimates["underlap"].value)
        levels, idx = _levels(np.abs(fit.data.dp))
        for g, dp in enumerate(levels):
            sel = (idx == g) & ~fit.outliers
            ax.plot(opening[sel] * 100, fit.residuals[sel] * 100, "o", ms=3,
                    color=curve_style(g, False)["color"], label=f"{dp / 1e6:.3g} MPa")
        out = np.flatnonzero(fit.outliers)
        if out.size:
            ax.plot(opening[out] * 100, fit.residuals[out] * 100, "x", color="k", ms=7,
                    label=f"flagged ({out.size}), by CSV line")
            for i in out[np.argsort(-np.abs(fit.residuals[out]))][:MAX_LABELS]:
                ax.annotate(str(fit.points.lines[i]), (opening[i] * 100,
                                                       fit.residuals[i] * 100),
                            fontsize=6, xytext=(3, 3), textcoords="offset points")
        ax.axhspan(-300 * fit.sigma, 300 * fit.sigma, color="g", alpha=0.08,
                   label=f"+-3 sigma ({fit.sigma * 100:.2g} %)")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set(ylabel=ylabel,
               title=f"{name}, edge {edge} ({fit.data.model}): residuals (n {fit.n}, rms "
                     f"{fit.rms * 100:.2g} %)")
        _legend(ax)
    axs[-1].set(xlabel="fitted opening of the edge, % of x_max")
    return fig


def _meet_dp(fit: EdgeFit, x: float, nu: float) -> float:
    """The drop (Pa) where the law's laminar and turbulent asymptotes meet at opening x (m):
    paper, 4 (C w x)^2 dp / (rho R_c (w + x) nu) = C w x sqrt(2 dp / rho); pcr, p_cr."""
    e, d = fit.estimates, fit.data
    if fit.law == "pcr":
        return e["p_cr"].value
    b = e["R_c"].value * (d.w + x) * nu
    return d.rho * b * b / (8.0 * (e["C_dt"].value * d.w * x) ** 2)


def _against_drop(ax: Any, fit: EdgeFit) -> None:
    d, pts = fit.data, fit.points
    z = z_of(fit)
    keep = (pts.q_m3s > 0.0) & (pts.dp_pa > 0.0)
    rounded = np.array([float(f"{x:.3g}") for x in pts.spool])
    levels = np.unique(rounded[keep])
    if len(levels) > MAX_OPENINGS:      # some openings, spread over the measured ones
        levels = levels[np.unique(np.linspace(0, len(levels) - 1, MAX_OPENINGS).round()
                                  .astype(int))]
        ax.plot([], [], " ", label=f"{len(levels)} of {len(np.unique(rounded))} openings")
    dps = np.geomspace(float(pts.dp_pa[keep].min()), float(pts.dp_pa[keep].max()), 200)
    lap = fit.estimates["underlap"].value
    for g, s in enumerate(levels):
        sel = (rounded == s) & keep
        style = curve_style(g % 10, g >= 10)
        ax.loglog(pts.dp_pa[sel] / 1e6, pts.q_m3s[sel] * LPM, "o", ms=3, color=style["color"],
                  label=f"spool {s * 100:.3g} %")
        nu = float(np.median(d.nu[sel]))
        sg = edge_law.SPOOL_SIGN[fit.edge]
        line = dataclasses.replace(d, s=np.full_like(dps, sg * s), dp=dps,
                                   nu=np.full_like(dps, nu))
        q = edge_law.flow(line, z)
        ax.loglog(dps / 1e6, np.where(q > 0, q, np.nan) * LPM, color=style["color"], lw=1.0)
        x = float(edge_law.opening(line, lap)[0]) * d.L
        if x > 0.0:
            meet = _meet_dp(fit, x, nu)
            if dps[0] <= meet <= dps[-1]:
                qm = edge_law.flow(dataclasses.replace(line, s=line.s[:1],
                                                       dp=np.array([meet]), nu=line.nu[:1]), z)
                ax.loglog([meet / 1e6], qm * LPM, "|", ms=12, mew=1.5, color=style["color"])
    ax.set(xlabel="drop across the edge, MPa")


def _against_opening(ax: Any, fit: EdgeFit) -> None:
    d, pts = fit.data, fit.points
    z = z_of(fit)
    keep = (pts.q_m3s > 0.0) & (d.s > 0.0)
    dp = float(np.median(np.abs(d.dp)))
    grid = np.geomspace(max(float(d.s[keep].min()), 1e-3), float(d.s[keep].max()), 200)
    line = dataclasses.replace(d, s=grid, dp=np.full_like(grid, dp),
                               nu=np.full_like(grid, float(np.median(d.nu))))
    ax.loglog(d.s[keep] * 100, pts.q_m3s[keep] * LPM, "o", ms=3, color="C0",
              label=f"{dp / 1e6:.3g} MPa, measured")
    ax.loglog(grid * 100, edge_law.flow(line, z) * LPM, color="C0", lw=1.0)
    ax.set(xlabel="spool in the edge's opening direction, % of x_max")


def flow_map_figure(ident: Identification, name: str) -> Figure:
    fig, axs = _panels(ident, 3.8)
    for ax, (edge, fit) in zip(axs, ident.edges.items()):
        one_drop = len(np.unique(np.round(fit.points.dp_pa, -3))) == 1
        (_against_opening if one_drop else _against_drop)(ax, fit)
        ax.plot([], [], color="k", lw=1.0, label=f"fitted law ({fit.data.model})")
        if not one_drop:
            ax.plot([], [], "|", color="k", ms=10, label="laminar meets turbulent")
        ax.set(ylabel="flow, L/min",
               title=f"{name}, edge {edge}: flow map (log-log; laminar: slope 1, turbulent: "
                     "slope 1/2)")
        _legend(ax)
    return fig


def compare_figure(ident: Identification, records: Sequence[tuple[str, Any, Any, Any]]
                   ) -> Figure:
    """The replay (:mod:`.replay`): per record (label, RunData, the fitted plant's and the
    config's Prediction) the position and the chamber pressures, measured and predicted."""
    fig, axs = plt.subplots(3, len(records), figsize=(6 * len(records), 8),
                            layout="constrained", squeeze=False, sharex="col")
    fig.text(0.0, 0.0, footer_text(ident.config), fontsize=7, color="0.35", ha="left",
             va="top")
    for j, (label, r, fitted, unfitted) in enumerate(records):
        for i, (what, scale, unit) in enumerate((("y", 1e3, "position, mm"),
                                                 ("p1", 1e-6, "P_1, MPa"),
                                                 ("p2", 1e-6, "P_2, MPa"))):
            ax = axs[i, j]
            ax.plot(r.t, getattr(r, what) * scale, color="k", lw=1.2, label="logged")
            ax.plot(r.t, getattr(fitted, what) * scale, color="C0", lw=1.0, label="fitted plant")
            ax.plot(r.t, getattr(unfitted, what) * scale, color="C3", lw=1.0, ls="--",
                    label="config's plant")
            ax.set(ylabel=unit)
            ax.grid(True, alpha=0.3)
        axs[0, j].set_title(f"{label}: the logged command replayed open loop", fontsize=9)
        axs[0, j].legend(fontsize=7)
        axs[-1, j].set(xlabel="time, s")
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write a figure as a PNG to ``path`` (the temporary file of
    :func:`ehss.config.files.replaced_together`) and close it."""
    try:
        fig.savefig(path, dpi=110, format="png")
    finally:
        plt.close(fig)
    return path


FIGURES = (".residuals.png", ".flowmap.png")    # beside FITTED.toml, FITTED + suffix


def figure_makers(ident: Identification, name: str) -> dict[str, Callable[[], Figure]]:
    """FITTED.residuals.png and FITTED.flowmap.png (beside FITTED.toml): the figure of each
    suffix."""
    return {FIGURES[0]: lambda: residual_figure(ident, name),
            FIGURES[1]: lambda: flow_map_figure(ident, name)}
