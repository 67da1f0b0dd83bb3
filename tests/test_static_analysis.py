"""Static analysis: cppcheck with its MISRA C:2012 addon and clang-tidy on the generated C
(examples/bench.toml: the ehss profile; examples/bench-cia408.toml: the CANopen device's object
dictionary) and firmware/core (the control task, the CANopen services), ruff and mypy on the
Python.

Every C finding allowed to stay is listed with its reason and its exact count per file in
tests/static/deviations.toml; a count that differs in either direction fails (a fixed finding
too, so that the file never claims more than there is). docs/static-analysis.md says how to run
the tools by hand.
"""

from __future__ import annotations

import collections
import re
import shutil
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest

from ehss import config
from ehss.codegen.generate import generate
from ehss.codegen.writer import write_files
from ehss.firmware.sources import canopen_sources, task_sources

from .conftest import CONFIGS, ROOT, missing_tool

CORE = ROOT / "firmware" / "core"
CIA408_CONFIG = ROOT / "examples" / "bench-cia408.toml"
DEVIATIONS_FILE = Path(__file__).resolve().parent / "static" / "deviations.toml"
DEVIATIONS = tomllib.loads(DEVIATIONS_FILE.read_text(encoding="utf-8"))
GENERATED = "generated/"          # the prefix of generated files in the deviations file
GENERATED_CIA408 = "generated-cia408/"   # ... of those generated from CIA408_CONFIG
MISRA_PREFIX = "misra-c2012-"
MISRA_CATEGORIES = ("required", "advisory")   # mandatory rules cannot be deviated
CLANG_TIDY_CHECKS = "-*,bugprone-*,cert-*,clang-analyzer-*"
# ehss_ctrl.c is analysed in each of its preprocessor variants (ehss_ctrl.h), the rest once
CTRL_VARIANTS = ((), ("-DEHSS_NARROW_ARITH=1",), ("-DEHSS_PORTABLE_CLZ",))

Counts = dict[str, dict[str, int]]   # finding (rule or check id) -> {file: count}


@dataclass(frozen=True)
class CSources:
    gen: Path                 # the generated files of one config
    c_files: tuple[Path, ...]
    prefix: str = GENERATED   # how the deviations file names the files in gen

    def label(self, path: str | Path) -> str:
        """A file as the deviations file names it."""
        p = Path(path).resolve()
        if p.is_relative_to(self.gen):
            return self.prefix + p.relative_to(self.gen).as_posix()
        return p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else str(p)


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        missing_tool(f"{name} not found on PATH")
    return path


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> CSources:
    gen = write_files(generate(config.load(CONFIGS["bench"])),
                      tmp_path_factory.mktemp("static") / "gen").resolve()
    task_c, _ = task_sources(gen)
    return CSources(gen, tuple(task_c))


@pytest.fixture(scope="module")
def co_sources(tmp_path_factory: pytest.TempPathFactory) -> CSources:
    """The CANopen device (can.profile = "cia408"): its generated controller and object
    dictionary and the services of firmware/core, as every port compiles them."""
    gen = write_files(generate(config.load(CIA408_CONFIG)),
                      tmp_path_factory.mktemp("static-cia408") / "gen").resolve()
    co_c, _ = canopen_sources(gen)
    return CSources(gen, tuple(co_c), GENERATED_CIA408)


def _controller_again(src: CSources, label: str) -> bool:
    """A finding in the CANopen build's generated controller (ehss_ctrl.[ch]): the same
    template's output is counted in the bench run; it is analysed here only as the rest's
    context."""
    return label.startswith(src.prefix + "ehss_ctrl.")


# --- cppcheck and MISRA ----------------------------------------------------------------------

@dataclass(frozen=True)
class CppcheckFinding:
    id: str
    severity: str
    file: str
    line: int
    msg: str


