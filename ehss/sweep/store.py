"""A sweep's folder: its definition, the finished batches, the tables of every case.

``DIR/sweep.json`` holds the definition (:func:`ehss.sweep.spec.definition`) with its hash,
written before the first case runs; each finished batch is one Parquet file in ``DIR/parts/``
(written to a temporary name, then renamed, so an interrupted sweep leaves only whole batches);
``DIR/cases.parquet`` and ``DIR/cases.csv`` are every case in index order, written at the end
from the parts. ``--resume`` reads the parts to find the cases that have no result yet.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Sequence

import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from ehss.config.errors import EhssError

from .cases import FIGURES, MODES
from .spec import Vary, definition_sha256, difference

PARTS = "parts"
SWEEP_JSON = "sweep.json"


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


def start(out: Path, defn: dict[str, Any], meta: dict[str, Any], *, resume: bool) -> None:
    """Check the folder against ``--resume`` and write sweep.json."""
    path = out / SWEEP_JSON
    sha = definition_sha256(defn)
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise EhssError(f"-o {out}: cannot read {SWEEP_JSON}: {e}") from None
        if not resume:
            raise EhssError(f"-o {out}: holds a sweep already ({SWEEP_JSON}); allowed: "
                            "--resume to finish it, or another folder")
        if old.get("definition_sha256") != sha:
            diff = difference(old.get("definition", {}), defn) or "its definition"
            raise EhssError(f"--resume: the sweep in {out} differs in {diff}; allowed: the "
                            "same definition, or another folder")
    elif resume:
        raise EhssError(f"--resume: {out} holds no sweep ({SWEEP_JSON} is missing)")
    doc = {**meta, "definition": defn, "definition_sha256": sha}
    _write_text(path, json.dumps(doc, indent=2) + "\n")
    (out / PARTS).mkdir(exist_ok=True)


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_batch(out: Path, rows: Sequence[dict[str, Any]], sch: pa.Schema) -> Path:
    """One finished batch into DIR/parts, whole or not at all."""
    first, last = rows[0]["index"], rows[-1]["index"]
    path = out / PARTS / f"cases-{first:07d}-{last:07d}.parquet"
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(pa.Table.from_pylist(list(rows), schema=sch), tmp)
    os.replace(tmp, path)
    return path


def finished(out: Path, sch: pa.Schema) -> list[dict[str, Any]]:
    """Every case row of the finished batches, in index order."""
    parts = sorted((out / PARTS).glob("cases-*.parquet"))
    rows: list[dict[str, Any]] = []
    for p in parts:
        try:
            rows += pq.read_table(p, schema=sch).to_pylist()
        except (OSError, pa.ArrowException) as e:
            raise EhssError(f"{p}: cannot read a finished batch: {e}; delete it to run its "
                            "cases again") from None
    return sorted(rows, key=lambda r: int(r["index"]))


def write_tables(out: Path, rows: Sequence[dict[str, Any]], sch: pa.Schema) -> list[Path]:
    """cases.parquet and cases.csv of every case."""
    table = pa.Table.from_pylist(list(rows), schema=sch)
    paths = [out / "cases.parquet", out / "cases.csv"]
    tmp = [p.with_name(p.name + ".tmp") for p in paths]
    pq.write_table(table, tmp[0])
    pa_csv.write_csv(table, tmp[1])
    for t, p in zip(tmp, paths):
        os.replace(t, p)
    return paths
