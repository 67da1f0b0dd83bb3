"""The generated C under UBSan and ASan (-fno-wrapv, no recovery), in a child process so that
a sanitizer report ends the run visibly instead of being swallowed by output capture: both
arithmetic paths, the host's own and the ARMv6-M one forced (EHSS_NARROW_ARITH 1); and the
CANopen device (firmware/core co_*.c, ehss_cia408.c over the generated object dictionary)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ehss.codegen.build import sanitizer_env

from .conftest import CONFIGS, ROOT


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("path", ["wide", "narrow"])
def test_sanitized_build_equals_golden(name: str, cc: str, path: str) -> None:
    r = subprocess.run([sys.executable, "-m", "tests.san_check", str(CONFIGS[name]), cc,
                        "1000000", path], cwd=ROOT, env=sanitizer_env(cc), capture_output=True,
                       text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{path} path" in r.stdout and "0 mismatches" in r.stdout
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_sanitized_canopen_device_sends_what_the_plain_build_sends(cc: str) -> None:
    """The CANopen device (tests/san_canopen.py): SDO to every entry, aborts, SYNC periods, a
    fault with its EMCY and the reset (its EMCY held for the inhibit time, then sent), under
    UBSan and ASan."""
    r = subprocess.run([sys.executable, "-m", "tests.san_canopen",
                        str(ROOT / "examples" / "bench-cia408.toml"), cc], cwd=ROOT,
                       env=sanitizer_env(cc), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 mismatches" in r.stdout and "0 EMCY" not in r.stdout
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr
