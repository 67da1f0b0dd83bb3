"""A sweep's folder: its definition, the finished batches, the tables of every case.

``DIR/sweep.json`` holds the definition (:func:`ehss.sweep.spec.definition`) with its hash and
whether the sweep is complete (``"complete": false`` with the ``"reason"`` until the tables are
written; a sweep that stopped says why if the disk still takes it), written once the cluster
is reached and before the first case runs; each finished batch is one Parquet file in
``DIR/parts/``
(``cases-FIRST-LAST.parquet``); ``DIR/cases.parquet`` and ``DIR/cases.csv`` are every case in
index order, written at the end from the parts. Every file is written whole
(:func:`ehss.config.files.replaced`: a temporary name, then a rename), so an interrupted sweep
leaves only whole batches and no temporary file.

``--resume`` trusts nothing it reads back (:func:`check_folder`, :func:`finished`): sweep.json
must match :data:`SWEEP_SCHEMA` and the definition of the command; ``parts`` must be the folder
the sweep made, holding only regular files named as above (anything else, a symbolic link
included, is a stranger and refused by name); each part's rows must be the cases its name
claims, each case's index and drawn values equal to what this sweep draws, no case in two
parts. A refusal names the file and writes nothing.
"""

from __future__ import annotations

import json
import os
import re
import stat
from pathlib import Path
from typing import Any, Sequence

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from ehss.config.documents import HEX64, checked
from ehss.config.errors import EhssError, InputFileError, IOFailure
from ehss.config.files import (JSON_BYTES_MAX, check_out_folder, read_json, regular_file,
                               replaced, write_text)

from .cases import FIGURES, MODES, STATUSES
from .spec import Value, Vary, definition_sha256, difference

PARTS = "parts"
SWEEP_JSON = "sweep.json"
TABLE_FILES = ("cases.parquet", "cases.csv")     # every case, written at the end
PART_NAME = re.compile(r"cases-([0-9]{7})-([0-9]{7})\.parquet")
PART_BYTES_MAX = 16 << 20     # a batch of at most 25 cases is some 20 KiB
# the reason sweep.json gives while the sweep runs; a sweep that stops replaces it with its
# cause if it still can (on a full disk it may not), so it is true of either
RUNNING = ("not finished: the sweep is running, or it stopped before it could record why "
           "(--resume finishes it)")
_NUMBER = {"type": ["integer", "string"]}
SWEEP_SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": ["definition", "definition_sha256"],
    "properties": {
        "definition": {
            "type": "object",
            "required": ["scenario", "scenario_values", "config_sha256", "flow_table_sha256",
                         "vary", "n", "seed"],
            "properties": {
                "scenario": {"type": "string"}, "scenario_values": {"type": "object"},
                "config_sha256": HEX64,
                "flow_table_sha256": {"oneOf": [HEX64, {"type": "null"}]},
                "vary": {"type": "array", "items": {"type": "string"}},
                "n": {"type": "integer", "minimum": 1},
                "seed": {"type": "integer", "minimum": 0}}},
        "definition_sha256": HEX64,
        "complete": {"type": "boolean"},
        "reason": {"type": "string"},
        "cases": {"type": "integer", "minimum": 0},
    },
}


def schema(varies: Sequence[Vary]) -> pa.Schema:
    """The columns of the case table: index, status, error, the sampled values, the figures."""
    types = {float: pa.float64(), int: pa.int64(), str: pa.string()}
    cols = [("index", pa.int64()), ("status", pa.string()), ("error", pa.string())]
    cols += [(v.key, types[v.tp]) for v in varies]
    for mode in MODES:
        cols += [(f"{f}_{mode}", pa.int64() if f == "fault_steps" else pa.float64())
                 for f, _, _ in FIGURES]
        cols.append((f"diverged_{mode}", pa.bool_()))
    return pa.schema(cols)


def _read_sweep_json(out: Path) -> dict[str, Any]:
    path = out / SWEEP_JSON
    try:
        doc = checked(read_json(path, JSON_BYTES_MAX), SWEEP_SCHEMA, str(path),
                      "the record of a sweep")
    except InputFileError as e:
        raise EhssError(f"--resume: {e}; allowed: the folder of a sweep, or another folder"
                        ) from None
    return dict(doc)


