"""ehss node --config CONFIG --bus BUS [--node python|native]: the controller node alone on a
bus until SIGINT or SIGTERM.

What an engineer runs on a Linux controller with a CAN adapter, and what an outside master or
host talks to. With can.profile = "ehss" the node is the control task of the EHSS_* frames
(free-running: its watchdogs count on its own control period); with "cia408" it is the CANopen
device (NMT, SDO, PDOs, SYNC, EMCY, the CiA 408 state machine; docs/canopen.md), which boots
into pre-operational and waits for its master. On the signal the node is stopped and its
counters are printed (--json: as one document). Exit status: 0 after a signal, 1 when the
node died, 2 for bad input.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from typing import Any

from ehss.codegen.cache import generated_dir
from ehss.hil.rig.can_bus import default_bus, parse_bus, with_bitrate
from ehss.hil.rig.controller_nodes import NODES, make_node

from .console import ui_of
from .options import add_config_option, load_config


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("node", help="the controller node alone on a bus, until a signal",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    add_config_option(p)
    p.add_argument("--bus", default=None,
                   help="INTERFACE:CHANNEL[,key=value...], any python-can interface (default: "
                        "python-can's configuration, else socketcan:vcan0 if it exists, else "
                        "virtual:ehss)")
    p.add_argument("--node", default="python", choices=NODES,
                   help="python (the C in a cffi module, default) or native (the executable; "
                        "profile ehss only)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    cfg = load_config(args)
    spec = with_bitrate(parse_bus(args.bus or default_bus()), cfg.firmware.can_bitrate)
    gen = generated_dir(cfg)
    # (with can.profile = "cia408" the CANopen device; make_node refuses what is not built)
    node = make_node(args.node, cfg, gen, spec, compensator=cfg.controller.compensator,
                     lockstep=False)
    stop = threading.Event()
    got: list[str] = []

    def handler(signum: int, frame: Any) -> None:
        got.append(signal.Signals(signum).name)
        stop.set()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        node.start()
        ui.show(f"ehss node: {cfg.can.profile} node on {spec} ({args.node}); SIGINT or SIGTERM "
               "ends it")
        died = None
        while not stop.wait(0.2):
            died = node.alive()
            if died:
                break
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    stats = node.stop()
    ui.emit({"command": "node", "profile": cfg.can.profile, "bus": str(spec),
             "node": args.node, "signal": got[0] if got else None, "died": died,
             "counters": stats})
    ui.show("counters: " + ", ".join(f"{k} {v}" for k, v in stats.items()))
    if died:
        print(f"ehss: node died: {died}", file=sys.stderr)
        return 1
    return 0
