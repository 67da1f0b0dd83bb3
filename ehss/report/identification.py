"""The report's identification section: for a config ``ehss identify`` fitted, its record
(FITTED.identify.json beside it, :mod:`ehss.identify.record`): the data and their hash, the
models compared and chosen, the estimates with their intervals and what held them, the
residuals, the replay of a run against the config's plant, and the residual plots.

The record is input like any file: it is shown only when its ``fitted_config_sha256`` is the
config's (a config edited since the fit is not the fitted one), every value goes through
:func:`~ehss.report.content.cell`, and its plots are read from beside it by file name only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from ehss.config import Config, config_sha256
from ehss.identify.record import read_sidecar, sidecar_path

from .content import SECTIONS, Plot, Section, Table, _mapping, cell, embed_png

SECTION = "identification"


def _models(doc: Mapping[str, Any]) -> Table:
    rows = []
    for edge, cands in _mapping(doc.get("models")).items():
        for c in cands if isinstance(cands, list) else []:
            c = _mapping(c)
            rows.append((str(edge), cell(c.get("law")), cell(c.get("shape")),
                         cell(c.get("n_free")), cell(c.get("rms")), cell(c.get("bic")),
                         cell(c.get("delta_bic")), "chosen" if c.get("chosen") is True else
                         cell(c.get("error")) if c.get("error") else ""))
    return Table("Models compared per edge (BIC: lower is better; dBIC against the edge's "
                 "best)", ("edge", "law", "edge shape", "free parameters", "rms residual",
                           "BIC", "dBIC", ""), rows)


def _estimates(doc: Mapping[str, Any]) -> Table:
    rows = []
    for edge, e in _mapping(doc.get("edges")).items():
        for name, est in _mapping(_mapping(e).get("estimates")).items():
            est = _mapping(est)
            held = est.get("held")
            ci = "-" if held else f"{cell(est.get('low'))} .. {cell(est.get('high'))}"
            note = ("held (--fix)" if held == "--fix" else f"held: {held}" if held else
                    "" if est.get("significant", True) else "not significant: set to 0")
            rows.append((str(edge), str(name), cell(est.get("value")), ci,
                         cell(est.get("unit")) or "-", note))
    return Table("Estimates with their 95 % confidence intervals (given the held values)",
                 ("edge", "parameter", "estimate", "95 % CI", "unit", "note"), rows)


def _residuals(doc: Mapping[str, Any]) -> Table:
    rows = [(str(edge), cell(_mapping(e).get("law")), cell(_mapping(e).get("shape")),
             cell(_mapping(e).get("n")), cell(_mapping(e).get("rms")),
             cell(_mapping(e).get("sigma")), cell(_mapping(e).get("outliers")))
            for edge, e in _mapping(doc.get("edges")).items()]
    return Table("Residuals of the chosen models (relative for a flow test, of the chamber "
                 "flows for a run)", ("edge", "law", "edge shape", "points", "rms", "noise "
                                      "sigma", "flagged"), rows)


def _compare(doc: Mapping[str, Any]) -> list[Table]:
    run = _mapping(doc.get("run"))
    rows = [(str(k), *(cell(_mapping(v).get(c)) for c in ("position_rms_mm",
                                                          "position_max_mm", "position_fit_pct",
                                                          "p1_rms_mpa", "p2_rms_mpa",
                                                          "p1_fit_pct", "p2_fit_pct")))
            for k, v in _mapping(run.get("compare")).items()]
    if not rows:
        return []
    return [Table("Replay of the logged command: prediction errors of the fitted plant and of "
                  "the config's (fit: 100 (1 - |y - y_model| / |y - mean y|))",
                  ("plant", "position rms mm", "position max mm", "position fit %",
                   "P_1 rms MPa", "P_2 rms MPa", "P_1 fit %", "P_2 fit %"), rows)]


def identification_section(config_path: Path, cfg: Config) -> Section | str:
    """The section for the config read from ``config_path``, or why there is none."""
    doc = read_sidecar(config_path)
    side = sidecar_path(config_path)
    if doc is None:
        return f"not fitted: no {side.name} beside the config (ehss identify writes it)"
    if doc.get("fitted_config_sha256") != config_sha256(cfg):
        return (f"{side.name} is the record of another config (sha256 "
                f"{cell(doc.get('fitted_config_sha256'))}): the config was changed after "
                "the fit")
    data = _mapping(doc.get("data"))
    sec = Section(SECTION, SECTIONS[SECTION], tables=[
        Table("The data fitted", ("", ""),
              [("kind", cell(data.get("kind"))), ("file", cell(data.get("path"))),
               ("sha256", cell(data.get("sha256"))), ("input config", cell(doc.get("config"))),
               ("edge shape written", cell(doc.get("shape")))]),
        _models(doc), _estimates(doc), _residuals(doc), *_compare(doc)])
    lines = [*(doc.get("notes") or []), *(doc.get("misfits") or [])]
    sec.note = " ".join(cell(x) for x in lines if isinstance(x, str))
    for f in doc.get("files") or []:
        if not (isinstance(f, str) and f.endswith(".png")):
            continue
        p = side.parent / Path(f).name
        plot = embed_png(p) if p.is_file() else None
        if plot is not None:
            sec.plots.append(Plot(plot.name, plot.data_uri))
    return sec
