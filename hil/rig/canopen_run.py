"""The HIL run of a ``can.profile = "cia408"`` config: the controller as a CANopen device,
the host as its master, the plant as its sensors, one scenario in lockstep.

:func:`run_canopen` (``ehss hil`` with such a config; :func:`ehss.hil.rig.hil_run.run_hil`
hands it over) starts the logger, the controller node
(:func:`~ehss.hil.rig.controller_nodes.make_node`: the CANopen device), the plant
(:class:`~ehss.hil.rig.plant_peer.PlantPeer`: the PDO plant,
:class:`~ehss.hil.rig.pdo_plant.PdoPlant`) and the master
(:class:`~ehss.hil.rig.canopen_master.CanopenMaster`), which boots and configures the device
and then runs every period: set-point RPDO, the plant's sensor RPDOs, SYNC, the device's
TPDOs. The record has the columns of the ehss profile's (:data:`ehss.hil.sim.records.
LOOP_COLUMNS`), filled from the same quantities: for the same config, scenario and
compensator setting the two profiles' records are equal number for number (the fault column
is the latched code 0x2111 of the period's TPDO). The summary says ``"profile": "cia408"`` and
holds under ``"canopen"`` the identity read, every EMCY with its period, the SDO aborts of
injections, the period of the first safe state (fault code set, valve command 0, state
FAULT_DISABLED) and the device's state read by SDO after the run.

Lockstep only: the device's SYNC and heartbeat watchdogs run on the wall clock, and a real-time
master for the profile is not built (``--mode realtime`` is refused in one line).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ehss.codegen.cache import generated_dir
from ehss.codegen.canopen_od import FAULTS
from ehss.codegen.dbc import OIL_TEMP_PER_C
from ehss.codegen.qformat import Q15_ONE
from ehss.config import Config
from ehss.config.errors import EhssError

from .can_bus import deep_rcvbuf, open_bus, parse_bus, with_bitrate
from .can_log import CanLog, LogFailed
from .canopen_faults import CanopenInjector, check_canopen_injections
from .canopen_master import CanopenMaster
from .canopen_pdos import rig_pdos
from .controller_nodes import make_node
from .hil_result import HilResult, Interrupted, default_peer_timeout
from .plant_on_bus import PeerLost
from .plant_peer import PlantPeer
from ..native.plant_faults import Injection
from ..sim.records import LOOP_COLUMNS, Record, lockstep_summary, loop_summary
from ..sim.scenarios import Scenario
from ..sim.sensors import quantise

FAULT_NAMES = {code: name.lower().replace("_", " ") for code, name, *_ in FAULTS}
STATE_FAULT_DISABLED = 0x1


def _row(t: float, ref: float, s: dict[str, int], o: dict[str, int], plsb: float,
         xlsb: float) -> tuple[float, ...]:
    """A period's row, as :meth:`ehss.hil.rig.bus_master.Host._row` makes it for ehss."""
    p1, p2, ps, pr = (s[k] * plsb for k in ("pressure_a", "pressure_b", "pressure_supply",
                                            "pressure_tank"))
    x = s["position_actual"] * xlsb
    u_cmd = o["valve_command"] / Q15_ONE
    return (t, ref, x, ref - x, o["valve_demand"] / Q15_ONE, u_cmd, p1, p2, ps, pr,
            (ps - p1) if u_cmd >= 0 else (p1 - pr), float("nan"),
            s["oil_temperature"] / OIL_TEMP_PER_C, float(o["loop_flags"]),
            float(o["fault_code"]))


