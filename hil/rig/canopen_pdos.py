"""The PDOs of a ``cia408`` HIL run: who sends which, and their frame layouts.

On the rig the device's receive PDOs have two senders: the master (the control word, the
position set-point, the compensator switch) and the plant, which stands in for the sensors
(the four pressures, the position actual value and the oil temperature: CiA 404 measuring
devices would send them the same way). :func:`rig_pdos` sorts the device's PDOs, as the config
maps them at boot (``[can.pdo.*]``), into those roles and refuses, in one line naming the key,
a mapping the rig cannot drive: a PDO that mixes the two senders, a sensor the loop needs that
no PDO carries, or a transmit PDO with what a run records that does not go out on every SYNC.

:class:`PdoLayout` packs and unpacks one PDO's frame (little-endian, byte-aligned objects, as
CiA 301 lays them out): the plant's raw frames. The master uses the ``canopen`` package's PDO
maps of its RemoteNode instead (:mod:`ehss.hil.rig.canopen_master`).
"""

from __future__ import annotations

from dataclasses import dataclass

from ehss.config import Config
from ehss.config.canopen import PDO_DEFAULTS, PROCESS_BY_NAME
from ehss.config.cross_checks import pdo_cob_id, pdo_map
from ehss.config.errors import EhssError

# what the plant measures, by the object name a mapping uses
SENSOR_OBJECTS = ("pressure_a", "pressure_b", "pressure_supply", "pressure_tank",
                  "position_actual", "oil_temperature")
# what the loop cannot step without (ehss_cia408.c: a step needs P_1, P_S, P_R and the position)
SENSORS_NEEDED = ("pressure_a", "pressure_supply", "pressure_tank", "position_actual")
# what the master sends
MASTER_OBJECTS = ("control_word", "position_setpoint", "compensator_on")
# what a run's record needs from the device's transmit PDOs every period
RECORDED_OBJECTS = ("status_word", "valve_command", "valve_demand", "loop_flags", "fault_code")


@dataclass(frozen=True)
class PdoLayout:
    """One PDO as the device boots: its key (rpdo1 ...), COB-ID, transmission type and the
    mapped objects as (name, byte offset, size in bytes, signed)."""

    key: str
    cob_id: int
    transmission_type: int
    fields: tuple[tuple[str, int, int, bool], ...]

    @property
    def length(self) -> int:
        return sum(size for _, _, size, _ in self.fields)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f[0] for f in self.fields)

    def pack(self, values: dict[str, int]) -> bytes:
        """The frame's data; every mapped object must be in ``values`` (each saturated to its
        type's range, as the C's pack does)."""
        out = bytearray(self.length)
        for name, off, size, signed in self.fields:
            lo = -(1 << (8 * size - 1)) if signed else 0
            hi = (1 << (8 * size - 1)) - 1 if signed else (1 << (8 * size)) - 1
            v = min(max(int(values[name]), lo), hi)
            out[off:off + size] = v.to_bytes(size, "little", signed=signed)
        return bytes(out)

    def unpack(self, data: bytes) -> dict[str, int] | None:
        """The mapped values of a frame; None when its length is not the mapping's."""
        if len(data) != self.length:
            return None
        return {name: int.from_bytes(data[off:off + size], "little", signed=signed)
                for name, off, size, signed in self.fields}


def layout(cfg: Config, key: str) -> PdoLayout:
    """PDO ``key`` (rpdo1 ... tpdo2) as the config maps it at boot."""
    fields = []
    off = 0
    for name in pdo_map(cfg, key):
        o = PROCESS_BY_NAME[name]
        size = o.bits // 8
        fields.append((name, off, size, o.dtype.startswith("INTEGER")))
        off += size
    return PdoLayout(key, pdo_cob_id(cfg, key), getattr(cfg.can.pdo, key).transmission_type,
                     tuple(fields))


@dataclass(frozen=True)
class RigPdos:
    """The device's PDOs by sender: ``master`` and ``plant`` (receive PDOs), ``recorded`` (the
    transmit PDOs a run waits for after each SYNC: every one with an object it records),
    ``command`` (the transmit PDO with the valve command, which the plant waits for)."""

    master: tuple[PdoLayout, ...]
    plant: tuple[PdoLayout, ...]
    recorded: tuple[PdoLayout, ...]
    command: PdoLayout


def rig_pdos(cfg: Config) -> RigPdos:
    """The config's PDOs sorted by sender (see the module docstring); an EhssError of one line
    naming the key where the rig cannot drive the mapping."""
    master: list[PdoLayout] = []
    plant: list[PdoLayout] = []
    recorded: list[PdoLayout] = []
    for key, rx, *_ in PDO_DEFAULTS:
        lay = layout(cfg, key)
        if not lay.fields:
            continue
        if rx:
            sensors = [n for n in lay.names if n in SENSOR_OBJECTS]
            if sensors and len(sensors) != len(lay.names):
                raise EhssError(f"can.pdo.{key}.map: got {' '.join(lay.names)!r}; allowed on "
                                "the rig: sensor objects only (the plant sends them: "
                                f"{', '.join(SENSOR_OBJECTS)}) or the master's only "
                                f"({', '.join(MASTER_OBJECTS)})")
            (plant if sensors else master).append(lay)
        elif any(n in RECORDED_OBJECTS for n in lay.names):
            if lay.transmission_type != 1:
                raise EhssError(f"can.pdo.{key}.transmission_type: got "
                                f"{lay.transmission_type}; allowed on the rig: 1 (it carries "
                                "what a run records, needed after every SYNC)")
            recorded.append(lay)
    mapped_rx = {n for lay in plant for n in lay.names}
    mapped_tx = {n for lay in recorded for n in lay.names}
    missing = [n for n in SENSORS_NEEDED if n not in mapped_rx]
    if missing:
        raise EhssError(f"can.pdo: no receive PDO maps {', '.join(missing)}; allowed on the "
                        "rig: a mapping that carries every sensor the loop steps on "
                        f"({', '.join(SENSORS_NEEDED)})")
    if "position_setpoint" not in {n for lay in master for n in lay.names}:
        raise EhssError("can.pdo: no receive PDO maps position_setpoint; allowed on the rig: "
                        "a mapping with the master's set-point")
    lost = [n for n in RECORDED_OBJECTS if n not in mapped_tx]
    if lost:
        raise EhssError(f"can.pdo: no transmit PDO maps {', '.join(lost)}; allowed on the "
                        f"rig: transmit PDOs that carry what a run records "
                        f"({', '.join(RECORDED_OBJECTS)})")
    command = next(lay for lay in recorded if "valve_command" in lay.names)
    return RigPdos(tuple(master), tuple(plant), tuple(recorded), command)
