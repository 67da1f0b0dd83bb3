"""The host as the CANopen master of a ``cia408`` HIL run, with the ``canopen`` package.

:class:`CanopenMaster` does what a PLC's CANopen manager does with the device, in this order
(:meth:`CanopenMaster.boot`):

1. NMT reset communication, and the device's boot-up message awaited;
2. its identity read by SDO and checked: 0x1000 (profile 408 in the low 16 bits) and 0x1018
   sub 1..4 against the config's ``[can.identity]`` (a mismatch is one line naming the key);
3. its PDOs configured by SDO from the generated EDS (``ehss.eds``: the mapping the config
   gives): for each RPDO and TPDO, COB-ID marked not valid, transmission type, mapping count
   0, the entries, the count, COB-ID valid again (the ``canopen`` package's
   ``PdoMap.read(from_od=True)`` and ``PdoMap.save()``);
4. 0x1006 communication cycle period 0 (a lockstep period takes whatever wall time it takes,
   so SYNC is not monitored against the clock), 0x1015 EMCY inhibit time 0 (for the same
   reason: an EMCY held for a wall-clock time would come in a period that depends on the
   machine's speed; without it every EMCY, one per rejected RPDO, comes in the period that
   caused it), 0x2102 the run's compensator setting, 0x6042 device mode 1 (set-point via the
   bus), 0x6043 control mode 8 (axis position control);
5. 0x1016 set to consume the master's heartbeat (its node ID ``can.master_node_id`` and
   ``can.master_heartbeat_ms``; when 0, :data:`DEFAULT_CONSUMER_MS`), then that heartbeat
   started (every :func:`heartbeat_period_s`; the device monitors it from the first one it
   hears);
6. NMT start, then the CiA 408 device state machine by the control word 0x6040: D (DISABLED),
   D H (HOLD), D H M (ACTIVE, closed-loop axis position control), each state read back from
   0x6041.

Then each lockstep period (:meth:`CanopenMaster.period`): the set-point RPDO (control word D H
M and the position set-point, encoded by the RemoteNode's PDO map), the plant's sensor RPDOs
awaited, SYNC, the device's transmit PDOs awaited and decoded by the RemoteNode's maps. The
PDO data go through the ``canopen`` package's PDO maps (not its LocalNode, which does not link
PDOs to its dictionary); the frames the master waits for are read from one queue filled by
the package's network subscriptions, so each period takes exactly its own frames. Every EMCY
is kept with the period it came in.
"""

from __future__ import annotations

import queue
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import canopen

from ehss.codegen.canopen_od import (CONTROL_MODE_AXIS_POSITION, DEVICE_MODE_BUS,
                                     DEVICE_PROFILE)
from ehss.config import Config
from ehss.config.errors import EhssError

from .can_bus import BusSpec, deep_rcvbuf, open_bus
from .canopen_pdos import RigPdos, rig_pdos
from .plant_on_bus import PeerLost

DEFAULT_CONSUMER_MS = 500       # 0x1016 time when the config leaves it to the master
NMT_RESET_COMMUNICATION = 0x82
NMT_OPERATIONAL = 0x05
CW_ACTIVE = 0x7                 # control word D H M
# the state machine's way up: control word, the state the status word must then show
STATE_WAY = ((0x1, 0x9, "DISABLED"), (0x3, 0xB, "HOLD"), (CW_ACTIVE, 0xF, "ACTIVE"))
STATE_NAMES = {0x8: "INIT", 0x9: "DISABLED", 0xB: "HOLD", 0xF: "ACTIVE",
               0x7: "FAULT_REACTION", 0x1: "FAULT_DISABLED"}
SDO_TIMEOUT_S = 2.0             # a loaded machine answers late, not never


def heartbeat_period_s(consumer_ms: int) -> float:
    """The master's heartbeat period: a quarter of the time the device waits for it, so a
    starved heartbeat thread is not taken for a lost master."""
    return max(consumer_ms / 4.0, 1.0) / 1000.0


