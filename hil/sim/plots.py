"""PNG plots that mirror the paper's figures, with and without the compensator overlaid.

matplotlib with the Agg backend (no display). One function per figure builds it
(:func:`figures` lists them for the recorded runs, :class:`ehss.hil.sim.records.Record`);
:func:`plot_records` writes them and returns the paths:

* steady runs: flow against input per dp (Fig. 3), C_d against input (Fig. 4), compensated
  against expected flow (Fig. 5) and its % error (Fig. 6), and for a single input the flow,
  command and drop against dp (Figs. 7-9);
* sine runs: reference and actual position (Figs. 9/12), the error (Figs. 10/13) and both
  chamber pressures (Figs. 8/11).

Legibility with many curves: a curve's colour says its group (a valve drop, a chamber), its
line style whether the compensator was on (solid off, dashed on); past ten groups the colours
come round again with another pair of styles (:data:`STYLES`), so up to 20 groups (40 curves)
no two curves look alike. Legends sit right of the axes, outside the data. Each title names the
bench, and a footer gives the bench and the short hash of its config (the ``config_id`` of
the generated C).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from cycler import cycler  # noqa: E402
from matplotlib.colors import TABLEAU_COLORS  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ehss.config import Config, config_sha256  # noqa: E402

from .records import Record  # noqa: E402

LPM = 6e4  # m^3/s -> L/min
# (off, on) line styles by round of the colour cycle; a group's colour and round from its index
STYLES = cycler(styles=[("-", "--"), ("-.", ":")]) * cycler(color=list(TABLEAU_COLORS.values()))
_STYLES = list(STYLES)


def curve_style(group: int, compensator: bool) -> dict[str, Any]:
    """Colour and line style of group ``group``'s curve with the compensator on or off."""
    s = _STYLES[group % len(_STYLES)]
    return {"color": s["color"], "linestyle": s["styles"][1 if compensator else 0]}


def footer_text(cfg: Config) -> str:
    """The bench and the short hash of its config (the generated C's ``config_id``)."""
    return f"bench {cfg.name}, config sha256 {config_sha256(cfg)[:8]}"


def _label(r: Record) -> str:
    return f"compensator {'on' if r.compensator else 'off'} ({r.controller})"


def _onoff(r: Record) -> str:
    return "on" if r.compensator else "off"


def _figure(cfg: Config, figsize: tuple[float, float], nrows: int = 1,
            sharex: bool = False) -> tuple[Figure, Any]:
    fig, axs = plt.subplots(nrows, 1, figsize=figsize, sharex=sharex, layout="constrained")
    fig.text(0.0, 0.0, footer_text(cfg), fontsize=7, color="0.35", ha="left", va="top")
    return fig, axs


def _legend(ax: Any, **kw: Any) -> None:
    """The legend to the right of the axes, outside the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7,
              **kw)
    ax.grid(True, alpha=0.3)


def _title(cfg: Config, r: Record, what: str) -> str:
    return f"{cfg.name}, {r.scenario.name}: {what}"


def position_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _figure(cfg, (9, 4))
    c0 = records[0].columns
    ax.plot(c0["t_s"], c0["ref_m"] * 1e3, "k-", lw=1.0, label="reference")
    for r in records:
        ax.plot(r.columns["t_s"], r.columns["pos_m"] * 1e3, label=_label(r),
                **curve_style(1, r.compensator))
    ax.set(xlabel="t, s", ylabel="position, mm",
           title=_title(cfg, records[0], "displacement (Figs. 9, 12)"))
    _legend(ax)
    return fig


def error_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _figure(cfg, (9, 4))
    for r in records:
        ax.plot(r.columns["t_s"], r.columns["err_m"] * 1e3,
                label=f"{_label(r)}, max " + ("-" if r.summary["max_abs_error_mm"] is None
                                              else f"{r.summary['max_abs_error_mm']:.2f} mm"),
                **curve_style(3, r.compensator))
    ax.set(xlabel="t, s", ylabel="error r - y, mm",
           title=_title(cfg, records[0], "position error (Figs. 10, 13)"))
    _legend(ax)
    return fig


def pressures_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _figure(cfg, (9, 4))
    for r in records:
        for g, (key, name) in enumerate((("p1_pa", "P_1"), ("p2_pa", "P_2"))):
            ax.plot(r.columns["t_s"], r.columns[key] / 1e6, label=f"{name}, {_label(r)}",
                    **curve_style(g, r.compensator))
    ax.set(xlabel="t, s", ylabel="pressure, MPa",
           title=_title(cfg, records[0], "chamber pressures (Figs. 8, 11)"))
    _legend(ax)
    return fig


def _dps(records: Sequence[Record]) -> list[float]:
    """The valve drops of the runs, in order: a drop's index is its colour in every figure."""
    return sorted({dp for r in records for dp in r.columns["dp_target_pa"].tolist()})


