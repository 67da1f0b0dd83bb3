"""Configs with more than one constant set, for the compensator's tests: the bench with two
different compensated edges, and the bench with a Walther oil and the oil-temperature schedule
(20..60 degC)."""

from __future__ import annotations

import re
from pathlib import Path

from ehss import config
from ehss.config.resources import example_config

PER_EDGE = """
[valve.pa]
c_dt = 0.66
r_c = 150.0

[valve.at]
c_dt = 0.58
r_c = 210.0
"""

WALTHER = """
[oil.viscosity]
law = "walther"
nu1_m2_s = 46e-6
t1_c = 40.0
nu2_m2_s = 6.8e-6
t2_c = 100.0
"""


def _bench_text() -> str:
    return Path(example_config()).read_text()


def write_config(tmp: Path, name: str, scheduled: bool, per_edge: bool) -> config.Config:
    """The bench config with the per-edge valve and/or the scheduled Walther oil."""
    text = _bench_text()
    if scheduled:
        text = re.sub(r"(?m)^nu_m2_s\s*=.*$", "", text, count=1)
        text = re.sub(r"(?m)^\[controller\]$", "[controller]\noil_temp_schedule = true\n"
                      "oil_temp_min_c = 20.0\noil_temp_max_c = 60.0", text, count=1)
        text += WALTHER
    if per_edge:
        text += PER_EDGE
    path = tmp / f"{name}.toml"
    path.write_text(text)
    return config.load(path)
