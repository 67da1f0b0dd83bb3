"""The HIL run over CAN: plant, controller node and host on one bus, one scenario.

:func:`run_hil` starts the plant (``python``: a thread on ``virtual``, a process elsewhere;
``native``: the C executable of :mod:`ehss.hil.native.build`; see :mod:`ehss.hil.rig.plant_peer`),
the controller node (``python`` or ``native``; see
:mod:`ehss.hil.rig.controller_nodes`) and a logger, then lets the host
(:class:`ehss.hil.rig.bus_master.Host`) drive the scenario with EHSS_Setpoint frames:

* lockstep: the plant waits for each setpoint, so the run is deterministic and equal to
  :func:`ehss.hil.sim.loop_stepped.simulate` without CAN;
* realtime: setpoints on the wall clock; the plant sends its sensors on the wall clock too.

A config with ``can.profile = "cia408"`` is run by :func:`ehss.hil.rig.canopen_run.run_canopen`
instead (the host as the device's CANopen master; docs/canopen.md).

Every frame on the bus goes to the CAN log (:mod:`ehss.hil.rig.can_log`: can.log, .asc or .blf,
on its own Bus instance). The rows the host decoded make the record; :func:`run_many` writes
``run.csv``, ``summary.json`` and the plots with :func:`ehss.hil.sim.outputs.write_outputs`. A peer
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
memory locked, CPU). The native plant's come from 1 us histograms. They are real-time
figures: a lockstep run's summary has ``deadline_misses`` and the two latencies as null and
none of the others (:data:`ehss.hil.sim.records.REALTIME_KEYS`).
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ehss.codegen.cache import generated_dir
from ehss.config import Config
from ehss.config.errors import EhssError, IOFailure
from ehss.codegen.protocol import Codec

from .can_bus import BusSpec, deep_rcvbuf, for_config, open_bus, parse_bus
from .can_log import CanLog, LogFailed
from .bus_master import Host
from .hil_result import HilResult, Interrupted, default_peer_timeout
from .inject import HostInjector, check_injections, kill_node, plant_share
from .controller_nodes import NODES, make_node
from ..sim.outputs import run_dir_name, write_outputs
from ..native.plant_faults import Injection, unanswered
from .plant_on_bus import PeerLost
from .plant_peer import PLANTS, PlantPeer
from ..sim.control_task import FAULT_NAMES
from ..sim.records import (FAULT_CODE_UNHEARD, LOOP_COLUMNS, REALTIME_TIMING_KEYS, Record,
                           lockstep_summary, loop_summary)
from ..sim.scenarios import Scenario

MODES = ("lockstep", "realtime")


class _HostBus:
    """The host's bus, noting whether its last receive came back empty, so that a real-time
    run with the native plant ends only after the host has read the frames it was behind on
    (:meth:`ehss.hil.rig.plant_peer.PlantPeer.done_ok`); a receive after the run's CAN log
    failed to be written raises :class:`LogFailed`, which ends the run within the host's
    next wait (at most 0.1 s)."""

    def __init__(self, bus: Any, log: CanLog) -> None:
        self._bus = bus
        self._log = log
        self.idle = False

    def recv(self, timeout: float | None = None) -> Any:
        if self._log.failure is not None:
            raise LogFailed(self._log.failure)
        msg = self._bus.recv(timeout)
        self.idle = msg is None
        return msg

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)


def _end_peers(peer: PlantPeer | None, ctrl: Any, at_once: bool,
               plant_left_s: float | None = None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Stop the plant and the node after a failed or interrupted run; their counters where
    they could still give them ({} or an error where not). ``at_once``: kill the node too.
    ``plant_left_s``: let the plant run (at most that long) to its own end first, so that its
    counters tell how it met a dead controller."""
    plant_res: dict[str, Any] = {}
    node_res: dict[str, Any] = {}
    if peer is not None:
        if plant_left_s is None:
            peer.kill()
        plant_res = peer.finish(timeout=5.0 if plant_left_s is None else plant_left_s)
    if ctrl is not None:
        if at_once:
            kill_node(ctrl)
        try:
            node_res = ctrl.stop()
        except EhssError as e:
            node_res = {"error": str(e)}
    return plant_res, node_res


def run_spec(cfg: Config, bus: str, inject: Sequence[Injection] = ()) -> BusSpec:
    """The bus of a run of ``cfg`` on ``bus`` (:func:`~ehss.hil.rig.can_bus.for_config`), with
    the faults ``inject`` (on a CAN FD set they corrupt its FD frames); an EhssError where
    the bus disagrees with the config."""
    return for_config(parse_bus(bus), cfg)


