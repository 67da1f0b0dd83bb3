"""``ehss identify``'s input as an adversary writes it: a flow test whose line ends are not the
editor's (a form feed, U+2028, U+2029, a quoted line end, a lone CR), numbers in other
spellings (``1_0``, Arabic-Indic and full-width digits), another file altogether (a password
file), a FIFO, a device; and its outputs: nothing created when refused, nothing replaced
without ``--force``, none of FITTED.toml, its record and its plots left when one of them cannot
be written. Every refusal is one line naming the file, exit 2 (1 for a failed write)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from .conftest import EXAMPLES
from .full_disk import run_on_full_disk
from .hostile import Outcome, run_child, run_main

HEADER = "edge,spool,dp_pa,q_m3s\n"
GOOD = "PA,0.5,1e6,1e-4\n"
BAD = "PA,0.5,1e6,x\n"       # refused: its line is the one the error must name


@pytest.mark.parametrize("text,line", [
    (HEADER + "\f\n" + BAD, 3),                          # a form feed is no line end
    (HEADER + "\u2028\n" + "\u2029\n" + BAD, 4),         # nor are U+2028 and U+2029
    (HEADER + '" \n "\n' + BAD, 4),                    # a quoted line end: a row of 2 lines
    (HEADER.replace("\n", "\r") + GOOD.replace("\n", "\r") + BAD, 3),   # old Mac line ends
    (HEADER.replace("\n", "\r\n") + GOOD.replace("\n", "\r\n") + BAD, 3),
    (HEADER + GOOD + "PA,0.5,1e6,1e-4\u2028\n", 3),     # U+2028 in a cell: that cell refused
])
def test_the_line_an_error_names_is_the_line_an_editor_shows(
        text: str, line: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "test.csv"
    csv.write_text(text, newline="")
    run_main(capsys, ["identify", str(csv), "-o", str(tmp_path / "out" / "F.toml")]).refused(
        2, f"{csv}: line {line}, column q_m3s: not a number")
    assert not (tmp_path / "out").exists()


def test_a_row_with_a_quoted_line_end_is_named_by_its_first_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "test.csv"
    csv.write_text(HEADER + GOOD + '"P\nA",0.5,1e6,1e-4\n')
    run_main(capsys, ["identify", str(csv), "-o", str(tmp_path / "F.toml")]).refused(
        2, f"{csv}: line 3, column edge: not an edge")


@pytest.mark.parametrize("cell", ["1_0", "\u0661\u0660", "\uff11\uff10", "nan", "inf", "0x10",
                                  "1e6\u00a0"])
def test_numbers_in_other_spellings_are_refused_naming_line_and_column(
        cell: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "test.csv"
    csv.write_text(HEADER + GOOD + f"PA,0.5,{cell},1e-4\n", encoding="utf-8")
    line = run_main(capsys, ["identify", str(csv), "-o", str(tmp_path / "F.toml")]).refused(
        2, f"{csv}: line 3, column dp_pa: not a number in plain decimal")
    assert cell not in line
    assert "allowed: a number from 0 to 1e9 Pa" in line


PASSWD = "root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n"


@pytest.mark.parametrize("text,where", [
    (PASSWD, "line 1, column 1: not a column name"),
    (HEADER + "root,0,0,0\n", "line 2, column edge: not an edge"),
    (HEADER + "PA,root:x:0:0,1e6,1e-4\n", "line 2, column spool: not a number"),
    (HEADER + "PA,0.5,1e6,1e-4,root:x\n", "line 2: 5 cells"),
])
@pytest.mark.parametrize("via", ["identify", "plant.flow_table"])
def test_an_error_names_file_line_and_column_and_quotes_nothing_of_the_file(
        text: str, where: str, via: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    secret = tmp_path / "passwd"
    secret.write_text(text)
    if via == "identify":
        argv = ["identify", str(secret), "-o", str(tmp_path / "F.toml")]
        fragments = [f"{secret}: {where}"]
    else:
        cfg = tmp_path / "table.toml"
        cfg.write_text((EXAMPLES / "flowtest-table.toml").read_text().replace(
            'flow_table = "flowtest.csv"', f"flow_table = {str(secret)!r}"))
        argv, fragments = ["config", "--check", str(cfg)], [f"plant.flow_table: {secret}: {where}"]
    line = run_main(capsys, argv).refused(2, *fragments).replace(str(tmp_path), "TMP")
    assert "root" not in line and "daemon" not in line and "bash" not in line, line


@pytest.mark.parametrize("kind", ["fifo", "/dev/zero", "folder"])
def test_a_flow_test_that_is_no_regular_file_is_refused_unread(kind: str,
                                                               tmp_path: Path) -> None:
    p = tmp_path / "test.csv"
    if kind == "fifo":
        os.mkfifo(p)
    elif kind == "folder":
        p.mkdir()
    else:
        p.symlink_to("/dev/zero")
    run_child(["identify", str(p), "-o", str(tmp_path / "F.toml")], timeout_s=60).refused(
        2, str(p), "allowed: a regular file")


def test_a_run_csv_with_numbers_in_other_spellings_is_refused_naming_line_and_column(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    run.mkdir()
    cols = "t_s,u_cmd,p1_pa,p2_pa,ps_pa,pr_pa,pos_m"
    (run / "run.csv").write_text(f"{cols}\n0,0,1e6,1e6,2e7,0,0.1\r0.001,1_0,1e6,1e6,2e7,0,0.1\n",
                                 newline="")
    line = run_main(capsys, ["identify", "--run", str(run), "-o", str(tmp_path / "o" / "F.toml"),
                             "--config", str(EXAMPLES / "bench.toml")]).refused(
        2, f"{run / 'run.csv'}: line 3, column u_cmd: not a finite number")
    assert "1_0" not in line
    assert not (tmp_path / "o").exists()


def test_fix_refuses_numbers_in_other_spellings(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    run_main(capsys, ["identify", str(EXAMPLES / "flowtest.csv"), "--fix", "pa.underlap=1_0",
                      "-o", str(tmp_path / "F.toml")]).refused(2, "--fix pa.underlap=1_0",
                                                               "allowed: a number from")


def test_a_refused_identify_creates_no_folder(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER + BAD)
    out = tmp_path / "a" / "b" / "FITTED.toml"
    run_main(capsys, ["identify", str(bad), "-o", str(out)]).refused(2, str(bad))
    run_main(capsys, ["identify", str(EXAMPLES / "flowtest.csv"), "--config",
                      str(tmp_path / "none.toml"), "-o", str(out)]).refused(2, "none.toml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


@pytest.mark.parametrize("existing", ["FITTED.toml", "FITTED.identify.json",
                                      "FITTED.flowmap.png"])
def test_an_existing_output_is_refused_without_force(
        existing: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / existing).write_text("the user's file")
    line = run_main(capsys, ["identify", str(EXAMPLES / "flowtest.csv"), "-o",
                             str(tmp_path / "FITTED.toml")]).refused(2, "exists", "--force")
    assert existing in line
    assert [p.name for p in tmp_path.iterdir()] == [existing]
    assert (tmp_path / existing).read_text() == "the user's file"


def test_force_replaces_an_existing_output(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "FITTED.toml"
    out.write_text("the old fit")
    res = run_main(capsys, ["identify", str(EXAMPLES / "flowtest.csv"), "-o", str(out),
                            "--force"])
    assert res.code == 0, res.err
    assert out.read_text().startswith("# fitted by ehss")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "FITTED.flowmap.png", "FITTED.identify.json", "FITTED.residuals.png", "FITTED.toml"]


@pytest.mark.parametrize("free", [0, 30_000])
def test_identify_on_a_full_disk_leaves_none_of_its_files(free: int, tmp_path: Path) -> None:
    disk = tmp_path / "disk"
    doc = run_on_full_disk(disk, free, ["identify", str(EXAMPLES / "flowtest.csv"), "--config",
                                        str(EXAMPLES / "bench.toml"), "-o",
                                        str(disk / "fit" / "FITTED.toml")])
    assert isinstance(doc["code"], int), doc["code"]
    Outcome(doc["code"], "", str(doc["err"])).refused(1, str(disk / "fit" / "FITTED"),
                                                     "No space left on device")
    assert [p for p in doc["left"] if p != "fit"] == [], doc["left"]


def _axis_dbc() -> str:
    from ehss import config
    from ehss.codegen.generate import generate

    return generate(config.load(EXAMPLES / "bench.toml"))["ehss.dbc"]


SECRET = "hunter2secret"


@pytest.mark.parametrize("dbc,what", [
    (f"root:x:0:0:{SECRET}:/root:/bin/bash\n", "not DBC syntax at line 1, column 26"),
    ("DBC", "no message EHSS_Command"),           # the message renamed to SECRET
    ("unit", "signal EHSS_Sensor.P_1 is in a unit ehss does not read"),
    ("overlap", "not a consistent DBC"),          # a signal SECRET over P_1's bits
])
def test_a_bad_dbc_beside_a_can_log_is_named_and_never_quoted(
        dbc: str, what: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = _axis_dbc()
    text = {"DBC": good.replace("EHSS_Command", SECRET),
            "unit": "\n".join(ln.replace('"Pa"', f'"{SECRET}"') if ln.startswith(" SG_ P_1 ")
                               else ln for ln in good.splitlines()),
            "overlap": good.replace(" SG_ P_1 :", f' SG_ {SECRET} : 16|16@1+ (1,0) [0|1] "" '
                                                  "Host\n SG_ P_1 :", 1)}.get(dbc, dbc)
    assert text != good and SECRET in text
    run = tmp_path / "run"
    run.mkdir()
    (run / "ehss.dbc").write_text(text)
    (run / "can.log").write_text("(0.000000) vcan0 101#0000000000000000 R\n")
    line = run_main(capsys, ["identify", "--run", str(run), "--scenario", "sine-heavy-load",
                             "--config", str(EXAMPLES / "bench.toml"), "-o",
                             str(tmp_path / "F.toml")]).refused(2, f"{run / 'ehss.dbc'}: {what}",
                                                                "allowed: the DBC of an ehss axis")
    assert SECRET not in line and "root" not in line.replace(str(tmp_path), "")
