"""The output of the run commands (sim, hil, demo): the runs table and the run folders'
provenance.

A run command writes one run into its output folder, or several (compensator off and on)
each into comp-off/ and comp-on/ with the overlaid plots and a summary.json of all of them at
the top (:mod:`ehss.hil.sim.outputs`). :func:`write_run_provenance` adds config.toml and
provenance.json (and, for runs over CAN, the DBC) to every one of those folders and returns
every path written, which is what the command prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable, Sequence

from rich.console import RenderableType

from ehss.config import Config
from ehss.config.tables import sig, table
from ehss.hil.sim.records import REALTIME_KEYS

from .options import provenance



def _range(lo: str, hi: str) -> Callable[[dict[str, Any]], str]:
    return lambda s: f"{sig(s.get(lo))}-{sig(s.get(hi))}" if s.get(lo) is not None else "-"


def _key(k: str, fmt: Callable[[Any], str] = sig) -> Callable[[dict[str, Any]], str]:
    return lambda s: "-" if s.get(k) is None else fmt(s[k])


# column header -> how a summary fills it; a column is shown when some run has its key
COLUMNS: dict[str, tuple[str, Callable[[dict[str, Any]], str]]] = {
    "compensator": ("compensator", lambda s: "on" if s["compensator"] else "off"),
    "controller": ("controller", _key("controller", str)),
    "bus": ("bus", _key("bus", str)),
    "node": ("node", _key("node", str)),
    "plant": ("plant", _key("plant", str)),
    "max err mm": ("max_abs_error_mm", _key("max_abs_error_mm")),
    "max err after start-up mm": ("max_abs_error_after_startup_mm",
                                  _key("max_abs_error_after_startup_mm")),
    "rms err mm": ("rms_error_mm", _key("rms_error_mm")),
    "drop MPa": ("dp_min_mpa", _range("dp_min_mpa", "dp_max_mpa")),
    "P_1 MPa": ("p1_min_mpa", _range("p1_min_mpa", "p1_max_mpa")),
    "max flow err %": ("max_abs_flow_error_pct", _key("max_abs_flow_error_pct",
                                                      lambda v: f"{v:.1f}")),
    "sent": ("frames_sent", _key("frames_sent", str)),
    "received": ("frames_received", _key("frames_received", str)),
    "rejected": ("frames_rejected", _key("frames_rejected", str)),
    "faults": ("faults", lambda s: ", ".join(f"{f['node']} {f['name']}" for f in s["faults"])
               or "-"),
    "misses": ("deadline_misses", _key("deadline_misses", str)),
    "lat p50": ("latency_us_p50", _key("latency_us_p50")),
    "lat p99": ("latency_us_p99", _key("latency_us_p99")),
    "lat max": ("latency_us_max", _key("latency_us_max")),
    "wake p99": ("wakeup_late_us_p99", _key("wakeup_late_us_p99")),
    "overruns": ("overruns", _key("overruns", str)),
}


def shown(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's keys that mean something for its run: without the real-time keys in a
    lockstep run."""
    if summary.get("mode", "realtime") == "realtime":
        return summary
    return {k: v for k, v in summary.items() if k not in REALTIME_KEYS}


# what a run ran with: a column where the runs differ, else a word of the title line
IDENTITY = ("controller", "bus", "node", "plant")


def runs_table(summaries: Sequence[dict[str, Any]], *, title: str,
               extra: Sequence[tuple[str, Callable[[dict[str, Any]], str]]] = ()
               ) -> RenderableType:
    """One row per run, the columns of :data:`COLUMNS` that some run has, then ``extra``; what
    all runs share of :data:`IDENTITY` is said in the title line. Drop ranges (``drop MPa``)
    are P_S - P_1 for a sine, the drops held for a steady test."""
    runs = [shown(s) for s in summaries]
    same = [k for k in IDENTITY if len({str(s.get(k)) for s in runs}) == 1]
    title += "".join(f"; {k} {runs[0][k]}" for k in same if runs[0].get(k) is not None)
    cols = [(h, f) for h, (k, f) in COLUMNS.items()
            if k not in same and any(s.get(k) is not None for s in runs)]
    cols += list(extra)
    if any(COLUMNS[h][0] in REALTIME_KEYS[1:] for h, _ in cols if h in COLUMNS):
        title += "; lat: latency, wake: wake-up lateness, in us"
    return table([h for h, _ in cols], [[f(s) for _, f in cols] for s in runs], title=title,
                 numeric_from=sum(1 for h, _ in cols if h in ("compensator", *IDENTITY)))


def run_dirs(out: Path, compensators: Sequence[bool]) -> list[Path]:
    """The folder of each run, in order (the output folder itself for a single run)."""
    from ehss.hil.sim.outputs import run_dir_name

    return [out / run_dir_name(c) for c in compensators] if len(compensators) > 1 else [out]


def plots_written(out: Path, compensators: Sequence[bool]) -> list[Path]:
    """The plots a run command wrote into ``out``: the PNGs written after the runs' CSV files
    (for a caller that was not handed their paths; an older PNG in the folder is not listed)."""
    since = min((d / "run.csv").stat().st_mtime_ns for d in run_dirs(out, compensators))
    return [p for p in sorted(out.glob("*.png")) if p.stat().st_mtime_ns >= since]


def write_partial_provenance(args: argparse.Namespace, out: Path, cfg: Config,
                             compensators: Sequence[bool]) -> list[Path]:
    """The provenance of the run folders a run that ended early (a lost peer, a signal) did
    write, so that ``ehss decode`` reads their logs too; returns the paths written."""
    written: list[Path] = []
    for d in run_dirs(out, compensators):
        if (d / "run.csv").exists():
            files = [d / "run.csv", d / "summary.json", *sorted(d.glob("can.*"))]
            written += provenance(args, d, cfg, [f for f in files if f.exists()], can=True)
    return written


def write_run_provenance(args: argparse.Namespace, out: Path, cfg: Config,
                         compensators: Sequence[bool], *, logs: Sequence[Path] = (),
                         plots: Sequence[str | Path] = (), can: bool = False) -> list[Path]:
    """The provenance of each run folder and of the output folder; returns every path the run
    wrote (its CSV, summaries, logs, plots and the provenance files), the run folders first."""
    dirs = run_dirs(out, compensators)
    written: list[Path] = []
    for i, d in enumerate(dirs):
        files = [d / "run.csv", d / "summary.json", *([logs[i]] if logs else [])]
        if d != out:
            files += provenance(args, d, cfg, files, can=can)
        written += files
    top = [*written, *(Path(p) for p in plots)]
    if len(dirs) > 1:
        top.append(out / "summary.json")
    return top + provenance(args, out, cfg, top, can=can)