def run_hil(cfg: Config, sc: Scenario, *, bus: str, node: str = "python",
            compensator: bool = True, mode: str = "lockstep", out_dir: str | Path,
            peer_timeout_s: float | None = None, fault_hook: Any = None,
            plant: str = "python", plant_cpu: int | None = None,
            log_format: str = "log", inject: Sequence[Injection] = ()) -> HilResult:
    """One scenario, one compensator setting over CAN; writes the CAN log into out_dir and
    returns the record (its CSV/summary/plots are written by :func:`run_many`).

    A peer lost (:class:`PeerLost`), a signal (:class:`Interrupted`) or a CAN log that cannot
    be written (:class:`LogFailed`, seen at the host's next receive) ends the run: the peers
    are stopped, the log is flushed and the exception carries the run so far in its
    ``result`` (summary ``complete`` false, with the log's failure as its reason), then
    propagates."""
    if not sc.loop:
        raise EhssError(f"hil: scenario {sc.name!r} is {sc.kind!r}; allowed: position-loop "
                        "scenarios (sine, step, move, profile); steady flow maps have no "
                        "position loop to run over CAN")
    if plant == "native" and sc.varying_load:
        raise EhssError(f"hil: scenario {sc.name!r} has a spring or a force profile; allowed "
                        "with --plant python (the native plant holds a constant load)")
    if mode not in MODES:
        raise EhssError(f"--mode: got {mode!r}; allowed: {', '.join(MODES)}")
    if cfg.can.profile == "cia408":
        from .canopen_run import run_canopen     # (it builds on this module)
        return run_canopen(cfg, sc, bus=bus, node=node, compensator=compensator, mode=mode,
                           out_dir=out_dir, peer_timeout_s=peer_timeout_s, plant=plant,
                           plant_cpu=plant_cpu, log_format=log_format, inject=inject)
    if node not in NODES:
        raise EhssError(f"--node: got {node!r}; allowed: {', '.join(NODES)}")
    if plant not in PLANTS:
        raise EhssError(f"--plant: got {plant!r}; allowed: {', '.join(PLANTS)}")
    spec = run_spec(cfg, bus, inject)
    timeout = default_peer_timeout() if peer_timeout_s is None else peer_timeout_s
    T = cfg.controller.sample_period_s
    n_settle, n = int(round(sc.settle_s / T)), int(round(sc.duration_s / T))
    total = n_settle + n + 1
    check_injections(inject, total, mode)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    gen = generated_dir(cfg)
    codec = Codec(cfg)
    share = plant_share(inject)
    # worked out before any peer starts (it steps the plant's pair check through the run)
    skip = frozenset(unanswered(cfg, share, total)) if share and mode == "lockstep" else frozenset()

    switch = sys.getswitchinterval()
    if mode == "realtime":
        sys.setswitchinterval(5e-5)   # threads hand the GIL over within 50 us, not 5 ms
    log_bus = open_bus(spec)
    deep_rcvbuf(log_bus)
    can_log = CanLog(log_bus, out, log_format, host_tx_ids={codec.id("setpoint")})
    host_bus = None
    ctrl = None
    peer = None
    host = None
    plant_res: dict[str, Any] = {}
    workdir = Path(tempfile.mkdtemp(prefix="ehss-hil-", dir=str(out)))
    try:
        host_bus = open_bus(spec)
        deep_rcvbuf(host_bus)
        ctrl = make_node(node, cfg, gen, spec, compensator=compensator,
                         lockstep=(mode == "lockstep"))
        ctrl.start()
        hb = _HostBus(host_bus, can_log)
        peer = PlantPeer(cfg, sc, spec, mode, total, total * T, timeout, workdir, plant=plant,
                         cpu=plant_cpu, host_idle=lambda: hb.idle,
                         inject=share)
        host = Host(cfg, sc, codec, hb, compensator, timeout, peer, ctrl,
                    HostInjector(inject, codec))
        if fault_hook is not None:
            fault_hook(host=host, plant=peer, node=ctrl)
        if mode == "lockstep":
            rows = host.run_lockstep(n_settle, n, unanswered=skip,
                                     jumps=[i.period for i in share if i.kind == "counter-jump"])
        else:
            rows = host.run_realtime(n_settle, n)
        # a real-time plant runs its whole duration (plus at most half a peer timeout of
        # catching up) whatever the host does
        plant_res = peer.finish(timeout=max(5.0, timeout)
                                + (total * T if mode == "realtime" else 0.0))
        peer = None
        if plant_res.get("error"):
            raise PeerLost(plant_res["error"])
        host.drain(0.1 if not os.environ.get("EHSS_IN_VM") else 0.5)
        node_res = ctrl.stop()
        ctrl = None
        host.drain(0.05)
    except (PeerLost, Interrupted, LogFailed) as e:
        # a controller killed by an injection: the plant's reaction is what the run measures
        left = (min(total * T, timeout) + 1.0 if host is not None and isinstance(e, PeerLost)
                and "controller" in host.injector.deaths else None)
        ended_plant, node_res = _end_peers(peer, ctrl, at_once=isinstance(e, Interrupted),
                                           plant_left_s=left)
        if peer is not None:        # else the plant had ended, with an error, in plant_res
            plant_res = ended_plant
        if host is not None:
            e.result = HilResult(
                _record(sc, compensator, str(spec), node, mode, total, host.rows, host,
                        plant_res, node_res, plant, inject, ended=e),
                can_log.path, plant_res, node_res)
            if isinstance(e, LogFailed):
                e.result.record.summary.update(complete=False, reason=str(e))
        raise
    except BaseException:
        _end_peers(peer, ctrl, at_once=True)
        raise
    finally:
        sys.setswitchinterval(switch)
        if host_bus is not None:
            host_bus.shutdown()
        time.sleep(0.05)
        can_log.stop()
        shutil.rmtree(workdir, ignore_errors=True)

    rec = _record(sc, compensator, str(spec), node, mode, total, rows, host, plant_res,
                  node_res, plant, inject)
    if can_log.failure is not None:
        rec.summary.update(complete=False, reason=can_log.failure)
        failed = LogFailed(can_log.failure)
        failed.result = HilResult(rec, can_log.path, plant_res, node_res)
        raise failed
    return HilResult(rec, can_log.path, plant_res, node_res)




