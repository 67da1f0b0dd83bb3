"""The identification's figures (PNG, matplotlib Agg, the house style of :mod:`ehss.hil.sim.plots`):
the relative residuals against the edge's opening, and the flow map, the fitted law against
the measured points, one panel per edge."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ehss.config.flowtest import FlowTest  # noqa: E402
from ehss.hil.sim.plots import LPM, curve_style, footer_text  # noqa: E402

from . import edge_law  # noqa: E402
from .results import EdgeFit, Identification  # noqa: E402

MAX_LEVELS = 8        # drop levels drawn as curves; more distinct drops are grouped


def _levels(dp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The drop levels (Pa) and each point's level: the distinct drops (3 significant
    digits), or MAX_LEVELS groups of equal size when there are more."""
    rounded = np.array([float(f"{v:.3g}") for v in dp])
    levels = np.unique(rounded)
    if len(levels) > MAX_LEVELS:
        edges = np.quantile(dp, np.linspace(0, 1, MAX_LEVELS + 1))
        idx = np.clip(np.searchsorted(edges, dp, side="right") - 1, 0, MAX_LEVELS - 1)
        levels = np.array([np.median(dp[idx == i]) if np.any(idx == i) else edges[i]
                           for i in range(MAX_LEVELS)])
        return levels, idx
    return levels, np.searchsorted(levels, rounded)


def _panels(ident: Identification, height: float) -> tuple[Figure, list]:
    n = len(ident.edges)
    fig, axs = plt.subplots(n, 1, figsize=(9, height * n), layout="constrained", squeeze=False)
    fig.text(0.0, 0.0, footer_text(ident.config), fontsize=7, color="0.35", ha="left",
             va="top")
    return fig, list(axs[:, 0])


def _legend(ax: object) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,  # type: ignore[attr-defined]
              fontsize=7)
    ax.grid(True, alpha=0.3)  # type: ignore[attr-defined]


def _z(fit: EdgeFit) -> np.ndarray:
    e = fit.estimates
    return edge_law.to_z(e["C_dt"].value, e["R_c"].value, e["underlap"].value,
                         e["leakage"].value)


def residual_figure(ident: Identification, test: FlowTest) -> Figure:
    fig, axs = _panels(ident, 3.2)
    for ax, (edge, fit) in zip(axs, ident.edges.items()):
        opening = edge_law.opening(fit.data, fit.estimates["underlap"].value)
        levels, idx = _levels(fit.data.dp)
        for g, dp in enumerate(levels):
            sel = (idx == g) & ~fit.outliers
            ax.plot(opening[sel] * 100, fit.residuals[sel] * 100, "o", ms=3,
                    color=curve_style(g, False)["color"], label=f"{dp / 1e6:.3g} MPa")
        if fit.outliers.any():
            ax.plot(opening[fit.outliers] * 100, fit.residuals[fit.outliers] * 100, "x",
                    color="k", ms=7, label=f"outliers ({int(fit.outliers.sum())})")
        ax.axhspan(-300 * fit.sigma, 300 * fit.sigma, color="g", alpha=0.08,
                   label=f"+-3 sigma ({fit.sigma * 100:.2g} %)")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set(ylabel="(fit - measured) / measured, %",
               title=f"{test.path.name}, edge {edge}: residuals (n {fit.n}, rms "
                     f"{fit.rms * 100:.2g} %)")
        _legend(ax)
    axs[-1].set(xlabel="fitted opening of the edge, % of x_max")
    return fig


def flow_map_figure(ident: Identification, test: FlowTest) -> Figure:
    fig, axs = _panels(ident, 3.6)
    for ax, (edge, fit) in zip(axs, ident.edges.items()):
        d, pts = fit.data, fit.points
        sign = edge_law.SPOOL_SIGN[edge]
        grid = np.linspace(float(pts.spool.min()), float(pts.spool.max()), 300)
        levels, idx = _levels(d.dp)
        z = _z(fit)
        for g, dp in enumerate(levels):
            sel = idx == g
            if not sel.any():
                continue
            style = curve_style(g, False)
            ax.plot(pts.spool[sel] * 100, pts.q_m3s[sel] * LPM, "o", ms=3,
                    color=style["color"], label=f"{dp / 1e6:.3g} MPa, measured")
            nu = float(np.median(d.nu[sel]))
            line = dataclasses.replace(d, s=sign * grid, dp=np.full_like(grid, dp),
                                       nu=np.full_like(grid, nu))
            ax.plot(grid * 100, edge_law.flow(line, z) * LPM, color=style["color"], lw=1.0,
                    label="fitted law (lines)" if g == 0 else "_nolegend_")
        ax.set(ylabel="flow, L/min", title=f"{test.path.name}, edge {edge}: fitted law "
               f"against the flow test")
        _legend(ax)
    axs[-1].set(xlabel="spool, % of x_max")
    return fig


def write_figures(ident: Identification, test: FlowTest, fitted: Path) -> list[Path]:
    """FITTED.residuals.png and FITTED.flowmap.png next to FITTED.toml; returns the paths."""
    out = []
    for suffix, build in ((".residuals.png", residual_figure), (".flowmap.png",
                                                                 flow_map_figure)):
        path = fitted.with_name(fitted.stem + suffix)
        tmp = path.with_name(f".{path.stem}.tmp.png")
        fig = build(ident, test)
        try:
            fig.savefig(tmp, dpi=110)
            tmp.replace(path)
        finally:
            plt.close(fig)
            tmp.unlink(missing_ok=True)
        out.append(path)
    return out
