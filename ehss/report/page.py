"""The report as one self-contained HTML page: CSS inline, plots as ``data:`` URIs, no script,
nothing fetched. Every text is escaped (Jinja autoescape), config and run-folder text included.

:func:`write_page` writes it atomically: a temporary file beside the target, then one rename.
"""

from __future__ import annotations

import os
import tempfile
from functools import lru_cache
from pathlib import Path

import jinja2

from ehss.config.errors import EhssError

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


def check_writable(out: Path) -> Path:
    """``out``'s folder made if missing and a file writable there; one clear error otherwise,
    before anything runs."""
    if out.is_dir():
        raise EhssError(f"-o {out}: is a folder; give the HTML file to write")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out.parent):
            pass
    except OSError as e:
        raise EhssError(f"-o {out}: cannot write there: {e.strerror or e}") from None
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_page(html: str, out: Path) -> Path:
    """Write ``html`` to ``out``: all of it or nothing (temporary file, then rename)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                fh.write(html)
            os.chmod(tmp, 0o666 & ~_umask())      # mkstemp makes it 0600
            os.replace(tmp, out)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError as e:
        raise EhssError(f"-o {out}: cannot write the report: {e.strerror or e}") from None
    return out
