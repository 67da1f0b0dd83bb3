"""ehss identify FLOWTEST.csv [--config CONFIG] -o FITTED.toml: fit the valve's orifice law,
edge by edge, to a flow test (docs/flowtest.md, docs/identify.md).

For each edge the CSV has points for: C_dt, R_c (at each point's oil viscosity), the underlap
(negative: an overlap) and a leakage, by robust least squares on the relative residuals, with
95 % confidence intervals and residual statistics. Data that cannot identify a parameter is an
error naming it and the points that would. Writes FITTED.toml (CONFIG with the fitted values
in [valve.pa], [valve.at] and [plant.pa|at|pb|bt], plant.law = "paper"; its first lines name
the flow test's sha256), and next to it FITTED.residuals.png and FITTED.flowmap.png.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ehss.config.errors import EhssError
from ehss.config.flowtest import read
from ehss.config.tables import table

from .console import log, ui_of
from .options import add_config_option, config_path, load_config, writable_out

if TYPE_CHECKING:
    from ehss.identify.results import Identification


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("identify", help="fit the valve's orifice law to a flow test",
                       description=__doc__)
    p.add_argument("flowtest", metavar="FLOWTEST.csv", help="flow test (docs/flowtest.md)")
    add_config_option(p)
    p.add_argument("-o", "--out", metavar="FITTED.toml", required=True,
                   help="the fitted config to write (the plots go next to it)")
    p.set_defaults(run=run)


def _out_path(text: str) -> Path:
    out = Path(text)
    if out.suffix != ".toml":
        raise EhssError(f"-o {out}: expected a file name ending in .toml")
    if out.is_dir():
        raise EhssError(f"-o {out}: is a folder; expected the file FITTED.toml to write")
    writable_out(out.parent if str(out.parent) else Path("."))
    return out


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def estimates_table(ident: Identification) -> Any:
    rows = [(edge, e.name, _fmt(e.value), f"{_fmt(e.low)} .. {_fmt(e.high)}", e.unit or "-",
             "" if e.significant else "not significant: set to 0")
            for edge, fit in ident.edges.items() for e in fit.estimates.values()]
    return table(("edge", "parameter", "estimate", "95 % CI", "unit", "note"), rows,
                 title="fitted parameters", right=(2, 3))


def residuals_table(ident: Identification) -> Any:
    rows = [(edge, f.n, f"{f.rms * 100:.3g}", f"{f.max_abs * 100:.3g}", int(f.outliers.sum()),
             f"{f.sigma * 100:.3g}") for edge, f in ident.edges.items()]
    return table(("edge", "points", "rms %", "max %", "outliers", "noise sigma %"), rows,
                 title="relative residuals (fit - measured) / measured; rms without the "
                       "outliers (beyond 3 sigma)")


def _document(ident: Identification, args: argparse.Namespace, written: list[Path],
              sha256: str) -> dict[str, Any]:
    from ehss.identify.fit import misfits

    return {"command": "identify", "flowtest": str(args.flowtest), "flowtest_sha256": sha256,
            "config": config_path(args), "out": str(args.out),
            "misfits": misfits(ident),
            "edges": {edge: {"n": f.n, "rms": f.rms, "max_abs": f.max_abs,
                             "outliers": int(f.outliers.sum()), "sigma": f.sigma,
                             "f_scale": f.f_scale,
                             "estimates": {e.name: {"value": e.value, "low": e.low,
                                                    "high": e.high, "unit": e.unit,
                                                    "significant": e.significant}
                                           for e in f.estimates.values()}}
                      for edge, f in ident.edges.items()},
            "files": [str(p) for p in written]}


def run(args: argparse.Namespace) -> int:
    from ehss.codegen.design import design
    from ehss.identify.fit import identify, misfits
    from ehss.identify.fitted import write_fitted
    from ehss.identify.plots import write_figures

    ui = ui_of(args)
    out = _out_path(args.out)
    test = read(args.flowtest)
    cfg = load_config(args)
    with ui.progress("fitting the edges of " + Path(args.flowtest).name):
        ident = identify(test, cfg)
    design(ident.config)     # the compensator's fixed-point design takes the fitted values
    for line in misfits(ident):
        log.warning("%s", line)
    written = [write_fitted(out, ident, test), *write_figures(ident, test, out)]
    ui.show(estimates_table(ident), residuals_table(ident))
    ui.files(written, title=f"ehss identify {args.flowtest}")
    ui.emit(_document(ident, args, written, test.sha256))
    return 0