def run_canopen(cfg: Config, sc: Scenario, *, bus: str, node: str = "python",
                compensator: bool = True, mode: str = "lockstep", out_dir: str | Path,
                peer_timeout_s: float | None = None, plant: str = "python",
                plant_cpu: int | None = None, log_format: str = "log",
                inject: Sequence[Injection] = ()) -> HilResult:
    """One scenario, one compensator setting over CANopen (see the module docstring); the
    arguments of :func:`~ehss.hil.rig.hil_run.run_hil`. A lost peer or a signal ends the run
    with the run so far in the exception's ``result``."""
    if mode != "lockstep":
        raise EhssError(f"--mode: got {mode!r} with can.profile = \"cia408\"; allowed: "
                        "lockstep (a real-time CANopen master is not built)")
    spec = with_bitrate(parse_bus(bus), cfg.firmware.can_bitrate)
    pdos = rig_pdos(cfg)
    timeout = default_peer_timeout() if peer_timeout_s is None else peer_timeout_s
    T = cfg.controller.sample_period_s
    n_settle, n = int(round(sc.settle_s / T)), int(round(sc.duration_s / T))
    total = n_settle + n + 1
    check_canopen_injections(inject, total)
    if plant == "native" and inject:
        raise EhssError("--inject: with --plant native and can.profile = \"cia408\"; allowed: "
                        "--plant python (the native PDO plant begins each period on the "
                        "set-point PDO, which these faults hold back or break)")
    gen = generated_dir(cfg)
    ctrl: Any = make_node(node, cfg, gen, spec, compensator=compensator, lockstep=True)
    injector = CanopenInjector(inject, cfg.can.timeout_periods, int(round(T * 1e6)), timeout)
    out = Path(out_dir)
    peer: PlantPeer | None = None
    master: CanopenMaster | None = None
    can_log: CanLog | None = None
    workdir: Path | None = None
    rows: list[tuple[float, ...]] = []
    state: dict[str, Any] = {"identity": None, "first_fault": None, "safe": None}
    plant_res: dict[str, Any] = {}
    node_res: dict[str, Any] = {}
    device: dict[str, Any] = {}
    try:
        out.mkdir(parents=True, exist_ok=True)
        log_bus = open_bus(spec)
        deep_rcvbuf(log_bus)       # a slow host falls behind instead of losing log frames
        can_log = CanLog(log_bus, out, log_format,
                         host_tx_ids={lay.cob_id for lay in pdos.master} | {0x000, 0x080})
        workdir = Path(tempfile.mkdtemp(prefix="ehss-hil-", dir=str(out)))
        peer = PlantPeer(cfg, sc, spec, mode, total, total * T, timeout, workdir, plant=plant,
                         cpu=plant_cpu)
        master = CanopenMaster(cfg, gen, spec, timeout)
        ctrl.start()
        state["identity"] = master.boot(compensator)
        _lockstep(cfg, sc, master, injector, n_settle, n, rows, state, can_log)
        plant_res = peer.finish(timeout=max(5.0, timeout))
        peer = None
        if plant_res.get("error"):
            raise PeerLost(plant_res["error"])
        device = master.device_state()
        node_res = ctrl.stop()
        ctrl = None
    except (PeerLost, Interrupted, LogFailed) as e:
        if master is not None and ctrl is not None:
            device = master.device_state()
        plant_res, node_res = _end(peer, ctrl, plant_res)
        if master is not None and can_log is not None:
            e.result = HilResult(_record(cfg, sc, compensator, str(spec), node, total, rows,
                                         master, injector, state, device, plant_res,
                                         node_res, ended=e),
                                 can_log.path, plant_res, node_res)
            if isinstance(e, LogFailed):
                e.result.record.summary.update(complete=False, reason=str(e))
        raise
    except BaseException:
        _end(peer, ctrl, plant_res)
        raise
    finally:
        if master is not None:
            master.close()
        if can_log is not None:
            time.sleep(0.05)
            can_log.stop()
        if workdir is not None:
            shutil.rmtree(workdir, ignore_errors=True)
    rec = _record(cfg, sc, compensator, str(spec), node, total, rows, master, injector, state,
                  device, plant_res, node_res)
    if can_log.failure is not None:      # failed after the last period's check
        rec.summary.update(complete=False, reason=can_log.failure)
        failed = LogFailed(can_log.failure)
        failed.result = HilResult(rec, can_log.path, plant_res, node_res)
        raise failed
    return HilResult(rec, can_log.path, plant_res, node_res)


