"""Outputs on a full disk and where a file's path is a folder: one line naming the file, exit 1,
no temporary file left, and either the previous state or an output marked incomplete.

The full disk is a small tmpfs mounted in a mount namespace of the command's own
(:mod:`tests.full_disk`), so nothing of it outlives the command on the host."""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path

import pytest

from ehss import config
from ehss.cli.main import main
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.sweep.runner import Sweep

from .conftest import CONFIGS, EXAMPLES
from .full_disk import run_on_full_disk
from .hostile import Outcome, run_main


def _no_temporaries(left: list[str]) -> None:
    temps = [p for p in left if ".tmp" in p or Path(p).name.startswith(".")]
    assert temps == [], f"temporary files left behind: {temps}"


def _outcome(doc: dict[str, object]) -> Outcome:
    assert isinstance(doc["code"], int), doc["code"]
    return Outcome(doc["code"], "", str(doc["err"]))


@pytest.mark.parametrize("free", [0, 24_000])
def test_generate_on_a_full_disk_is_one_line_exit_1_and_leaves_nothing(
        free: int, tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, free, ["generate", str(CONFIGS["bench"]), "-o",
                                        str(disk / "gen")])
    _outcome(doc).refused(1, str(disk / "gen"), "No space left on device")
    _no_temporaries(doc["left"])
    assert [p for p in doc["left"] if p.startswith("gen/")] == []


def test_init_on_a_full_disk_is_one_line_exit_1_and_leaves_nothing(tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, 0, ["init", str(disk / "bench")])
    _outcome(doc).refused(1, "No space left on device")
    _no_temporaries(doc["left"])
    assert [p for p in doc["left"] if p.startswith("bench/")] == []


def test_report_on_a_full_disk_is_one_line_exit_1_and_leaves_nothing(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"scenario": "x", "compensator": True}))
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, 0, ["report", str(run), "-o", str(disk / "r.html")])
    _outcome(doc).refused(1, str(disk / "r.html"), "No space left on device")
    _no_temporaries(doc["left"])
    assert doc["left"] == []


def test_a_sweep_on_a_full_disk_says_how_far_it_got_and_is_marked_incomplete(
        short_sine_file: Path, tmp_path: Path) -> None:
    scenario = short_sine_file
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, 12_000, [
        "sweep", str(scenario), "--config", str(CONFIGS["bench"]),
        "--vary", "scenario.relief_extend_pa=uniform(2e6,3.5e6)", "-n", "40",
        "--workers", "1", "--no-plots", "-o", str(disk / "sweep")])
    line = _outcome(doc).refused(1, "No space left on device", "of 40 cases",
                                 "--resume")
    assert "sweep" in line
    _no_temporaries(doc["left"])
    sweep_json = json.loads(doc["json"]["sweep/sweep.json"])
    assert sweep_json["complete"] is False and sweep_json["reason"]


def test_sim_on_a_full_disk_is_one_line_exit_1_and_leaves_no_temporary(tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, 20_000, ["sim", "sine-heavy-load", "--no-plots", "-o",
                                          str(disk / "sim")])
    _outcome(doc).refused(1, "No space left on device", str(disk / "sim"))
    _no_temporaries(doc["left"])


def test_a_generated_file_whose_path_is_a_folder_is_one_line_exit_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "gen"
    (out / "ehss_ctrl.c").mkdir(parents=True)
    run_main(capsys, ["generate", str(CONFIGS["bench"]), "-o", str(out)]).refused(
        2, "holds ehss_ctrl.c", "--force")        # no output folder of ehss: refused unwritten
    run_main(capsys, ["generate", str(CONFIGS["bench"]), "-o", str(out), "--force"]).refused(
        1, "ehss_ctrl.c")
    assert sorted(p.name for p in out.iterdir()) == ["ehss_ctrl.c"]


