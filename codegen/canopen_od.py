"""The object dictionary of the CANopen device (``can.profile = "cia408"``): one description,
from which the C tables (``ehss_od.[ch]``), the EDS (:mod:`ehss.codegen.canopen_eds`) and the DBC
of the PDOs (:mod:`ehss.codegen.canopen_dbc`) are all rendered. Pure.

:func:`object_dictionary` lists every object with its sub-entries: the CiA 301 communication
area (0x1000..0x1FFF), the compensator's own quantities in the manufacturer area (0x2100..)
and the CiA 408 objects (0x6040..0x6610); each entry names the C member of ``ehss_od_t`` that
holds it. The process-data objects come from :data:`ehss.config.canopen.PROCESS_OBJECTS` (the
names a config's PDO mappings use). docs/canopen.md describes every object.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass
from typing import Any

from ehss import __version__
from ehss.config import Config
from ehss.config.canopen import (DATA_TYPES, PDO_DEFAULTS, PDO_MAP_MAX, PROCESS_BY_NAME,
                                 ProcessObject)
from ehss.config.cross_checks import pdo_cob_id, pdo_map

from .dbc import supply_min_counts
from .design import Design
from .templating import banner_lines, environment

OD_API_VERSION = 2      # bump when ehss_od.h's API changes; firmware/core/co_od.c checks it

# CiA 408 device type (0x1000): the profile number in the low 16 bits.
DEVICE_PROFILE = 408
DEVICE_MODE_BUS = 1             # 0x6042: set-point input via the bus
CONTROL_MODE_AXIS_POSITION = 8  # 0x6043: drive (axis) position control, closed loop
STATUS_INIT = 0x8               # 0x6041 after boot: state INIT (R M H D = 1000)
SYNC_COB_ID = 0x080             # 0x1005 at boot: the SYNC's COB-ID (CiA 301 pre-defined set)
TAG_BYTES = 32                  # 0x2130 application tag, bytes
ERROR_HISTORY = 8               # sub-indices of 0x1003
EMCY_INHIBIT_UNITS_PER_MS = 10  # 0x1015 counts 100 us

# ehss fault codes of the device (0x2111): 1..3 the loop's EHSS_FAULT_*, 4..6 as the ehss
# profile's task, 7.. CANopen's own; each with its EMCY error code (CiA 301 table 21) and the
# error register bits (0x1001) it sets besides bit 0.
FAULTS: tuple[tuple[int, str, int, int, str], ...] = (
    (1, "PRESSURE_RANGE", 0x7310, 0x20, "a pressure above the sensor's full scale"),
    (2, "POSITION_RANGE", 0x7320, 0x20, "the position or its set-point out of range"),
    (3, "P1_IMPLAUSIBLE", 0x7330, 0x20, "P_1 above the measured P_S by more than the margin"),
    (4, "SENSOR_TIMEOUT", 0x8250, 0x10, "no sensor RPDOs for can.timeout_periods SYNCs"),
    (5, "SETPOINT_TIMEOUT", 0x8251, 0x10, "no set-point RPDO for can.timeout_periods SYNCs"),
    (6, "SUPPLY_LOSS", 0xFF01, 0x80, "measured P_S below controller.supply_min_pa"),
    (7, "SYNC_TIMEOUT", 0x8100, 0x10, "no SYNC for can.timeout_periods x 0x1006"),
    (8, "HEARTBEAT_LOST", 0x8130, 0x10, "the master's heartbeat missing for its 0x1016 time"),
)
# EMCY codes of events that are no latched fault
EMCY_PDO_SHORT = 0x8210         # RPDO shorter than its mapping: not processed
EMCY_PDO_LONG = 0x8220          # RPDO longer than its mapping: not processed
EMCY_SYNC_LENGTH = 0x8240       # SYNC with a data length other than 0 or 1
EMCY_RESET = 0x0000             # error reset: the fault was cleared


@dataclass(frozen=True)
class Sub:
    """One entry of the dictionary: a VAR, or a sub-index of an ARRAY or RECORD."""

    sub: int
    name: str
    dtype: str
    access: str                 # const, ro, rw (as the EDS writes it)
    default: int | str
    member: str                 # the C member of ehss_od_t ("" for sub 0 of a constant count)
    pdo: str = ""               # "rx" or "tx": mappable into a receive or transmit PDO
    lo: int | None = None       # value limits a write must meet (None: the type's)
    hi: int | None = None
    comm: bool = False          # in the communication area (reset by NMT reset communication)

    @property
    def bits(self) -> int:
        return DATA_TYPES[self.dtype][1]

    @property
    def size(self) -> int:
        """Bytes of storage."""
        return TAG_BYTES if self.dtype == "VISIBLE_STRING" and self.access == "rw" else (
            len(str(self.default)) if self.dtype == "VISIBLE_STRING" else self.bits // 8)


@dataclass(frozen=True)
class Obj:
    index: int
    name: str
    kind: str                   # VAR, ARRAY or RECORD
    subs: tuple[Sub, ...]


def real32(x: float) -> int:
    """The bit pattern of an IEEE 754 single (REAL32): the C holds it as a uint32_t."""
    return int.from_bytes(struct.pack("<f", x), "little")


def _var(index: int, name: str, dtype: str, access: str, default: int | str, member: str,
         **kw: Any) -> Obj:
    return Obj(index, name, "VAR", (Sub(0, name, dtype, access, default, member, **kw),))


def _count(n: int, access: str = "const", member: str = "", **kw: Any) -> Sub:
    return Sub(0, "Highest sub-index supported", "UNSIGNED8", access, n, member, **kw)


def _process(o: ProcessObject, default: int = 0) -> Sub:
    label = o.doc.split(" (")[0].split(",")[0].split(";")[0]
    return Sub(o.sub, label[0].upper() + label[1:], o.dtype, "rw" if o.rx else "ro", default,
               o.name, pdo="rx" if o.rx else "tx")


def _pdo_objects(cfg: Config) -> list[Obj]:
    out: list[Obj] = []
    for rx in (True, False):
        keys = [d for d in PDO_DEFAULTS if d[1] == rx]
        for i, (key, _, _, _, _) in enumerate(keys):
            arr = f"{'rpdo' if rx else 'tpdo'}[{i}]"
            pc = getattr(cfg.can.pdo, key)
            comm = [_count(2 if rx else 5, comm=True),
                    Sub(1, "COB-ID used by PDO", "UNSIGNED32", "rw", pdo_cob_id(cfg, key),
                        f"{arr}.cob_id", comm=True),
                    Sub(2, "Transmission type", "UNSIGNED8", "rw", pc.transmission_type,
                        f"{arr}.type", comm=True)]
            if not rx:
                comm += [Sub(3, "Inhibit time", "UNSIGNED16", "rw", 0, f"{arr}.inhibit_100us",
                             comm=True),
                         Sub(5, "Event timer", "UNSIGNED16", "rw", 0, f"{arr}.event_ms",
                             comm=True)]
            base = 0x1400 if rx else 0x1800
            what = "RPDO" if rx else "TPDO"
            out.append(Obj(base + i, f"{what} communication parameter {i + 1}", "RECORD",
                           tuple(comm)))
            names = pdo_map(cfg, key)
            maps = [_count(len(names), "rw", f"{arr}.count", comm=True, lo=0, hi=PDO_MAP_MAX)]
            maps += [Sub(j + 1, f"Application object {j + 1}", "UNSIGNED32", "rw",
                         PROCESS_BY_NAME[names[j]].mapping if j < len(names) else 0,
                         f"{arr}.map[{j}]", comm=True)
                     for j in range(PDO_MAP_MAX)]
            out.append(Obj(base + 0x200 + i, f"{what} mapping parameter {i + 1}", "RECORD",
                           tuple(maps)))
    return out


def object_dictionary(cfg: Config, d: Design) -> tuple[Obj, ...]:
    """Every object of the device, sorted by index (its entries by sub-index)."""
    c, n = cfg.can, cfg.can.node_id
    ident = c.identity
    po = PROCESS_BY_NAME
    name = f"ehss {cfg.name}"
    objs = [
        _var(0x1000, "Device type", "UNSIGNED32", "const", DEVICE_PROFILE, "device_type",
             comm=True),
        _var(0x1001, "Error register", "UNSIGNED8", "ro", 0, "error_register", pdo="tx"),
        Obj(0x1003, "Pre-defined error field", "ARRAY", (
            _count(0, "rw", "error_count", lo=0, hi=0),
            *(Sub(i, f"Standard error field {i}", "UNSIGNED32", "ro", 0, f"error_field[{i - 1}]")
              for i in range(1, ERROR_HISTORY + 1)))),
        _var(0x1005, "COB-ID SYNC", "UNSIGNED32", "rw", SYNC_COB_ID, "sync_cob_id", comm=True),
        _var(0x1006, "Communication cycle period", "UNSIGNED32", "rw",
             cfg.controller.sample_period_us, "cycle_period_us", comm=True),
        _var(0x1008, "Manufacturer device name", "VISIBLE_STRING", "const", name,
             "device_name", comm=True),
        _var(0x100A, "Manufacturer software version", "VISIBLE_STRING", "const", __version__,
             "software_version", comm=True),
        _var(0x1014, "COB-ID EMCY", "UNSIGNED32", "rw", 0x80 + n, "emcy_cob_id", comm=True),
        _var(0x1015, "Inhibit time EMCY", "UNSIGNED16", "rw",
             EMCY_INHIBIT_UNITS_PER_MS * c.emcy_inhibit_ms, "emcy_inhibit_100us", comm=True),
        Obj(0x1016, "Consumer heartbeat time", "ARRAY", (
            _count(1, comm=True),
            Sub(1, "Consumer heartbeat time", "UNSIGNED32", "rw",
                (c.master_node_id << 16) | c.master_heartbeat_ms, "hb_consumer", comm=True))),
        _var(0x1017, "Producer heartbeat time", "UNSIGNED16", "rw", c.heartbeat_ms,
             "hb_producer_ms", comm=True),
        Obj(0x1018, "Identity object", "RECORD", (
            _count(4, comm=True),
            Sub(1, "Vendor-ID", "UNSIGNED32", "const", ident.vendor_id, "vendor_id", comm=True),
            Sub(2, "Product code", "UNSIGNED32", "const", ident.product_code, "product_code",
                comm=True),
            Sub(3, "Revision number", "UNSIGNED32", "const", ident.revision, "revision",
                comm=True),
            Sub(4, "Serial number", "UNSIGNED32", "const", ident.serial, "serial", comm=True))),
        Obj(0x1200, "SDO server parameter", "RECORD", (
            _count(2, comm=True),
            Sub(1, "COB-ID client to server", "UNSIGNED32", "const", 0x600 + n, "sdo_rx_cob_id",
                comm=True),
            Sub(2, "COB-ID server to client", "UNSIGNED32", "const", 0x580 + n, "sdo_tx_cob_id",
                comm=True))),
        *_pdo_objects(cfg),
        Obj(0x2100, "Pressure actual values", "ARRAY", (
            _count(4), *(_process(po[k]) for k in ("pressure_a", "pressure_b",
                                                   "pressure_supply", "pressure_tank")))),
        _var(0x2101, "Oil temperature", "INTEGER16", "rw", round(d.design.temp_c * 10.0),
             "", pdo="rx"),
        _var(0x2102, "Compensator on", "UNSIGNED8", "rw", 1 if d.compensator_default else 0, "",
             pdo="rx", lo=0, hi=1),
        Obj(0x2110, "Loop outputs", "RECORD", (
            _count(4), *(_process(po[k]) for k in ("valve_command", "valve_demand",
                                                   "loop_flags", "dp_in_use")))),
        _var(0x2111, "Fault code", "UNSIGNED8", "ro", 0, "", pdo="tx"),
        Obj(0x2120, "Controller constants", "RECORD", tuple(
            [_count(len(_constants(d)))]
            + [Sub(i + 1, label, "REAL32", "const", real32(v), f"constants[{i}]")
               for i, (label, v) in enumerate(_constants(d))])),
        _var(0x2130, "Application tag", "VISIBLE_STRING", "rw", "", "tag"),
        _var(0x6040, "Device control word", "UNSIGNED16", "rw", 0, "", pdo="rx"),
        _var(0x6041, "Device status word", "UNSIGNED16", "ro", STATUS_INIT, "", pdo="tx"),
        _var(0x6042, "Device mode", "INTEGER8", "rw", DEVICE_MODE_BUS, "device_mode",
             lo=DEVICE_MODE_BUS, hi=DEVICE_MODE_BUS),
        _var(0x6043, "Device control mode", "INTEGER8", "rw", CONTROL_MODE_AXIS_POSITION,
             "control_mode", lo=CONTROL_MODE_AXIS_POSITION, hi=CONTROL_MODE_AXIS_POSITION),
        Obj(0x6600, "Axis position set-point", "RECORD", (_count(1),
                                                          _process(po["position_setpoint"]))),
        Obj(0x6601, "Axis position actual value", "RECORD", (_count(1),
                                                             _process(po["position_actual"]))),
        Obj(0x6610, "Axis position demand value", "RECORD", (_count(1),
                                                             _process(po["position_demand"]))),
    ]
    return tuple(_with_members(o) for o in sorted(objs, key=lambda o: o.index))


def _with_members(o: Obj) -> Obj:
    """Process objects get their member from their process name, constant counts one of
    their own."""
    by_place = {(p.index, p.sub): p for p in PROCESS_BY_NAME.values()}
    subs = []
    for s in o.subs:
        if not s.member and (o.index, s.sub) in by_place:
            s = dataclasses.replace(s, member=by_place[(o.index, s.sub)].name)
        elif not s.member and s.sub == 0 and o.kind != "VAR":
            s = dataclasses.replace(s, member=f"count_{o.index:04x}")   # a constant count
        subs.append(s)
    return Obj(o.index, o.name, o.kind, tuple(subs))


def _constants(d: Design) -> list[tuple[str, float]]:
    """0x2120: the controller's constants, read-only, in SI units."""
    return [("K_p (1/m)", d.K_p), ("delta_min", d.delta_min), ("lambda P-A", d.lam),
            ("mu", d.mu), ("Nominal supply drop (Pa)", d.dp_nominal_pa),
            ("Pressure LSB (Pa)", d.pressure_lsb_pa), ("Position LSB (m)", d.position_lsb_m),
            ("Control period (s)", d.sample_period_s)]


