"""The DBC of the CANopen device's frames (``can.profile = "cia408"``): its PDOs as their
mappings lay them out at boot, and NMT, SYNC, EMCY, heartbeat and SDO as raw fields, so that
cantools, candump and ``ehss decode`` read every frame on the bus. Pure; from the one
description of the object dictionary (:func:`ehss.codegen.canopen_od.object_dictionary`).

A PDO's signals are its mapped objects in frame order, little-endian, named after the
:data:`ehss.config.canopen.PROCESS_OBJECTS` they carry (``pressure_a`` is ``PressureA``),
pressures and positions scaled to physical units as in the ehss profile's DBC.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

from ehss.config import Config
from ehss.config.canopen import PDO_DEFAULTS, PROCESS_BY_NAME, ProcessObject
from ehss.config.cross_checks import pdo_cob_id, pdo_map

from .dbc import _LENGTH_UNITS, _PRESSURE_UNITS, _tidy, _unit_scale, banner
from .dbc import render_dbc as ehss_dbc
from .qformat import Q15_ONE

ECU_MASTER, ECU_PLANT, ECU_DEVICE = "Master", "Plant", "Controller"


def signal_name(name: str) -> str:
    """The DBC signal of a process object: ``pressure_a`` -> ``PressureA``."""
    return "".join(p.capitalize() for p in name.split("_"))


def _scale(cfg: Config, o: ProcessObject) -> tuple[float, float, str]:
    """(scale, offset, unit) of an object's raw value."""
    if o.name.startswith("pressure") or o.name == "dp_in_use":
        unit, scale = _unit_scale(cfg.sensors.pressure.lsb_pa, _PRESSURE_UNITS)
        return float(scale), 0.0, unit
    if o.name.startswith("position"):
        unit, scale = _unit_scale(cfg.sensors.position.lsb_m, _LENGTH_UNITS)
        return float(scale), 0.0, unit
    if o.name == "oil_temperature":
        return 0.1, 0.0, "degC"
    if o.name.startswith("valve"):
        return 1.0, 0.0, f"1/{Q15_ONE}"
    return 1.0, 0.0, ""


def _raw(name: str, start: int, bits: int, signed: bool = False, comment: str = "",
         scale: float = 1.0, unit: str = "", receivers: tuple[str, ...] = ()) -> Any:
    from cantools.database.can import Signal
    from cantools.database.conversion import BaseConversion
    lo = -(1 << (bits - 1)) if signed else 0
    hi = (1 << (bits - 1)) - 1 if signed else (1 << bits) - 1
    return Signal(name, start, bits, byte_order="little_endian", is_signed=signed,
                  conversion=BaseConversion.factory(scale=scale, offset=0.0, is_float=False),
                  minimum=_tidy(lo * scale), maximum=_tidy(hi * scale), unit=unit or None,
                  comment=comment or None, receivers=list(receivers))


def build_database(cfg: Config) -> Any:
    from cantools.database.can import Database, Message, Node
    from cantools.database.can.formats.dbc.dbc_attribute_definition import (
        DbcAttributeDefinition)
    from cantools.database.can.formats.dbc.dbc_specifics import DbcSpecifics

    n, m = cfg.can.node_id, cfg.can.master_node_id
    period_ms = cfg.controller.sample_period_s * 1000.0
    msgs = []
    for key, rx, _, ttype, _ in PDO_DEFAULTS:
        sigs, pos = [], 0
        for name in pdo_map(cfg, key):
            o = PROCESS_BY_NAME[name]
            scale, _, unit = _scale(cfg, o)
            sigs.append(_raw(signal_name(name), pos, o.bits, o.dtype.startswith("INTEGER"),
                             f"{o.doc} (0x{o.index:04X} sub {o.sub})", scale, unit,
                             (ECU_DEVICE,) if rx else (ECU_MASTER, ECU_PLANT)))
            pos += o.bits
        sender = ((ECU_MASTER if key == "rpdo1" else ECU_PLANT) if rx else ECU_DEVICE)
        cycle = int(round(period_ms * ttype)) if 1 <= ttype <= 240 else None
        msgs.append(Message(pdo_cob_id(cfg, key), f"CO_{key.upper()}", (pos + 7) // 8, sigs,
                            comment=f"{'R' if rx else 'T'}PDO{key[-1]} of node {n}",
                            senders=[sender], cycle_time=cycle or None, strict=True))
    msgs += [
        Message(0x000, "CO_NMT", 2, [_raw("Command", 0, 8, comment="NMT command specifier"),
                                     _raw("NodeId", 8, 8, comment="0: all nodes")],
                comment="NMT node control", senders=[ECU_MASTER], strict=True),
        Message(0x080, "CO_SYNC", 0, [], comment="SYNC: one control step",
                senders=[ECU_MASTER], cycle_time=max(1, int(round(period_ms))), strict=True),
        Message(0x080 + n, "CO_EMCY", 8, [
            _raw("ErrorCode", 0, 16, comment="CiA 301 emergency error code"),
            _raw("ErrorRegister", 16, 8, comment="0x1001"),
            _raw("FaultCode", 24, 8, comment="ehss fault code (0x2111)")],
            comment="emergency of the controller", senders=[ECU_DEVICE], strict=True),
        Message(0x700 + n, "CO_HEARTBEAT", 1, [
            _raw("State", 0, 7, comment="NMT state: 0 boot-up, 4 stopped, 5 operational, "
                 "127 pre-operational")],
            comment="heartbeat of the controller", senders=[ECU_DEVICE], strict=True),
        Message(0x700 + m, "CO_MASTER_HEARTBEAT", 1, [
            _raw("State", 0, 7, comment="NMT state of the master")],
            comment="heartbeat of the master", senders=[ECU_MASTER], strict=True),
    ]
    for cob, name, sender in ((0x600 + n, "CO_SDO_RX", ECU_MASTER),
                              (0x580 + n, "CO_SDO_TX", ECU_DEVICE)):
        msgs.append(Message(cob, name, 8, [
            _raw("Command", 0, 8, comment="SDO command specifier byte"),
            _raw("Index", 8, 16), _raw("SubIndex", 24, 8),
            _raw("Data", 32, 32, comment="expedited data or abort code")],
            comment=f"SDO {'client to server' if sender == ECU_MASTER else 'server to client'}",
            senders=[sender], strict=True))
    defs: OrderedDict[str, Any] = OrderedDict()
    defs["GenMsgCycleTime"] = DbcAttributeDefinition(
        "GenMsgCycleTime", default_value=0, kind="BO_", type_name="INT", minimum=0,
        maximum=65535)
    nodes = [Node(ECU_MASTER, comment=f"CANopen master, node {m}"),
             Node(ECU_PLANT, comment="plant: sensor values as PDOs"),
             Node(ECU_DEVICE, comment=f"ehss controller, CANopen node {n} (CiA 408)")]
    return Database(messages=sorted(msgs, key=lambda x: x.frame_id), nodes=nodes,
                    version=" ".join(banner(cfg)),
                    dbc_specifics=DbcSpecifics(attribute_definitions=defs))


def render_dbc(cfg: Config) -> str:
    return build_database(cfg).as_dbc_string().replace("\r\n", "\n")


def profile_dbc(cfg: Config) -> str:
    """The text of ehss.dbc for ``cfg``'s profile: the CANopen device's frames for ``cia408``,
    the EHSS_* frames (:func:`ehss.codegen.dbc.render_dbc`) for ``ehss``."""
    return render_dbc(cfg) if cfg.can.profile == "cia408" else ehss_dbc(cfg)
