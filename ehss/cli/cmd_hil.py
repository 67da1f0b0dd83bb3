"""ehss hil SCENARIO [--config CONFIG] [--bus BUS] [--node python|native] [--plant python|native]
[--profile ehss|cia408] [--compensator ...] [--mode lockstep|realtime] [--inject KIND@PERIOD,...]
[-o DIR]: the closed loop over a CAN bus.

The plant, the controller node and this host exchange the frames of the generated ehss.dbc.
With can.profile = "cia408" (--profile cia408 checks that the config has it) the controller is
a CANopen device and this host its master (docs/canopen.md, "The rig as a CANopen network").
Writes the CAN log (--log-format: can.log candump, can.asc, can.blf), run.csv, summary.json
(with the CAN counters) and the plots into DIR (default build/hil/SCENARIO); with --compensator
both each run goes into comp-on/ and comp-off/. Every one of those folders also holds
config.toml, provenance.json and the ehss.dbc the run used (ehss decode RUN_DIR reads them).
BUS is any python-can interface (docs/can.md); it defaults to python-can's own configuration,
else socketcan:vcan0 where that interface exists, else virtual:ehss (python-can's in-process
bus). --plant native runs the plant as the native executable (SCHED_FIFO, locked memory,
clock_nanosleep; docs/realtime.md); --plant-cpu N pins it to CPU N. --inject injects faults
(ehss.hil.rig.inject; docs/bench.md).

Exit status: 0 for a complete run without a fault; 1 for a run that ended in a fault of a node
(faults in the summary not empty; one line on stderr names each with its first period) or whose
peer died, or that is incomplete (its summary says
why: complete false, peer_lost); 2 for bad input; 130/143 (128 + the signal) when SIGINT/SIGTERM
ended it: the plant and node are ended at once, the log flushed and the runs so far written with
"complete": false, "interrupted": "SIGTERM".
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ehss.config.errors import EhssError, IOFailure
from ehss.config.files import check_out_folder, removed_if_left_empty
from ehss.config.numbers import parse_float

from .console import ui_of
from .options import (RUN_FILES, RUN_FOLDERS, add_compensator_option, add_config_option,
                      add_force_option, bounded_int, check_plant_inputs, compensator_runs,
                      load_config, positive_float)
from .runs import (fault_lines, plots_written, runs_table, write_partial_provenance,
                   write_run_provenance)

# the bound of --peer-timeout (NaN and inf fail it too): a peer silent for at most 10 minutes;
# --periods is bounded by the simulated time of a run (ehss.hil.sim.scenarios.RUN_S_MAX)
MAX_PEER_TIMEOUT_S = 600


def add_parser(subparsers: Any) -> None:
    from ehss.config.schema import CAN_PROFILES
    from ehss.hil.rig.can_log import LOG_FORMATS
    from ehss.hil.rig.controller_nodes import NODES
    from ehss.hil.rig.hil_run import MODES
    from ehss.hil.rig.inject import INJECT_KINDS, parse_injections
    from ehss.hil.rig.plant_peer import PLANTS

    p = subparsers.add_parser("hil", help="closed loop over a CAN bus (plant, node, host)",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a position-loop scenario (sine, step, move, profile) of "
                        "hil/sim/scenarios (ehss scenarios lists them) or a .toml file")
    add_config_option(p)
    p.add_argument("--bus", default=None,
                   help="INTERFACE:CHANNEL[,key=value...], any python-can interface (e.g. "
                        "socketcan:vcan0, virtual:NAME, udp_multicast[:GROUP], "
                        "pcan:PCAN_USBBUS1,bitrate=500000; default: python-can's "
                        "configuration, else socketcan:vcan0 if it exists, else virtual:ehss)")
    p.add_argument("--node", default="python", choices=NODES,
                   help="python (cffi shim, default) or native")
    p.add_argument("--profile", default=None, choices=CAN_PROFILES,
                   help="the CAN profile of the run: ehss (the EHSS_* frames) or cia408 (the "
                        "controller as a CANopen device, this host its master; "
                        "docs/canopen.md); must be the config's can.profile (default: the "
                        "config's)")
    p.add_argument("--plant", default="python", choices=PLANTS,
                   help="python (default) or native (the plant as a C executable: real-time "
                        "loop, 1 us histograms; docs/realtime.md)")
    p.add_argument("--plant-cpu", type=bounded_int(0, 1023, "a CPU number"), default=None,
                   metavar="N",
                   help="pin the native plant to CPU N (only with --plant native)")
    add_compensator_option(p)
    p.add_argument("--mode", default="lockstep", choices=MODES,
                   help="lockstep (deterministic, default) or realtime (1 kHz wall clock)")
    p.add_argument("--periods", type=_periods, default=None,
                   help="recorded sine periods (default: the scenario's; settling and the "
                        "periods at most 1000 simulated seconds)")
    p.add_argument("--peer-timeout", type=positive_float(MAX_PEER_TIMEOUT_S, "seconds"),
                   default=None, metavar="S",
                   help="seconds without an answer that end the run (default 5, 30 in the VM)")
    p.add_argument("--inject", type=parse_injections, default=(), metavar="KIND@PERIOD,...",
                   help="inject faults at control periods of the run (from its first, settling "
                        f"included); KIND: {', '.join(INJECT_KINDS)} (the last five: cia408)")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default build/hil/SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--log-format", default="log", choices=LOG_FORMATS,
                   help="CAN log: log (can.log, candump; default), asc or blf (Vector)")
    add_force_option(p)
    p.set_defaults(run=run)


def _periods(text: str) -> float:
    """An argparse ``type``: a number of periods > 0 in plain decimal (its upper bound depends
    on the scenario: :func:`with_periods`)."""
    x = parse_float(text)
    if x is None or x <= 0:
        raise argparse.ArgumentTypeError(f"got {text!r}; allowed: a number of periods > 0")
    return x


def with_periods(sc: Any, periods: float) -> Any:
    """The sine scenario ``sc`` recording ``periods`` periods, once its run (settling and the
    periods) is within the simulated time of a run, ``RUN_S_MAX``."""
    from ehss.hil.sim.scenarios import RUN_S_MAX

    if sc.kind != "sine":
        raise EhssError(f"--periods: scenario {sc.name} is of kind {sc.kind!r}; allowed: "
                        "only with a sine scenario")
    longer = sc.with_(periods=periods)
    if not longer.run_s <= RUN_S_MAX:
        most = math.floor((RUN_S_MAX - sc.settle_s) * sc.frequency_hz * 1000) / 1000
        raise EhssError(f"--periods: got {periods:.10g}; allowed: at most {most:g} periods of "
                        f"{sc.name} (a period {1 / sc.frequency_hz:g} s, after {sc.settle_s:g} s "
                        f"of settling): a run is at most {RUN_S_MAX:g} simulated seconds")
    return longer


def run(args: argparse.Namespace) -> int:
    from ehss.hil.rig import hil_run as hil
    from ehss.hil.rig.hil_result import signals_end_the_run
    from ehss.hil.rig.can_bus import default_bus, parse_bus
    from ehss.hil.rig.can_log import LogFailed
    from ehss.hil.rig.plant_on_bus import PeerLost
    from ehss.hil.sim.scenarios import load as load_scenario

    if args.plant_cpu is not None and args.plant != "native":
        raise EhssError(f"--plant-cpu: got {args.plant_cpu!r} with --plant {args.plant}; "
                        "allowed: only with --plant native")
    bus = args.bus or default_bus()
    parse_bus(bus)
    cfg = load_config(args)
    if args.profile is not None and args.profile != cfg.can.profile:
        raise EhssError(f"--profile: got {args.profile!r} but the config's can.profile is "
                        f"{cfg.can.profile!r}; allowed: the config's profile (set can.profile "
                        f"= \"{args.profile}\" in the config to run that one)")
    hil.run_spec(cfg, bus, args.inject)   # the bus agrees with the config before a file is made
    sc = load_scenario(args.scenario, cfg.cylinder.stroke)
    if args.periods is not None:
        sc = with_periods(sc, args.periods)
    check_plant_inputs(cfg)
    # nothing is created before the run's own checks (ehss.hil.rig.hil_run.run_hil)
    out = check_out_folder(Path(args.out) if args.out else Path("build") / "hil" / sc.name,
                           (*RUN_FILES, "can.log", "can.asc", "can.blf"), force=args.force)
    ui_of(args).begin(f"running {sc.name} over {bus} ({args.mode}, {args.compensator})")
    with removed_if_left_empty(out, RUN_FOLDERS):    # a full disk leaves no empty folder
        try:
            with signals_end_the_run():
                results = hil.run_many(cfg, sc, compensator_runs(args), bus=bus, node=args.node,
                                       mode=args.mode, out_dir=out, plots=not args.no_plots,
                                       peer_timeout_s=args.peer_timeout, plant=args.plant,
                                       plant_cpu=args.plant_cpu, log_format=args.log_format,
                                       inject=args.inject)
        except hil.Interrupted as e:
            ui_of(args).end()
            write_partial_provenance(args, out, cfg, compensator_runs(args))
            print(f"ehss: {e}: the run stopped; what it recorded is in {out} (incomplete)",
                  file=sys.stderr)
            return 128 + e.signum
        except LogFailed:
            ui_of(args).end()
            try:           # the runs are written without their log, marked incomplete
                write_partial_provenance(args, out, cfg, compensator_runs(args))
            except IOFailure:
                pass       # the disk is full: the log's failure is the line to tell
            raise
        except PeerLost as e:
            ui_of(args).end()
            write_partial_provenance(args, out, cfg, compensator_runs(args))
            print(f"ehss: {e}; what the run recorded is in {out} (incomplete)", file=sys.stderr)
            return 1
        return _report(args, cfg, out, sc, results)


def _report(args: argparse.Namespace, cfg: Any, out: Path, sc: Any, results: Any) -> int:
    """The provenance of the run folders, then the runs table and the files written; exit 1
    when a run faulted or is incomplete."""
    ui = ui_of(args)
    ui.end()
    runs = compensator_runs(args)
    written = write_run_provenance(args, out, cfg, runs, logs=[r.log_path for r in results],
                                   plots=plots_written(out, runs), can=True)
    summaries = [r.record.summary for r in results]
    ui.show(runs_table(summaries, title=f"ehss hil {sc.name}, {args.mode}: {sc.description}"))
    ui.files(written)
    ui.emit({"command": "hil", "scenario": sc.name, "out": str(out),
             "runs": summaries,
             "files": [str(p) for p in written]})
    for line in fault_lines(summaries):
        print(f"ehss: {line}", file=sys.stderr)
    short = [s for s in summaries if not s["faults"] and not s["complete"]]
    for s in short:
        print(f"ehss: the run with the compensator {'on' if s['compensator'] else 'off'} is "
              "incomplete", file=sys.stderr)
    return 1 if short or any(s["faults"] for s in summaries) else 0

