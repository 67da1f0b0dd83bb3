"""Writing recorded runs: ``run.csv`` and ``summary.json`` per run, the overlaid plots.

Used by ``ehss sim`` and by the CAN runner alike. One run writes into the output folder itself;
several (compensator off and on) each into ``comp-off/`` / ``comp-on/`` (:func:`run_dir_name`),
with a top-level ``summary.json`` of ``{"runs": [...]}`` and the plots of all of them overlaid
in the output folder.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
from typing import Any, Sequence

from ehss.config import Config

from .records import Array, Record


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_csv(path: Path, cols: dict[str, Array]) -> None:
    """The columns as CSV, a header row of their names then 9 significant digits a value."""
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(cols)
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[n] for n in names)):
            w.writerow([f"{v:.9g}" for v in row])
    os.replace(tmp, path)


def run_dir_name(compensator: bool) -> str:
    """The sub-folder of one run among several: ``comp-on`` or ``comp-off``."""
    return f"comp-{'on' if compensator else 'off'}"


def write_outputs(out_dir: str | Path, records: Sequence[Record], *, cfg: Config,
                  plots: bool = True, many: bool | None = None) -> dict[str, Any]:
    """Write each run's ``run.csv`` and ``summary.json`` (into ``comp-on/``/``comp-off/`` when
    there are several runs, else into out_dir) and the overlaid plots into out_dir. The top-level
    ``summary.json`` is the run's summary for one run, ``{"runs": [...]}`` for several. The
    plots name ``cfg``'s bench and config hash. ``many`` (default: more than one record) says
    the records are of a series of several runs, as when one of them ended the series early.
    Each file is written to a temporary name and renamed, so none is ever half-written.
    Returns {"summaries": [...], "plots": [paths], "csv": [paths]}."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    many = len(records) > 1 if many is None else many
    csvs = []
    for rec in records:
        d = out / run_dir_name(rec.compensator) if many else out
        write_csv(d / "run.csv", rec.columns)
        _write_text(d / "summary.json", json.dumps(rec.summary, indent=2) + "\n")
        csvs.append(str(d / "run.csv"))
    if many:
        _write_text(out / "summary.json",
                    json.dumps({"runs": [r.summary for r in records]}, indent=2) + "\n")
    pngs: list[str] = []
    if plots:
        # matplotlib is imported only when plots are wanted (--no-plots skips its start-up)
        from .plots import plot_records
        pngs = [str(p) for p in plot_records(out, records, cfg)]
    return {"summaries": [r.summary for r in records], "plots": pngs, "csv": csvs}