def _per_dp(cfg: Config, records: Sequence[Record], col: str, scale: float, ylabel: str,
            what: str) -> tuple[Figure, Any]:
    """``col`` against the input, a curve for each drop and compensator setting."""
    fig, ax = _figure(cfg, (9, 5))
    dps = _dps(records)
    for r in records:
        c = r.columns
        for g, dp in enumerate(dps):
            sel = c["dp_target_pa"] == dp
            if sel.any():
                ax.plot(c["u_demand"][sel] * 100, c[col][sel] * scale, marker=".",
                        label=f"{dp / 1e6:g} MPa, {_onoff(r)}", **curve_style(g, r.compensator))
    ax.set(xlabel="input, %", ylabel=ylabel, title=_title(cfg, records[0], what))
    return fig, ax


def flow_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _per_dp(cfg, records, "q_m3_s", LPM, "load flow, L/min",
                      "flow against input (Figs. 3, 5)")
    c = records[0].columns
    u = np.unique(c["u_demand"])
    ax.plot(u * 100, np.interp(u, c["u_demand"], c["q_expected_m3_s"]) * LPM, color="k",
            linestyle=(0, (1, 3)), lw=1.5, label="expected flow")
    _legend(ax, ncol=2)
    return fig


def cd_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _per_dp(cfg, records, "cd", 1.0, "C_d at the commanded opening",
                      "discharge coefficient (Fig. 4)")
    _legend(ax, ncol=2)
    return fig


def flow_error_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, ax = _per_dp(cfg, records, "err_pct", 1.0, "(Q - Q_exp) / Q_exp, %",
                      "error against the expected flow (Fig. 6)")
    ax.axhspan(-20, 20, color="g", alpha=0.08, label="+-20 %")
    ax.set(ylim=(-100, 100))
    _legend(ax, ncol=2)
    return fig


def dp_sweep_figure(cfg: Config, records: Sequence[Record]) -> Figure:
    fig, axs = _figure(cfg, (8, 8), nrows=3, sharex=True)
    for r in records:
        c = r.columns
        st = curve_style(0, r.compensator)
        axs[0].plot(c["dp_pa"] / 1e6, c["q_m3_s"] * LPM, marker="o", label=_label(r), **st)
        axs[1].plot(c["dp_pa"] / 1e6, c["u_cmd"] * 100, marker="o", **st)
        axs[2].plot(c["dp_target_pa"] / 1e6, c["dp_pa"] / 1e6, marker="o", **st)
    c = records[0].columns
    axs[0].axhline(c["q_expected_m3_s"][0] * LPM, color="k", lw=0.8, label="expected")
    axs[0].set(ylabel="load flow, L/min", title=_title(
        cfg, records[0], f"input {c['u_demand'][0] * 100:.0f} % (Figs. 7-9)"))
    axs[1].set(ylabel="valve command, %")
    axs[2].set(xlabel="valve drop, MPa", ylabel="measured drop, MPa")
    _legend(axs[0])
    for a in axs[1:]:
        a.grid(True, alpha=0.3)
    return fig


Builder = Callable[[Config, Sequence[Record]], Figure]


def figures(records: Sequence[Record]) -> dict[str, Builder]:
    """The figures of these runs: PNG file name -> the function that builds it."""
    if not records:
        return {}
    if records[0].scenario.kind == "sine":
        return {"position.png": position_figure, "error.png": error_figure,
                "pressures.png": pressures_figure}
    if len(set(records[0].columns["u_demand"].tolist())) == 1:
        return {"dp_sweep.png": dp_sweep_figure}
    return {"flow.png": flow_figure, "cd.png": cd_figure, "flow_error.png": flow_error_figure}


def plot_records(out: Path, records: Sequence[Record], cfg: Config) -> list[Path]:
    """Write the figures of ``records`` (of a run of ``cfg``) into ``out``; their paths."""
    paths = []
    for name, build in figures(records).items():
        fig = build(cfg, records)
        fig.savefig(out / name, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(out / name)
    return paths
