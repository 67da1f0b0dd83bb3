"""What the command line prints and leaves behind: provenance in every output folder, paths
printed that are the paths written, ehss decode with the run's own DBC, --json that parses,
-q that prints nothing, -v that logs, help in plain words, argparse's checks."""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
from pathlib import Path
from typing import Any

import cantools
import pytest

from ehss import __version__
from ehss.cli import cmd_bench
from ehss.cli.main import build_parser, main
from ehss.cli.options import bounded_int, positive_float
from ehss.cli.runs import runs_table
from ehss import config
from ehss.codegen.dbc import render_dbc
from ehss.codegen.provenance import KEYS
from ehss.config.tables import plain, sig

from .conftest import CONFIGS


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict[str, Any]:
    """Run ``ehss --json ARGV``: exit 0, nothing on stderr, one JSON document on stdout."""
    rc = main(["--json", *argv])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    lines = cap.out.splitlines()
    assert len(lines) == 1, cap.out[:2000]
    return json.loads(lines[0])  # type: ignore[no-any-return]


def _check_provenance(folder: Path, cfg: config.Config, *, can: bool) -> dict[str, Any]:
    """folder holds config.toml (reloading to the same config), provenance.json with every
    key, and for CAN runs the DBC of cfg; every file listed is there with its hash."""
    prov = json.loads((folder / "provenance.json").read_text())
    assert tuple(prov) == KEYS
    assert prov["generator_version"] == __version__
    assert prov["config_sha256"] == config.config_sha256(cfg)
    assert config.config_sha256(config.load(folder / "config.toml")) == prov["config_sha256"]
    assert prov["command"][0] == "ehss"
    if can:
        assert prov["dbc_file"] == "ehss.dbc"
        assert (folder / "ehss.dbc").read_text() == render_dbc(cfg)
    else:
        assert prov["dbc_file"] is None and not (folder / "ehss.dbc").exists()
    for rel, f in prov["files"].items():
        data = (folder / rel).read_bytes()
        assert (len(data), hashlib.sha256(data).hexdigest()) == (f["bytes"], f["sha256"]), rel
    return prov  # type: ignore[no-any-return]


def _files_under(folder: Path) -> set[str]:
    return {str(p) for p in folder.rglob("*") if p.is_file()}