def _faults(host: Host, plant_res: dict[str, Any], node_res: dict[str, Any],
            ended: BaseException | None, total: int) -> list[dict[str, Any]]:
    """Every fault of every node while the scenario ran (its ``total`` periods: after them, a
    real-time node times the silent plant out, which is the end of the run, not a fault of
    it), each {"node", "code", "name", "period"} (the run's control period it was first seen
    in)."""
    out: list[dict[str, Any]] = []
    safe = None if host.safe is None else host.period_of(host.safe)
    safe = safe if safe is not None and safe < total else None
    codes = {c: p for c, p in ((c, host.period_of(m)) for c, m in host.codes.items())
             if p < total}
    if safe is not None and not codes:
        # faulted commands but no status frame heard yet: the node's latched code, if any
        code = int(node_res.get("fault") or 0)
        if code:
            codes = {code: safe}
        else:
            out.append({"node": "controller", "code": None, "name": "fault (code not heard)",
                        "period": safe})
    for code, period in sorted(codes.items()):
        out.append({"node": "controller", "code": code, "name": FAULT_NAMES.get(code, "?"),
                    "period": safe if safe is not None else period})
    if plant_res.get("failsafe_since_period") is not None:
        out.append({"node": "plant", "code": None, "name": "command timeout: fail-safe",
                    "period": int(plant_res["failsafe_since_period"])})
    for who, mark in host.injector.deaths.items():
        out.append({"node": who, "code": None, "name": f"died (injected {who}-death)",
                    "period": host.period_of(mark)})
    if isinstance(ended, PeerLost) and not host.injector.deaths:
        out.append({"node": "host", "code": None, "name": str(ended),
                    "period": host.period_of(host.mark())})
    return out