# --------------------------------------------------------------------------------------------
# C view model

_CTYPE = {"UNSIGNED8": "uint8_t", "UNSIGNED16": "uint16_t", "UNSIGNED32": "uint32_t",
          "INTEGER8": "int8_t", "INTEGER16": "int16_t", "INTEGER32": "int32_t",
          "REAL32": "uint32_t", "VISIBLE_STRING": "char"}
ATTR_R, ATTR_W, ATTR_RPDO, ATTR_TPDO, ATTR_STR, ATTR_SIGNED = 1, 2, 4, 8, 16, 32


def _c_lit(v: int, dtype: str) -> str:
    if dtype.startswith("INTEGER"):
        return f"({v})" if v < 0 else str(v)
    return f"0x{v:X}u" if v > 9 else f"{v}u"


def _c_string(text: str) -> str:
    """A config-derived string as a C literal (the config's SAFE_TEXT set only reaches here:
    no quote, backslash or control character to escape, checked again)."""
    assert all(ch.isalnum() or ch in " _.+-" for ch in text), text
    return f'"{text}"'


def _attr(s: Sub) -> int:
    a = 0
    if s.access in ("ro", "rw", "const"):
        a |= ATTR_R
    if s.access == "rw":
        a |= ATTR_W
    if s.pdo == "rx":
        a |= ATTR_RPDO
    if s.pdo == "tx":
        a |= ATTR_TPDO
    if s.dtype == "VISIBLE_STRING":
        a |= ATTR_STR
    if s.dtype.startswith("INTEGER"):
        a |= ATTR_SIGNED
    return a


