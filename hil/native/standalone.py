"""The native plant with no bus: :func:`free_run` runs its real-time loop alone (its timing)
and :func:`compute_bench` the period's work back to back (its cost): the benchmarks' tools.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.config.errors import EhssError

from ..sim.plant import Plant
from .build import build_native_plant
from .params_file import params_text
from .result_file import result_dict


def _run_exe(cfg: Config, text: str, args: list[str], timeout: float) -> dict[str, Any]:
    exe = build_native_plant(generated_dir(cfg))
    with tempfile.TemporaryDirectory(prefix="ehss-plant-") as d:
        params, result = Path(d) / "params.txt", Path(d) / "result.json"
        params.write_text(text)
        r = subprocess.run([str(exe), "--params", str(params), "--result", str(result), *args],
                           capture_output=True, text=True, timeout=timeout)
        if not result.exists():
            raise EhssError(f"native plant (exit {r.returncode}): {r.stderr.strip()}")
        res = result_dict(json.loads(result.read_text()))
    res["stderr"] = [ln for ln in r.stderr.splitlines() if '"ready"' not in ln]
    return res


def free_run(cfg: Config, seconds: float, *, period_s: float | None = None,
             cpu: int | None = None, rt: bool = True) -> dict[str, Any]:
    """The real-time loop for ``seconds`` with no bus (frames packed, sent nowhere): its
    wake-up lateness, overruns and compute per period, on this machine as it is loaded."""
    T = cfg.controller.sample_period_s if period_s is None else period_s
    text = params_text(cfg, None, mode="realtime", periods=max(1, int(round(seconds / T))),
                       peer_timeout_s=0.0, period_s=T)
    args = ["--no-bus"] + (["--cpu", str(cpu)] if cpu is not None else [])
    return _run_exe(cfg, text, args + ([] if rt else ["--no-rt"]), timeout=seconds + 30.0)


def compute_bench(cfg: Config, period_s: float, periods: int) -> dict[str, Any]:
    """The period's work (advance one period, measure, pack the pair) ``periods`` times back to
    back at control period ``period_s``: its duration per period (``compute_us_*``, and the
    mean in ``compute_us_mean``)."""
    text = params_text(cfg, None, mode="realtime", periods=periods, peer_timeout_s=0.0,
                       period_s=period_s)
    # SCHED_OTHER: a busy loop under SCHED_FIFO would hold a core of a shared machine
    res = _run_exe(cfg, text, ["--compute-bench", "--no-rt"], timeout=600.0)
    h = res["hist"]["compute"]
    res["compute_us_mean"] = h["sum_ns"] / 1e3 / h["n"] if h.get("n") else None
    res["substeps"] = Plant(cfg).substeps(period_s)
    return res
