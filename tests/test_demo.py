"""`make demo` runs end to end: generate, verify, the sine without CAN and over CAN."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from ehss.cli import demo
from ehss.config import Config
from ehss.config.tables import plain
from ehss.hil.sim import scenarios

from .conftest import CONFIGS


def test_demo_runs_end_to_end(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "ehss", "demo", "--config", str(CONFIGS["bench"]),
                        "-o", str(tmp_path / "demo")],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    out = r.stdout
    for step in ("1. ehss generate", "2. ehss verify", "3. ehss sim", "4. ehss hil"):
        assert step in out
    assert re.search(r"^result +PASS$", out, re.M)
    # the sim and the HIL tables: a row off and a row on each, the paper's number beside
    assert len(re.findall(r"^off +\d", out, re.M)) == 2 and len(re.findall(r"^on +\d", out,
                                                                              re.M)) == 2
    assert "paper max err mm" in out and "demo done" in out
    for sub in ("", "gen", "sim", "sim/comp-on", "hil", "hil/comp-off"):
        assert (tmp_path / "demo" / sub / "provenance.json").is_file(), sub


def test_sim_table(bench_cfg: Config, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    short = scenarios.load("sine-heavy-load").with_(periods=1.0)
    monkeypatch.setattr(demo, "load_scenario", lambda name, stroke=None: short)
    view, summaries, plots = demo.sim_step(bench_cfg, tmp_path)
    table = plain(view)
    assert "0.8" in table and "0.4" in table  # the paper's numbers beside ours
    assert str(tmp_path / "error.png") in table and str(tmp_path / "error.png") in plots
    assert [s["compensator"] for s in summaries] == [False, True]
    assert (tmp_path / "comp-on" / "summary.json").exists()
