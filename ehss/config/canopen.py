"""The CANopen vocabulary of the config: the process-data objects a PDO may map, by the name
``can.pdo.*.map`` uses, with their index, sub-index, data type and direction.

The generator's object dictionary (:mod:`ehss.codegen.canopen_od`) builds these entries from
this table, and the cross-checks (:mod:`ehss.config.cross_checks`) use it to refuse a mapping
that names an unknown object, maps one against its direction or is longer than a frame; so the
names a config can give and the objects the device has are one list.
"""

from __future__ import annotations

from dataclasses import dataclass

# CANopen data types (CiA 301 table 44): EDS DataType code and size in bits
DATA_TYPES: dict[str, tuple[int, int]] = {
    "BOOLEAN": (0x0001, 1), "INTEGER8": (0x0002, 8), "INTEGER16": (0x0003, 16),
    "INTEGER32": (0x0004, 32), "UNSIGNED8": (0x0005, 8), "UNSIGNED16": (0x0006, 16),
    "UNSIGNED32": (0x0007, 32), "REAL32": (0x0008, 32), "VISIBLE_STRING": (0x0009, 0),
}


@dataclass(frozen=True)
class ProcessObject:
    """An object a PDO may carry: ``rx`` is written by a received PDO (an input of the
    device), else it is read into a transmitted one (an output)."""

    name: str
    index: int
    sub: int
    dtype: str
    rx: bool
    doc: str

    @property
    def bits(self) -> int:
        return DATA_TYPES[self.dtype][1]

    @property
    def mapping(self) -> int:
        """The mapping entry of 0x1600/0x1A00: index << 16 | sub << 8 | length in bits."""
        return (self.index << 16) | (self.sub << 8) | self.bits


PROCESS_OBJECTS: tuple[ProcessObject, ...] = (
    ProcessObject("control_word", 0x6040, 0, "UNSIGNED16", True,
                  "device control word (CiA 408): D, H, M, R bits"),
    ProcessObject("position_setpoint", 0x6600, 1, "INTEGER32", True,
                  "axis position set-point, position sensor counts"),
    ProcessObject("position_actual", 0x6601, 1, "INTEGER32", True,
                  "axis position actual value (actual value via bus), position sensor counts"),
    ProcessObject("pressure_a", 0x2100, 1, "UNSIGNED16", True,
                  "rodless-chamber pressure P_1, pressure sensor counts"),
    ProcessObject("pressure_b", 0x2100, 2, "UNSIGNED16", True,
                  "rod-chamber pressure P_2, pressure sensor counts"),
    ProcessObject("pressure_supply", 0x2100, 3, "UNSIGNED16", True,
                  "supply pressure P_S, pressure sensor counts"),
    ProcessObject("pressure_tank", 0x2100, 4, "UNSIGNED16", True,
                  "tank pressure P_R, pressure sensor counts"),
    ProcessObject("oil_temperature", 0x2101, 0, "INTEGER16", True,
                  "measured oil temperature, 0.1 degC"),
    ProcessObject("compensator_on", 0x2102, 0, "UNSIGNED8", True,
                  "1: laminar-flow compensator on, 0: P loop only"),
    ProcessObject("status_word", 0x6041, 0, "UNSIGNED16", False,
                  "device status word (CiA 408): D, H, M, R bits of the state"),
    ProcessObject("position_demand", 0x6610, 1, "INTEGER32", False,
                  "axis position demand value the loop ran on, position sensor counts"),
    ProcessObject("valve_command", 0x2110, 1, "INTEGER16", False,
                  "commanded opening after the compensator, Q15 (32767: fully open)"),
    ProcessObject("valve_demand", 0x2110, 2, "INTEGER16", False,
                  "uncompensated P-loop demand, Q15"),
    ProcessObject("loop_flags", 0x2110, 3, "UNSIGNED8", False,
                  "EHSS_FLAG_* bits of the last step"),
    ProcessObject("dp_in_use", 0x2110, 4, "UNSIGNED16", False,
                  "valve pressure drop the compensator used, pressure sensor counts"),
    ProcessObject("fault_code", 0x2111, 0, "UNSIGNED8", False,
                  "latched ehss fault code, 0: none"),
    ProcessObject("error_register", 0x1001, 0, "UNSIGNED8", False,
                  "CiA 301 error register"),
)
PROCESS_BY_NAME = {o.name: o for o in PROCESS_OBJECTS}

# (PDO key, receive?, default mapping, default transmission type, pre-defined COB-ID base)
PDO_DEFAULTS: tuple[tuple[str, bool, str, int, int], ...] = (
    ("rpdo1", True, "control_word position_setpoint", 1, 0x200),
    ("rpdo2", True, "pressure_a pressure_b pressure_supply pressure_tank", 1, 0x300),
    ("rpdo3", True, "position_actual oil_temperature", 1, 0x400),
    ("tpdo1", False, "status_word valve_command valve_demand loop_flags fault_code", 1, 0x180),
    ("tpdo2", False, "position_demand dp_in_use error_register", 1, 0x280),
)
PDO_FRAME_BITS = 64          # classic CAN: 8 data bytes
PDO_MAP_MAX = 8              # mapping entries per PDO (sub-indices 1..8 of 0x1600/0x1A00)
TRANSMISSION_TYPES = "0..240 (synchronous: every n-th SYNC), 254 or 255 (event-driven)"


def transmission_type_ok(t: int) -> bool:
    return 0 <= t <= 240 or t in (254, 255)
