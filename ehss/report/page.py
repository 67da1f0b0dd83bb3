"""The report as one self-contained HTML page: CSS inline, plots as ``data:`` URIs, no script,
nothing fetched. Every text is escaped (Jinja autoescape), config and run-folder text included.

:func:`check_writable` checks the target before anything runs, and creates nothing;
:func:`write_page` makes its folder and writes it whole (:func:`ehss.config.files.write_text`:
a temporary file beside the target, then one rename; a failed write is one line, exit 1).
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

import jinja2

from ehss.config.errors import EhssError, IOFailure
from ehss.config.files import write_text

from .content import Report

TEMPLATE = "report.html.j2"


@lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """Jinja for HTML: autoescape on for every template, StrictUndefined (the generator's
    environment, :func:`ehss.codegen.templating.environment`, is for C and never escapes)."""
    return jinja2.Environment(loader=jinja2.PackageLoader("ehss.templates", ""),
                              undefined=jinja2.StrictUndefined, autoescape=True,
                              trim_blocks=True, lstrip_blocks=True)


def render_page(report: Report) -> str:
    return environment().get_template(TEMPLATE).render(report=report)


def _existing_ancestor(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_writable(out: Path, *, force: bool = False) -> Path:
    """``out`` once it could be written: not a folder, not an existing file unless ``force``,
    and its nearest existing folder writable. Nothing is created here."""
    if out.is_dir():
        raise EhssError(f"-o {out}: is a folder; give the HTML file to write")
    if (out.exists() or out.is_symlink()) and not force:
        raise EhssError(f"-o {out}: exists; allowed: another file, or --force to replace it")
    base = _existing_ancestor(out.parent)
    if not base.is_dir() or not os.access(base, os.W_OK | os.X_OK):
        raise EhssError(f"-o {out}: cannot write there: {base} is not a writable folder")
    return out


def write_page(html: str, out: Path) -> Path:
    """Write ``html`` to ``out`` (its folder made if missing): all of it or nothing."""
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise IOFailure(f"-o {out}: cannot create its folder: {e.strerror or e}") from None
    return write_text(out, html)
