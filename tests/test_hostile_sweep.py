"""ehss sweep against hostile input: work bounded before anything is drawn, distributions that
would overflow, numbers in other spellings, scheduler addresses that do not answer or answer
junk, and resumed folders that were tampered with. Each refusal is one line, exit 2, and
writes nothing."""

from __future__ import annotations

import json
import shutil
import socket
import threading
from pathlib import Path
from typing import Iterator

import pytest

from ehss import config
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.sweep import engine, runner
from ehss.sweep.runner import Sweep

from .conftest import CONFIGS, SHORT_SINE_VARY
from .hostile import run_main, tree


def _argv(short_sine_file: Path, out: Path, *extra: str, vary: list[str] = SHORT_SINE_VARY,
          n: str = "2", seed: str = "3") -> list[str]:
    return ["sweep", str(short_sine_file), "--config", str(CONFIGS["bench"]),
            *(w for v in vary for w in ("--vary", v)), "-n", n, "--seed", seed, "--no-plots",
            "-o", str(out), *extra]


def _finished_sweep(folder: Path, short_sine_file: Path, seed: int) -> Path:
    """A finished sweep of SHORT_SINE_VARY, -n 2, run here case by case."""
    cfg = config.load(CONFIGS["bench"])
    sc = load_scenario(str(short_sine_file), cfg.cylinder.stroke)
    sweep = Sweep.plan(cfg, sc, SHORT_SINE_VARY, 2, seed)
    folder.mkdir(parents=True)
    sweep.start(folder, ["ehss", "sweep"], resume=False)
    sweep.run(folder, local=True)
    sweep.finish(folder, plots=False)
    return folder


@pytest.fixture(scope="module")
def swept(tmp_path_factory: pytest.TempPathFactory, short_sine_file: Path) -> dict[int, Path]:
    root = tmp_path_factory.mktemp("swept")
    return {seed: _finished_sweep(root / f"seed{seed}", short_sine_file, seed) for seed in (3, 4)}


# --------------------------------------------------------------------------------------------
# Bounded work, distributions, numbers


