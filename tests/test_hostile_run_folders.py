"""ehss decode and ehss report RUN_DIR on run folders that were tampered with: the provenance,
summary and size reports are checked by their schema (a wrong type, a 5000-digit integer, deep
nesting are one line naming the file, exit 2); a bad line of can.log is counted and named by its
number while the rest decodes; a DBC or log that is not a regular file is refused without
being read; the report leaves out a "PNG" that is a folder and writes nothing on a refusal, and
overwrites an existing page only with --force."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from ehss import config
from ehss.codegen.dbc import load_dbc, render_dbc
from ehss.codegen.provenance import write_provenance

from .conftest import CONFIGS
from .hostile import run_child, run_main, tree


def _frame_lines(cfg: config.Config) -> list[str]:
    """A candump -L line of each message of the config's DBC, all-zero data."""
    db = load_dbc(render_dbc(cfg))
    return [f"({i:.6f}) vcan0 {m.frame_id:03X}#{'00' * m.length} R"
            for i, m in enumerate(db.messages)]


def _run_folder(folder: Path, log_lines: list[str] | None = None) -> Path:
    cfg = config.load(CONFIGS["bench"])
    folder.mkdir(parents=True)
    lines = _frame_lines(cfg) if log_lines is None else log_lines
    (folder / "can.log").write_text("\n".join(lines) + "\n")
    write_provenance(folder, cfg, [folder / "can.log"], command=["ehss", "hil"], can=True)
    return folder


def _prov(folder: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((folder / "provenance.json").read_text())
    return doc


def _set_prov(folder: Path, **changes: Any) -> None:
    (folder / "provenance.json").write_text(json.dumps({**_prov(folder), **changes}))


# --------------------------------------------------------------------------------------------
# ehss decode


def test_bad_can_log_lines_are_counted_by_number_and_the_rest_decodes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = config.load(CONFIGS["bench"])
    good = [ln.encode() for ln in _frame_lines(cfg)]
    lines = [good[0], b"hello, this is text", good[1], b"\x00\x01\xfe binary",
             b"(1.0) vcan0 1A0#GG", good[2], b"(1.0)", good[0]]
    folder = _run_folder(tmp_path / "run", [])
    (folder / "can.log").write_bytes(b"\n".join(lines) + b"\n")
    write_provenance(folder, cfg, [folder / "can.log"], command=["ehss", "hil"], can=True)
    out = run_main(capsys, ["decode", str(folder)])
    assert out.code == 0, out.err
    assert "Traceback" not in out.err
    warn = [ln for ln in out.err.splitlines() if "can.log" in ln]
    assert len(warn) == 1 and "4 lines" in warn[0] and "2, 4, 5, 7" in warn[0], out.err
    names = {m.name for m in load_dbc(render_dbc(cfg)).messages}
    frames_part = out.out.split("Frame timing against the DBC's periods")[0]  # not the table
    decoded = [ln for ln in frames_part.splitlines() if any(n in ln for n in names)]
    assert len(decoded) == 4, out.out


@pytest.mark.parametrize("what,change,fragment", [
    ("files a list", {"files": []}, "files"),
    ("dbc_file a number", {"dbc_file": 5}, "dbc_file"),
    ("dbc_file a path outside", {"dbc_file": "../../../../etc/passwd"}, "dbc_file"),
    ("dbc_file absolute", {"dbc_file": "/dev/zero"}, "dbc_file"),
    ("dbc_sha256 a list", {"dbc_sha256": [1]}, "dbc_sha256"),
    ("config_sha256 a dict", {"config_sha256": {"a": 1}}, "config_sha256"),
    ("config_name a 5000-digit integer", {"config_name": int("1" * 4000)}, "digits"),
])
def test_decode_refuses_provenance_of_the_wrong_schema(
        what: str, change: dict[str, Any], fragment: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    folder = _run_folder(tmp_path / "run")
    _set_prov(folder, **change)
    if what == "config_name a 5000-digit integer":    # beyond Python's 4300-digit limit
        text = (folder / "provenance.json").read_text()
        (folder / "provenance.json").write_text(text.replace("1" * 4000, "1" * 5000))
    run_main(capsys, ["decode", str(folder)]).refused(2, "provenance.json", fragment)


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, "1" * 5000, "[]", "null",
                                  '{"generator": "ehss", "files": ' + "[" * 50_000 + "]" * 50_000
                                  + "}"])
