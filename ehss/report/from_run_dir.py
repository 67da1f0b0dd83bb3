"""The report of a run folder (an output of ``ehss demo``, ``generate``, ``sim``, ``hil`` or
``firmware``): what is there is shown, nothing is run.

* generated C: the first ``manifest.json`` found (the folder beside it holds the files and the
  DBC it names);
* closed-loop runs: each ``summary.json`` (``{"runs": [...]}`` or one run's summary; the
  per-run copies in ``comp-on/``/``comp-off/`` beside a top-level one are not repeated) with
  the PNG plots of its folder;
* firmware: each ``size.json`` of ``ehss firmware``;
* the bench: the ``config.toml`` a command wrote beside its files (the shallowest one that
  loads), for the bench's figures and what the compensator does on it; a summary's runs are set
  beside the paper's numbers only where the config.toml of their folder is the paper's bench
  and their scenario the paper's.

Every JSON file is checked against its schema first (:mod:`ehss.report.run_files`), every file
read bounded and only if it is a regular file: a folder that was tampered with is one error
naming the file, or (a "PNG" that is not one) a note on the page.

A run folder holds no ``verify`` result nor firmware cost figures: those say "not run".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from ehss.codegen.dbc import load_dbc
from ehss.config import Config, load
from ehss.config.errors import EhssError, InputFileError
from ehss.config.files import DBC_BYTES_MAX, GENERATED_BYTES_MAX, read_bytes
from ehss.hil.sim.outputs import run_dir_name
from ehss.hil.sim.paper import is_papers_run

from .content import (SECTIONS, Report, RunGroup, Section, assemble, can_section,
                      closed_loop_section, files_section, firmware_size_tables, overview,
                      quantities_section)
from .run_files import read_checked
from .verdict import Check, run_check, verdict_section

PER_RUN_FOLDERS = {run_dir_name(True), run_dir_name(False)}
NOT_RUN_VERIFY = ("not run: a run folder holds no verify result (`ehss report CONFIG` runs it, "
                  "as does `ehss verify CONFIG`)")


def found_files(folder: Path, name: str) -> Iterator[Path]:
    """Files called ``name`` under ``folder``, shallowest first, hidden folders left out."""
    hits = (p for p in folder.rglob(name)
            if p.is_file() and not any(part.startswith(".")
                                       for part in p.relative_to(folder).parts))
    return iter(sorted(hits, key=lambda p: (len(p.parts), str(p))))


def _where(folder: Path, p: Path) -> str:
    rel = p.relative_to(folder).as_posix()
    return rel if rel != "." else folder.name


def _read(path: Path, limit: int) -> bytes:
    try:
        return read_bytes(path, limit)
    except InputFileError as e:
        raise EhssError(str(e)) from None


def _dbc(path: Path) -> object:
    try:
        return load_dbc(_read(path, DBC_BYTES_MAX).decode("utf-8"))
    except EhssError:
        raise
    except Exception as e:  # noqa: BLE001 - cantools raises several types
        raise EhssError(f"{path}: not a valid DBC: {type(e).__name__}") from None


def _config_in(folder: Path) -> Config | None:
    """The config.toml a command wrote into ``folder``, or None (none there, or one that does
    not load: a run folder is input)."""
    path = folder / "config.toml"
    if not path.is_file():
        return None
    try:
        return load(path)
    except EhssError:
        return None


def run_groups(folder: Path, cfg: Config | None = None) -> list[RunGroup]:
    """The runs of every summary.json under ``folder``, each with the PNG plots of its folder;
    the paper's experiment where the runs' config (``cfg``, else their folder's config.toml)
    is the paper's bench and their scenario the paper's."""
    groups = []
    for path in found_files(folder, "summary.json"):
        if path.parent.name in PER_RUN_FOLDERS and (path.parent.parent / "summary.json").is_file():
            continue
        data = read_checked(path)
        runs = data["runs"] if "runs" in data else [data]
        bench = cfg or _config_in(path.parent)
        papers = bench is not None and all(is_papers_run(bench, str(r.get("scenario")))
                                           for r in runs)
        groups.append(RunGroup(_where(folder, path.parent), runs,
                               sorted(path.parent.glob("*.png")), papers=papers))
    return groups


def bench_config(folder: Path) -> Config | None:
    """The shallowest config.toml under ``folder`` that loads, or None."""
    for path in found_files(folder, "config.toml"):
        cfg = _config_in(path.parent)
        if cfg is not None:
            return cfg
    return None


def _firmware(folder: Path) -> Section | None:
    tables = []
    for path in found_files(folder, "size.json"):
        size = read_checked(path)
        tables += firmware_size_tables(size)
    if not tables:
        return None
    return Section("firmware", SECTIONS["firmware"], tables=tables,
                   note="cost tables (instructions and cycles per call): not run; a run folder "
                        "holds none (`ehss report CONFIG` measures them)")


def report_for_run_dir(folder: Path, *, command: str, date: str) -> Report:
    """The page for what ``folder`` holds."""
    found: dict[str, Section] = {}
    missing = {"verify": NOT_RUN_VERIFY,
               "identification": "not run: a run folder's report (ehss report FITTED.toml "
                                 "shows the identification of a fitted config)"}
    manifests = list(found_files(folder, "manifest.json"))
    manifest: dict[str, Any] = {}
    if manifests:
        gen = manifests[0].parent
        manifest = read_checked(manifests[0])
        files = {p.name: _read(p, GENERATED_BYTES_MAX) for p in sorted(gen.iterdir())
                 if p.is_file() and not p.name.startswith(".")}
        found["files"] = files_section(files, f"in {_where(folder, gen)}")
        found["quantities"] = quantities_section(manifest)
        can = manifest.get("can")
        if isinstance(can, dict) and isinstance(can.get("dbc"), str):
            dbc = gen / Path(can["dbc"]).name        # only a file beside the manifest
            if dbc.is_file():
                found["can"] = can_section(_dbc(dbc), can, _where(folder, dbc))
            else:
                missing["can"] = f"not found: {_where(folder, dbc)}, named by manifest.json"
        else:
            missing["can"] = "manifest.json names no CAN database"
    else:
        why = "not run: no manifest.json (generated C) in this folder"
        missing.update(files=why, quantities=why, can=why)
    others = ", ".join(_where(folder, p) for p in manifests[1:])
    rows = [("bench", manifest.get("name", "unknown: no manifest.json")),
            ("run folder", str(folder)),
            ("config sha256", manifest.get("config_sha256", "unknown")),
            ("generator", f"ehss {manifest['generator_version']}" if "generator_version"
             in manifest else "unknown"),
            ("date (UTC)", date), ("command", command)]
    if others:
        rows.append(("other manifests (not shown)", others))
    found["overview"] = overview("The run folder and this report", rows)
    groups = run_groups(folder)
    if groups:
        found["closed-loop"] = closed_loop_section(groups)
    else:
        missing["closed-loop"] = "not run: no summary.json of ehss sim or hil in this folder"
    fw = _firmware(folder)
    if fw is not None:
        found["firmware"] = fw
    else:
        missing["firmware"] = "not run: no size.json of ehss firmware in this folder"
    checks = [Check("generated C against the double model", "not run",
                    "a run folder holds no verify result")]
    checks += [run_check(g) for g in groups]
    cfg = bench_config(folder)
    if groups or cfg is not None:
        found["verdict"] = verdict_section(
            checks=checks, groups=groups, cfg=cfg,
            why_no_config="no config.toml in this folder that loads: the bench's data and what "
                          "the compensator does on it are not shown")
    else:
        missing["verdict"] = ("not run: no runs and no config.toml in this folder (ehss report "
                              "CONFIG runs everything)")
    name = manifest.get("name")
    return assemble(f"ehss report: {name if isinstance(name, str) else folder.name}", found,
                    missing)
