"""The native plant's result file: its counters and its 1 us histograms (latency sensor pair
out -> command answering it, wake-up lateness, send lateness, how late the commands that missed
their deadline came, compute per period) as a dict; :func:`hist_percentiles` turns a histogram
into p50/p99/p99.9/max.
"""

from __future__ import annotations

import math
from typing import Any

from ehss.codegen.e2e import E2E_NAMES

from .plant_faults import REJECT_REASONS

HISTS = ("latency", "wakeup_late", "send_late", "deadline_miss_late", "compute")


def hist_percentiles(h: dict[str, Any] | None,
                     qs: tuple[float, ...] = (50.0, 99.0, 99.9)) -> dict[str, float | None]:
    """p50/p99/p99.9/max (us) of a 1 us histogram of the result file. A percentile is the upper
    edge of its bin (so within 1 us above the true value), never above the exact max; one that
    falls into the overflow bin is the max."""
    keys = [("p" + format(q, "g").replace(".", "_")) for q in qs]
    if not h or not h.get("n"):
        return {**{k: None for k in keys}, "max": None}
    n = int(h["n"])
    mx = float(h["max_ns"]) / 1e3
    bins = sorted((int(b), int(c)) for b, c in h["bins"])
    out: dict[str, float | None] = {}
    for key, q in zip(keys, qs):
        rank = max(1, math.ceil(q * n / 100.0 - 1e-9))   # 99.9 % of 1000 is 999, not 1000
        cum, val = 0, mx
        for b, c in bins:
            cum += c
            if cum >= rank:
                val = min(float(b + 1), mx)
                break
        out[key] = val
    out["max"] = mx
    return out


def result_dict(raw: dict[str, Any]) -> dict[str, Any]:
    """The executable's result file as the counters :meth:`PlantNode.result` reports, plus the
    percentiles of every histogram."""
    codes = list(raw.get("reject_codes") or [])
    hist = raw.get("hist") or {}
    p = {name: hist_percentiles(hist.get(name)) for name in HISTS}
    res: dict[str, Any] = {
        "plant": "native", "steps": raw.get("steps", 0), "frames_sent": raw.get("frames_sent", 0),
        "tx_failed": raw.get("tx_failed", 0),
        "commands_accepted": raw.get("commands_accepted", 0),
        "commands_rejected": raw.get("commands_rejected", 0),
        "reject_reasons": {E2E_NAMES.get(c, str(c)): int(k) for c, k in enumerate(codes)
                           if c and k},
        "commands_lost": raw.get("commands_lost", 0),
        "commands_mismatched": raw.get("commands_mismatched", 0),
        "commands_unmatched": raw.get("commands_unmatched", 0),
        "deadline_misses": raw.get("deadline_misses", 0), "overruns": raw.get("overruns"),
        "rx_dropped": raw.get("rx_dropped", 0), "rt": raw.get("rt"), "state": raw.get("state"),
        "error": raw.get("error"), "exit_status": raw.get("exit_status"), "hist": hist,
        "rejected_by_reason": {r: int(n) for r, n in
                               zip(REJECT_REASONS, raw.get("rejected_by_reason") or
                                   [0] * len(REJECT_REASONS))},
        **{k: raw.get(k, 0) for k in ("setpoints_accepted", "pending_dropped",
                                      "periods_without_command", "command_timeouts",
                                      "failsafe_periods", "silence_periods")},
        "failsafe_since_period": raw.get("failsafe_since_period"),
        "injections_applied": list(raw.get("injections_applied") or []),
        "terminated": raw.get("exit_status") == 5,
    }
    if res["rt"] is not None and res["rt"].get("cpu", -1) < 0:
        res["rt"]["cpu"] = None
    for name, key in (("latency", "latency_us"), ("send_late", "jitter_us"),
                      ("wakeup_late", "wakeup_late_us"),
                      ("deadline_miss_late", "deadline_miss_late_us"),
                      ("compute", "compute_us")):
        for q, v in p[name].items():
            res[f"{key}_{q}"] = v
    if raw.get("mode") == "lockstep":
        for key in ("jitter_us", "wakeup_late_us", "compute_us"):
            for q in ("p50", "p99", "p99_9", "max"):
                res[f"{key}_{q}"] = None
        res["overruns"] = None
    return res