def _end(peer: PlantPeer | None, ctrl: Any, plant_res: dict[str, Any]
         ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Stop the plant and the node after a failed run; their counters where they gave them."""
    node_res: dict[str, Any] = {}
    if peer is not None:
        peer.kill()
        plant_res = peer.finish(timeout=5.0)
    if ctrl is not None:
        try:
            node_res = ctrl.stop()
        except EhssError as e:
            node_res = {"error": str(e)}
    return plant_res, node_res


def _lockstep(cfg: Config, sc: Scenario, master: CanopenMaster, inj: CanopenInjector,
              n_settle: int, n: int, rows: list[tuple[float, ...]],
              state: dict[str, Any], log: CanLog) -> None:
    """Every period of the run (settling included; rows from period 0 of the scenario); a CAN
    log that failed to be written ends it (:class:`LogFailed`) at the next period."""
    x = cfg.sensors.position
    plsb = cfg.sensors.pressure.lsb_pa
    T = cfg.controller.sample_period_s
    for k in range(-n_settle, n + 1):
        if log.failure is not None:
            raise LogFailed(log.failure)
        j = k + n_settle
        t = k * T
        ref = sc.reference(t)
        counts = quantise(ref, x.lsb_m, x.max_counts)
        master.period_no = j
        inj.before(j, master, counts)
        held = inj.holds_sync(j, master)
        p = master.period(j, counts, setpoint=inj.setpoint(j), sync=not held)
        if held:
            inj.release_sync(master, cfg.can.timeout_periods)
            master.sync()
            p.outputs = master.outputs()
        o = p.outputs
        if o["fault_code"] and state["first_fault"] is None:
            state["first_fault"] = (int(o["fault_code"]), j)
        if (state["safe"] is None and o["fault_code"] and o["valve_command"] == 0
                and o["status_word"] & 0xF == STATE_FAULT_DISABLED):
            state["safe"] = j
        if k >= 0:
            rows.append(_row(t, ref, p.sensors, o, plsb, x.lsb_m))


def _record(cfg: Config, sc: Scenario, compensator: bool, bus: str, node: str, total: int,
            rows: list[tuple[float, ...]], master: CanopenMaster, inj: CanopenInjector,
            state: dict[str, Any], device: dict[str, Any], plant_res: dict[str, Any],
            node_res: dict[str, Any], ended: BaseException | None = None) -> Record:
    cols = {k: np.asarray([r[i] for r in rows], dtype=float)
            for i, k in enumerate(LOOP_COLUMNS)}
    faults = []
    if state["first_fault"] is not None:
        code, period = state["first_fault"]
        faults.append({"node": "controller", "code": code, "name": FAULT_NAMES.get(code, "?"),
                       "period": period})
    if isinstance(ended, PeerLost):
        faults.append({"node": "host", "code": None, "name": str(ended),
                       "period": master.period_no})
    expected = total - int(round(sc.settle_s / cfg.controller.sample_period_s))
    sent = (master.sent + int(plant_res.get("frames_sent") or 0)
            + int(node_res.get("tx_ok") or 0))
    # received: what the device took (PDOs, SYNC, SDO, NMT, heartbeat) and the TPDOs the
    # master read (the plant reads TPDO1 too: one receiver counted per frame)
    received = (master.received + int(node_res.get("rx_frames") or 0)
                - int(node_res.get("rx_ignored") or 0))
    rejected = sum(1 for e in master.emcy if e.code in (0x8210, 0x8220))
    summ = loop_summary(
        sc, compensator, "fixed", cols, bus=bus, node=node, profile="cia408",
        frames_sent=sent, frames_received=received, frames_rejected=rejected, frames_lost=None,
        deadline_misses=int(plant_res.get("deadline_misses") or 0),
        latency_us_p50=plant_res.get("latency_us_p50"),
        latency_us_p99=plant_res.get("latency_us_p99"), faults=faults, mode="lockstep",
        steps=int(plant_res.get("steps") or 0), plant=plant_res.get("plant", "python"),
        periods_expected=expected, periods_recorded=len(rows),
        complete=ended is None and len(rows) == expected,
        interrupted=ended.name if isinstance(ended, Interrupted) else None,
        peer_lost=str(ended) if isinstance(ended, PeerLost) else None,
        fault_codes=sorted({f["code"] for f in faults if f["code"] is not None}),
        frames_sent_by={"host": master.sent, "plant": plant_res.get("frames_sent"),
                        "controller": node_res.get("tx_ok")},
        injections=[{"kind": k, "period": p} for k, p in inj.at.items()],
        injected_at=dict(inj.fired),
        canopen={"node_id": cfg.can.node_id, "identity": state["identity"],
                 "emcy": [{"code": e.code, "register": e.register, "period": e.period}
                          for e in master.emcy],
                 "sdo_aborts": inj.aborts, "injection_waits_missed": inj.waits_missed,
                 "safe_period": state["safe"], "device": device,
                 "node": {k: v for k, v in node_res.items()}})
    summ = lockstep_summary(summ)
    return Record(sc, compensator, "fixed", cols, summ, bus=bus, node=node)