def _record(sc: Scenario, compensator: bool, bus: str, node: str, mode: str, total: int,
            rows: list[tuple[float, ...]], host: Host, plant_res: dict[str, Any],
            node_res: dict[str, Any], plant: str = "python",
            inject: Sequence[Injection] = (), ended: BaseException | None = None) -> Record:
    """The run's record: the host's rows as columns (the fault column the latched code where
    the command's Fault bit is set), the loop summary plus the CAN counters of host, plant and
    node, its completeness and its faults."""
    cols = {k: np.asarray([r[i] for r in rows], dtype=float)
            for i, k in enumerate(LOOP_COLUMNS)}
    inj = host.injector
    sent = (host.sent + inj.bad_sent + int(plant_res.get("frames_sent", 0))
            + int(node_res.get("tx_ok", 0)))
    received = (int(node_res.get("rx_ok", 0)) + int(plant_res.get("commands_accepted", 0))
                + host.rx["status"].accepted)
    rejected = (int(node_res.get("rx_rejected", 0))
                + int(plant_res.get("commands_rejected", 0)) + host.rx["status"].rejected)
    faults = _faults(host, plant_res, node_res, ended, total)
    code = next((f["code"] for f in faults if f["node"] == "controller"
                 and f["code"] is not None), FAULT_CODE_UNHEARD)
    cols["fault"] = np.where(cols["fault"] != 0, float(code), 0.0)
    # the periods an injected fault leaves unanswered in lockstep have no row to expect
    expected = total - int(round(sc.settle_s / host.T)) - host.skipped
    lat50, lat99 = plant_res.get("latency_us_p50"), plant_res.get("latency_us_p99")
    summ = loop_summary(
        sc, compensator, "fixed", cols, bus=bus, node=node, profile="ehss",
        frames_sent=sent, frames_received=received, frames_rejected=rejected,
        frames_lost=sent - received - rejected,
        deadline_misses=int(plant_res.get("deadline_misses") or 0),
        latency_us_p50=lat50, latency_us_p99=lat99, faults=faults, mode=mode,
        steps=total if mode == "lockstep" and ended is None
        else int(plant_res.get("steps") or 0),
        jitter_us_p99=plant_res.get("jitter_us_p99"),
        node_exec_us_max=node_res.get("exec_us_max"),
        plant=plant, **{k: plant_res.get(k) for k in REALTIME_TIMING_KEYS},
        plant_compute_us_p99=plant_res.get("compute_us_p99"),
        plant_compute_us_max=plant_res.get("compute_us_max"),
        plant_rt=plant_res.get("rt"),
        periods_expected=expected, periods_recorded=len(rows),
        complete=ended is None and len(rows) == expected,
        interrupted=ended.name if isinstance(ended, Interrupted) else None,
        peer_lost=str(ended) if isinstance(ended, PeerLost) else None,
        fault_codes=sorted({f["code"] for f in faults
                            if f["node"] == "controller" and f["code"] is not None}),
        host_rejected=dict(host.rejected), host_stale=host.stale,
        plant_rejected=plant_res.get("rejected_by_reason"),
        controller_rejected=node_res.get("rx_rejected"),
        frames_sent_by={"host": host.sent, "plant": plant_res.get("frames_sent"),
                        "controller": node_res.get("tx_ok")},
        frames_unknown_sent=inj.unknown_sent, frames_bad_sent=inj.bad_sent,
        injections=[{"kind": i.kind, "period": i.period} for i in inject],
        injected_at={k: host.period_of(m) for k, m in inj.fired.items()},
        last_sensor_period=None if host.last_sensor is None
        else host.period_of(host.last_sensor),
        last_setpoint_period=None if host.last_setpoint is None
        else host.period_of(host.last_setpoint))
    if mode == "lockstep":
        summ = lockstep_summary(summ)
    return Record(sc, compensator, "fixed", cols, summ, bus=bus, node=node)


def run_many(cfg: Config, sc: Scenario, compensators: Sequence[bool], *, bus: str,
             node: str = "python", mode: str = "lockstep", out_dir: str | Path,
             plots: bool = True, peer_timeout_s: float | None = None, plant: str = "python",
             plant_cpu: int | None = None, log_format: str = "log",
             inject: Sequence[Injection] = ()) -> list[HilResult]:
    """Run each compensator setting (logs in comp-on/ and comp-off/ when several) and write
    run.csv, summary.json and the plots with the simulation's writer. A run ended by a lost
    peer or a signal stops the series: the runs so far and its partial record are written
    (no plots after a signal), then its exception propagates."""
    out = Path(out_dir)
    results: list[HilResult] = []
    for c in compensators:
        d = out / run_dir_name(c) if len(compensators) > 1 else out
        try:
            results.append(run_hil(cfg, sc, bus=bus, node=node, compensator=c, mode=mode,
                                   out_dir=d, peer_timeout_s=peer_timeout_s, plant=plant,
                                   plant_cpu=plant_cpu, log_format=log_format,
                                   inject=inject))
        except (PeerLost, Interrupted, LogFailed) as e:
            partial = getattr(e, "result", None)
            done = results + ([partial] if partial is not None else [])
            if isinstance(e, LogFailed) and partial is not None:
                partial.log_path.unlink(missing_ok=True)    # torn: not kept as if whole
            try:
                if done:
                    write_outputs(out, [r.record for r in done], cfg=cfg, plots=plots and
                                  isinstance(e, PeerLost) and all(len(r.record.columns["t_s"])
                                                                  for r in done),
                                  many=len(compensators) > 1)
            except IOFailure:
                if not isinstance(e, LogFailed):
                    raise    # else the log's failure is told: what could be written is marked
            raise
    write_outputs(out, [r.record for r in results], cfg=cfg, plots=plots)
    return results