def c_view(cfg: Config, d: Design, objs: tuple[Obj, ...]) -> dict[str, Any]:
    """Every C fact of ehss_od.[ch]."""
    entries: list[dict[str, Any]] = []
    limits: list[dict[str, Any]] = []
    defaults_comm: list[str] = []
    defaults_app: list[str] = []
    members: dict[str, tuple[str, int]] = {}      # top-level plain member -> (ctype, chars)
    for o in objs:
        for s in o.subs:
            path = s.member
            if not path:
                continue
            entries.append(dict(index=f"0x{o.index:04X}u", sub=f"0x{s.sub:02X}u",
                                attr=_attr(s), size=s.size, member=path,
                                comment=f"{o.name}" + (f": {s.name}" if o.kind != "VAR" else "")))
            if s.lo is not None and s.hi is not None:
                limits.append(dict(index=f"0x{o.index:04X}u", sub=f"0x{s.sub:02X}u",
                                   lo=s.lo, hi=s.hi))
            if s.dtype == "VISIBLE_STRING":
                text = str(s.default)
                stmt = (f"copy_text(od->{path}, {_c_string(text)}, {len(text)}u, "
                        f"{s.size}u);")
            else:
                stmt = f"od->{path} = {_c_lit(int(s.default), s.dtype)};"
            (defaults_comm if s.comm else defaults_app).append(stmt)
            if "." not in path and "[" not in path:
                members[path] = (_CTYPE[s.dtype], s.size if s.dtype == "VISIBLE_STRING" else 0)
            elif "[" in path and "." not in path:
                base = path.split("[")[0]
                count = max(int(path.split("[")[1].rstrip("]")) + 1,
                            members.get(base, ("", 0))[1])
                members[base] = (_CTYPE[s.dtype], count)
    plain = [dict(name=k, ctype=t, dim=n) for k, (t, n) in members.items()]
    t_us = cfg.controller.sample_period_us
    return dict(
        api_version=OD_API_VERSION, node_id=cfg.can.node_id, entries=entries, limits=limits,
        members=plain, defaults_comm=defaults_comm, defaults_app=defaults_app,
        rpdos=sum(1 for p in PDO_DEFAULTS if p[1]), tpdos=sum(1 for p in PDO_DEFAULTS
                                                               if not p[1]),
        map_max=PDO_MAP_MAX, error_history=ERROR_HISTORY, tag_bytes=TAG_BYTES,
        timeout_periods=cfg.can.timeout_periods, supply_min_counts=supply_min_counts(cfg),
        faults=FAULTS, emcy_pdo_short=f"0x{EMCY_PDO_SHORT:04X}u",
        emcy_pdo_long=f"0x{EMCY_PDO_LONG:04X}u",
        emcy_sync_length=f"0x{EMCY_SYNC_LENGTH:04X}u",
        period_us=t_us, profile=DEVICE_PROFILE,
        attrs=dict(R=ATTR_R, W=ATTR_W, RPDO=ATTR_RPDO, TPDO=ATTR_TPDO, STR=ATTR_STR,
                   SIGNED=ATTR_SIGNED),
        config_id=f"0x{d.config_sha256[:8]}",
        str_max=max(max(s.size for o in objs for s in o.subs if s.dtype == "VISIBLE_STRING"),
                    4),
        sdo_timeout_ms=max(100, math.ceil(cfg.can.timeout_periods * t_us / 1000)),
    )


