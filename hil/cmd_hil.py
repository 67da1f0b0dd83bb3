"""`ehss hil SCENARIO [--config CONFIG] [--bus BUS] [--node python|native] [--compensator ...]
[--mode lockstep|realtime] [-o DIR]`: the closed loop over a CAN bus.

The plant, the controller node and this host exchange the frames of the generated ``ehss.dbc``.
Writes ``can.log`` (candump format), ``run.csv``, ``summary.json`` (with the CAN counters) and
the plots into DIR (default ``build/hil/SCENARIO``); with ``--compensator both`` each run goes
into ``comp-on/`` and ``comp-off/``. BUS defaults to ``socketcan:vcan0`` where that interface
exists, else ``virtual:ehss`` (python-can's in-process bus).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from codegen.config import load as load_config
from codegen.errors import EhssError

DEFAULT_CONFIG = "examples/bench.toml"
SUMMARY_KEYS = ("compensator", "bus", "node", "max_abs_error_mm", "rms_error_mm", "dp_min_mpa",
                "dp_max_mpa", "frames_sent", "frames_received", "frames_rejected",
                "deadline_misses", "latency_us_p50", "latency_us_p99", "faults")


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("hil", help="closed loop over a CAN bus (plant, node, host)",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("scenario", metavar="SCENARIO",
                   help="a sine scenario of hil/scenarios (sine-heavy-load) or a .toml file")
    p.add_argument("--config", default=DEFAULT_CONFIG,
                   help=f"bench config (default {DEFAULT_CONFIG})")
    p.add_argument("--bus", default=None,
                   help="socketcan:IFNAME, virtual:NAME or udp_multicast[:GROUP] (default "
                        "socketcan:vcan0 if it exists, else virtual:ehss)")
    p.add_argument("--node", default="python", help="python (cffi shim, default) or native")
    p.add_argument("--compensator", default="both", help="on, off or both (default both)")
    p.add_argument("--mode", default="lockstep",
                   help="lockstep (deterministic, default) or realtime (1 kHz wall clock)")
    p.add_argument("--periods", type=float, default=None,
                   help="recorded sine periods (default: the scenario's)")
    p.add_argument("--peer-timeout", type=float, default=None, metavar="S",
                   help="seconds without an answer that end the run (default 5, 30 in the VM)")
    p.add_argument("-o", "--out", default=None, metavar="DIR",
                   help="output folder (default build/hil/SCENARIO)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from . import hil
    from .can_bus import default_bus, parse_bus
    from .node import NODES
    from .scenarios import load as load_scenario

    choices = {"on": (True,), "off": (False,), "both": (False, True)}
    if args.compensator not in choices:
        raise EhssError(f"--compensator: got {args.compensator!r}; allowed: on, off, both")
    if args.node not in NODES:
        raise EhssError(f"--node: got {args.node!r}; allowed: {', '.join(NODES)}")
    if args.mode not in hil.MODES:
        raise EhssError(f"--mode: got {args.mode!r}; allowed: {', '.join(hil.MODES)}")
    if args.periods is not None and not args.periods > 0:
        raise EhssError(f"--periods: got {args.periods!r}; allowed: a number > 0")
    if args.peer_timeout is not None and not args.peer_timeout > 0:
        raise EhssError(f"--peer-timeout: got {args.peer_timeout!r}; allowed: seconds > 0")
    bus = args.bus or default_bus()
    parse_bus(bus)
    cfg = load_config(args.config)
    sc = load_scenario(args.scenario, cfg.cylinder.stroke)
    if args.periods is not None:
        sc = sc.with_(periods=args.periods)
    out = Path(args.out) if args.out else Path("build") / "hil" / sc.name
    results = hil.run_many(cfg, sc, choices[args.compensator], bus=bus, node=args.node,
                           mode=args.mode, out_dir=out, plots=not args.no_plots,
                           peer_timeout_s=args.peer_timeout)
    for r in results:
        s = r.record.summary
        print(json.dumps({k: s.get(k) for k in SUMMARY_KEYS}))
    print(f"wrote {out}/summary.json, run.csv and can.log")
    return 0


def demo(config: str = DEFAULT_CONFIG, out: str = "build/demo-hil", bus: str | None = None,
         node: str = "python") -> str:
    """`make demo`: sine-heavy-load with and without the compensator over the default bus."""
    from . import hil
    from .can_bus import default_bus
    from .scenarios import load as load_scenario
    from .sim import PAPER_MAX_ERROR_MM

    cfg = load_config(config)
    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    bus = bus or default_bus()
    results = hil.run_many(cfg, sc, (False, True), bus=bus, node=node, out_dir=out)
    lines = [f"HIL sine-heavy-load over {bus}, {node} node, lockstep: {sc.description}",
             f"{'compensator':<11} {'max err mm':>10} {'rms err mm':>10} {'dp MPa':>11} "
             f"{'frames sent':>11} {'rejected':>8} {'paper max err':>14}"]
    for r in sorted(results, key=lambda r: r.record.compensator):
        s = r.record.summary
        lines.append(f"{'on' if s['compensator'] else 'off':<11} {s['max_abs_error_mm']:>10.3f} "
                     f"{s['rms_error_mm']:>10.3f} {s['dp_min_mpa']:>5.2f}-{s['dp_max_mpa']:<5.2f} "
                     f"{s['frames_sent']:>11} {s['frames_rejected']:>8} "
                     f"{PAPER_MAX_ERROR_MM[s['compensator']]:>11.1f} mm")
    lines.append(f"logs, CSV, plots and summary.json in {out}")
    return "\n".join(lines)


if __name__ == "__main__":   # `make demo`: python -m hil.cmd_hil [CONFIG]
    import sys
    try:
        print(demo(*sys.argv[1:2]))
    except EhssError as e:
        print(f"ehss: error: {e}", file=sys.stderr)
        sys.exit(2)
