"""Input files that are not what they claim: a config or a flow table (``plant.flow_table``)
that is a device, a FIFO, a folder, too big, or another text file altogether. Each is refused
before it is read (nothing hangs, nothing fills the memory) in one line naming the key or the
file, exit 2; a flow-table error never quotes the file; ``config --check`` refuses a flow table
that is not there; ``sim`` with a bad flow table writes nothing; a scenario that asks for more
simulated time or points than the bounds is refused before anything runs."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from .conftest import EXAMPLES
from ehss.cli.main import main

from .hostile import Outcome, run_child, run_main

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
    assert ("allowed: a regular file" in line if kind != "sparse 200 MB"
            else "allowed: at most 1 MiB" in line), line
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


@pytest.mark.parametrize("argv,fragment", [
    (["sim", "SCENARIO"], "a run of 5001 simulated seconds; allowed: at most 1000 s"),
    (["hil", "sine-heavy-load", "--periods", "1000"],
     "--periods: got 1000; allowed: at most 499.5 periods of sine-heavy-load (a period 2 s, "
     "after 1 s of settling): a run is at most 1000 simulated seconds"),
    (["hil", "sine-heavy-load", "--periods", "499.6"], "--periods: got 499.6; allowed: at most "
                                                       "499.5 periods"),
    (["sim", "STEADY"], "40000 points; allowed: at most 10000"),
])
def test_scenario_work_is_bounded_before_anything_runs(
        argv: list[str], fragment: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    long_sine = tmp_path / "long.toml"
    long_sine.write_text('kind = "sine"\namplitude_m = 5e-3\nfrequency_hz = 1.0\n'
                         "center_m = 0.1\nperiods = 5000\n")
    steady = tmp_path / "steady.toml"
    inputs, dps = ", ".join(["0.05"] * 200), ", ".join(["1e6"] * 200)
    steady.write_text(f'kind = "steady"\ncenter_m = 0.1\ninputs = [{inputs}]\n'
                      f"dps_pa = [{dps}]\n")
    argv = [{"SCENARIO": str(long_sine), "STEADY": str(steady)}.get(a, a) for a in argv]
    out = tmp_path / "out"
    run_main(capsys, [*argv, "-o", str(out)]).refused(2, fragment)
    assert not out.exists()


@pytest.mark.parametrize("argv", [
    ["generate", str(EXAMPLES / "bench.toml")],
    ["sim", "sine-heavy-load", "--no-plots"],
    ["hil", "sine-heavy-load", "--periods", "0.1", "--bus", "virtual:foreign-folder"],
    ["firmware", "--target", "cortex-m3"],
    ["bench", "--only", "plant"],
    ["faults", "--kind", "bad-crc", "--node", "python", "--bus", "virtual:foreign-faults"],
    ["demo"],
])
def test_a_folder_of_the_users_files_is_not_written_into_without_force(
        argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "config.toml").write_text("the user's config")
    run_main(capsys, [*argv, "-o", str(tmp_path)]).refused(
        2, f"-o {tmp_path}: holds config.toml", "no provenance.json", "--force")
    assert [p.name for p in tmp_path.iterdir()] == ["config.toml"]
    assert (tmp_path / "config.toml").read_text() == "the user's config"


@pytest.mark.parametrize("argv,fragment", [
    (["hil", "flow-map"], "steady flow maps have no position loop"),
    (["hil", "sine-heavy-load", "--inject", "controller-death@99999999"], "--inject"),
    (["tune", "BAD"], "not valid TOML"),
    (["report", "BAD"], "not valid TOML"),
    (["faults", "--kind", "sync-lost"], "--kind: got 'sync-lost' with can.profile = \"ehss\""),
])
def test_a_refused_command_creates_no_output_folder(
        argv: list[str], fragment: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    out = tmp_path / "a" / "b" / ("out.toml" if argv[0] == "tune" else
                                  "r.html" if argv[0] == "report" else "out")
    argv = [str(bad) if a == "BAD" else a for a in argv]
    code = main([*argv, "-o", str(out), *(["--bus", "virtual:no-folder"]
                                          if argv[0] == "hil" else [])])   # hil: main thread
    Outcome(code, "", capsys.readouterr().err).refused(2, fragment)
    assert [p.name for p in tmp_path.iterdir()] == ["bad.toml"]


def test_report_of_a_config_refuses_an_existing_page_before_it_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    page = tmp_path / "r.html"
    page.write_text("the old page")
    run_main(capsys, ["report", str(EXAMPLES / "bench.toml"), "-o", str(page)]).refused(
        2, f"-o {page}: exists", "--force")
    assert page.read_text() == "the old page"


def _lattice(blank: str) -> str:
    """A flow test of 2 x 2 points per edge (16 points), ``blank`` after each row."""
    rows = [f"{e},{s},{dp},{q}" for e in ("PA", "AT", "PB", "BT")
            for s, dp, q in ((0.2, 1e6, 1e-5), (0.2, 4e6, 2e-5), (0.8, 1e6, 4e-5),
                             (0.8, 4e6, 8e-5))]
    return "edge,spool,dp_pa,q_m3s\n" + "".join(r + "\n" + blank for r in rows)


def test_a_flow_table_is_limited_by_its_points_as_it_is_parsed_not_by_its_lines(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from ehss.config import flowtest

    monkeypatch.setattr(flowtest, "MAX_ROWS", 16)
    spaced = tmp_path / "spaced.csv"
    spaced.write_text(_lattice("\n" * 3))      # 16 points on 65 lines: within the limit
    assert run_main(capsys, ["config", "--check", str(_table_config(tmp_path, str(spaced)))]
                    ).code == 0
    more = tmp_path / "more.csv"
    more.write_text(_lattice("") + "PA,0.5,2e6,3e-5\nPA,0.5,3e6,3e-5\n")
    run_main(capsys, ["config", "--check", str(_table_config(tmp_path, str(more)))]).refused(
        2, f"plant.flow_table: {more}: line 18", "more than 16 points; allowed: at most 16")


def test_bench_writes_into_its_own_earlier_folder_and_over_the_users_files_only_with_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from ehss.bench.result import Result
    from ehss.cli import cmd_bench

    monkeypatch.setitem(cmd_bench.BENCHES, "plant", lambda cfg, path: Result({"n": 1}))
    argv = ["bench", "--only", "plant", "-o", str(tmp_path)]
    (tmp_path / "bench.json").write_text("the user's numbers")
    run_main(capsys, argv).refused(2, f"-o {tmp_path}: holds bench.json", "--force")
    assert (tmp_path / "bench.json").read_text() == "the user's numbers"
    assert run_main(capsys, [*argv, "--force"]).code == 0
    assert run_main(capsys, argv).code == 0          # its own folder (provenance.json)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["bench.json", "bench.txt", "config.toml", "provenance.json"]
    assert '"n": 1' in (tmp_path / "bench.json").read_text()


def test_faults_writes_over_the_users_campaign_only_with_force_and_reuses_its_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["faults", "--kind", "bad-crc", "--node", "python", "-o", str(tmp_path)]
    (tmp_path / "campaign.csv").write_text("the user's table")
    run_main(capsys, argv).refused(2, f"-o {tmp_path}: holds campaign.csv", "--force")
    assert (tmp_path / "campaign.csv").read_text() == "the user's table"
    assert main([*argv, "--force"]) == 0
    assert (tmp_path / "campaign.csv").read_text().startswith("kind,node,")
    prov = (tmp_path / "provenance.json").read_text()
    assert "campaign.json" in prov and "bad-crc/python/run.csv" in prov
    assert main(argv) == 0                            # its own folder now
    capsys.readouterr()
