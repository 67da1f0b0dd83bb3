"""Input files that are not what they claim: a config or a flow table (``plant.flow_table``)
that is a device, a FIFO, a folder, too big, or another text file altogether. Each is refused
before it is read (nothing hangs, nothing fills the memory) in one line naming the key or the
file, exit 2; a flow-table error never quotes the file; ``config --check`` refuses a flow table
that is not there; ``sim`` with a bad flow table writes nothing."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from .conftest import EXAMPLES
from .hostile import run_child, run_main

SPECIAL = ["/dev/zero", "fifo", "folder", "sparse 200 MB"]


def _special(tmp_path: Path, kind: str, name: str) -> Path:
    p = tmp_path / name
    if kind == "/dev/zero":
        p.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "folder":
        p.mkdir()
    else:
        with open(p, "wb") as f:
            f.truncate(200 << 20)
    return p


@pytest.mark.parametrize("kind", SPECIAL)
@pytest.mark.parametrize("command", [["config", "--check"], ["generate"]])
def test_a_config_that_is_no_regular_file_or_too_big_is_refused_unread(
        kind: str, command: list[str], tmp_path: Path) -> None:
    cfg = _special(tmp_path, kind, "bench.toml")
    argv = [*command, str(cfg)] + (["-o", str(tmp_path / "gen")] if command == ["generate"]
                                   else [])
    line = run_child(argv, timeout_s=60).refused(2, str(cfg))
    assert ("regular file" in line) != (kind == "sparse 200 MB")
    assert not (tmp_path / "gen").exists()


def _table_config(tmp_path: Path, table: str) -> Path:
    text = (EXAMPLES / "flowtest-table.toml").read_text()
    cfg = tmp_path / "table.toml"
    cfg.write_text(text.replace('flow_table = "flowtest.csv"', f"flow_table = {table!r}"))
    assert f"flow_table = {table!r}" in cfg.read_text()
    return cfg


@pytest.mark.parametrize("kind", SPECIAL)
def test_a_flow_table_that_is_no_regular_file_or_too_big_is_refused_unread(
        kind: str, tmp_path: Path) -> None:
    table = _special(tmp_path, kind, "table.csv")
    cfg = _table_config(tmp_path, str(table))
    run_child(["config", "--check", str(cfg)], timeout_s=60).refused(2, "plant.flow_table",
                                                                     str(table))


def test_a_flow_table_of_another_file_names_the_key_and_quotes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin\n")
    cfg = _table_config(tmp_path, str(secret))
    line = run_main(capsys, ["config", "--check", str(cfg)]).refused(2, "plant.flow_table")
    line = line.replace(str(secret), "TABLE")
    assert "root" not in line and "daemon" not in line and "bash" not in line


def test_config_check_refuses_a_missing_flow_table(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _table_config(tmp_path, "nowhere.csv")
    run_main(capsys, ["config", "--check", str(cfg)]).refused(2, "plant.flow_table",
                                                              "nowhere.csv")


def test_sim_with_a_bad_flow_table_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("edge,spool,dp_pa,q_m3s\nPA,0.5,1e6,not-a-number\n")
    cfg = _table_config(tmp_path, str(bad))
    out = tmp_path / "a" / "out"
    run_main(capsys, ["sim", "sine-heavy-load", "--config", str(cfg), "-o", str(out)]
             ).refused(2, "plant.flow_table")
    assert not (tmp_path / "a").exists()
    shutil.rmtree(tmp_path, ignore_errors=True)
