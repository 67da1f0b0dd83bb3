"""ehss identify FLOWTEST.csv | --run RUN_DIR [--config CONFIG] [--fix KEY=VALUE ...]
[--law auto|paper|pcr] [--edges auto|rounded|sharp] -o FITTED.toml: fit the valve's edges, one
by one, to a flow test or a datasheet (docs/flowtest.md), or to a closed-loop run of the axis
(docs/identify.md).

For each edge: C_dt, the laminar parameter (R_c of the paper's law, p_cr of the
critical-pressure one), the underlap (negative: an overlap) and a leakage, by robust least
squares, with 95 % confidence intervals; the law and the edge shape chosen by the Bayesian
information criterion unless --law/--edges fix them. A parameter the data do not identify is
held at the config's value (said in a note); --fix holds a known one. Writes FITTED.toml
(CONFIG with the fitted values, its comments and layout kept), FITTED.identify.json (the
record: estimates, intervals, models, flagged rows) and the plots next to them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from ehss import __version__
from ehss.codegen.design import design
from ehss.config.errors import EhssError
from ehss.config.files import (CONFIG_BYTES_MAX, check_new_file, make_folder, naming, read_text,
                               replaced_together)
from ehss.config.flowtest import read
from ehss.config.resources import example_config
from ehss.config.tables import table
from ehss.identify.edge_law import LAWS, SHAPES
from ehss.identify.fit import OUTLIER_SIGMAS, identify, misfits
from ehss.identify.fitted import fitted_text, head_lines
from ehss.identify.holds import parse as parse_holds
from ehss.identify.plots import FIGURES, figure_makers, save
from ehss.identify.record import document, flagged, models_doc, sidecar_path
from ehss.identify.results import Identification
from ehss.identify.run_fit import WINDOW

from .console import log, ui_of
from .options import add_config_option, bounded_int, config_path, load_config

if TYPE_CHECKING:
    from matplotlib.figure import Figure

AUTO = "auto"
MAX_FLAGGED_SHOWN = 10     # flagged rows listed per edge under the residual table


def add_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("identify", help="fit the valve's edges to a flow test, a datasheet or "
                       "a run of the axis", description=__doc__)
    p.add_argument("flowtest", metavar="FLOWTEST.csv", nargs="?", default=None,
                   help="flow test or datasheet (docs/flowtest.md)")
    p.add_argument("--run", metavar="RUN_DIR", action="append", default=None, dest="run_dir",
                   help="fit to closed-loop records instead: an ehss sim or hil run folder "
                        "(or its run.csv), or a CAN log (can.log) with its ehss.dbc; "
                        "repeatable (runs under different loads identify more)")
    p.add_argument("--scenario", metavar="SCENARIO", default=None,
                   help="with --run: the scenario (its load) the axis ran, for the replay "
                        "(default: the one the run folder's provenance.json names)")
    p.add_argument("--window", metavar="PERIODS", type=bounded_int(2, 1000), default=WINDOW,
                   help=f"with --run: control periods per window of the chambers' oil "
                        f"balance (default {WINDOW})")
    add_config_option(p)
    p.add_argument("--fix", metavar="KEY=VALUE", action="append", default=[],
                   help="hold a parameter at a known value: c_dt, r_c, p_cr_pa, underlap, "
                        "leakage_m3_s_pa, for every edge or one (pa.underlap=0.01); repeatable")
    p.add_argument("--law", choices=(AUTO, *LAWS), default=AUTO,
                   help="the edges' law (default auto: chosen per edge by the data)")
    p.add_argument("--edges", choices=(AUTO, *SHAPES), default=AUTO,
                   help="the underlap's edge shape (default auto: chosen by the data)")
    p.add_argument("-o", "--out", metavar="FITTED.toml", required=True,
                   help="the fitted config to write (the record and plots go next to it)")
    p.add_argument("--force", action="store_true",
                   help="replace FITTED.toml, its record and plots if they exist (without it "
                        "an existing one is refused)")
    p.set_defaults(run=run)


def output_files(out: Path, figures: Sequence[str]) -> list[Path]:
    """FITTED.toml, its record and its figures (``figures``: their suffixes)."""
    return [out, sidecar_path(out), *(out.with_name(out.stem + s) for s in figures)]


def out_path(args: argparse.Namespace, figures: Sequence[str]) -> Path:
    """``-o FITTED.toml`` once it and the files beside it could be written: none a folder,
    none there unless ``--force``. Nothing is created."""
    out = Path(args.out)
    if out.suffix != ".toml":
        raise EhssError(f"-o {out}: expected a file name ending in .toml")
    for p in output_files(out, figures):
        check_new_file(p, force=args.force, option="-o" if p == out else f"-o {out}: beside it,")
    return out


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def models_table(ident: Identification) -> Any:
    rows = []
    for edge, cands in models_doc(ident).items():
        for c in cands:
            if c["error"]:
                rows.append((edge, c["law"], c["shape"], "-", "-", "-", "-",
                             "not fitted: " + c["error"].split(": ", 2)[-1][:60]))
                continue
            rows.append((edge, c["law"], c["shape"], c["n_free"], f"{c['rms'] * 100:.3g}",
                         f"{c['bic']:.1f}", f"{c['delta_bic']:+.1f}",
                         "chosen" if c["chosen"] else ""))
    return table(("edge", "law", "edge shape", "free", "rms %", "BIC", "dBIC", ""), rows,
                 title="models compared (BIC, the Bayesian information criterion: lower is "
                       "better; dBIC against the edge's best)", right=(3, 4, 5, 6))


def estimates_table(ident: Identification) -> Any:
    def note(e: Any) -> str:
        if e.held:
            return "held (--fix)" if e.held == "--fix" else "held: not identified (see note)"
        return "" if e.significant else "not significant: set to 0"

    rows = [(edge, e.name, _fmt(e.value),
             "-" if e.held else f"{_fmt(e.low)} .. {_fmt(e.high)}", e.unit or "-", note(e))
            for edge, fit in ident.edges.items() for e in fit.estimates.values()]
    return table(("edge", "parameter", "estimate", "95 % CI", "unit", "note"), rows,
                 title="fitted parameters (the intervals given the held values)",
                 right=(2, 3))


def residuals_table(ident: Identification, title: str | None = None) -> Any:
    rows = [(edge, f.data.model, f.n, f"{f.rms * 100:.3g}", f"{f.max_abs * 100:.3g}",
             int(f.outliers.sum()), f"{f.sigma * 100:.3g}") for edge, f in ident.edges.items()]
    return table(("edge", "model", "points", "rms %", "max %", "flagged", "noise sigma %"),
                 rows, right=(2, 3, 4, 5, 6),
                 title=title or "relative residuals (fit - measured) / measured; rms without "
                                f"the flagged points (beyond {OUTLIER_SIGMAS:g} sigma)")


def flagged_table(ident: Identification) -> Any | None:
    """The flagged points by CSV line (MAX_FLAGGED_SHOWN per edge; all in the record)."""
    rows, more = [], 0
    for edge, f in ident.edges.items():
        found = flagged(f)
        more += max(len(found) - MAX_FLAGGED_SHOWN, 0)
        rows += [(edge, r["line"], "" if r["source"] == edge else r["source"],
                  f"{r['spool'] + 0.0:g}", f"{r['dp_pa']:.4g}", f"{r['q_m3s']:.4g}",
                  f"{r['q_fit_m3s']:.4g}", f"{r['residual'] * 100:+.3g}")
                 for r in found[:MAX_FLAGGED_SHOWN]]
    if not rows:
        return None
    title = "flagged rows of the data (largest first per edge)"
    if more:
        title += f"; {more} more in FITTED.identify.json"
    return table(("edge", "line", "row of", "spool", "dp_pa", "q_m3s", "fit m^3/s", "resid. %"),
                 rows, title=title, right=(1, 3, 4, 5, 6, 7))


def warn_bundled(args: argparse.Namespace) -> None:
    if not args.config:
        log.warning("no --config: the starting point is the bundled paper bench (%s: its "
                    "valve's port width, maximum opening and oil); give your valve's config "
                    "for a fit of your valve", example_config().name)


def _options(args: argparse.Namespace) -> dict[str, Any]:
    return {"holds": parse_holds(args.fix),
            "laws": LAWS if args.law == AUTO else (args.law,),
            "shapes": SHAPES if args.edges == AUTO else (args.edges,)}


def write_outputs(out: Path, ident: Identification, head: list[str], source_path: str,
                  data: dict[str, Any], figures: dict[str, Callable[[], Figure]],
                  **extra: Any) -> tuple[list[Path], dict[str, Any]]:
    """FITTED.toml, its record and its figures (``figures``: the figure of each suffix), the
    text and the record made before the first file is written, all written together: a failed
    write (a full disk) leaves none of them (:func:`ehss.config.files.replaced_together`)."""
    design(ident.config)     # the compensator's fixed-point design takes the fitted values
    text = fitted_text(ident.config, ident.source, head,
                       read_text(source_path, CONFIG_BYTES_MAX))
    files = output_files(out, list(figures))
    doc = document(ident, config=source_path, out=str(out), misfits=misfits(ident),
                   files=[str(p) for p in files], **data)
    doc.update(extra)
    contents = [text.encode(), (json.dumps(doc, indent=2) + "\n").encode()]
    make_folder(out.parent)
    with replaced_together(files) as tmp:
        for path, content in zip(files, contents):
            with naming(path):
                tmp[path].write_bytes(content)
        for path, make in zip(files[2:], figures.values()):
            with naming(path):
                save(make(), tmp[path])
    return files, doc


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    if (args.flowtest is None) == (args.run_dir is None):
        raise EhssError("give a flow test (FLOWTEST.csv) or --run RUN_DIR, one of them")
    if args.run_dir is None and (args.scenario or args.window != WINDOW):
        raise EhssError("--scenario and --window go with --run RUN_DIR")
    if args.run_dir is not None:
        from .identify_run import RUN_FIGURES
    out = out_path(args, FIGURES if args.run_dir is None else RUN_FIGURES)
    opts = _options(args)
    if args.run_dir is not None:
        from .identify_run import run_identify
        return run_identify(args, out, opts)
    test = read(args.flowtest, datasheet=True)
    cfg = load_config(args)
    with ui.progress("fitting the edges of " + Path(args.flowtest).name):
        ident = identify(test, cfg, **opts)
    warn_bundled(args)
    for line in ident.notes:
        log.warning("%s", line)
    for line in misfits(ident):
        log.warning("%s", line)
    head = head_lines(f"the flow test {test.path.name}", test.sha256, "flowtest_sha256",
                      ident.edges, __version__)
    written, doc = write_outputs(out, ident, head, config_path(args),
                                 {"kind": "flowtest", "path": str(args.flowtest),
                                      "sha256": test.sha256},
                                  figure_makers(ident, test.path.name))
    ui.show(*(t for t in (models_table(ident), estimates_table(ident), residuals_table(ident),
                          flagged_table(ident)) if t is not None))
    ui.files(written, title=f"ehss identify {args.flowtest}")
    ui.emit(doc)
    return 0
