"""The HIL run over CAN: plant, controller node and host on one bus, one scenario.

:func:`run_hil` starts the plant (``python``: a thread on ``virtual``, a process elsewhere;
``native``: the C executable of :mod:`ehss.hil.native_plant`; see :mod:`ehss.hil.plant_proc`),
the controller node (``python`` or ``native``; see
:mod:`ehss.hil.node`) and a logger, then lets the host (:class:`ehss.hil.host.Host`) drive the
scenario with EHSS_Setpoint frames:

* lockstep: the plant waits for each setpoint, so the run is deterministic and equal to
  :func:`ehss.hil.closed_loop.simulate` without CAN;
* realtime: setpoints on the wall clock; the plant sends its sensors on the wall clock too.

Every frame on the bus goes to the CAN log (:mod:`ehss.hil.can_log`: can.log, .asc or .blf,
on its own Bus instance). The rows the host decoded make the record; :func:`run_many` writes
``run.csv``, ``summary.json`` and the plots with :func:`ehss.hil.outputs.write_outputs`. A peer
that stops answering ends the run with an EhssError within ``peer_timeout_s`` (the log so far
is kept).

Frame accounting: every frame has one designated receiver (sensor, position, setpoint: the
controller; command: the plant; status: the host), so ``frames_sent`` (host + plant + node)
equals ``frames_received + frames_rejected`` (+ ``frames_lost`` in flight, only ever non-zero in
realtime runs at the end, or on a lossy transport).

Timing keys of the summary beside ``latency_us_p50``/``latency_us_p99`` (all in us; null where
the plant does not measure them): ``latency_us_p99_9``, ``latency_us_max``;
``wakeup_late_us_{p50,p99,p99_9,max}`` (the real-time loop's wake-up against its schedule);
``overruns`` (native real time: periods skipped because the loop woke a period or more late,
each also a deadline miss); ``deadline_miss_late_us_{p50,p99,p99_9,max}`` (native: how late the
commands that missed their deadline came); ``plant_compute_us_{p99,max}`` (native real time:
wake-up to sensor pair sent); ``plant_rt`` (native real time: scheduling class, priority,
memory locked, CPU). The native plant's come from 1 us histograms.
"""

from __future__ import annotations

import dataclasses
import os
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ehss.codegen.cache import generated_dir
from ehss.codegen.config import Config
from ehss.codegen.errors import EhssError
from ehss.codegen.protocol import Codec

from .can_bus import open_bus, parse_bus, with_bitrate
from .can_log import CanLog
from .host import Host
from .node import NODES, make_node
from .outputs import run_dir_name, write_outputs
from .plant_proc import PLANTS, PlantPeer
from .records import SINE_COLUMNS, Record, sine_summary
from .scenarios import Scenario

MODES = ("lockstep", "realtime")


class _HostBus:
    """The host's bus, noting whether its last receive came back empty, so that a real-time
    run with the native plant ends only after the host has read the frames it was behind on
    (:meth:`ehss.hil.plant_proc.PlantPeer.done_ok`)."""

    def __init__(self, bus: Any) -> None:
        self._bus = bus
        self.idle = False

    def recv(self, timeout: float | None = None) -> Any:
        msg = self._bus.recv(timeout)
        self.idle = msg is None
        return msg

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)


RCVBUF_BYTES = 8 << 20   # ~10,000 CAN frames of kernel buffer (truesize ~ 800 B a frame)


def _deep_rcvbuf(bus: Any) -> None:
    """Give a SocketCAN bus of the host a deep receive buffer: a host slower than the run
    (Python in the emulated VM beside two native peers) then falls behind instead of losing
    frames in the kernel (the default buffer holds a few hundred). A no-op elsewhere."""
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return
    # SO_RCVBUFFORCE (Linux 33, absent from Python's socket module) passes rmem_max as root
    force = getattr(socket, "SO_RCVBUFFORCE", 33 if sys.platform.startswith("linux") else None)
    try:
        sock.setsockopt(socket.SOL_SOCKET, force or socket.SO_RCVBUF, RCVBUF_BYTES)
    except OSError:             # not root: as deep as net.core.rmem_max allows
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass


def default_peer_timeout() -> float:
    """Seconds without an answer that mean a lost peer (longer inside the slow VM)."""
    env = os.environ.get("EHSS_PEER_TIMEOUT_S")
    if env:
        return float(env)
    return 30.0 if os.environ.get("EHSS_IN_VM") else 5.0


@dataclasses.dataclass
class HilResult:
    """One run over CAN: its record, its candump log and the plant's and node's counters."""

    record: Record
    log_path: Path
    plant: dict[str, Any]
    node: dict[str, Any]


def run_hil(cfg: Config, sc: Scenario, *, bus: str, node: str = "python",
            compensator: bool = True, mode: str = "lockstep", out_dir: str | Path,
            peer_timeout_s: float | None = None, fault_hook: Any = None,
            plant: str = "python", plant_cpu: int | None = None,
            log_format: str = "log") -> HilResult:
    """One scenario, one compensator setting over CAN; writes the CAN log into out_dir and
    returns the record (its CSV/summary/plots are written by :func:`run_many`)."""
    if sc.kind != "sine":
        raise EhssError(f"hil: scenario {sc.name!r} is {sc.kind!r}; allowed: sine scenarios "
                        "(sine-heavy-load); steady flow maps have no position loop to run "
                        "over CAN")
    if mode not in MODES:
        raise EhssError(f"--mode: got {mode!r}; allowed: {', '.join(MODES)}")
    if node not in NODES:
        raise EhssError(f"--node: got {node!r}; allowed: {', '.join(NODES)}")
    if plant not in PLANTS:
        raise EhssError(f"--plant: got {plant!r}; allowed: {', '.join(PLANTS)}")
    spec = with_bitrate(parse_bus(bus), cfg.firmware.can_bitrate)
    timeout = default_peer_timeout() if peer_timeout_s is None else peer_timeout_s
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gen = generated_dir(cfg)
    codec = Codec(cfg)
    T = cfg.controller.sample_period_s
    n_settle, n = int(round(sc.settle_s / T)), int(round(sc.duration_s / T))
    total = n_settle + n + 1

    switch = sys.getswitchinterval()
    if mode == "realtime":
        sys.setswitchinterval(5e-5)   # threads hand the GIL over within 50 us, not 5 ms
    log_bus = open_bus(spec)
    _deep_rcvbuf(log_bus)
    can_log = CanLog(log_bus, out, log_format, host_tx_ids={codec.id("setpoint")})
    host_bus = None
    ctrl = None
    peer = None
    workdir = Path(tempfile.mkdtemp(prefix="ehss-hil-", dir=str(out)))
    try:
        host_bus = open_bus(spec)
        _deep_rcvbuf(host_bus)
        ctrl = make_node(node, cfg, gen, spec, compensator=compensator,
                         lockstep=(mode == "lockstep"))
        ctrl.start()
        hb = _HostBus(host_bus)
        peer = PlantPeer(cfg, sc, spec, mode, total, total * T, timeout, workdir, plant=plant,
                         cpu=plant_cpu, host_idle=lambda: hb.idle)
        host = Host(cfg, sc, codec, hb, compensator, timeout, peer, ctrl)
        if fault_hook is not None:
            fault_hook(host=host, plant=peer, node=ctrl)
        rows = host.run_lockstep(n_settle, n) if mode == "lockstep" else host.run_realtime(
            n_settle, n)
        # a real-time plant runs its whole duration (plus at most half a peer timeout of
        # catching up) whatever the host does
        plant_res = peer.finish(timeout=max(5.0, timeout)
                                + (total * T if mode == "realtime" else 0.0))
        peer = None
        if plant_res.get("error"):
            raise EhssError(plant_res["error"])
        host.drain(0.1 if not os.environ.get("EHSS_IN_VM") else 0.5)
        node_res = ctrl.stop()
        ctrl = None
        host.drain(0.05)
    except BaseException:
        if peer is not None:
            peer.kill()
            peer.finish(timeout=5.0)
        if ctrl is not None:
            try:
                ctrl.stop()
            except EhssError:
                pass
        raise
    finally:
        sys.setswitchinterval(switch)
        if host_bus is not None:
            host_bus.shutdown()
        time.sleep(0.05)
        can_log.stop()
        for p in workdir.iterdir():
            p.unlink()
        workdir.rmdir()

    rec = _record(sc, compensator, str(spec), node, mode, total, rows, host, plant_res,
                  node_res, plant)
    return HilResult(rec, can_log.path, plant_res, node_res)


