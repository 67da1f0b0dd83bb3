"""The report as one self-contained HTML page: CSS inline, plots as ``data:`` URIs, no script,
nothing fetched. Every text is escaped (Jinja autoescape), config and run-folder text included.

:func:`ehss.config.files.check_new_file` checks the target before anything runs, and creates
nothing; :func:`write_page` makes its folder and writes it whole
(:func:`ehss.config.files.write_text`: a temporary file beside the target, then one rename; a
failed write is one line, exit 1).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import jinja2

from ehss.config.files import make_folder, write_text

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


def write_page(html: str, out: Path) -> Path:
    """Write ``html`` to ``out`` (its folder made if missing): all of it or nothing."""
    make_folder(out.parent)
    return write_text(out, html)
