"""Generation: config -> {file name: text}. Pure: no file is read or written here.

:func:`generate` returns every generated file: the controller (ehss_ctrl.[ch], manifest.json),
the CAN database and its C pack/unpack (ehss.dbc, ehss_can.[ch]); manifest.json holds the
bus load of the message set (:mod:`ehss.codegen.bus_load`).
:func:`ehss.codegen.writer.write_files` is the one place that writes them.
"""

from __future__ import annotations

from . import bus_check, bus_load, dbc
from ehss.config import Config
from .design import Design, design
from .render import render


def generate(cfg: Config, d: Design | None = None) -> dict[str, str]:
    """All generated files for ``cfg``, as texts (byte-stable: no timestamps). A message set
    that does not fit its bus is refused first (:func:`ehss.codegen.bus_check.check`)."""
    load = bus_check.check(cfg)
    d = design(cfg) if d is None else d
    can = {**dbc.manifest_entry(cfg),
           "bus_load": bus_load.manifest_entry(load, cfg.can.max_bus_load)}
    files = render(d, can=can)
    files.update(dbc.render_files(cfg))
    return dict(sorted(files.items()))