def check_folder(out: Path, defn: dict[str, Any], *, resume: bool,
                 outputs: Sequence[str] = (), force: bool = False) -> None:
    """Whether ``out`` may take this sweep: a new sweep needs a folder without one, where
    none of ``outputs`` (the files it will write) is a file ehss did not write unless
    ``force`` (:func:`~ehss.config.files.check_out_folder`), and no ``parts`` but an empty
    folder (whatever is there would be read as the sweep's batches); a resumed one the folder
    of a sweep with the same definition. Reads only; writes nothing."""
    path = out / SWEEP_JSON
    if out.exists() and not out.is_dir():
        raise EhssError(f"-o {out}: exists and is not a folder")
    if not resume:
        if path.exists() or path.is_symlink():
            raise EhssError(f"-o {out}: holds a sweep already ({SWEEP_JSON}); allowed: "
                            "--resume to finish it, or another folder")
        check_out_folder(out, (SWEEP_JSON, PARTS, *TABLE_FILES, *outputs), force=force)
        parts = out / PARTS
        if os.path.lexists(parts) and (parts.is_symlink() or not parts.is_dir()
                                       or any(parts.iterdir())):
            raise EhssError(f"-o {out}: {PARTS} is there and is no empty folder; allowed: a "
                            f"folder without {PARTS} or with an empty one (a new sweep keeps "
                            "its batches there and would read anything else as its own; "
                            "--force does not delete it)")
        return
    if not out.is_dir():
        raise EhssError(f"--resume: {out} is no folder (there is no sweep to finish); "
                        "allowed: the folder of a sweep")
    if not (path.exists() or path.is_symlink()):
        raise EhssError(f"--resume: {out} holds no sweep ({SWEEP_JSON} is missing)")
    old = _read_sweep_json(out)
    if old["definition_sha256"] != definition_sha256(defn):
        diff = difference(old["definition"], defn) or "its definition"
        raise EhssError(f"--resume: the sweep in {out} differs in {diff}; allowed: the "
                        "same definition, or another folder")
    _parts_folder(out)


def _parts_folder(out: Path) -> Path | None:
    """DIR/parts if it is there as a real folder (None if missing); a refusal naming it if it
    is anything else."""
    parts = out / PARTS
    try:
        st = os.lstat(parts)
    except FileNotFoundError:
        return None
    if not stat.S_ISDIR(st.st_mode):
        kind = "a symbolic link" if stat.S_ISLNK(st.st_mode) else "not a folder"
        raise EhssError(f"--resume: {parts} is {kind}; allowed: the folder of finished "
                        "batches the sweep made")
    return parts


def start(out: Path, defn: dict[str, Any], meta: dict[str, Any], *, resume: bool) -> None:
    """Write sweep.json (marked incomplete) and make DIR/parts; a resumed sweep keeps its
    batches (and drops a temporary file a killed run left)."""
    path = out / SWEEP_JSON
    doc = {**meta, "definition": defn, "definition_sha256": definition_sha256(defn),
           "complete": False, "reason": RUNNING}
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / PARTS).mkdir(exist_ok=True)
    except OSError as e:
        raise IOFailure(f"-o {out}: cannot make the sweep's folder: {e.strerror or e}"
                        ) from None
    if resume:
        for p in (out / PARTS).iterdir():
            if p.name.startswith(".") and p.name.endswith(".tmp") and p.is_file():
                p.unlink()
    write_text(path, json.dumps(doc, indent=2) + "\n")


def mark(out: Path, *, complete: bool, reason: str = "") -> None:
    """Record in sweep.json whether the sweep is complete (and why not)."""
    path = out / SWEEP_JSON
    doc = _read_sweep_json(out)
    doc["complete"] = complete
    if complete:
        doc.pop("reason", None)
    else:
        doc["reason"] = reason
    write_text(path, json.dumps(doc, indent=2) + "\n")


def write_batch(out: Path, rows: Sequence[dict[str, Any]], sch: pa.Schema) -> Path:
    """One finished batch into DIR/parts, whole or not at all."""
    first, last = rows[0]["index"], rows[-1]["index"]
    path = out / PARTS / f"cases-{first:07d}-{last:07d}.parquet"
    with replaced(path) as tmp:
        _write_parquet(pa.Table.from_pylist(list(rows), schema=sch), tmp, path)
    return path