def run_cppcheck(files: tuple[Path, ...], include: tuple[Path, ...],
                 label: Callable[[str], str]) -> list[CppcheckFinding]:
    """cppcheck with the misra addon on ``files``; its findings, from the XML report."""
    cmd = [_tool("cppcheck"), "--addon=misra", "--enable=warning,style,portability",
           "--std=c99", "--platform=arm32-wchar_t4", "--error-exitcode=1", "--quiet",
           "--suppress=missingIncludeSystem", "--xml", "--xml-version=2",
           *[f"-I{i}" for i in include], *map(str, files)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    try:
        root = ET.fromstring(r.stderr)
    except ET.ParseError:
        pytest.fail(f"cppcheck gave no XML report (exit {r.returncode}):\n{r.stdout}\n{r.stderr}")
    found = []
    for e in root.iter("error"):
        loc = e.find("location")
        found.append(CppcheckFinding(
            id=e.get("id", ""), severity=e.get("severity", ""), msg=e.get("msg", ""),
            file=label(loc.get("file", "")) if loc is not None else "(no file)",
            line=int(loc.get("line", "0")) if loc is not None else 0))
    assert r.returncode == (1 if found else 0), f"cppcheck exit {r.returncode}:\n{r.stdout}"
    return found


@pytest.fixture(scope="module")
def cppcheck_findings(sources: CSources, co_sources: CSources) -> list[CppcheckFinding]:
    """The findings of both runs: the ehss profile's task, the CANopen device."""
    co = run_cppcheck(co_sources.c_files, (co_sources.gen, CORE), co_sources.label)
    return [*run_cppcheck(sources.c_files, (sources.gen, CORE), sources.label),
            *(f for f in co if not _controller_again(co_sources, f.file))]


def _counts(pairs: list[tuple[str, str]]) -> Counts:
    out: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
    for key, file in pairs:
        out[key][file] += 1
    return {k: dict(sorted(c.items())) for k, c in sorted(out.items())}


def _expected(section: str) -> Counts:
    return {k: dict(sorted(v["counts"].items())) for k, v in DEVIATIONS.get(section, {}).items()}


def _toml_section(section: str, actual: Counts) -> str:
    """``actual`` in the deviations file's format, rationales kept (TODO where there is none)."""
    lines = []
    for key, counts in actual.items():
        old = DEVIATIONS.get(section, {}).get(key, {})
        lines.append(f'[{section}."{key}"]')
        if section == "misra":
            lines.append(f'category = "{old.get("category", "TODO required or advisory")}"')
        rationale = old.get("rationale", "TODO: why this finding stays")
        lines.append(f'rationale = """{rationale}"""')
        lines.append("counts = { " + ", ".join(f'"{f}" = {n}' for f, n in counts.items()) + " }")
        lines.append("")
    return "\n".join(lines)


def _check_counts(section: str, actual: Counts, what: str) -> None:
    expected = _expected(section)
    if actual == expected:
        return
    diff = []
    for key in sorted(set(actual) | set(expected)):
        for f in sorted(set(actual.get(key, {})) | set(expected.get(key, {}))):
            a, e = actual.get(key, {}).get(f, 0), expected.get(key, {}).get(f, 0)
            if a != e:
                diff.append(f"  {key} in {f}: found {a}, {DEVIATIONS_FILE.name} allows {e}")
    pytest.fail(f"{what} differ from {DEVIATIONS_FILE.relative_to(ROOT)}:\n" + "\n".join(diff)
                + "\nThe counts found, in the file's format (review, then paste):\n\n"
                + _toml_section(section, actual))


def test_cppcheck_reports_no_error_warning_or_portability_finding(
        cppcheck_findings: list[CppcheckFinding]) -> None:
    bad = [f for f in cppcheck_findings if f.severity != "style"]
    assert not bad, "cppcheck:\n" + "\n".join(
        f"  {f.file}:{f.line}: {f.severity} [{f.id}] {f.msg}" for f in bad)


def test_cppcheck_style_findings_are_the_listed_ones(
        cppcheck_findings: list[CppcheckFinding]) -> None:
    style = [(f.id, f.file) for f in cppcheck_findings
             if f.severity == "style" and not f.id.startswith(MISRA_PREFIX)]
    _check_counts("cppcheck", _counts(style), "cppcheck's style findings")


def test_misra_findings_are_the_deviated_ones(cppcheck_findings: list[CppcheckFinding]) -> None:
    misra = [(f.id.removeprefix(MISRA_PREFIX), f.file) for f in cppcheck_findings
             if f.id.startswith(MISRA_PREFIX)]
    _check_counts("misra", _counts(misra), "The MISRA C:2012 findings")


def test_misra_addon_reports_a_known_violation(tmp_path: Path) -> None:
    """The addon really runs: a file that breaks rules 14.4 and 15.5 is reported for both (an
    addon that silently did nothing would otherwise pass once no deviation is left)."""
    src = tmp_path / "bad.c"
    src.write_text("int f(int x);\nint f(int x)\n{\n    if (x) {\n        return 1;\n    }\n"
                   "    return 0;\n}\n")
    rules = {f.id for f in run_cppcheck((src,), (), str)}
    assert {MISRA_PREFIX + "14.4", MISRA_PREFIX + "15.5"} <= rules, rules


def test_deviations_file_gives_a_category_rationale_and_counts_for_each_entry() -> None:
    for section in ("misra", "cppcheck"):
        for key, entry in DEVIATIONS.get(section, {}).items():
            where = f'{DEVIATIONS_FILE.name} [{section}."{key}"]'
            if section == "misra":
                assert re.fullmatch(r"\d+\.\d+", key), f"{where}: a rule is written like 15.5"
                assert entry.get("category") in MISRA_CATEGORIES, \
                    f"{where}: category must be one of {MISRA_CATEGORIES}"
            assert len(entry.get("rationale", "").split()) >= 8, f"{where}: give a rationale"
            counts = entry.get("counts", {})
            assert counts and all(isinstance(n, int) and n > 0 for n in counts.values()), \
                f"{where}: counts are {{file = n}}, n >= 1"
    for check, entry in DEVIATIONS.get("clang_tidy_disabled", {}).items():
        assert len(entry.get("rationale", "").split()) >= 8, \
            f"{DEVIATIONS_FILE.name} [clang_tidy_disabled.{check}]: give a rationale"


# --- clang-tidy ------------------------------------------------------------------------------

CLANG_DIAG = re.compile(r"^(?P<file>[^\s:][^:]*):(?P<line>\d+):\d+: (?:warning|error): .*$", re.M)
NOLINT = re.compile(r"NOLINT(?:NEXTLINE|BEGIN|END)?(?P<rest>.*)")
NOLINT_WITH_REASON = re.compile(r"\([\w.,*-]+\)\s*[:-]?\s*\w+(?:\W+\w+){2,}")


def test_clang_tidy_is_clean(sources: CSources, co_sources: CSources) -> None:
    checks = CLANG_TIDY_CHECKS + "".join(f",-{c}" for c in DEVIATIONS["clang_tidy_disabled"])
    ctrl = sources.gen / "ehss_ctrl.c"
    co_files = tuple(c for c in co_sources.c_files if c.name != "ehss_ctrl.c")
    runs = ([(sources.c_files, (), sources.gen)]
            + [((ctrl,), v, sources.gen) for v in CTRL_VARIANTS[1:]]
            + [(co_files, (), co_sources.gen)])
    problems = []
    for files, defines, gen in runs:
        cmd = [_tool("clang-tidy"), f"-checks={checks}", "--warnings-as-errors=*",
               "--header-filter=.*", "--quiet", *map(str, files), "--",
               "-std=c99", f"-I{gen}", f"-I{CORE}", *defines]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        diags = [m.group(0) for m in CLANG_DIAG.finditer(r.stdout + r.stderr)]
        if r.returncode != 0 or diags:
            problems.append(f"{' '.join(defines) or 'default'} (exit {r.returncode}):\n"
                            + "\n".join(diags or [r.stdout + r.stderr]))
    assert not problems, "clang-tidy:\n" + "\n".join(problems)


def test_clang_tidy_is_clean_with_the_feedforward(tmp_path: Path) -> None:
    """The loop step's other shape: the 16 MPa axis with controller.feedforward on (its P_1
    check and the feedforward's code), both arithmetic paths."""
    doc = config.to_dict(config.load(CONFIGS["bench"].parent / "axis-16mpa.toml"))
    doc["controller"]["feedforward"] = True
    gen = write_files(generate(config.from_dict(doc)), tmp_path / "gen").resolve()
    checks = CLANG_TIDY_CHECKS + "".join(f",-{c}" for c in DEVIATIONS["clang_tidy_disabled"])
    for defines in ((), ("-DEHSS_NARROW_ARITH=1",)):
        cmd = [_tool("clang-tidy"), f"-checks={checks}", "--warnings-as-errors=*",
               "--header-filter=.*", "--quiet", str(gen / "ehss_ctrl.c"), "--", "-std=c99",
               f"-I{gen}", *defines]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        diags = [m.group(0) for m in CLANG_DIAG.finditer(r.stdout + r.stderr)]
        assert r.returncode == 0 and not diags, "\n".join(diags or [r.stdout + r.stderr])


def test_every_nolint_names_its_check_and_reason(sources: CSources,
                                                 co_sources: CSources) -> None:
    files = [(src, p) for src in (sources, co_sources) for p in src.gen.glob("*.[ch]")]
    files += [(sources, p) for p in CORE.glob("*.[ch]")]
    bare = [f"{src.label(p)}:{i}: {line.strip()}"
            for src, p in files for i, line in enumerate(p.read_text().splitlines(), 1)
            for m in [NOLINT.search(line)] if m and not NOLINT_WITH_REASON.match(m["rest"])]
    assert not bare, ("a NOLINT names the check and says why, "
                      "`NOLINT(check-name): reason`:\n" + "\n".join(bare))


# --- Python ----------------------------------------------------------------------------------

def _python_tool(module: str, *args: str) -> subprocess.CompletedProcess[str]:
    probe = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True)
    if probe.returncode != 0:
        pytest.fail(f"{module} is not installed in {sys.executable}: it is in the dev extra "
                    "(pip install -e '.[dev]', which `make test` does)")
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)


def test_ruff_is_clean() -> None:
    r = _python_tool("ruff", "check", "--no-cache", "--output-format=concise", ".")
    assert r.returncode == 0, f"ruff (rules in pyproject [tool.ruff]):\n{r.stdout}{r.stderr}"


def test_mypy_is_clean(tmp_path: Path) -> None:
    r = _python_tool("mypy", "--cache-dir", str(tmp_path / "mypy-cache"))
    assert r.returncode == 0, f"mypy (pyproject [tool.mypy]):\n{r.stdout}{r.stderr}"
