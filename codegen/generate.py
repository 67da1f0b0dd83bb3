"""Generation: config -> {file name: text}. Pure: no file is read or written here.

:func:`generate` returns every generated file: the controller (ehss_ctrl.[ch], manifest.json),
the same controller for a PLC (ehss_ctrl.st, ehss_ctrl.xml), the CAN database and its C
pack/unpack (ehss.dbc, ehss_can.[ch]), or for the CANopen profile the object dictionary, the EDS
and the DBC of the device's frames; manifest.json holds the bus load of the message set
(:mod:`ehss.codegen.bus_load`), either profile's.
:func:`ehss.codegen.writer.write_files` is the one place that writes them.
"""

from __future__ import annotations

from . import bus_check, bus_load, canopen_dbc, canopen_eds, canopen_od, dbc
from ehss.config import Config
from .design import Design, design
from .render import render


def generate(cfg: Config, d: Design | None = None) -> dict[str, str]:
    """All generated files for ``cfg``, as texts (byte-stable: no timestamps). A message set
    that does not fit its bus is refused first (:func:`ehss.codegen.bus_check.check`). With
    ``can.profile = "cia408"`` the CAN files are the CANopen device's: its object dictionary
    (ehss_od.[ch]), its EDS and the DBC of its frames, instead of ehss_can.[ch]."""
    load = bus_check.check(cfg)
    d = design(cfg) if d is None else d
    entry = bus_load.manifest_entry(load, cfg.can.max_bus_load)
    if cfg.can.profile == "cia408":
        objs = canopen_od.object_dictionary(cfg, d)
        files = render(d, can={**canopen_od.manifest_entry(cfg), "bus_load": entry})
        files.update(canopen_od.render_files(cfg, d, objs))
        files[canopen_eds.EDS_FILE] = canopen_eds.render_eds(cfg, d, objs)
        files["ehss.dbc"] = canopen_dbc.profile_dbc(cfg)
    else:
        files = render(d, can={**dbc.manifest_entry(cfg), "bus_load": entry})
        files.update(dbc.render_files(cfg))
    return dict(sorted(files.items()))
