"""The sweep's plots (matplotlib, Agg), in the house style of :mod:`ehss.hil.sim.plots`.

* ``error_bands_KEY.png`` for each varied numeric key: the 5-95 % band and the median of the
  max error after the start-up, without and with the compensator, against the key (the cases
  grouped by the key's value when it takes at most :data:`EXACT_MAX` values, a grid; else in
  :data:`BINS` bins of equal counts);
* ``error_ratio.png``: a histogram of the on/off ratio of that error (below 1: the compensator
  helped).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ehss.config import Config  # noqa: E402
from ehss.config.files import replaced  # noqa: E402
from ehss.hil.sim.plots import curve_style, footer_text  # noqa: E402

from .cases import MODES  # noqa: E402
from .spec import Vary  # noqa: E402
from .summary import error_ratio  # noqa: E402

EXACT_MAX = 12
BINS = 10


def _groups(x: np.ndarray) -> list[np.ndarray]:
    """Masks of the cases per group of x (its values, or bins of equal counts)."""
    values = np.unique(x)
    if values.size <= EXACT_MAX:
        return [x == v for v in values]
    edges = np.quantile(x, np.linspace(0.0, 1.0, BINS + 1))
    idx = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, BINS - 1)
    return [idx == i for i in range(BINS) if np.any(idx == i)]


def _figure(cfg: Config) -> tuple[Any, Any]:
    fig, ax = plt.subplots(figsize=(8, 4), layout="constrained")
    fig.text(0.0, 0.0, footer_text(cfg), fontsize=7, color="0.35", ha="left", va="top")
    return fig, ax


def _legend(ax: Any) -> None:
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7)
    ax.grid(True, alpha=0.3)


def band_figure(cfg: Config, title: str, rows: Sequence[dict[str, Any]], key: str) -> Any:
    fig, ax = _figure(cfg)
    for mode in MODES:
        x = np.array([r[key] for r in rows], dtype=np.float64)
        y = np.array([r[f"err_max_mm_{mode}"] for r in rows], dtype=np.float64)
        ok = np.isfinite(x) & np.isfinite(y)
        x, y = x[ok], y[ok]
        if not x.size:
            continue
        groups = _groups(x)
        xs = np.array([np.median(x[g]) for g in groups])
        p5, p50, p95 = (np.array([np.percentile(y[g], p) for g in groups]) for p in (5, 50, 95))
        style = curve_style(0, mode == "on")
        ax.fill_between(xs, p5, p95, color=style["color"], alpha=0.15 if mode == "off" else 0.3,
                        label=f"compensator {mode}: 5-95 %")
        ax.plot(xs, p50, marker="o", ms=3, label=f"compensator {mode}: median", **style)
    ax.set(xlabel=key, ylabel="max |error| after the start-up, mm",
           title=f"{title}: error against {key}")
    _legend(ax)
    return fig


def ratio_figure(cfg: Config, title: str, rows: Sequence[dict[str, Any]]) -> Any:
    fig, ax = _figure(cfg)
    ratio = error_ratio(rows)
    if ratio.size:
        ax.hist(ratio, bins=min(50, max(5, ratio.size // 5)), color=curve_style(0, True)["color"])
    ax.axvline(1.0, color="k", lw=1.0, label="no change")
    ax.set(xlabel="max error on / off (below 1: the compensator helped)", ylabel="cases",
           title=f"{title}: compensator on/off error ratio ({ratio.size} cases)")
    _legend(ax)
    return fig


def _band_name(v: Vary) -> str:
    return f"error_bands_{re.sub(r'[^A-Za-z0-9_]', '_', v.key)}.png"


def plot_names(varies: Sequence[Vary]) -> list[str]:
    """The files :func:`plot_sweep` writes for a sweep varying ``varies``."""
    return [*(_band_name(v) for v in varies if v.numeric), "error_ratio.png"]


def plot_sweep(out: Path, cfg: Config, title: str, rows: Sequence[dict[str, Any]],
               varies: Sequence[Vary]) -> list[Path]:
    """Write the plots into ``out`` (:func:`plot_names`), each whole (a temporary name, then a
    rename); their paths."""
    made = [(_band_name(v), band_figure(cfg, title, rows, v.key)) for v in varies if v.numeric]
    made.append(("error_ratio.png", ratio_figure(cfg, title, rows)))
    paths = []
    for name, fig in made:
        try:
            with replaced(out / name) as tmp:
                fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
        finally:
            plt.close(fig)
        paths.append(out / name)
    return paths