OD_FILES = ("ehss_od.h", "ehss_od.c")


def render_files(cfg: Config, d: Design, objs: tuple[Obj, ...]) -> dict[str, str]:
    """ehss_od.h and ehss_od.c of the description ``objs``."""
    env = environment()
    v = c_view(cfg, d, objs)
    banner = banner_lines(d.generator_version, d.config_sha256)
    return {name: env.get_template(f"{name}.j2").render(v=v, banner=banner)
            for name in OD_FILES}


def manifest_entry(cfg: Config) -> dict[str, Any]:
    """The ``"can"`` value of manifest.json for the CANopen profile."""
    c = cfg.can
    return {
        "profile": "cia408", "dbc": "ehss.dbc", "eds": "ehss.eds", "node_id": c.node_id,
        "master_node_id": c.master_node_id, "heartbeat_ms": c.heartbeat_ms,
        "master_heartbeat_ms": c.master_heartbeat_ms, "emcy_inhibit_ms": c.emcy_inhibit_ms,
        "timeout_periods": c.timeout_periods, "supply_min_counts": supply_min_counts(cfg),
        "identity": {"vendor_id": c.identity.vendor_id,
                     "product_code": c.identity.product_code,
                     "revision": c.identity.revision, "serial": c.identity.serial},
        "pdos": [{"name": key, "cob_id": pdo_cob_id(cfg, key),
                  "transmission_type": getattr(c.pdo, key).transmission_type,
                  "map": pdo_map(cfg, key)} for key, *_ in PDO_DEFAULTS],
        "faults": [{"code": code, "name": name, "emcy": emcy} for code, name, emcy, _, _
                   in FAULTS],
    }