# the plant's timing keys copied into the summary as they are (see the module docstring)
_TIMING_KEYS = ("latency_us_p99_9", "latency_us_max",
                *(f"wakeup_late_us_{q}" for q in ("p50", "p99", "p99_9", "max")),
                "overruns",
                *(f"deadline_miss_late_us_{q}" for q in ("p50", "p99", "p99_9", "max")))


def _record(sc: Scenario, compensator: bool, bus: str, node: str, mode: str, total: int,
            rows: list[tuple[float, ...]], host: Host, plant_res: dict[str, Any],
            node_res: dict[str, Any], plant: str = "python") -> Record:
    """The run's record: the host's rows as columns, the sine summary plus the CAN counters
    of host, plant and node."""
    cols = {k: np.asarray([r[i] for r in rows], dtype=float)
            for i, k in enumerate(SINE_COLUMNS)}
    sent = host.sent + int(plant_res["frames_sent"]) + int(node_res["tx_ok"])
    received = (int(node_res["rx_ok"]) + int(plant_res["commands_accepted"])
                + host.status_rx.accepted)
    rejected = (int(node_res["rx_rejected"]) + int(plant_res["commands_rejected"])
                + host.status_rx.rejected)
    # faults seen while the scenario ran (after it, a real-time node times the silent plant
    # out: that is the end of the run, not a fault of it)
    faults = sorted({int(f) for f in host.faults if f > 0}
                    | ({int(node_res["fault"])} if node_res.get("fault") and mode == "lockstep"
                       else set()))
    lat50, lat99 = plant_res.get("latency_us_p50"), plant_res.get("latency_us_p99")
    summ = sine_summary(
        sc, compensator, "fixed", cols, bus=bus, node=node,
        frames_sent=sent, frames_received=received, frames_rejected=rejected,
        frames_lost=sent - received - rejected,
        deadline_misses=int(plant_res.get("deadline_misses", 0)),
        latency_us_p50=lat50, latency_us_p99=lat99, faults=faults, mode=mode,
        steps=total if mode == "lockstep" else int(plant_res.get("steps", 0)),
        jitter_us_p99=plant_res.get("jitter_us_p99"),
        node_exec_us_max=node_res.get("exec_us_max"),
        plant=plant, **{k: plant_res.get(k) for k in _TIMING_KEYS},
        plant_compute_us_p99=plant_res.get("compute_us_p99"),
        plant_compute_us_max=plant_res.get("compute_us_max"),
        plant_rt=plant_res.get("rt"))
    return Record(sc, compensator, "fixed", cols, summ, bus=bus, node=node)


def run_many(cfg: Config, sc: Scenario, compensators: Sequence[bool], *, bus: str,
             node: str = "python", mode: str = "lockstep", out_dir: str | Path,
             plots: bool = True, peer_timeout_s: float | None = None, plant: str = "python",
             plant_cpu: int | None = None, log_format: str = "log") -> list[HilResult]:
    """Run each compensator setting (logs in comp-on/ and comp-off/ when several) and write
    run.csv, summary.json and the plots with the simulation's writer."""
    out = Path(out_dir)
    results = []
    for c in compensators:
        d = out / run_dir_name(c) if len(compensators) > 1 else out
        results.append(run_hil(cfg, sc, bus=bus, node=node, compensator=c, mode=mode,
                               out_dir=d, peer_timeout_s=peer_timeout_s, plant=plant,
                               plant_cpu=plant_cpu, log_format=log_format))
    write_outputs(out, [r.record for r in results], cfg=cfg, plots=plots)
    return results
