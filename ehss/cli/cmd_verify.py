"""ehss verify CONFIG [--st]: compile the generated C on the host and compare it with the double
model (and the golden integer model) over the whole envelope; exit 1 if the bound is broken.

With --st, also run the generated Structured Text (ehss_ctrl.st) in ehss's ST evaluator and
compare it with the golden model and the C bit for bit: the compensator on 100,000 random
vectors and the edge table (and at several oil temperatures with a schedule), the loop as
1,000 instances over 100 calls each; and read the PLCopen XML (ehss_ctrl.xml) back and compare
it with the ST (docs/plc.md). Exit 1 if anything differs."""

from __future__ import annotations

import argparse
import dataclasses
from typing import TYPE_CHECKING

from ehss.config import Config, load

from .console import UI, log, ui_of

if TYPE_CHECKING:
    from ehss.codegen.design import Design
    from ehss.codegen.st_verify import StReport
    from ehss.codegen.verify import Report


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("verify", help="prove the generated C against the double model",
                       description=__doc__)
    p.add_argument("config", metavar="CONFIG", help="bench config (TOML)")
    p.add_argument("--cc", default="gcc", choices=("gcc", "clang"),
                   help="host compiler (default: gcc)")
    p.add_argument("--st", action="store_true",
                   help="also check the Structured Text against the C and the golden model "
                        "(and the PLCopen XML against the ST)")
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


def prove_st(ui: UI, cfg: Config, d: Design, cc: str = "gcc") -> StReport:
    """Run the generated ST in the evaluator against the golden model and the C."""
    from ehss.codegen.build import Flavor
    from ehss.codegen.host import HostController
    from ehss.codegen.render import render_plc
    from ehss.codegen.st_verify import run as run_st

    files = render_plc(d)
    ctrl = HostController(cfg, Flavor(cc=cc))   # built (and cached) by prove
    with ui.progress("parsing the Structured Text and running it (vectors)"):
        return run_st(d, files["ehss_ctrl.st"], files["ehss_ctrl.xml"], ctrl)


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    cfg = load(args.config)
    report = prove(ui, cfg, args.cc)
    ui.show(report.rich_table(title=f"ehss verify {args.config} ({args.cc}, -O2, strict "
                                    "warnings)"))
    doc = {"command": "verify", "config": str(args.config), "cc": args.cc, "ok": report.ok,
           "report": dataclasses.asdict(report)}
    st_ok = True
    if args.st:
        from ehss.codegen.design import design

        st = prove_st(ui, cfg, design(cfg), args.cc)
        ui.show(st.rich_table(title=f"ehss verify {args.config} --st (ehss_ctrl.st in the ST "
                                    "evaluator, bit for bit)"))
        doc["st"] = {"ok": st.ok, "report": dataclasses.asdict(st)}
        doc["ok"] = report.ok and st.ok
        st_ok = st.ok
        if not st.ok:
            log.error("verify %s --st: FAIL: the Structured Text differs (run without -q for "
                      "the table)", args.config)
    ui.emit(doc)
    if not report.ok:
        log.error("verify %s: FAIL: the error bound is broken (run without -q for the table)",
                  args.config)
    return 0 if report.ok and st_ok else 1
