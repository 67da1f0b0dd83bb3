"""Writing recorded runs: ``run.csv`` and ``summary.json`` per run, the overlaid plots.

Used by ``ehss sim`` and by the CAN runner alike. One run writes into the output folder itself;
several (compensator off and on) each into ``comp-off/`` / ``comp-on/`` (:func:`run_dir_name`),
with a top-level ``summary.json`` of ``{"runs": [...]}`` and the plots of all of them overlaid
in the output folder.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, Sequence

from ehss.config import Config
from ehss.config.errors import IOFailure
from ehss.config.files import make_folder, replaced, write_text

from .records import Array, Record


def write_csv(path: Path, cols: dict[str, Array]) -> None:
    """The columns as CSV, a header row of their names then 9 significant digits a value;
    written whole (:func:`ehss.config.files.replaced`), a failed write an IOFailure naming
    the file."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise IOFailure(f"{path.parent}: cannot create it: {e.strerror or e}") from None
    names = list(cols)
    with replaced(path) as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for row in zip(*(cols[n] for n in names)):
            w.writerow([f"{v:.9g}" for v in row])


def run_dir_name(compensator: bool) -> str:
    """The sub-folder of one run among several: ``comp-on`` or ``comp-off``."""
    return f"comp-{'on' if compensator else 'off'}"


def _mark_incomplete(out: Path, records: Sequence[Record], many: bool, reason: str) -> None:
    """After a failed write: every summary.json of the runs says ``"complete": false`` and
    the reason (after the reason its run already had, as a CAN log that failed); a run folder
    whose summary cannot be written either keeps no run.csv, so that nothing is left that
    looks like a whole run."""
    marked = [{**r.summary, "complete": False,
               "reason": "; ".join(dict.fromkeys(filter(None, (r.summary.get("reason"), reason))))}
              for r in records]
    folders = [(out / run_dir_name(r.compensator) if many else out, [m])
               for r, m in zip(records, marked)]
    if many:
        why = "; ".join(dict.fromkeys(str(m["reason"]) for m in marked))
        folders.append((out, [{"runs": marked, "complete": False, "reason": why}]))
    for d, (doc,) in folders:
        if not d.is_dir():
            continue
        try:
            write_text(d / "summary.json", json.dumps(doc, indent=2) + "\n")
        except IOFailure:
            for name in ("summary.json", *(() if d == out and many else ("run.csv",))):
                (d / name).unlink(missing_ok=True)


def write_outputs(out_dir: str | Path, records: Sequence[Record], *, cfg: Config,
                  plots: bool = True, many: bool | None = None) -> dict[str, Any]:
    """Write each run's ``run.csv`` and ``summary.json`` (into ``comp-on/``/``comp-off/`` when
    there are several runs, else into out_dir) and the overlaid plots into out_dir. The top-level
    ``summary.json`` is the run's summary for one run, ``{"runs": [...]}`` for several. The
    plots name ``cfg``'s bench and config hash. ``many`` (default: more than one record) says
    the records are of a series of several runs, as when one of them ended the series early.
    Each file is written to a temporary name and renamed, so none is ever half-written and no
    temporary file is left; a failed write (a full disk, an I/O error) is an IOFailure naming
    the file, and leaves every summary.json marked ``"complete": false`` with the reason (a
    folder where even that cannot be written keeps no run.csv).
    Returns {"summaries": [...], "plots": [paths], "csv": [paths]}."""
    out = make_folder(out_dir)
    many = len(records) > 1 if many is None else many
    csvs: list[str] = []
    try:
        for rec in records:
            d = out / run_dir_name(rec.compensator) if many else out
            write_csv(d / "run.csv", rec.columns)
            write_text(d / "summary.json", json.dumps(rec.summary, indent=2) + "\n")
            csvs.append(str(d / "run.csv"))
        if many:
            write_text(out / "summary.json",
                       json.dumps({"runs": [r.summary for r in records]}, indent=2) + "\n")
        pngs: list[str] = []
        if plots:
            # matplotlib is imported only when plots are wanted (--no-plots skips its start-up)
            from .plots import plot_records
            pngs = [str(p) for p in plot_records(out, records, cfg)]
    except IOFailure as e:
        _mark_incomplete(out, records, many, str(e))
        raise
    return {"summaries": [r.summary for r in records], "plots": pngs, "csv": csvs}