def state_name(status_word: int) -> str:
    return STATE_NAMES.get(status_word & 0xF, f"0x{status_word & 0xF:X}")


@dataclass
class Emcy:
    code: int
    register: int
    period: int


@dataclass
class Period:
    """What the master saw in one period: the plant's sensor values and the device's
    outputs, by object name."""

    sensors: dict[str, int] = field(default_factory=dict)
    outputs: dict[str, int] = field(default_factory=dict)


class CanopenMaster:
    """The master on its own bus: a ``canopen.Network`` with the device as a RemoteNode."""

    def __init__(self, cfg: Config, gen: Path, bus: BusSpec, timeout_s: float) -> None:
        self.cfg = cfg
        self.pdos: RigPdos = rig_pdos(cfg)
        self.timeout_s = timeout_s
        self.node_id = cfg.can.node_id
        self.consumer_ms = cfg.can.master_heartbeat_ms or DEFAULT_CONSUMER_MS
        self.bus = open_bus(bus)
        deep_rcvbuf(self.bus)
        self.net = canopen.Network(self.bus)
        self.net.connect()              # the bus is given: this starts the notifier
        self.node = self.net.add_node(self.node_id, str(gen / "ehss.eds"))
        self.node.sdo.RESPONSE_TIMEOUT = SDO_TIMEOUT_S
        self.frames: queue.Queue[tuple[int, bytes]] = queue.Queue()
        self.emcy: list[Emcy] = []
        self.sent = 0                   # PDOs, SYNCs, NMT and SDO requests of the run
        self.received = 0               # the device's TPDOs the master took for a period
        self.period_no = 0
        self.heartbeat: Any = None
        self.compensator = True
        self.held: dict[int, list[bytes]] = {}
        self.sensor_cobs = {lay.cob_id for lay in self.pdos.plant}
        self.output_cobs = {lay.cob_id for lay in self.pdos.recorded}
        for cob in (*self.sensor_cobs, *self.output_cobs, 0x080 + self.node_id,
                    0x700 + self.node_id):
            self.net.subscribe(cob, self._on_frame)

    def _on_frame(self, cob: int, data: bytearray, timestamp: float) -> None:
        self.frames.put((cob, bytes(data)))

    # -- frames ---------------------------------------------------------------------------
    def _next(self, deadline: float, what: str) -> tuple[int, bytes]:
        """The next watched frame (EMCYs noted on the way); PeerLost after the deadline."""
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLost(f"hil: peer lost: no {what} in period {self.period_no} within "
                               f"{self.timeout_s:g} s (controller node or plant silent); the "
                               "CAN log so far is kept")
            try:
                cob, data = self.frames.get(timeout=min(left, 0.1))
            except queue.Empty:
                continue
            if cob == 0x080 + self.node_id and len(data) == 8:
                self.emcy.append(Emcy(int.from_bytes(data[:2], "little"), data[2],
                                      self.period_no))
            return cob, data

    def _take(self, cobs: set[int], what: str, timeout_s: float | None = None
              ) -> dict[int, bytes]:
        """One frame of each COB-ID in ``cobs``, in bus order; frames of a COB-ID already
        taken wait for the next period's take (each is sent once a period)."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        got: dict[int, bytes] = {}
        for cob in cobs:
            if self.held.get(cob):
                got[cob] = self.held[cob].pop(0)
        while not cobs <= got.keys():
            cob, data = self._next(deadline, what)
            if cob in cobs:
                if cob in got:
                    self.held.setdefault(cob, []).append(data)
                else:
                    got[cob] = data
                self.received += cob in self.output_cobs
        return got

    def wait_emcy(self, code: int, timeout_s: float) -> bool:
        """Frames until an EMCY with ``code`` came (True) or ``timeout_s`` passed (False);
        PDOs read on the way are kept for their period."""
        deadline = time.monotonic() + timeout_s
        while not any(e.code == code for e in self.emcy):
            if time.monotonic() >= deadline:
                return False
            try:
                cob, data = self._next(deadline, f"EMCY 0x{code:04X}")
            except PeerLost:
                return False
            if cob in self.sensor_cobs or cob in self.output_cobs:
                self.held.setdefault(cob, []).append(data)
        return True

    def sdo_write(self, index: int, sub: int | None, value: int) -> None:
        """An SDO download of ``value`` (SdoAbortedError: the device's abort)."""
        obj = self.node.sdo[index] if sub is None else self.node.sdo[index][sub]
        obj.raw = value
        self.sent += 1

    def sdo_read(self, index: int, sub: int | None = None) -> Any:
        """An SDO upload, decoded by the EDS's data type."""
        obj = self.node.sdo[index] if sub is None else self.node.sdo[index][sub]
        self.sent += 1
        return obj.raw

    # -- boot -----------------------------------------------------------------------------
    def boot(self, compensator: bool) -> dict[str, Any]:
        """Steps 1..6 of the module docstring; the identity read (a dict)."""
        self.compensator = compensator
        try:
            self._boot_up()
            identity = self._check_identity()
            for maps in (self.node.rpdo, self.node.tpdo):
                for m in (maps.map or {}).values():
                    m.read(from_od=True)
                    m.save()
                    self.sent += 4 + len(m.map)
            self.sdo_write(0x1006, None, 0)
            self.sdo_write(0x1015, None, 0)
            self.sdo_write(0x2102, None, 1 if compensator else 0)
            self.sdo_write(0x6042, None, DEVICE_MODE_BUS)
            self.sdo_write(0x6043, None, CONTROL_MODE_AXIS_POSITION)
            # the consumer first, then the heartbeat: the device monitors from the first one
            # it hears after 0x1016 was written
            self.sdo_write(0x1016, 1, (self.cfg.can.master_node_id << 16) | self.consumer_ms)
            self.heartbeat = self.net.send_periodic(
                0x700 + self.cfg.can.master_node_id, bytes([NMT_OPERATIONAL]),
                heartbeat_period_s(self.consumer_ms))
            self.node.nmt.state = "OPERATIONAL"
            self.sent += 1
            for cw, want, name in STATE_WAY:
                self.sdo_write(0x6040, None, cw)
                got = int(self.sdo_read(0x6041))
                if got & 0xF != want:
                    raise EhssError(f"hil: the CANopen device did not reach {name} with control "
                                    f"word 0x{cw:X}: status word 0x{got:04X} "
                                    f"({state_name(got)})")
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError) as e:
            raise PeerLost(f"hil: the CANopen device's start-up failed: {e}") from None
        return identity

    def _boot_up(self) -> None:
        self.node.nmt.send_command(NMT_RESET_COMMUNICATION)
        self.sent += 1
        deadline = time.monotonic() + self.timeout_s
        while True:
            try:
                cob, data = self._next(deadline, "boot-up message of the CANopen device")
            except PeerLost:
                raise PeerLost(f"hil: the CANopen device (node {self.node_id}) sent no boot-up "
                               f"within {self.timeout_s:g} s of NMT reset communication") from None
            if cob == 0x700 + self.node_id and data == b"\x00":
                return

    def _check_identity(self) -> dict[str, Any]:
        dtype = int(self.sdo_read(0x1000))
        if dtype & 0xFFFF != DEVICE_PROFILE:
            raise EhssError(f"hil: the CANopen device's 0x1000 device type is 0x{dtype:08X}; "
                            f"allowed: profile {DEVICE_PROFILE} in the low 16 bits")
        ident = self.cfg.can.identity
        read = {}
        for sub, key in ((1, "vendor_id"), (2, "product_code"), (3, "revision"),
                         (4, "serial")):
            got, want = int(self.sdo_read(0x1018, sub)), int(getattr(ident, key))
            if got != want:
                raise EhssError(f"can.identity.{key}: the device's 0x1018 sub {sub} is "
                                f"0x{got:08X}, the config's 0x{want:08X}; allowed: the device "
                                "the config describes")
            read[key] = got
        return read

    # -- periods --------------------------------------------------------------------------
    def setpoint_data(self, counts: int) -> dict[int, bytes]:
        """The master's RPDOs of one period (set-point ``counts``), by COB-ID, encoded by
        the RemoteNode's PDO maps."""
        values = {(0x6040, 0): CW_ACTIVE, (0x6600, 1): counts,
                  (0x2102, 0): 1 if self.compensator else 0}
        out = {}
        for lay in self.pdos.master:
            m = self._map(self.node.rpdo, lay.cob_id)
            for var in m.map:
                var.raw = values.get((var.index, var.subindex), var.raw)
            out[lay.cob_id] = bytes(m.data)
        return out

    def _map(self, maps: Any, cob: int) -> Any:
        return next(m for m in maps.map.values() if m.cob_id == cob)

    def _decode(self, maps: Any, cob: int, data: bytes, names: tuple[str, ...]
                ) -> dict[str, int]:
        m = self._map(maps, cob)
        if len(data) * 8 != m.length:
            raise PeerLost(f"hil: PDO 0x{cob:03X} of {len(data)} bytes in period "
                           f"{self.period_no}; its mapping has {m.length // 8}")
        out = {}
        for name, var in zip(names, m.map):
            chunk = data[var.offset // 8:(var.offset + var.length) // 8]
            out[name] = int(var.od.decode_raw(chunk))
        return out

    def send(self, cob: int, data: bytes) -> None:
        self.net.send_message(cob, data)
        self.sent += 1

    def sensors(self) -> dict[str, int]:
        got = self._take(self.sensor_cobs, "sensor RPDOs of the plant")
        out: dict[str, int] = {}
        for lay in self.pdos.plant:
            out |= self._decode(self.node.rpdo, lay.cob_id, got[lay.cob_id], lay.names)
        return out

    def sync(self) -> None:
        self.net.sync.transmit()
        self.sent += 1

    def outputs(self, timeout_s: float | None = None) -> dict[str, int]:
        got = self._take(self.output_cobs, "transmit PDOs of the device", timeout_s)
        out: dict[str, int] = {}
        for lay in self.pdos.recorded:
            out |= self._decode(self.node.tpdo, lay.cob_id, got[lay.cob_id], lay.names)
        return out

    def period(self, k: int, counts: int, *, setpoint: bool = True, sync: bool = True
               ) -> Period:
        """Lockstep period ``k``: set-point out (unless withheld), the plant's sensors in,
        SYNC (unless withheld: then the caller sends it), the device's outputs in."""
        self.period_no = k
        if setpoint:
            for cob, data in self.setpoint_data(counts).items():
                self.send(cob, data)
        p = Period(self.sensors())
        if sync:
            self.sync()
            p.outputs = self.outputs()
        return p

    # -- end ------------------------------------------------------------------------------
    def device_state(self) -> dict[str, Any]:
        """The device's state by SDO at the end of a run (None where it no longer answers)."""
        try:
            sw = int(self.sdo_read(0x6041))
            return {"status_word": sw, "state": state_name(sw),
                    "fault_code": int(self.sdo_read(0x2111)),
                    "error_register": int(self.sdo_read(0x1001)),
                    "valve_command": int(self.sdo_read(0x2110, 1))}
        except (canopen.SdoAbortedError, canopen.SdoCommunicationError):
            return {"status_word": None, "state": None, "fault_code": None,
                    "error_register": None, "valve_command": None}

    def stop_heartbeat(self) -> None:
        if self.heartbeat is not None:
            self.heartbeat.stop()
            self.heartbeat = None

    def close(self) -> None:
        """The heartbeat stopped, the notifier and the bus closed."""
        self.stop_heartbeat()
        self.net.disconnect()
