"""Helpers of the adversarial tests (tests/test_hostile_*.py): a command run in this process or
in a child with a time limit, and the check that a refusal is one line, the right exit code and
no traceback."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from ehss.cli.main import main

from .conftest import ROOT


@dataclass
class Outcome:
    code: int
    out: str
    err: str

    def refused(self, code: int = 2, *fragments: str) -> str:
        """The command was refused: exit ``code``, one line on stderr, no traceback, every
        fragment in that line. Returns the line."""
        lines = self.err.strip().splitlines()
        assert self.code == code, (self.code, self.err[-2000:])
        assert "Traceback" not in self.err, self.err[-2000:]
        assert len(lines) == 1, self.err[-2000:]
        for f in fragments:
            assert f in lines[0], (f, lines[0])
        return lines[0]


def run_main(capsys: pytest.CaptureFixture[str], argv: list[str], *,
             timeout_s: float = 120.0) -> Outcome:
    """``ehss ARGV`` in this process (in a thread, so that a hang fails the test instead of
    hanging it); an exception escaping main is a failure of the test."""
    result: dict[str, Any] = {}

    def target() -> None:
        try:
            result["code"] = main(list(argv))
        except BaseException as e:   # noqa: BLE001 - handed to the test
            result["error"] = e

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(timeout_s)
    assert not th.is_alive(), f"ehss {' '.join(argv)} still running after {timeout_s:g} s"
    cap = capsys.readouterr()
    if "error" in result:
        e = result["error"]
        raise AssertionError(f"ehss {' '.join(argv)} raised {type(e).__name__}: {e}"[:2000])
    return Outcome(result["code"], cap.out, cap.err)


def run_child(argv: list[str], *, timeout_s: float = 120.0, env: dict[str, str] | None = None,
              cwd: Path | None = None) -> Outcome:
    """``python -m ehss ARGV`` in a child process (for what could hang or crash a process);
    a child still running after ``timeout_s`` is killed and fails the test."""
    full_env = {**os.environ, **(env or {})}
    try:
        r = subprocess.run([sys.executable, "-m", "ehss", *argv], capture_output=True,
                           text=True, timeout=timeout_s, env=full_env, cwd=cwd or ROOT)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"ehss {' '.join(argv)} still running after {timeout_s:g} s"
                             ) from None
    return Outcome(r.returncode, r.stdout, r.stderr)


def tree(folder: Path) -> list[str]:
    """Every path under ``folder`` (relative), sorted: what a command left behind."""
    if not folder.exists():
        return []
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*"))