def _write_parquet(table: pa.Table, tmp: Path, path: Path) -> None:
    try:
        pq.write_table(table, tmp)
    except pa.ArrowException as e:
        raise IOFailure(f"{path}: cannot write: {str(e).splitlines()[0][:200]}") from None


def _rows_of_part(p: Path, sch: pa.Schema) -> list[dict[str, Any]]:
    try:
        regular_file(p, PART_BYTES_MAX)
        return list(pq.read_table(p, schema=sch).to_pylist())
    except InputFileError as e:
        raise EhssError(f"--resume: {e}; delete it to run its cases again") from None
    except (OSError, pa.ArrowException) as e:
        detail = str(e).splitlines()[0][:200] if str(e) else type(e).__name__
        raise EhssError(f"--resume: {p}: cannot read a finished batch: {detail}; delete it "
                        "to run its cases again") from None


def _same(stored: Any, drawn: Value) -> bool:
    return type(stored) is type(drawn) and stored == drawn


def _check_part(p: Path, rows: list[dict[str, Any]], first: int, last: int,
                cases: Sequence[dict[str, Value]]) -> None:
    """The rows of a part against the cases this sweep draws (see the module docstring)."""
    def refuse(why: str) -> EhssError:
        return EhssError(f"--resume: {p}: {why}; it is not a batch of this sweep: delete it "
                         "to run its cases again")
    if not rows or not first <= last < len(cases):
        raise refuse(f"names cases {first}..{last} of a sweep of {len(cases)}")
    for r in rows:
        i = r.get("index")
        if not isinstance(i, int) or not first <= i <= last:
            raise refuse(f"holds case {i!r}, outside the cases {first}..{last} its name claims")
        if r.get("status") not in STATUSES:
            raise refuse(f"case {i} has the status {str(r.get('status'))[:20]!r}")
        for key, want in cases[i].items():
            if not _same(r.get(key), want):
                raise refuse(f"case {i} holds {key} = {r.get(key)!r}, this sweep draws "
                             f"{want!r}")


def finished(out: Path, sch: pa.Schema, cases: Sequence[dict[str, Value]]
             ) -> list[dict[str, Any]]:
    """Every case row of the finished batches, in index order, each checked against
    ``cases`` (the cases this sweep draws; see the module docstring)."""
    parts = _parts_folder(out)
    if parts is None:
        return []
    rows: list[dict[str, Any]] = []
    where: dict[int, Path] = {}
    for p in sorted(parts.iterdir()):
        if p.name.startswith(".") and p.name.endswith(".tmp"):
            continue                    # a temporary file of a killed run: not a batch
        m = PART_NAME.fullmatch(p.name)
        if m is None:
            raise EhssError(f"--resume: {p}: not a batch of a sweep (allowed in {parts}: "
                            "cases-FIRST-LAST.parquet files the sweep wrote)")
        part = _rows_of_part(p, sch)
        _check_part(p, part, int(m.group(1)), int(m.group(2)), cases)
        for r in part:
            i = int(r["index"])
            if i in where:
                raise EhssError(f"--resume: case {i} is in two batches, {where[i].name} and "
                                f"{p.name} in {parts}; allowed: each case once: delete one")
            where[i] = p
        rows += part
    return sorted(rows, key=lambda r: int(r["index"]))


def write_tables(out: Path, rows: Sequence[dict[str, Any]], sch: pa.Schema) -> list[Path]:
    """cases.parquet and cases.csv of every case."""
    table = pa.Table.from_pylist(list(rows), schema=sch)
    paths = [out / name for name in TABLE_FILES]
    for p in paths:
        if p.is_dir() and not p.is_symlink():
            raise IOFailure(f"{p}: cannot write: a folder is in the way")
    with replaced(paths[0]) as tmp:
        _write_parquet(table, tmp, paths[0])
    with replaced(paths[1]) as tmp:
        try:
            pa_csv.write_csv(table, tmp)
        except pa.ArrowException as e:
            raise IOFailure(f"{paths[1]}: cannot write: {str(e).splitlines()[0][:200]}"
                            ) from None
    return paths
