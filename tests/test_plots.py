"""Plots that stay legible with many curves (issue 12): no two curves alike in colour and line
style, legends outside the axes, the bench and its config hash on every figure. Checked on the
matplotlib objects, not on pixels."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pytest
from matplotlib.colors import to_hex
from matplotlib.figure import Figure

from ehss.config import Config, config_sha256
from ehss.hil.sim import scenarios
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.plots import curve_style, figures, plot_records
from ehss.hil.sim.records import Record


@pytest.fixture(scope="module")
def flow_map(bench_cfg: Config) -> list[Record]:
    """The example bench's flow map, off and on, at three inputs (every drop: 12 curves)."""
    sc = scenarios.load("flow-map", bench_cfg.cylinder.stroke).with_(
        inputs=(-0.1, 0.05, 0.1), hold_s=0.3, measure_s=0.05)
    return [simulate(bench_cfg, sc, controller="fixed", compensator=c) for c in (False, True)]


@pytest.fixture(scope="module")
def sine(bench_cfg: Config) -> list[Record]:
    sc = scenarios.load("sine-heavy-load", bench_cfg.cylinder.stroke).with_(periods=0.2,
                                                                            settle_s=0.1)
    return [simulate(bench_cfg, sc, controller="fixed", compensator=c) for c in (False, True)]


def _check(fig: Figure, cfg: Config, min_curves: int) -> None:
    fig.canvas.draw()
    ax = fig.axes[0]
    looks = [(to_hex(ln.get_color()), str(ln.get_linestyle())) for ln in ax.get_lines()]
    assert len(looks) >= min_curves
    assert len(set(looks)) == len(looks), f"curves alike: {looks}"
    legend = ax.get_legend()
    assert legend is not None
    lb, ab = legend.get_window_extent(), ax.get_window_extent()
    assert lb.x0 >= ab.x1, "legend over the data"
    # the legend is inside the figure as drawn (constrained layout made room)
    assert lb.x1 <= fig.get_window_extent().x1 + 1
    texts = " ".join(t.get_text() for t in fig.texts)
    assert cfg.name in texts and config_sha256(cfg)[:8] in texts
    assert cfg.name in ax.get_title()


def test_flow_map_curves_are_distinct_legend_outside_footer(bench_cfg: Config,
                                                            flow_map: list[Record]) -> None:
    built = figures(flow_map)
    assert set(built) == {"flow.png", "cd.png", "flow_error.png"}
    for name, build in built.items():
        fig = build(bench_cfg, flow_map)
        try:
            # 6 drops x compensator off and on (+ the expected flow on flow.png)
            _check(fig, bench_cfg, 12)
        finally:
            plt.close(fig)


def test_sine_figures_too(bench_cfg: Config, sine: list[Record]) -> None:
    for build in figures(sine).values():
        fig = build(bench_cfg, sine)
        try:
            _check(fig, bench_cfg, 2)
        finally:
            plt.close(fig)


def test_styles_distinct_for_twenty_groups() -> None:
    looks = {(curve_style(g, c)["color"], curve_style(g, c)["linestyle"])
             for g in range(20) for c in (False, True)}
    assert len(looks) == 40
    # the colour says the group, the style the compensator
    assert curve_style(3, False)["color"] == curve_style(3, True)["color"]
    assert curve_style(3, False)["linestyle"] != curve_style(3, True)["linestyle"]


def test_plot_records_writes_pngs(bench_cfg: Config, flow_map: list[Record],
                                  tmp_path: Path) -> None:
    paths = plot_records(tmp_path, flow_map, bench_cfg)
    assert {p.name for p in paths} == {"flow.png", "cd.png", "flow_error.png"}
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
    assert plt.get_fignums() == []          # every figure closed