def test_generate_records_its_provenance(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "gen"
    doc = _json(capsys, ["generate", str(CONFIGS["alt"]), "-o", str(out)])
    cfg = config.load(CONFIGS["alt"])
    prov = _check_provenance(out, cfg, can=True)
    assert prov["command"] == ["ehss", "--json", "generate", str(CONFIGS["alt"]), "-o", str(out)]
    # the paths printed are the paths written, and provenance lists every one but itself
    assert set(doc["files"]) == _files_under(out)
    assert set(prov["files"]) == {Path(p).name for p in doc["files"]} - {"provenance.json"}


def test_the_same_generate_twice_writes_the_same_bytes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    snapshots = []
    for _ in range(2):
        assert main(["-q", "generate", str(CONFIGS["bench"]), "-o", str(tmp_path)]) == 0
        snapshots.append({p.name: p.read_bytes() for p in tmp_path.iterdir()})
    assert snapshots[0] == snapshots[1] and "provenance.json" in snapshots[0]


def test_sim_records_provenance_in_every_run_folder(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sim"
    doc = _json(capsys, ["sim", "dp-sweep", "--no-plots", "-o", str(out)])
    cfg = config.load(CONFIGS["bench"])
    for folder in (out, out / "comp-on", out / "comp-off"):
        _check_provenance(folder, cfg, can=False)
    assert set(doc["files"]) == _files_under(out)
    assert [r["compensator"] for r in doc["runs"]] == [False, True]


@pytest.fixture(scope="module")
def hil_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A short HIL run of the 21 MPa bench over a virtual bus, compensator off and on."""
    out = tmp_path_factory.mktemp("hil") / "run"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["--json", "hil", "sine-heavy-load", "--config", str(CONFIGS["alt"]),
                   "--bus", "virtual:cli-provenance", "--periods", "0.1", "--no-plots",
                   "-o", str(out)])
    assert rc == 0
    return out, json.loads(buf.getvalue())


def test_hil_records_provenance_and_the_dbc_in_every_run_folder(
        hil_run: tuple[Path, dict[str, Any]]) -> None:
    out, doc = hil_run
    cfg = config.load(CONFIGS["alt"])
    for folder in (out, out / "comp-on", out / "comp-off"):
        _check_provenance(folder, cfg, can=True)
    for sub in ("comp-on", "comp-off"):
        assert "can.log" in json.loads((out / sub / "provenance.json").read_text())["files"]
    # the paths printed are where the files are: both run folders' logs among them
    assert set(doc["files"]) == _files_under(out)
    assert {str(out / s / "can.log") for s in ("comp-on", "comp-off")} <= set(doc["files"])


def test_decode_uses_the_runs_own_dbc(hil_run: tuple[Path, dict[str, Any]],
                                      capsys: pytest.CaptureFixture[str]) -> None:
    out, _ = hil_run
    cfg = config.load(CONFIGS["alt"])
    assert main(["--json", "decode", str(out / "comp-on"), "--message", "EHSS_Sensor",
                 "--limit", "5"]) == 0
    frames = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(frames) == 5 and {f["name"] for f in frames} == {"EHSS_Sensor"}
    lsb_pa = cfg.sensors.pressure.lsb_pa          # the DBC's pressures are in Pa
    for f in frames:
        assert f["signals"]["P_S"] == pytest.approx(cfg.supply.P_S, abs=lsb_pa)
    # each frame with its period from the DBC (0.8 ms: no GenMsgCycleTime could say it)
    assert {f["period_us"] for f in frames} == {800}
    assert frames[0]["gap_us"] is None and all(f["gap_us"] > 0 for f in frames[1:])
    # the README's DBC of the example bench reads the same frame as another pressure
    other = cantools.database.load_string(render_dbc(config.load(CONFIGS["bench"])), "dbc")
    wrong = other.decode_message(frames[0]["id"], bytes.fromhex(frames[0]["data"]))
    assert abs(wrong["P_S"] - cfg.supply.P_S) > 1e6

    assert main(["decode", str(out / "comp-on"), "--limit", "3"]) == 0
    text = capsys.readouterr().out
    assert "EHSS_Setpoint" in text and str(out / "comp-on" / "ehss.dbc") in text
    assert "Frame timing against the DBC's periods" in text


def test_a_run_whose_peer_died_keeps_its_provenance(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """The run folder of a run that ended early still decodes with its own DBC."""
    out = tmp_path / "died"
    assert main(["hil", "sine-heavy-load", "--bus", "virtual:cli-died", "--compensator", "on",
                 "--periods", "0.2", "--no-plots", "--inject", "controller-death@1050",
                 "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert "controller killed at period 1050" in err and "(incomplete)" in err
    prov = json.loads((out / "provenance.json").read_text())
    assert {"run.csv", "summary.json", "can.log"} <= {Path(f).name for f in prov["files"]}
    assert json.loads((out / "summary.json").read_text())["complete"] is False
    assert main(["--json", "decode", str(out), "--message", "EHSS_Command", "--limit", "3"]) == 0
    frames = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(frames) == 3 and {f["name"] for f in frames} == {"EHSS_Command"}


@pytest.mark.parametrize("where, words", [
    ("top", ["comp-off/", "comp-on/"]),
    ("no provenance", ["no provenance.json"]),
    ("changed dbc", ["ehss.dbc differs"]),
])
def test_decode_refuses_in_one_line(hil_run: tuple[Path, dict[str, Any]], tmp_path: Path,
                                    capsys: pytest.CaptureFixture[str], where: str,
                                    words: list[str]) -> None:
    out, _ = hil_run
    if where == "top":
        run_dir = out
    elif where == "no provenance":
        run_dir = tmp_path
        (tmp_path / "can.log").write_text("(0.0) vcan0 101#00\n")
    else:
        run_dir = tmp_path / "copy"
        run_dir.mkdir()
        for name in ("provenance.json", "can.log", "config.toml"):
            (run_dir / name).write_bytes((out / "comp-on" / name).read_bytes())
        (run_dir / "ehss.dbc").write_text(render_dbc(config.load(CONFIGS["bench"])))
    assert main(["decode", str(run_dir)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err


def test_hil_lockstep_table_has_no_real_time_columns(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["hil", "sine-heavy-load", "--bus", "virtual:cli-table", "--periods", "0.05",
                 "--compensator", "on", "--no-plots", "-o", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "max err mm" in text and "received" in text
    assert "misses" not in text and "lat p99" not in text
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["mode"] == "lockstep"


def test_firmware_records_its_provenance(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fw"
    doc = _json(capsys, ["firmware", "--target", "cortex-m3", "-o", str(out)])
    _check_provenance(out, config.load(CONFIGS["bench"]), can=False)
    (t,) = doc["targets"]
    assert t["target"] == "cortex-m3" and t["size"]["total"]["text"] > 0
    # every file of the folder but the objects (obj/) is printed
    assert set(t["files"]) == {str(p) for p in out.iterdir() if p.is_file()}
    assert str(out / "ehss_cortex-m3.elf") in t["files"]


def test_bench_records_its_provenance(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    doc = _json(capsys, ["bench", "--only", "plant", "-o", str(tmp_path)])
    _check_provenance(tmp_path, config.load(CONFIGS["bench"]), can=False)
    rows = doc["benches"]["plant"]["data"]
    assert all(r["realtime_factor"] > 0 for r in rows)
    assert json.loads((tmp_path / "bench.json").read_text())["benches"]["plant"]["data"] == rows
    assert "simulated s / wall s" in (tmp_path / "bench.txt").read_text()
    assert set(doc["files"]) == _files_under(tmp_path)
    assert list(cmd_bench.BENCHES)   # --only takes these names


def test_verify_and_init_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = _json(capsys, ["verify", str(CONFIGS["bench"])])
    assert doc["ok"] is True and doc["report"]["golden_mismatches"] == 0
    assert 0 < doc["report"]["max_err_lsb"] <= doc["report"]["bound_lsb"]
    doc = _json(capsys, ["init", str(tmp_path / "new")])
    assert doc["files"] == [str(tmp_path / "new" / "bench.toml")]


@pytest.mark.parametrize("argv", [
    ["-q", "generate", str(CONFIGS["bench"])],
    ["generate", str(CONFIGS["bench"]), "-q"],           # after the subcommand too
    ["-q", "sim", "dp-sweep", "--no-plots", "--compensator", "on"],
])
def test_quiet_prints_nothing_on_success(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                         argv: list[str]) -> None:
    assert main([*argv, "-o", str(tmp_path / "out")]) == 0
    cap = capsys.readouterr()
    assert (cap.out, cap.err) == ("", "")
    assert (tmp_path / "out" / "provenance.json").is_file()


def test_verbose_logs_what_is_done(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["sim", "dp-sweep", "--no-plots", "--compensator", "on", "-o", str(tmp_path)]
    assert main(argv) == 0
    assert "simulating dp-sweep" not in capsys.readouterr().err
    assert main(["-v", *argv]) == 0
    assert "simulating dp-sweep" in capsys.readouterr().err


def _parsers() -> dict[str, argparse.ArgumentParser]:
    top = build_parser()
    (sub,) = [a for a in top._actions if isinstance(a, argparse._SubParsersAction)]
    return {"ehss": top, **{f"ehss {n}": p for n, p in sub.choices.items()}}


@pytest.mark.parametrize("name", list(_parsers()))
def test_help_is_in_plain_words(name: str) -> None:
    text = _parsers()[name].format_help()
    assert "`" not in text, text
    for option in ("--json", "--quiet", "--verbose"):
        assert option in text


@pytest.mark.parametrize("argv, words", [
    (["sim", "dp-sweep", "--controller", "analog"], ["--controller", "invalid choice"]),
    (["firmware", "--target", "cortex-m9"], ["--target", "invalid choice", "cortex-m3"]),
    (["bench", "--only", "nothing"], ["--only", "invalid choice", "plant"]),
    (["decode", ".", "--limit", "0"], ["--limit", "got '0'", "1..1000000000"]),
])
def test_argparse_checks_are_one_line_exit_2(capsys: pytest.CaptureFixture[str],
                                             argv: list[str], words: list[str]) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err


@pytest.mark.parametrize("text", ["0", "-1", "nan", "inf", "1e9", "x", ""])
def test_positive_float_refuses(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="allowed: a number > 0 and <= 1000"):
        positive_float(1000)(text)


def test_positive_float_and_bounded_int_accept() -> None:
    assert positive_float(1000)("0.5") == 0.5 and positive_float(1000)("1000") == 1000.0
    assert bounded_int(0, 1023)("1023") == 1023
    for bad in ("-1", "1024", "1.5", "x"):
        with pytest.raises(argparse.ArgumentTypeError, match="0..1023"):
            bounded_int(0, 1023)(bad)


@pytest.mark.parametrize("x, text", [(0.81234, "0.812"), (3.0, "3.00"), (12.345, "12.3"),
                                     (28074.0, "28074"), (0.0, "0"), (None, "-"),
                                     (-0.01234, "-0.0123")])
def test_three_significant_digits(x: float | None, text: str) -> None:
    assert sig(x) == text


@pytest.mark.parametrize("mode, shown", [("lockstep", False), ("realtime", True)])
def test_real_time_columns_only_for_real_time_runs(mode: str, shown: bool) -> None:
    s = {"compensator": True, "mode": mode, "bus": "virtual:x", "max_abs_error_mm": 0.41234,
         "deadline_misses": 3, "latency_us_p50": 389.0, "latency_us_p99": 478.2}
    text = plain(runs_table([s], title="t"))
    assert "0.412" in text and "bus virtual:x" in text
    assert ("misses" in text, "lat p99" in text, "478" in text) == (shown, shown, shown)
