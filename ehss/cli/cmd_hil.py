"""`ehss hil SCENARIO [--config CONFIG] [--bus BUS] [--node python|native] [--plant python|native]
[--compensator ...] [--mode lockstep|realtime] [--inject KIND@PERIOD,...] [-o DIR]`: the closed
loop over a CAN bus.

The plant, the controller node and this host exchange the frames of the generated ``ehss.dbc``.
Writes the CAN log (``--log-format``: ``can.log`` candump, ``can.asc``, ``can.blf``),
``run.csv``, ``summary.json`` (with the CAN counters) and the plots into DIR (default
``build/hil/SCENARIO``); with ``--compensator both`` each run goes into ``comp-on/`` and
``comp-off/``. BUS is any python-can interface (docs/bench.md); it defaults to python-can's own
configuration, else ``socketcan:vcan0`` where that interface exists, else ``virtual:ehss``
(python-can's in-process bus). ``--plant native`` runs the plant
as the native executable (SCHED_FIFO, locked memory, clock_nanosleep; docs/realtime.md);
``--plant-cpu N`` pins it to CPU N. ``--inject`` injects faults (:mod:`ehss.hil.inject`;
docs/bench.md).

Exit status: 0 for a complete run without a fault; 1 for a run that ended in a fault of a node
(``faults`` in the summary not empty) or whose peer died, or that is incomplete (its summary
says why: ``complete`` false, ``peer_lost``); 2 for bad input; 130/143 (128 + the signal) when
SIGINT/SIGTERM ended it: the plant and node are ended at once, the log flushed and the runs so
far written with ``"complete": false, "interrupted": "SIGTERM"``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ehss.codegen.errors import EhssError
from ehss.hil.can_log import LOG_FORMATS
from ehss.hil.inject import FAULT_KINDS, parse_injections

from .options import (add_compensator_option, add_config_option, compensator_runs,
                      load_config, writable_out)

# bounds of the numeric options (NaN and inf fail them too): a run of at most 1000 sine periods,
# a peer silent for at most 10 minutes
MAX_PERIODS = 1000
MAX_PEER_TIMEOUT_S = 600
SUMMARY_KEYS = ("compensator", "bus", "node", "max_abs_error_mm", "rms_error_mm", "dp_min_mpa",
                "dp_max_mpa", "frames_sent", "frames_received", "frames_rejected",
                "deadline_misses", "latency_us_p50", "latency_us_p99", "faults", "plant",
                "latency_us_p99_9", "latency_us_max", "wakeup_late_us_p99", "overruns",
                "periods_expected", "periods_recorded", "complete", "host_rejected")


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("hil", help="closed loop over a CAN bus (plant, node, host)",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a sine scenario of hil/scenarios (sine-heavy-load) or a .toml file")
    add_config_option(p)
    p.add_argument("--bus", default=None,
                   help="INTERFACE:CHANNEL[,key=value...], any python-can interface (e.g. "
                        "socketcan:vcan0, virtual:NAME, udp_multicast[:GROUP], "
                        "pcan:PCAN_USBBUS1,bitrate=500000; default: python-can's "
                        "configuration, else socketcan:vcan0 if it exists, else virtual:ehss)")
    p.add_argument("--node", default="python", help="python (cffi shim, default) or native")
    p.add_argument("--plant", default="python",
                   help="python (default) or native (the plant as a C executable: real-time "
                        "loop, 1 us histograms; docs/realtime.md)")
    p.add_argument("--plant-cpu", type=int, default=None, metavar="N",
                   help="pin the native plant to CPU N (only with --plant native)")
    add_compensator_option(p)
    p.add_argument("--mode", default="lockstep",
                   help="lockstep (deterministic, default) or realtime (1 kHz wall clock)")
    p.add_argument("--periods", type=float, default=None,
                   help="recorded sine periods (default: the scenario's)")
    p.add_argument("--peer-timeout", type=float, default=None, metavar="S",
                   help="seconds without an answer that end the run (default 5, 30 in the VM)")
    p.add_argument("--inject", type=parse_injections, default=(), metavar="KIND@PERIOD,...",
                   help="inject faults at control periods of the run (from its first, settling "
                        f"included); KIND: {', '.join(FAULT_KINDS)}")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default build/hil/SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--log-format", default="log", choices=LOG_FORMATS,
                   help="CAN log: log (can.log, candump; default), asc or blf (Vector)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ehss.hil import hil
    from ehss.hil.can_bus import default_bus, parse_bus
    from ehss.hil.node import NODES
    from ehss.hil.plant_node import PeerLost
    from ehss.hil.plant_proc import PLANTS
    from ehss.hil.scenarios import load as load_scenario

    if args.node not in NODES:
        raise EhssError(f"--node: got {args.node!r}; allowed: {', '.join(NODES)}")
    if args.plant not in PLANTS:
        raise EhssError(f"--plant: got {args.plant!r}; allowed: {', '.join(PLANTS)}")
    if args.plant_cpu is not None and args.plant != "native":
        raise EhssError(f"--plant-cpu: got {args.plant_cpu!r} with --plant {args.plant}; "
                        "allowed: only with --plant native")
    if args.plant_cpu is not None and not 0 <= args.plant_cpu < 1024:
        raise EhssError(f"--plant-cpu: got {args.plant_cpu!r}; allowed: a CPU number 0..1023")
    if args.mode not in hil.MODES:
        raise EhssError(f"--mode: got {args.mode!r}; allowed: {', '.join(hil.MODES)}")
    if args.periods is not None and not 0 < args.periods <= MAX_PERIODS:
        raise EhssError(f"--periods: got {args.periods!r}; allowed: a number > 0 and "
                        f"<= {MAX_PERIODS}")
    if args.peer_timeout is not None and not 0 < args.peer_timeout <= MAX_PEER_TIMEOUT_S:
        raise EhssError(f"--peer-timeout: got {args.peer_timeout!r}; allowed: seconds > 0 and "
                        f"<= {MAX_PEER_TIMEOUT_S}")
    bus = args.bus or default_bus()
    parse_bus(bus)
    cfg = load_config(args)
    sc = load_scenario(args.scenario, cfg.cylinder.stroke)
    if args.periods is not None:
        sc = sc.with_(periods=args.periods)
    out = writable_out(Path(args.out) if args.out else Path("build") / "hil" / sc.name)
    try:
        with hil.signals_end_the_run():
            results = hil.run_many(cfg, sc, compensator_runs(args), bus=bus, node=args.node,
                                   mode=args.mode, out_dir=out, plots=not args.no_plots,
                                   peer_timeout_s=args.peer_timeout, plant=args.plant,
                                   plant_cpu=args.plant_cpu, log_format=args.log_format,
                                   inject=args.inject)
    except hil.Interrupted as e:
        print(f"ehss: {e}: the run stopped; what it recorded is in {out} (incomplete)",
              file=sys.stderr)
        return 128 + e.signum
    except PeerLost as e:
        print(f"ehss: {e}; what the run recorded is in {out} (incomplete)", file=sys.stderr)
        return 1
    bad = 0
    for r in results:
        s = r.record.summary
        print(json.dumps({k: s.get(k) for k in SUMMARY_KEYS}))
        bad |= bool(s["faults"]) or not s["complete"]
    print(f"wrote {out}/summary.json, run.csv and {results[0].log_path.name}")
    return 1 if bad else 0
