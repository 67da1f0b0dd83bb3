"""The PDOs of the native plant in a CANopen run (``can.profile = "cia408"``): which frames it
sends and takes, as the device's generated object dictionary boots them (docs/canopen.md).

The plant is the sensors' side of the device: it sends every receive PDO of the device whose
mapping holds only measured quantities (RPDO2 and RPDO3 at boot: P_1, P_2, P_S, P_R; the
position actual value and the oil temperature), waits for the receive PDO that carries the
position set-point (the master's, RPDO1 at boot) as the start of a period and for SYNC as its
step, and takes the valve command (0x2110.1) from the transmit PDO that maps it (TPDO1).
:func:`pdo_layout` works that out once for the parameter file (``CO_*`` fields of
:mod:`ehss.hil.native.params_file`, read by ``plant_canopen.c``); a mapping the plant cannot
serve is one :class:`EhssError` naming the key. :func:`sensor_pdo` is the Python twin of the
C's packing of one sensor PDO (the same counts as the ehss profile's frames, the oil
temperature as INTEGER16 0.1 degC: :func:`oil_temp_dc`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from ehss.codegen.canopen_od import SYNC_COB_ID
from ehss.config import Config
from ehss.config.canopen import PDO_DEFAULTS, PROCESS_BY_NAME
from ehss.config.cross_checks import pdo_cob_id, pdo_map
from ehss.config.errors import EhssError

from ..sim.sensors import Counts

# what the plant measures, by object name: its code in a CO_SENSOR_MAP_* field (plant_canopen.h)
SENSOR_CODES = {"pressure_a": 1, "pressure_b": 2, "pressure_supply": 3, "pressure_tank": 4,
                "position_actual": 5, "oil_temperature": 6}
CODE_BITS = 3                     # bits of one code in a map field (entry j at bits 3j..3j+2)
SENSOR_PDOS_MAX = 3               # the device's receive PDOs


@dataclass(frozen=True)
class PdoLayout:
    """The frames of the plant's side of a CANopen run."""

    sync_cob: int
    setpoint_cob: int                          # the master's PDO that begins a period
    command_cob: int                           # the device's PDO with the valve command
    command_at: int                            # byte offset of the valve command in it
    sensors: tuple[tuple[int, tuple[str, ...]], ...]   # (COB-ID, objects in frame order)

    def fields(self) -> list[int]:
        """The CO_* fields of the parameter file, in their order."""
        out = [self.sync_cob, self.setpoint_cob, self.command_cob, self.command_at]
        for i in range(SENSOR_PDOS_MAX):
            cob, names = self.sensors[i] if i < len(self.sensors) else (0, ())
            out += [cob, sum(SENSOR_CODES[n] << (CODE_BITS * j) for j, n in enumerate(names))]
        return out


NO_CANOPEN = PdoLayout(0, 0, 0, 0, ())     # the ehss profile: the fields are 0


def pdo_layout(cfg: Config) -> PdoLayout:
    """The plant's frames for ``cfg`` (:data:`NO_CANOPEN` unless ``can.profile = "cia408"``)."""
    if cfg.can.profile != "cia408":
        return NO_CANOPEN
    setpoint = command = None
    command_at = 0
    sensors: list[tuple[int, tuple[str, ...]]] = []
    for key, rx, *_ in PDO_DEFAULTS:
        names = pdo_map(cfg, key)
        if rx:
            measured = [n for n in names if n in SENSOR_CODES]
            if measured and len(measured) != len(names):
                raise EhssError(f"can.pdo.{key}.map: got {' '.join(names)!r}, sensor objects "
                                "with the master's; allowed for the native plant: a receive "
                                "PDO of sensor objects only (it sends whole PDOs)")
            if measured:
                sensors.append((pdo_cob_id(cfg, key), tuple(measured)))
            if "position_setpoint" in names and setpoint is None:
                setpoint = pdo_cob_id(cfg, key)
        elif "valve_command" in names and command is None:
            command = pdo_cob_id(cfg, key)
            at = names.index("valve_command")
            command_at = sum(PROCESS_BY_NAME[n].bits for n in names[:at]) // 8
    if setpoint is None:
        raise EhssError("can.pdo: no receive PDO maps position_setpoint; allowed for the "
                        "native plant: one does (the plant starts a period on it)")
    if command is None:
        raise EhssError("can.pdo: no transmit PDO maps valve_command; allowed for the native "
                        "plant: one does (the plant takes its valve command from it)")
    return PdoLayout(SYNC_COB_ID, setpoint, command, command_at, tuple(sensors))


def oil_temp_dc(temp_c: float) -> int:
    """0x2101 of an oil temperature (degC): 10 temp_c rounded half to even, saturated to
    INTEGER16 (plant_canopen.c: oil_temp_raw)."""
    t = temp_c * 10.0
    if not t >= -32768.0:                     # also NaN
        return -32768
    return 32767 if t > 32767.0 else round(t)


_PACK = {"pressure_a": ("<H", "p1"), "pressure_b": ("<H", "p2"), "pressure_supply": ("<H", "ps"),
         "pressure_tank": ("<H", "pr"), "position_actual": ("<i", "position")}


def sensor_pdo(names: tuple[str, ...], c: Counts, temp_c: float) -> bytes:
    """The data of a sensor PDO mapping ``names`` for the counts ``c`` and the oil's
    temperature: each object little endian in its mapped order."""
    out = b""
    for n in names:
        if n == "oil_temperature":
            out += struct.pack("<h", oil_temp_dc(temp_c))
        else:
            fmt, attr = _PACK[n]
            out += struct.pack(fmt, getattr(c, attr))
    return out
