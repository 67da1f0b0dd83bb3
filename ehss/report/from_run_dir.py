"""The report of a run folder (an output of ``ehss demo``, ``generate``, ``sim``, ``hil`` or
``firmware``): what is there is shown, nothing is run.

* generated C: the first ``manifest.json`` found (the folder beside it holds the files and the
  DBC it names);
* closed-loop runs: each ``summary.json`` (``{"runs": [...]}`` or one run's summary; the
  per-run copies in ``comp-on/``/``comp-off/`` beside a top-level one are not repeated) with
  the PNG plots of its folder;
* firmware: each ``size.json`` of ``ehss firmware``.

A run folder holds no ``verify`` result nor firmware cost figures: those say "not run".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from ehss.codegen.dbc import load_dbc_file
from ehss.config.errors import EhssError
from ehss.hil.sim.outputs import run_dir_name

from .content import (SECTIONS, Report, Section, assemble, can_section, closed_loop_section,
                      files_section, firmware_size_tables, overview, quantities_section,
                      read_json)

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


def run_groups(folder: Path) -> list[tuple[str, list[dict[str, Any]], list[Path]]]:
    """(where, summaries, PNG plots) of every summary.json under ``folder``."""
    groups = []
    for path in found_files(folder, "summary.json"):
        if path.parent.name in PER_RUN_FOLDERS and (path.parent.parent / "summary.json").is_file():
            continue
        data = read_json(path)
        runs = data.get("runs") if isinstance(data, dict) and "runs" in data else [data]
        if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs) or not runs:
            raise EhssError(f"{path}: not a summary of ehss sim or hil (expected an object, "
                            "or {\"runs\": [objects]})")
        groups.append((_where(folder, path.parent), runs, sorted(path.parent.glob("*.png"))))
    return groups


def _firmware(folder: Path) -> Section | None:
    tables = []
    for path in found_files(folder, "size.json"):
        size = read_json(path)
        if not (isinstance(size, dict) and isinstance(size.get("objects"), dict)):
            raise EhssError(f"{path}: not a size report of ehss firmware (no \"objects\")")
        tables += firmware_size_tables(size)
    if not tables:
        return None
    return Section("firmware", SECTIONS["firmware"], tables=tables,
                   note="cost tables (instructions and cycles per call): not run; a run folder "
                        "holds none (`ehss report CONFIG` measures them)")


def report_for_run_dir(folder: Path, *, command: str, date: str) -> Report:
    """The page for what ``folder`` holds."""
    found: dict[str, Section] = {}
    missing = {"verify": NOT_RUN_VERIFY}
    manifests = list(found_files(folder, "manifest.json"))
    manifest: dict[str, Any] = {}
    if manifests:
        gen = manifests[0].parent
        manifest = read_json(manifests[0])
        if not isinstance(manifest, dict):
            raise EhssError(f"{manifests[0]}: not a manifest of ehss generate (not an object)")
        files = {p.name: p.read_bytes() for p in sorted(gen.iterdir())
                 if p.is_file() and not p.name.startswith(".")}
        found["files"] = files_section(files, f"in {_where(folder, gen)}")
        found["quantities"] = quantities_section(manifest)
        can = manifest.get("can")
        if isinstance(can, dict) and isinstance(can.get("dbc"), str):
            dbc = gen / Path(can["dbc"]).name        # only a file beside the manifest
            if dbc.is_file():
                found["can"] = can_section(load_dbc_file(dbc), can, _where(folder, dbc))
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
    name = manifest.get("name")
    return assemble(f"ehss report: {name if isinstance(name, str) else folder.name}", found,
                    missing)
