"""Generation: config -> {file name: text}. Pure: no file is read or written here.

:func:`generate` returns every generated file: the controller (ehss_ctrl.[ch], manifest.json),
the same controller for a PLC (ehss_ctrl.st, ehss_ctrl.xml), the CAN database and its C
pack/unpack (ehss.dbc, ehss_can.[ch]).
:func:`ehss.codegen.writer.write_files` is the one place that writes them.
"""

from __future__ import annotations

from . import dbc
from ehss.config import Config
from .design import Design, design
from .render import render


def generate(cfg: Config, d: Design | None = None) -> dict[str, str]:
    """All generated files for ``cfg``, as texts (byte-stable: no timestamps)."""
    d = design(cfg) if d is None else d
    files = render(d, can=dbc.manifest_entry(cfg))
    files.update(dbc.render_files(cfg))
    return dict(sorted(files.items()))
