"""ehss faults [--config CONFIG] [--bus BUS] [--node python|native|both] [--plant python|native]
[--kind KIND,...] [-o DIR]: the fault campaign, every injection kind on every node.

Each kind of ``ehss hil --inject`` runs as a short HIL run of sine-heavy-load (lockstep or real
time, :data:`ehss.hil.rig.fault_campaign.PLANS`) with the fault injected 150 periods after
settling. The table shows per kind and node: the fault seen and the one expected, the periods from
the injection to the safe state and after how many periods detection was possible (the goal: safe
at most 2 periods after that), whether ``can.log`` has every frame the run sent, whether
nothing was lost where the run should go on, the frames rejected. Each run's files go into
DIR/KIND/NODE, the table into DIR/campaign.json and campaign.csv (default build/faults), with
config.toml, ehss.dbc and provenance.json. DIR is checked before the first run: one that holds
files of those names ehss did not write (no provenance.json) is refused unless --force.
BUS defaults to a virtual bus of the run's own. Exit status 1 when a kind misses its goal.
With can.profile = "cia408" the kinds are the CANopen master's (ehss.hil.rig.canopen_faults:
master-heartbeat-lost, sync-lost, setpoint-late, wrong-pdo-length, sdo-read-only), lockstep,
and the table adds the EMCYs heard and the CiA 408 state after the run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ehss.config.errors import EhssError
from ehss.config.files import check_out_folder

from .console import ui_of
from .options import (PROVENANCE_FILES, add_config_option, add_force_option, load_config,
                      provenance, writable_out)

NODE_CHOICES = {"python": ("python",), "native": ("native",), "both": ("python", "native")}


def _kinds(text: str) -> tuple[str, ...]:
    from ehss.hil.rig.inject import INJECT_KINDS

    kinds = tuple(k.strip() for k in text.split(","))
    bad = [k for k in kinds if k not in INJECT_KINDS]
    if bad:
        raise argparse.ArgumentTypeError(f"got {bad[0]!r}; allowed: {', '.join(INJECT_KINDS)}")
    return kinds


def add_parser(subparsers: Any) -> None:
    from ehss.hil.rig.canopen_faults import CANOPEN_FAULT_KINDS
    from ehss.hil.rig.inject import FAULT_KINDS

    p = subparsers.add_parser("faults", help="fault campaign: every injection kind, each node",
                              description=__doc__.splitlines()[0] if __doc__ else None)
    add_config_option(p)
    p.add_argument("--bus", default=None,
                   help="socketcan:IFNAME, virtual:NAME or udp_multicast[:GROUP] (default: a "
                        "virtual bus of each run's own)")
    p.add_argument("--node", default=None, choices=list(NODE_CHOICES),
                   help="controller node(s) to run the campaign on (default both; with "
                        "can.profile = \"cia408\" python)")
    p.add_argument("--plant", default="python", choices=["python", "native"],
                   help="the plant (default python)")
    p.add_argument("--kind", type=_kinds, default=None, metavar="KIND,...",
                   help=f"only these kinds (default all of the config's CAN profile: "
                        f"{', '.join(FAULT_KINDS)}; cia408: {', '.join(CANOPEN_FAULT_KINDS)})")
    p.add_argument("-o", "--out", default="build/faults", metavar="DIR",
                   help="output folder (default build/faults)")
    add_force_option(p)
    p.set_defaults(run=run)


def table(outcomes: list[Any]) -> Any:
    """The campaign as a rich Table."""
    from rich.table import Table

    t = Table(title="ehss fault campaign")
    canopen = any(o.emcy is not None for o in outcomes)
    for col in ("kind", "node", "mode", "fault seen", "expected",
                *(("EMCY", "408 state") if canopen else ()), "periods to safe",
                "detectable after", "log complete", "nothing lost", "rejected", "runs", "ok"):
        t.add_column(col)

    def yn(v: bool | None) -> str:
        return "n/a" if v is None else ("yes" if v else "NO")

    for o in outcomes:
        t.add_row(o.kind, o.node, o.mode, o.fault_seen, o.expected,
                  *((o.emcy or "-", o.device_state or "-") if canopen else ()),
                  "-" if o.periods_to_safe is None else str(o.periods_to_safe),
                  "-" if o.detectable_after is None else str(o.detectable_after),
                  yn(o.log_complete), yn(o.nothing_lost), str(o.rejected), str(o.attempts),
                  "ok" if o.ok else f"MISSED: {o.why}")
    return t


def run(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from ehss.hil.rig import fault_campaign as campaign, hil_run as hil
    from ehss.hil.rig.hil_result import signals_end_the_run
    from ehss.hil.sim.scenarios import load as load_scenario

    if args.bus is not None:
        from ehss.hil.rig.can_bus import parse_bus
        parse_bus(args.bus)
    cfg = load_config(args)
    sc = load_scenario("sine-heavy-load", cfg.cylinder.stroke)
    ui = ui_of(args)
    cia408 = cfg.can.profile == "cia408"
    from ehss.hil.rig.canopen_faults import CANOPEN_FAULT_KINDS
    from ehss.hil.rig.inject import FAULT_KINDS
    profile_kinds = CANOPEN_FAULT_KINDS if cia408 else FAULT_KINDS
    if args.kind is None:
        args.kind = profile_kinds
    bad = [k for k in args.kind if k not in profile_kinds]
    if bad:           # refused before a folder is made
        raise EhssError(f"--kind: got {bad[0]!r} with can.profile = \"{cfg.can.profile}\"; "
                        f"allowed: {', '.join(profile_kinds)}")
    nodes = NODE_CHOICES[args.node or ("python" if cia408 else "both")]
    out = writable_out(check_out_folder(
        Path(args.out), (*campaign.CAMPAIGN_FILES, *PROVENANCE_FILES, *args.kind),
        force=args.force))
    advance = ui.begin("fault campaign", total=len(args.kind) * len(nodes))

    def progress(kind: str, node: str) -> None:
        advance(description=f"fault campaign: {kind} on the {node} node")

    try:
        with signals_end_the_run():
            outcomes = campaign.run_campaign(
                cfg, sc, bus=args.bus, nodes=nodes, out_dir=out, kinds=args.kind,
                plant=args.plant, progress=progress)
    except hil.Interrupted as e:
        ui.end()
        print(f"ehss: {e}: the campaign stopped; the runs so far are in {out}",
              file=sys.stderr)
        return 128 + e.signum
    ui.end()
    missed = [o for o in outcomes if not o.ok]
    ui.show(table(outcomes),
            f"{len(outcomes) - len(missed)} of {len(outcomes)} met their goal")
    written = [out / name for name in campaign.CAMPAIGN_FILES]
    runs = sorted(f for k in args.kind for n in nodes if (out / k / n).is_dir()
                  for f in (out / k / n).iterdir() if f.is_file())
    written += provenance(args, out, cfg, [*written, *runs], can=True)
    ui.files(written)
    ui.emit({"command": "faults", "out": str(out), "outcomes": [asdict(o) for o in outcomes],
             "met": len(outcomes) - len(missed), "files": [str(p) for p in written]})
    return 1 if missed else 0
