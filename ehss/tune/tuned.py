"""TUNED.toml: the input config with the chosen ``controller.k_p_per_m``.

The file begins with comments naming the rule, the hydraulics it used and the chosen gain's
figures, and is written whole (a temporary file, then one rename); paths in the config (a
flow table) are written absolute, so they still resolve from wherever TUNED.toml lies.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import tomli_w

from ehss import __version__
from ehss.config import Config, input_path, to_dict
from ehss.config.files import make_folder, write_text

from .check import Candidate, with_gain
from .hydraulics import Hydraulics


def tuned_config(cfg: Config, k_p: float) -> Config:
    """cfg with the gain, its flow table (if any) as an absolute path."""
    out = with_gain(cfg, k_p)
    if out.plant.flow_table:
        out = out.replace(plant=dataclasses.replace(
            out.plant, flow_table=str(input_path(cfg, out.plant.flow_table).resolve())))
    return out


def tuned_text(cfg: Config, h: Hydraulics, c: Candidate) -> str:
    """The text of TUNED.toml."""
    s = c.step
    head = (f"# tuned by ehss {__version__} (ehss tune; docs/tune.md): controller.k_p_per_m = "
            f"{c.k_p:g} 1/m, K_v = {c.k_v:.4g} 1/s\n"
            f"# rule K_v <= w_0 / 3, w_0 = min(w_h = {h.w_h:.4g} rad/s at y = "
            f"{h.y_worst_m:.4g} m, w_v = {h.w_v:.4g} rad/s); margin to the rule "
            f"{c.rule_margin:.3g}\n"
            f"# step at the worst position: overshoot {s['overshoot_pct']:.3g} %, settling "
            f"{s['settling_time_s']:.3g} s (2 % band)\n")
    return head + tomli_w.dumps(to_dict(tuned_config(cfg, c.k_p)))


def write_tuned(path: Path, cfg: Config, h: Hydraulics, c: Candidate) -> Path:
    """Write TUNED.toml whole (its folder made if missing; a failed write is an IOFailure
    naming it, nothing left behind); returns its path."""
    make_folder(path.parent)
    return write_text(path, tuned_text(cfg, h, c))
