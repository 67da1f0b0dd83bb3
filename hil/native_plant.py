"""The native plant node: the plant's C inner loop, the generated CAN code and a CAN transport in
one executable (``hil/plant_native.c``), built and started here.

:func:`build_native_plant` compiles the plant's C (``plant_native.c``, its main, and the
``plant_*.c`` beside it, one job a file: :data:`SOURCES`), ``_plant.c``, the Linux CAN transport
and real-time set-up it shares with the native controller node
(:func:`ehss.firmware.sources.linux_sources`) and the generated ``ehss_can.c`` with the strict
flags into ``cache_dir("native")/<hash>/ehss-plant`` (the hash covers the sources, the flags and
the compiler), as the native controller node is built.

:func:`params_text` writes what the executable needs to know as the parameter file of
``hil/plant_params.h``: one number a line, the count in the header (:data:`FILE_FIELDS` names
them), then the table of the edges of law table (``TABLE_N`` numbers, the last field says how
many); the C refuses any other file with one line and exit status 2.

:class:`NativePlant` runs it as the plant of one CAN run (the ``native`` kind of
:class:`ehss.hil.plant_proc.PlantPeer`): on ``socketcan:`` it opens a raw CAN socket itself,
on the other buses it speaks struct can_frame records on stdin/stdout through
:class:`ehss.hil.node.StdioBridge`, the native controller node's bridge. Its counters and its
1 us histograms (latency sensor pair out -> command answering it, wake-up lateness, send
lateness, how late the commands that missed their deadline came, compute per period) come back
in a JSON result file; :func:`hist_percentiles` turns a histogram into p50/p99/p99.9/max.

:func:`free_run` runs the real-time loop with no bus at all (its timing alone) and
:func:`compute_bench` the period's work back to back (its cost): the benchmarks' tools.
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
import threading
from pathlib import Path
from collections.abc import Sequence
from typing import Any

from ehss.codegen.build import STRICT_FLAGS, build_executable
from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.codegen.e2e import E2E_NAMES
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec
from ehss.config.resources import package_dir
from ehss.firmware.sources import linux_sources

from .can_bus import BusSpec, open_bus
from .node import StdioBridge
from .plant import PARAMS, STATE, Plant
from .plant_faults import REJECT_REASONS, Injection, check_for, cli_arg
from .scenarios import Scenario

PLANT_DIR = package_dir("ehss.hil")
# hil/: main, parameter file, clock and signals, histograms, receiving, protocol, injected
# faults, loops, result
SOURCES = ("plant_native.c", "plant_params.c", "plant_time.c", "plant_hist.c", "plant_rx.c",
           "plant_protocol.c", "plant_faults.c", "plant_loops.c", "plant_result.c", "_plant.c")
HEADERS = ("plant_params.h", "plant_time.h", "plant_hist.h", "plant_rx.h", "plant_protocol.h",
           "plant_faults.h", "plant_loops.h", "plant_result.h", "_plant.h")
FLAGS = (*STRICT_FLAGS, "-O2", "-ffp-contract=off", "-pthread")

MAGIC, VERSION = "ehss-plant-params", 3
# the fields of the parameter file in order (hil/plant_params.h: EHSS_PF_*)
TAIL_FIELDS = ("P_LSB_PA", "P_MAX_COUNTS", "X_LSB_M", "X_MAX_COUNTS", "PERIOD_S", "SUBSTEPS",
               "STEP_H_S", "MODE", "PERIODS", "PEER_TIMEOUT_S", "START_DELAY_S", "END_GRACE_S",
               "COMMAND_TIMEOUT_PERIODS", "FAILSAFE_OPENING", "PS_START_BIT", "PS_BITS",
               "TABLE_N")
FILE_FIELDS = (*(f"param {p}" for p in PARAMS), *(f"state {s}" for s in STATE), *TAIL_FIELDS)
HISTS = ("latency", "wakeup_late", "send_late", "deadline_miss_late", "compute")


def build_native_plant(gen: Path, cc: str = "gcc") -> Path:
    """The native plant executable for the generated files in ``gen`` (cached)."""
    lsrc, lhdr = linux_sources()
    src = [PLANT_DIR / n for n in SOURCES] + lsrc + [gen / "ehss_can.c"]
    hdr = [PLANT_DIR / n for n in HEADERS] + lhdr + [gen / "ehss_can.h"]
    return build_executable("ehss-plant", src, hdr, FLAGS, libs=("-lm",), cc=cc)


def params_text(cfg: Config, sc: Scenario | None, *, mode: str, periods: int,
                peer_timeout_s: float, period_s: float | None = None,
                start_delay_s: float = 0.01, end_grace_s: float | None = None) -> str:
    """The parameter file of the run: the plant exactly as :class:`ehss.hil.plant.Plant` sets it
    up for ``sc`` (PARAMS with the scenario's load, the initial state), the sensor scaling, the
    period split into RK4 steps as ``Plant.step`` splits it, mode, periods and timeouts, the
    valve's command timeout and fail-safe opening, and where P_S lies in EHSS_Sensor (for the
    out-of-range fault), then the table (the flow grids of the edges of law table)."""
    if mode not in ("lockstep", "realtime"):
        raise EhssError(f"native plant mode: got {mode!r}; allowed: lockstep, realtime")
    plant = Plant(cfg, sc, backend="numpy")       # set-up only: PARAMS and the initial state
    T = cfg.controller.sample_period_s if period_s is None else period_s
    n = plant.substeps(T)
    pz, xz = cfg.sensors.pressure, cfg.sensors.position
    grace = min(0.05, 20 * T) if end_grace_s is None else end_grace_s
    ps = next(s for s in Codec(cfg).specs["sensor"].signals if s.name == "P_S")
    values = [*plant.params.vector(), *plant.state.tolist(), pz.lsb_pa, pz.max_counts, xz.lsb_m,
              xz.max_counts, T, n, T / n, 0 if mode == "lockstep" else 1, periods,
              peer_timeout_s, start_delay_s, grace, cfg.plant.command_timeout_periods,
              cfg.plant.failsafe_opening, ps.start, ps.length, len(plant.params.table)]
    assert len(values) == len(FILE_FIELDS)
    table = plant.params.table.tolist()
    names = [*FILE_FIELDS, *(f"table[{i}]" for i in range(len(table)))]
    lines = [f"{MAGIC} {VERSION} {len(names)}"]
    for name, v in zip(names, values + table):
        x = float(v)
        if not math.isfinite(x):
            raise EhssError(f"native plant: {name} is {x!r}; allowed: a finite number")
        lines.append(f"{x!r}  # {name}")
    return "\n".join(lines) + "\n"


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


class NativePlant:
    """The native plant as the plant of one run (the host's side: start, watch, finish)."""

    def __init__(self, cfg: Config, sc: Scenario, bus: BusSpec, mode: str, steps: int,
                 duration_s: float, peer_timeout_s: float, workdir: Path, *,
                 cpu: int | None = None, rt: bool = True,
                 inject: Sequence[Injection] = ()) -> None:
        T = cfg.controller.sample_period_s
        check_for(cfg, inject)
        periods = steps if mode == "lockstep" else int(round(duration_s / T))
        self.exe = build_native_plant(generated_dir(cfg))
        params = workdir / "plant-params.txt"
        params.write_text(params_text(cfg, sc, mode=mode, periods=periods,
                                      peer_timeout_s=peer_timeout_s))
        self.result_path = workdir / "plant-result.json"
        self.result_path.unlink(missing_ok=True)
        cmd = [str(self.exe), "--params", str(params), "--result", str(self.result_path)]
        socketcan = bus.interface == "socketcan"
        cmd += ["--can", bus.channel] if socketcan else ["--stdio"]
        if cpu is not None:
            cmd += ["--cpu", str(cpu)]
        if not rt:
            cmd.append("--no-rt")
        if inject:
            cmd += ["--inject", cli_arg(inject)]
        self.cmd = cmd
        self.bus = None if socketcan else open_bus(bus)
        codec = Codec(cfg)
        self.bridge = (StdioBridge(self.bus, {codec.id("command"), codec.id("setpoint")},
                                   "native plant") if self.bus is not None else None)
        self.stderr: list[str] = []
        self._ready = threading.Event()
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE if self.bridge else
                                     subprocess.DEVNULL,
                                     stdout=subprocess.PIPE if self.bridge else
                                     subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, bufsize=0)
        self._err_thread = threading.Thread(target=self._read_stderr, name="ehss-plant-stderr",
                                            daemon=True)
        self._err_thread.start()
        if self.bridge is not None:
            self.bridge.start(self.proc)
        if not self._ready.wait(max(10.0, peer_timeout_s)):
            why = self.alive() or "no ready line within the timeout"
            self.kill()
            self.finish(timeout=5.0)
            raise EhssError(f"native plant did not start: {why}")

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for raw in self.proc.stderr:
            line = raw.decode(errors="replace").strip()
            self.stderr.append(line)
            if '"ready"' in line and '"ehss_plant"' in line:
                self._ready.set()

    def _tail(self) -> str:
        return "; ".join(ln for ln in self.stderr[-3:] if '"ready"' not in ln)

    def alive(self) -> str | None:
        """None while the plant runs, else why it stopped."""
        if self.proc.poll() is not None:
            self._err_thread.join(timeout=1.0)
            return f"native plant exited with status {self.proc.returncode}: {self._tail()}"
        if self.bridge is not None and self.bridge.error:
            return self.bridge.error
        return None

    def done_ok(self) -> bool:
        return self.proc.poll() == 0

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()

    def finish(self, timeout: float) -> dict[str, Any]:
        """Wait (at most ``timeout`` s, then stop it) for the plant's end; its counters."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.terminate()           # the plant writes its result and exits
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.bridge is not None:
            self.bridge.halt()
            if self.proc.stdin is not None:
                try:
                    self.proc.stdin.close()
                except OSError:
                    pass
            self.bridge.join()
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        self._err_thread.join(timeout=2.0)
        res: dict[str, Any] = {}
        if self.result_path.exists():
            try:
                res = result_dict(json.loads(self.result_path.read_text()))
            except (ValueError, TypeError, AttributeError) as e:
                res = {"error": f"native plant: unreadable result file: {e}"}
        else:
            res = {"error": f"native plant left no result (exit status "
                            f"{self.proc.returncode}): {self._tail()}"}
        if self.proc.returncode not in (0, None) and not res.get("error"):
            res["error"] = (f"native plant exited with status {self.proc.returncode}: "
                            f"{self._tail()}")
        res["stderr"] = [ln for ln in self.stderr if '"ready"' not in ln]
        return res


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
