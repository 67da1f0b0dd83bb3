"""What the cases of a sweep show, summarised (summary.json and the printed table).

For each figure and compensator setting: the 5th, 50th and 95th percentile and the worst value
(the largest; for the valve drop the smallest) over the cases whose run gave the figure (every
case but the failed and diverged runs); the share of cases in which the compensator helped (its
max error after the start-up below the one without); the on/off ratio of that error; and the
faulted, diverged and failed cases by index.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ehss.hil.sim.records import STARTUP_PERIODS

from .cases import FIGURES, MODES, STATUSES

PERCENTILES = (5, 50, 95)


def _worst(fig: str, vals: np.ndarray) -> float:
    return float(vals.min() if fig == "dp_min_mpa" else vals.max())


def figure_stats(rows: Sequence[dict[str, Any]], fig: str, mode: str) -> dict[str, Any]:
    vals = np.array([r[f"{fig}_{mode}"] for r in rows], dtype=np.float64)
    vals = vals[np.isfinite(vals)]
    if not vals.size:
        return {"cases": 0, **{f"p{p}": None for p in PERCENTILES}, "worst": None}
    return {"cases": int(vals.size),
            **{f"p{p}": float(np.percentile(vals, p)) for p in PERCENTILES},
            "worst": _worst(fig, vals)}


def error_ratio(rows: Sequence[dict[str, Any]]) -> np.ndarray:
    """max error on / off of each case that has both (finite, off > 0)."""
    on = np.array([r["err_max_mm_on"] for r in rows], dtype=np.float64)
    off = np.array([r["err_max_mm_off"] for r in rows], dtype=np.float64)
    ok = np.isfinite(on) & np.isfinite(off) & (off > 0)
    return on[ok] / off[ok]


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    ratio = error_ratio(rows)
    by_status = {s: [int(r["index"]) for r in rows if r["status"] == s] for s in STATUSES}
    return {
        "cases": len(rows),
        "startup_periods_left_out": STARTUP_PERIODS,
        "figures": {f: {"unit": unit, "what": what,
                        **{m: figure_stats(rows, f, m) for m in MODES}}
                    for f, unit, what in FIGURES},
        "compensator_helped_share": float(np.mean(ratio < 1.0)) if ratio.size else None,
        "compensator_helped_cases": int(np.count_nonzero(ratio < 1.0)),
        "compared_cases": int(ratio.size),
        "error_ratio_on_off": {f"p{p}": float(np.percentile(ratio, p)) if ratio.size else None
                               for p in PERCENTILES},
        "counts": {s: len(v) for s, v in by_status.items()},
        "indices": {s: v for s, v in by_status.items() if s != "ok"},
    }