def test_a_sweep_table_whose_path_is_a_folder_is_one_line_exit_1_and_marked_incomplete(
        short_sine_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = short_sine_file
    cfg = config.load(CONFIGS["bench"])
    sc = load_scenario(str(scenario), cfg.cylinder.stroke)
    out = tmp_path / "sweep"
    out.mkdir()
    sweep = Sweep.plan(cfg, sc, ["scenario.relief_extend_pa=uniform(2e6,3.5e6)"], 2, 1)
    sweep.start(out, ["ehss", "sweep"], resume=False)
    sweep.run(out, local=True)
    (out / "cases.csv").mkdir()
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        run_main(capsys, ["sweep", str(scenario), "--config", str(CONFIGS["bench"]),
                          "--vary", "scenario.relief_extend_pa=uniform(2e6,3.5e6)", "-n", "2",
                          "--seed", "1", "--no-plots", "--scheduler", cluster.scheduler_address,
                          "-o", str(out), "--resume"]).refused(1, "cases.csv")
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["complete"] is False and "cases.csv" in doc["reason"]
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    shutil.rmtree(out)


def _summaries(folder: Path) -> dict[str, dict[str, object]]:
    return {p.relative_to(folder).as_posix(): json.loads(p.read_text())
            for p in sorted(folder.rglob("summary.json"))}


def _eio(monkeypatch: pytest.MonkeyPatch, name: str, times: int | None = None) -> None:
    """Make the atomic writer's flush of a file called ``name`` fail with EIO (``times``
    times, None: always)."""
    real = os.fsync
    left = [times]

    def fsync(fd: int) -> None:
        target = os.readlink(f"/proc/self/fd/{fd}")
        if Path(target).name.startswith(f".{name}.") and left[0] != 0:
            left[0] = None if left[0] is None else left[0] - 1
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real(fd)
    monkeypatch.setattr(os, "fsync", fsync)


def test_sim_failing_on_its_second_file_leaves_the_run_marked_incomplete(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    _eio(monkeypatch, "summary.json", times=1)
    out = tmp_path / "sim"
    run_main(capsys, ["sim", "sine-heavy-load", "--no-plots", "-o", str(out)]).refused(
        1, str(out / "comp-off" / "summary.json"), "Input/output error")
    docs = _summaries(out)
    assert sorted(docs) == ["comp-off/summary.json", "summary.json"]
    for doc in docs.values():
        assert doc["complete"] is False and "comp-off/summary.json" in str(doc["reason"])
    _no_temporaries([p.name for p in out.rglob("*")])


def test_sim_that_cannot_write_even_the_marker_leaves_no_run_that_looks_whole(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    _eio(monkeypatch, "summary.json")
    out = tmp_path / "sim"
    run_main(capsys, ["sim", "sine-heavy-load", "--no-plots", "-o", str(out)]).refused(
        1, "summary.json", "Input/output error")
    assert [p.name for p in out.rglob("*") if p.is_file()] == []


def test_sim_on_a_full_disk_leaves_only_runs_marked_incomplete(tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, 20_000, ["sim", "sine-heavy-load", "--no-plots", "-o",
                                          str(disk / "sim")])
    _outcome(doc).refused(1, "No space left on device", str(disk / "sim"))
    assert "sim/comp-off/run.csv" not in doc["left"]
    assert doc["json"], doc["left"]
    for text in doc["json"].values():
        assert json.loads(text)["complete"] is False


@pytest.mark.parametrize("there", [False, True])
def test_sim_that_could_write_nothing_leaves_no_folder_it_made(there: bool,
                                                               tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    out = disk / "a" / "sim"
    doc = run_on_full_disk(disk, 0, ["sim", "sine-heavy-load", "--no-plots", "-o", str(out)],
                           setup=f"mkdir {disk / 'a'}" if there else "")
    _outcome(doc).refused(1, "No space left on device", str(out / "comp-off" / "run.csv"))
    assert doc["left"] == (["a"] if there else [])     # a folder that was there stays


HIL = ["hil", "sine-heavy-load", "--periods", "0.3", "--compensator", "on", "--no-plots"]


@pytest.mark.parametrize("free", [0, 40_000])
def test_hil_whose_can_log_fills_the_disk_is_one_line_and_marked_incomplete_or_nothing(
        free: int, tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, free, [*HIL, "--bus", f"virtual:full-{free}", "-o",
                                        str(disk / "hil")])
    _outcome(doc).refused(1, str(disk / "hil" / "can.log"), "No space left on device")
    _no_temporaries(doc["left"])
    assert "hil/can.log" not in doc["left"]           # torn: removed
    summaries = {k: json.loads(v) for k, v in doc["json"].items() if k.endswith("summary.json")}
    for summary in summaries.values():
        assert summary["complete"] is False and "can.log" in summary["reason"]
        # the failure ended the run: the periods after it were never run
        assert summary["steps"] < summary["periods_expected"], summary
    if free:
        assert "hil/summary.json" in summaries, doc["left"]
    else:
        assert doc["left"] == []                      # nor the empty folder


def test_hil_of_two_runs_that_could_write_nothing_leaves_no_folder(tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    argv = [*HIL, "--bus", "virtual:full-both", "-o", str(disk / "hil")]
    doc = run_on_full_disk(disk, 0, [*argv[:5], "both", *argv[6:]])
    _outcome(doc).refused(1, str(disk / "hil" / "comp-off" / "can.log"),
                          "No space left on device")
    assert doc["left"] == []


# the frames logged before the EIO: past the settling (1000 periods of 4 frames; of the
# CANopen run's 6: RPDO1..3, SYNC, TPDO1, TPDO2, after its start-up's SDO traffic)
@pytest.mark.parametrize("bench, frames", [
    (EXAMPLES / "bench.toml", 4800), (EXAMPLES / "bench-cia408.toml", 7000)],
    ids=["ehss", "cia408"])
def test_hil_whose_can_log_has_an_io_error_is_one_line_and_marked_incomplete(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, bench: Path, frames: int) -> None:
    import can

    real = can.CanutilsLogWriter.on_message_received
    seen = [0]

    def write(self: can.CanutilsLogWriter, msg: can.Message) -> None:
        seen[0] += 1
        if seen[0] > frames:
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        real(self, msg)
    monkeypatch.setattr(can.CanutilsLogWriter, "on_message_received", write)
    out = tmp_path / "hil"
    code = main([*HIL, "--config", str(bench), "--bus", f"virtual:eio-log-{bench.stem}",
                 "-o", str(out)])
    Outcome(code, "", capsys.readouterr().err).refused(1, str(out / "can.log"),
                                                      "Input/output error")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "can.log: cannot write" in summary["reason"]
    # the failure ended the run: the periods after it were never run
    assert 0 < summary["periods_recorded"] < summary["periods_expected"] - 100, summary
    assert (out / "run.csv").is_file() and not (out / "can.log").exists()
    assert (out / "provenance.json").is_file()       # ehss decode and report read the folder
    _no_temporaries([p.name for p in out.rglob("*")])
