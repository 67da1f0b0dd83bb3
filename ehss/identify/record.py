"""The identification's record: the document ``ehss identify --json`` prints and
FITTED.identify.json holds beside FITTED.toml (docs/identify.md, "Outputs"), which
``ehss report`` reads for its identification section.

Its keys: ``command``, ``data`` (``kind`` "flowtest" or "run", ``path``, ``sha256``),
``config`` (the input config's path), ``out``, ``fitted_config_sha256`` (the config hash of
FITTED.toml), ``shape`` (the valve's edge shape written), ``models`` (per edge each candidate:
``law``, ``shape``, ``n_free``, ``rms``, ``bic``, ``delta_bic``, ``chosen``, ``error``),
``edges`` (per edge the chosen fit: ``law``, ``shape``, ``n``, ``rms``, ``max_abs``,
``outliers``, ``sigma``, ``f_scale``, ``bic``, ``estimates``: NAME -> ``value``, ``low``,
``high``, ``unit``, ``significant``, ``held`` (why it was held, "" when fitted), ``moves``
(held: how far the free estimates would move were it off); ``flagged``: the points beyond 3
sigma with their CSV ``line``, ``source``, ``spool``, ``dp_pa``, ``q_m3s``, ``q_fit_m3s``,
``residual``),
``misfits``, ``notes``, ``files``, and for a run ``run`` (:mod:`.run_fit`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ehss.config import config_sha256
from ehss.config.errors import EhssError

from .results import EdgeFit, Identification

SUFFIX = ".identify.json"


def sidecar_path(fitted: Path) -> Path:
    """FITTED.identify.json beside FITTED.toml."""
    return fitted.with_name(fitted.stem + SUFFIX)


def flagged(fit: EdgeFit) -> list[dict[str, Any]]:
    """The points flagged as outliers, by CSV line, largest residual first."""
    out = []
    src = fit.points.sources
    for i in sorted(range(fit.n), key=lambda i: -abs(fit.residuals[i])):
        if fit.outliers[i]:
            out.append({"line": int(fit.points.lines[i]), "source": str(src[i]) or fit.edge,
                        "spool": float(fit.points.spool[i]),
                        "dp_pa": float(fit.points.dp_pa[i]),
                        "q_m3s": float(fit.points.q_m3s[i]),
                        "q_fit_m3s": float(fit.q_fit[i]),
                        "residual": float(fit.residuals[i])})
    return out


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def edge_doc(fit: EdgeFit) -> dict[str, Any]:
    return {"law": fit.law, "shape": fit.shape, "n": fit.n, "rms": fit.rms,
            "max_abs": fit.max_abs, "outliers": int(fit.outliers.sum()), "sigma": fit.sigma,
            "f_scale": fit.f_scale, "bic": fit.bic,
            "estimates": {e.name: {"value": e.value, "low": _finite(e.low),
                                   "high": _finite(e.high), "unit": e.unit,
                                   "significant": e.significant, "held": e.held,
                                   "moves": e.moves}
                          for e in fit.estimates.values()},
            "flagged": flagged(fit)}


def models_doc(ident: Identification) -> dict[str, list[dict[str, Any]]]:
    """Per edge the candidates with their criterion against the best (delta_bic)."""
    out = {}
    for edge, cands in ident.candidates.items():
        best = min((c.fit.bic for c in cands if c.fit is not None), default=math.nan)
        chosen = ident.edges.get(edge)
        out[edge] = [{"law": c.law, "shape": c.shape,
                      "n_free": c.fit.n_free if c.fit else None,
                      "rms": c.fit.rms if c.fit else None,
                      "bic": c.fit.bic if c.fit else None,
                      "delta_bic": c.fit.bic - best if c.fit else None,
                      "chosen": c.fit is not None and c.fit is chosen, "error": c.error}
                     for c in cands]
    return out


def document(ident: Identification, *, kind: str, path: str, sha256: str, config: str,
             out: str, misfits: list[str], files: list[str]) -> dict[str, Any]:
    return {"command": "identify", "data": {"kind": kind, "path": path, "sha256": sha256},
            "config": config, "out": out,
            "fitted_config_sha256": config_sha256(ident.config), "shape": ident.shape,
            "models": models_doc(ident),
            "edges": {edge: edge_doc(f) for edge, f in ident.edges.items()},
            "misfits": misfits, "notes": list(ident.notes), "files": files}


def read_sidecar(path: Path) -> dict[str, Any] | None:
    """The record beside a config file (None: there is none); an :class:`EhssError` for one
    that is not an identification record."""
    side = sidecar_path(path)
    if not side.is_file():
        return None
    try:
        doc = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise EhssError(f"{side}: not an identification record ({type(e).__name__})") from None
    if not (isinstance(doc, dict) and doc.get("command") == "identify"
            and isinstance(doc.get("edges"), dict) and isinstance(doc.get("data"), dict)):
        raise EhssError(f"{side}: not an identification record (ehss identify writes it)")
    return doc