def test_decode_refuses_provenance_that_is_no_record(
        text: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _run_folder(tmp_path / "run")
    (folder / "provenance.json").write_text(text)
    run_main(capsys, ["decode", str(folder)]).refused(2, "provenance.json")


@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "folder"])
def test_a_dbc_or_log_that_is_not_a_regular_file_is_refused_unread(
        kind: str, tmp_path: Path) -> None:
    folder = _run_folder(tmp_path / "run")
    for name in ("ehss.dbc", "can.log"):
        target = folder / name
        saved = tmp_path / name
        target.rename(saved)
        if kind == "fifo":
            os.mkfifo(target)
        elif kind == "dev-zero":
            target.symlink_to("/dev/zero")
        else:
            target.mkdir()
        run_child(["decode", str(folder)], timeout_s=60).refused(2, name, "regular file")
        if target.is_dir() and not target.is_symlink():
            target.rmdir()
        else:
            target.unlink()
        saved.rename(target)


# --------------------------------------------------------------------------------------------
# ehss report RUN_DIR


def _report_folder(folder: Path) -> Path:
    folder.mkdir(parents=True)
    (folder / "summary.json").write_text(json.dumps(
        {"scenario": "sine-heavy-load", "compensator": True, "max_abs_error_mm": 0.4}))
    return folder


SIZE = {"target": "cortex-m3", "image": "ehss.elf", "objects": {"ehss_ctrl.o": {
    "text": 100, "data": 0, "bss": 8}}, "total": {"text": 100, "data": 0, "bss": 8},
    "controller_core": {"object": "ehss_ctrl.o", "flash": 100, "ram": 8, "helpers": []},
    "stack": {"ehss_loop_step": {"bytes": 40, "path": ["ehss_loop_step"]}}}


@pytest.mark.parametrize("name,text,fragment", [
    ("summary.json", "[" * 100_000 + "]" * 100_000, "summary.json"),
    ("summary.json", '{"max_abs_error_mm": ' + "1" * 5000 + "}", "summary.json"),
    ("summary.json", '{"runs": [{"compensator": true}, 5]}', "summary.json"),
    ("summary.json", '{"compensator": "yes", "max_abs_error_mm": [1]}', "summary.json"),
    ("size.json", json.dumps({**SIZE, "stack": {"root": {"bytes": 1, "path": 5}}}),
     "size.json"),
    ("size.json", json.dumps({**SIZE, "objects": {"a.o": {"text": "many"}}}), "size.json"),
    ("size.json", json.dumps({**SIZE, "controller_core": {"helpers": 7}}), "size.json"),
    ("size.json", '{"objects": ' + "[" * 100_000 + "]" * 100_000 + "}", "size.json"),
    ("manifest.json", '{"proof": ' + "[" * 100_000 + "]" * 100_000 + "}", "manifest.json"),
    ("manifest.json", '{"proof": [], "can": {"dbc": 5}, "name": ' + "1" * 5000 + "}",
     "manifest.json"),
])
def test_report_refuses_a_run_folder_file_of_the_wrong_schema(
        name: str, text: str, fragment: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    folder = _report_folder(tmp_path / "run")
    sub = folder / "fw" if name == "size.json" else folder / "gen" if name == "manifest.json" \
        else folder
    sub.mkdir(exist_ok=True)
    (sub / name).write_text(text)
    page = tmp_path / "new" / "r.html"
    run_main(capsys, ["report", str(folder), "-o", str(page)]).refused(2, fragment)
    assert not (tmp_path / "new").exists()


def test_a_folder_named_like_a_plot_is_left_out_with_a_note(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _report_folder(tmp_path / "run")
    (folder / "plot.png").mkdir()
    page = tmp_path / "r.html"
    out = run_main(capsys, ["report", str(folder), "-o", str(page)])
    assert out.code == 0, out.err
    assert "plot.png is not a PNG" in page.read_text()


def test_report_overwrites_an_existing_page_only_with_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = _report_folder(tmp_path / "run")
    page = tmp_path / "r.html"
    page.write_text("the old page")
    run_main(capsys, ["report", str(folder), "-o", str(page)]).refused(2, "exists", "--force")
    assert page.read_text() == "the old page"
    out = run_main(capsys, ["report", str(folder), "-o", str(page), "--force"])
    assert out.code == 0 and "Closed-loop" in page.read_text()


def test_report_of_a_bad_config_creates_no_output_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [")
    run_main(capsys, ["report", str(bad), "-o", str(tmp_path / "a" / "b" / "r.html")]
             ).refused(2, "not valid TOML")
    assert tree(tmp_path) == ["bad.toml"]
