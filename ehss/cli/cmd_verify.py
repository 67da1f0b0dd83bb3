"""ehss verify CONFIG: compile the generated C on the host and compare it with the double
model (and the golden integer model) over the whole envelope; exit 1 if the bound is broken."""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from ehss.config import Config, load

from .console import UI, log, ui_of

if TYPE_CHECKING:
    from ehss.codegen.verify import Report


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("verify", help="prove the generated C against the double model",
                       description=__doc__)
    p.add_argument("config", metavar="CONFIG", help="bench config (TOML)")
    p.add_argument("--cc", default="gcc", choices=("gcc", "clang"),
                   help="host compiler (default: gcc)")
    p.set_defaults(run=run)


def prove(ui: UI, cfg: Config, cc: str = "gcc") -> Report:
    """Build cfg's C with cc and sweep the envelope, a progress bar for each."""
    from ehss.codegen.build import Flavor
    from ehss.codegen.design import design
    from ehss.codegen.host import HostController
    from ehss.codegen.verify import envelope

    with ui.progress(f"building the generated C with {cc}"):
        ctrl = HostController(cfg, Flavor(cc=cc))
    with ui.progress("sweeping the envelope (vectors)", total=0) as advance:
        return envelope(design(cfg), ctrl.compensate,
                        progress=lambda done, n: advance(done=done, of=n))


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    report = prove(ui, load(args.config), args.cc)
    ui.show(report.rich_table(title=f"ehss verify {args.config} ({args.cc}, -O2, strict "
                                    "warnings)"))
    ui.emit({"command": "verify", "config": str(args.config), "cc": args.cc, "ok": report.ok,
             "report": dataclasses.asdict(report)})
    if not report.ok:
        log.error("verify %s: FAIL: the error bound is broken (run without -q for the table)",
                  args.config)
    return 0 if report.ok else 1
