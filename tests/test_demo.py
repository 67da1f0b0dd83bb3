"""`make demo` runs end to end: generate, verify, the sine without CAN and over CAN."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from .conftest import CONFIGS, ROOT


def test_demo_runs_end_to_end(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "codegen.demo", str(CONFIGS["bench"])],
                       cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    out = r.stdout
    for step in ("1. ehss generate", "2. ehss verify", "3. ehss sim", "4. ehss hil"):
        assert step in out
    assert "result                               PASS" in out
    assert out.count("sine-heavy-load  o") == 2           # the sim table: off and on
    assert "paper max err" in out and "demo done" in out
