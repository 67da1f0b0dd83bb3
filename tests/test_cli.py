"""The command line: help for every subcommand, clear errors with exit 2, generate/verify."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ehss.cli.main import COMMANDS

from .conftest import CONFIGS, ROOT


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ehss", *args], capture_output=True,
                          text=True, cwd=ROOT)


@pytest.mark.parametrize("cmd", list(COMMANDS))
def test_every_subcommand_has_help(cmd: str) -> None:
    r = _cli(cmd, "--help")
    assert r.returncode == 0 and f"ehss {cmd}" in r.stdout


@pytest.mark.parametrize("args,fragment", [
    (["frobnicate"], "invalid choice"),
    (["generate"], "CONFIG"),
    (["generate", str(CONFIGS["bench"]), "--bogus"], "unrecognized arguments"),
    (["verify", str(CONFIGS["bench"]), "--cc", "tcc"], "invalid choice"),
    (["verify", "does-not-exist.toml"], "cannot read config"),
])
def test_bad_arguments_exit_2_in_one_line(args: list[str], fragment: str) -> None:
    r = _cli(*args)
    assert r.returncode == 2
    assert fragment in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_no_command_prints_help_and_exits_2() -> None:
    r = _cli()
    assert r.returncode == 2 and "generate" in r.stdout


def test_generate_writes_the_files(tmp_path: Path) -> None:
    out = tmp_path / "gen"
    r = _cli("generate", str(CONFIGS["alt"]), "-o", str(out))
    assert r.returncode == 0, r.stderr
    names = {p.name for p in out.iterdir()}
    assert {"ehss_ctrl.c", "ehss_ctrl.h", "ehss_ctrl.st", "ehss_ctrl.xml", "manifest.json",
            "ehss.dbc"} <= names
    assert not any(n.startswith(".ehss-") for n in names)  # no temporary folder left behind
    assert json.loads((out / "manifest.json").read_text())["name"] == "alt-21mpa"


def test_generate_into_an_unwritable_place_is_a_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = _cli("generate", str(CONFIGS["bench"]), "-o", str(blocker / "gen"))
    assert r.returncode == 2 and "-o" in r.stderr and "Traceback" not in r.stderr


def test_verify_passes_and_prints_the_table() -> None:
    """With --st, the Structured Text's table follows the C's (docs/plc.md)."""
    r = _cli("verify", str(CONFIGS["bench"]), "--st")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "max |C - double|" in r.stdout and "PASS" in r.stdout
    assert "EHSS_LOOP = C" in r.stdout and "PLCopen XML read back" in r.stdout
    assert r.stdout.count("PASS") == 2


@pytest.mark.parametrize("cmd", [["sim", "dp-sweep", "--no-plots"],
                                 ["hil", "sine-heavy-load", "--bus", "virtual:cli-out",
                                  "--periods", "0.1", "--no-plots"],
                                 ["firmware", "--target", "cortex-m3"],
                                 ["demo"]])
@pytest.mark.parametrize("where", ["a file", "a place no folder can be made"])
def test_an_output_folder_that_cannot_be_written_is_one_line_before_anything_runs(
        tmp_path: Path, cmd: list[str], where: str) -> None:
    if where == "a file":
        out = tmp_path / "file"
        out.write_text("not a folder")
    else:
        out = Path("/proc/ehss-out")        # not even root can create a folder in /proc
    r = _cli(*cmd, "-o", str(out))
    assert r.returncode == 2, r.stdout[-500:] + r.stderr[-500:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"-o {out}" in lines[0] and "Traceback" not in r.stderr
    assert r.stdout == ""            # nothing ran
