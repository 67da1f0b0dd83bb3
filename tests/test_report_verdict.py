"""The report's opening section on any bench: the verdict from what was checked, the paper's
numbers only beside the paper's experiment, what the compensator does on the bench, the
constants without raw dictionaries, and a page made without the ARM cross toolchain (as on a
fresh machine where `make demo` is the first command)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path


from ehss.codegen.generate import generate
from ehss.codegen.writer import write_files
from ehss.config import Config, load
from ehss.hil.sim import paper, scenarios
from ehss.report.compensator import edge_effect, in_words
from ehss.report.content import RunGroup, constants_tables
from ehss.report.from_run_dir import run_groups
from ehss.report.verdict import Check, aims_check, overall, run_check

from .conftest import CONFIGS, ROOT
from .per_edge_and_schedule_configs import write_config

SUMMARIES = [{"scenario": "sine-heavy-load", "compensator": False, "max_abs_error_mm": 0.9},
             {"scenario": "sine-heavy-load", "compensator": True, "max_abs_error_mm": 0.4}]


def test_the_papers_bench_is_recognised_by_its_physics(bench_cfg: Config,
                                                       alt_cfg: Config) -> None:
    assert paper.is_papers_bench(replace(bench_cfg, name="my copy"))
    assert not paper.is_papers_bench(alt_cfg)
    gain = replace(bench_cfg, controller=replace(bench_cfg.controller, K_p=900.0))
    assert not paper.is_papers_bench(gain), "another gain is another experiment"
    sc = scenarios.load("sine-heavy-load")
    assert paper.is_papers_run(bench_cfg, sc.with_(periods=1.0))
    assert not paper.is_papers_run(bench_cfg, sc.with_(amplitude_m=0.01))
    assert not paper.is_papers_run(bench_cfg, scenarios.load("dp-sweep"))


def _runs_with(tmp: Path, config: Path) -> Path:
    """A run folder of the sine-heavy-load summaries, with ``config`` as its config.toml."""
    run = tmp / config.stem
    run.mkdir()
    (run / "summary.json").write_text(json.dumps({"runs": SUMMARIES}))
    shutil.copy(config, run / "config.toml")
    return run


def test_paper_numbers_only_beside_the_papers_bench(tmp_path: Path) -> None:
    (ours,) = run_groups(_runs_with(tmp_path, CONFIGS["bench"]))
    (theirs,) = run_groups(_runs_with(tmp_path, CONFIGS["alt"]))
    assert ours.papers and not theirs.papers


def test_a_fault_or_a_missed_aim_fails_the_verdict() -> None:
    ok = run_check(RunGroup("sim", SUMMARIES))
    assert ok.result == "PASS" and "on / off 0.44" in ok.figures
    fault = {"node": "python", "code": 3, "name": "P1_IMPLAUSIBLE", "period": 17}
    bad = run_check(RunGroup("hil", [SUMMARIES[0], {**SUMMARIES[1], "faults": [fault]}]))
    assert bad.result == "FAIL" and "python P1_IMPLAUSIBLE at period 17" in bad.figures
    assert overall([ok, bad]) == "FAIL" and overall([ok]) == "PASS"
    missed = aims_check(["M0+ static bound <= 250 instructions: NOT met (x)",
                         "M3 static bound <= 80 instructions: met (y)",
                         "M4F cycles <= 1.5 x the hard-float formula: not measured"], "")
    assert missed.result == "FAIL" and missed.figures.startswith("1 of 2 met")
    assert overall([Check("a", "not run", "")]) == ""


def test_the_compensator_on_a_high_pressure_bench_is_mostly_load_pressure(
        bench_cfg: Config, alt_cfg: Config) -> None:
    papers, high = edge_effect(bench_cfg, "pa"), edge_effect(alt_cfg, "pa")
    for e in (papers, high):
        # C_d <= C_dt: the compensator never opens less than a turbulent orifice needs
        assert e.laminar_factor[0] >= 1.0 - 1e-9
    assert high.laminar_share < papers.laminar_share
    assert "mostly a load-pressure correction" in in_words(high)
    assert "laminar-flow correction" in in_words(papers)
    thick = replace(bench_cfg, oil=replace(bench_cfg.oil, nu=4 * bench_cfg.oil.nu))
    assert edge_effect(thick, "pa").laminar_share > papers.laminar_share


def test_constants_are_grouped_without_raw_dictionaries(tmp_path: Path) -> None:
    cfg = write_config(tmp_path, "sched", scheduled=True, per_edge=True)
    manifest = json.loads(generate(cfg)["manifest.json"])
    tables = constants_tables(manifest)
    captions = [t.caption for t in tables]
    assert any("Each compensated edge" in c for c in captions)
    sets = next(t for t in tables if t.caption.startswith("Its constant sets"))
    assert len(sets.rows) == len(manifest["compensator"]["oil_temp_schedule"]["sets"]) > 1
    for t in tables:
        for row in t.rows:
            for c in row:
                assert "{" not in c and "[" not in c and "'" not in c, (t.caption, c)


def _path_without_arm(tmp: Path) -> str:
    """A PATH with every program of this one but arm-none-eabi-*, the interpreter's folder
    first."""
    shown = tmp / "bin"
    shown.mkdir()
    for folder in [str(Path(sys.executable).parent), *os.environ.get("PATH", "").split(":")]:
        d = Path(folder)
        if not d.is_dir():
            continue
        for exe in d.iterdir():
            if exe.name.startswith("arm-none-eabi-") or (shown / exe.name).exists():
                continue
            if exe.is_file() and os.access(exe, os.X_OK):
                (shown / exe.name).symlink_to(exe)
    return str(shown)


def test_report_without_the_arm_toolchain_shows_the_rest_and_names_what_is_missing(
        tmp_path: Path) -> None:
    """`make demo`'s last step on a machine without arm-none-eabi-gcc: the report of the config
    with the demo's runs."""
    runs = tmp_path / "demo"
    write_files(generate(load(CONFIGS["bench"])), runs / "gen")
    (runs / "sim").mkdir()
    (runs / "sim" / "summary.json").write_text(json.dumps({"runs": SUMMARIES}))
    env = {**os.environ, "PATH": _path_without_arm(tmp_path)}
    assert shutil.which("arm-none-eabi-gcc", path=env["PATH"]) is None
    assert shutil.which("gcc", path=env["PATH"]) is not None
    out = tmp_path / "report.html"
    r = subprocess.run([sys.executable, "-m", "ehss", "report", str(CONFIGS["bench"]), "--runs",
                        str(runs), "-o", str(out)], cwd=ROOT, env=env, capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "arm-none-eabi-gcc" in err[0] and "gcc-arm-none-eabi" in err[0], err
    html = out.read_text()
    assert html.count("arm-none-eabi-gcc not found on PATH") == 1, "one note in the page"
    assert "verdict-PASS" in html and "Q format" in html and "0x101" in html
    assert "Firmware size and cost" in r.stdout and "not run" in r.stdout