@pytest.mark.parametrize("vary,n,fragments", [
    (["plant.c_dt=grid(0.1,0.9,100000)", "plant.r_c=grid(100,200,100000)"], "1",
     ("10000000000 cases", "allowed: at most 1000000 cases")),
    (["plant.c_dt=grid(0.1,0.9,100000)", "plant.r_c=uniform(100,200)"], "10000000",
     ("-n", "1..1000000")),
    (["plant.c_dt=grid(0.1,0.9,100000)", "plant.r_c=uniform(100,200)"], "100",
     ("10000000 cases", "allowed: at most 1000000 cases")),
])
def test_the_total_number_of_cases_is_bounded_before_anything_is_drawn(
        vary: list[str], n: str, fragments: tuple[str, ...], short_sine_file: Path,
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    drawn: list[int] = []

    def draw_cases(varies: object, n: int, seed: int) -> list[dict[str, object]]:
        drawn.append(n)
        raise AssertionError("cases drawn")
    monkeypatch.setattr(runner, "draw_cases", draw_cases)
    out = run_main(capsys, _argv(short_sine_file, tmp_path / "out", vary=vary, n=n),
                   timeout_s=60)
    out.refused(2, *fragments)
    assert drawn == [], "refused before the cases were drawn"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("vary,fragment", [
    ("scenario.relief_extend_pa=uniform(-1e308,1e308)", "allowed: >= 0"),
    ("plant.c_dt=uniform(-1e308,1e308)", "plant.c_dt"),
    ("scenario.relief_extend_pa=pct(1e308)", "scenario.relief_extend_pa"),
    ("plant.mass_kg=pct(1e308)", "plant.mass_kg"),
    ("plant.c_dt=grid(-1e308,1e308,3)", "plant.c_dt"),
    ("scenario.force_n=grid(-1e308,1e308,3)", "scenario.force_n"),
    ("plant.c_dt=normal(0.6,1e308)", "sigma"),
    ("plant.c_dt=choice(0.6,1e309)", "finite"),
    ("plant.c_dt=uniform(0.05,0.7)", ">= 0.1 and <= 1"),
    ("scenario.periods=uniform(1,1000)", "at most 1000 s"),     # 1000 periods of 1 Hz
])
def test_a_distribution_outside_its_key_limits_is_refused_when_parsed(
        vary: str, fragment: str, short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    n = "1" if "grid(" in vary else "3"
    out = run_main(capsys, _argv(short_sine_file, tmp_path / "out", vary=[vary], n=n))
    line = out.refused(2, f"--vary {vary}: ", fragment)
    assert "Warning" not in out.err and "nan" not in line.lower()
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv_change,fragment", [
    (("-n", "1_0"), "-n"),
    (("-n", "\u0661\u0660"), "-n"),                       # Arabic-Indic 10
    (("--seed", "1_0"), "--seed"),
    (("--vary", "scenario.relief_extend_pa=uniform(2_000_000,3e6)"), "2_000_000"),
    (("--vary", "scenario.relief_extend_pa=uniform(\u0662e6,3e6)"), "digits 0-9"),
    (("--vary", "plant.c_dt=grid(0.2,0.6,\u0663)"), "digits 0-9"),
])
def test_numbers_in_other_spellings_are_refused(
        argv_change: tuple[str, str], fragment: str, short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    opt, value = argv_change
    argv = ["sweep", str(short_sine_file), "--config", str(CONFIGS["bench"]), "--no-plots",
            "-o", str(tmp_path / "out"), opt, value]
    if opt != "--vary":
        argv += ["--vary", "plant.mass_kg=pct(10)"]
    run_main(capsys, argv).refused(2, fragment)
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------------------------
# The scheduler


@pytest.fixture
def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _server(reply: bytes | None) -> Iterator[int]:
    """A loopback TCP server that answers every connection with ``reply`` (None: silence)."""
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            conns.append(c)
            if reply is not None:
                try:
                    c.sendall(reply)
                except OSError:
                    pass

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield int(srv.getsockname()[1])
    finally:
        stop.set()
        th.join(2)
        for c in conns:
            c.close()
        srv.close()


@pytest.fixture
def junk_port() -> Iterator[int]:
    yield from _server(b"\xff" * 64)


@pytest.fixture
def silent_port() -> Iterator[int]:
    yield from _server(None)


def test_an_unreachable_scheduler_writes_nothing_and_the_same_command_says_so_again(
        closed_port: int, short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    argv = _argv(short_sine_file, out, "--scheduler", f"tcp://127.0.0.1:{closed_port}")
    for _ in range(2):
        run_main(capsys, argv).refused(2, f"--scheduler tcp://127.0.0.1:{closed_port}",
                                       "cannot connect")
        assert tree(out) == []


@pytest.mark.parametrize("scheme", ["tls", "ucx", "inproc", "ws", "bogus"])
def test_every_scheduler_address_form_works_or_is_one_line(
        scheme: str, closed_port: int, short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    address = f"{scheme}://127.0.0.1:{closed_port}"
    run_main(capsys, _argv(short_sine_file, tmp_path / "out", "--scheduler", address),
             timeout_s=60).refused(2, f"--scheduler {address}")
    assert tree(tmp_path / "out") == []


@pytest.mark.parametrize("which", ["junk", "silent"])
def test_a_scheduler_port_that_answers_junk_or_nothing_is_one_line_in_bounded_time(
        which: str, request: pytest.FixtureRequest, short_sine_file: Path, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 2.0, raising=False)
    port = request.getfixturevalue(f"{which}_port")
    # a connection that hangs past the bound fails here (run_main's guard)
    out = run_main(capsys, _argv(short_sine_file, tmp_path / "out", "--scheduler",
                                 f"tcp://127.0.0.1:{port}"), timeout_s=30)
    out.refused(2, f"--scheduler tcp://127.0.0.1:{port}")
    assert tree(tmp_path / "out") == []


# --------------------------------------------------------------------------------------------
# --resume on a tampered folder


def _tamper_json(folder: Path, text: str) -> None:
    (folder / "sweep.json").write_text(text)


def _tamper_definition(folder: Path, value: object) -> None:
    doc = json.loads((folder / "sweep.json").read_text())
    doc["definition"] = value
    (folder / "sweep.json").write_text(json.dumps(doc))


def _parts_file(folder: Path) -> None:
    shutil.rmtree(folder / "parts")
    (folder / "parts").write_text("not a folder")


def _parts_loop(folder: Path) -> None:
    shutil.rmtree(folder / "parts")
    (folder / "loop").symlink_to(folder / "parts")
    (folder / "parts").symlink_to(folder / "loop")


def _first_part(folder: Path) -> Path:
    return sorted((folder / "parts").glob("*.parquet"))[0]


def _part_folder(folder: Path) -> None:
    (folder / "parts" / "cases-0000009-0000010.parquet").mkdir()


def _duplicate(folder: Path) -> None:
    p = _first_part(folder)
    shutil.copy(p, p.with_name(p.stem + "-copy.parquet"))


def _stranger(folder: Path, other: Path) -> None:
    p = _first_part(folder)
    p.unlink()
    shutil.copy(other / "parts" / p.name, p)


TAMPERED = {
    "sweep.json []": lambda f, o: _tamper_json(f, "[]"),
    "sweep.json null": lambda f, o: _tamper_json(f, "null"),
    "definition a string": lambda f, o: _tamper_definition(f, "a string"),
    "sweep.json nested deeply": lambda f, o: _tamper_json(f, "[" * 100_000 + "]" * 100_000),
    "sweep.json a 5000-digit number": lambda f, o: _tamper_json(f, "1" * 5000),
    "parts a file": lambda f, o: _parts_file(f),
    "parts a symlink loop": lambda f, o: _parts_loop(f),
    "a folder named like a part": lambda f, o: _part_folder(f),
    "a duplicated part": lambda f, o: _duplicate(f),
    "a part of a sweep with another seed": lambda f, o: _stranger(f, o),
}
NAMED = {"sweep.json []": "sweep.json", "sweep.json null": "sweep.json",
         "definition a string": "sweep.json", "sweep.json nested deeply": "sweep.json",
         "sweep.json a 5000-digit number": "sweep.json", "parts a file": "parts",
         "parts a symlink loop": "parts", "a folder named like a part": "cases-0000009",
         "a duplicated part": "cases-", "a part of a sweep with another seed": "cases-"}


@pytest.mark.parametrize("what", list(TAMPERED))
def test_resume_refuses_a_tampered_folder_naming_the_file(
        what: str, swept: dict[int, Path], short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "sweep"
    shutil.copytree(swept[3], folder, symlinks=True)
    (folder / "cases.parquet").unlink()
    TAMPERED[what](folder, swept[4])
    before = tree(folder)
    run_main(capsys, _argv(short_sine_file, folder, "--resume")).refused(2, NAMED[what])
    assert tree(folder) == before


def test_resume_on_a_missing_folder_creates_nothing(
        short_sine_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "a" / "b"
    run_main(capsys, _argv(short_sine_file, out, "--resume")).refused(2, "--resume")
    assert not (tmp_path / "a").exists()


def test_an_existing_sweep_folder_is_not_overwritten(
        swept: dict[int, Path], short_sine_file: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "sweep"
    shutil.copytree(swept[3], folder)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    run_main(capsys, _argv(short_sine_file, folder)).refused(2, "holds a sweep already")
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("left,extra,fragments", [
    ({"cases.csv": "the user's table"}, (), ("holds cases.csv", "no provenance.json",
                                             "--force")),
    ({"summary.json": "{}", "parts/mine.txt": "the user's notes"}, ("--force",),
     ("parts is there and is no empty folder", "--force does not delete it")),
    ({"cases.csv": "the user's table"}, ("--force", "--resume"),
     ("--force: given with --resume",)),
])
def test_a_new_sweep_does_not_write_over_the_users_files_unasked(
        left: dict[str, str], extra: tuple[str, ...], fragments: tuple[str, ...],
        short_sine_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "sweep"
    for name, text in left.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)
    before = {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    names = tree(folder)
    run_main(capsys, _argv(short_sine_file, folder, *extra)).refused(2, *fragments)
    assert {p: p.read_bytes() for p in folder.rglob("*") if p.is_file()} == before
    assert tree(folder) == names


def test_force_lets_a_new_sweep_replace_the_users_files_of_its_names(
        short_sine_file: Path, tmp_path: Path) -> None:
    folder = tmp_path / "sweep"
    folder.mkdir()
    (folder / "cases.csv").write_text("the user's table")
    cfg = config.load(CONFIGS["bench"])
    sweep = Sweep.plan(cfg, load_scenario(str(short_sine_file), cfg.cylinder.stroke),
                       SHORT_SINE_VARY, 2, 3)
    with pytest.raises(Exception, match="holds cases.csv"):
        sweep.check(folder, resume=False)
    sweep.start(folder, ["ehss", "sweep", "--force"], resume=False, force=True)
    sweep.run(folder, local=True)
    sweep.finish(folder, plots=False)
    assert (folder / "cases.csv").read_text().startswith('"index",')
