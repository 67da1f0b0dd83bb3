"""The CANopen device driven by direct calls (no bus, no thread): the host build (cffi) of the
C, or the ARM build in Unicorn (:class:`ehss.firmware.canopen_cycles.ArmNode`), fed the same
frames; what it sends, in order, is the result to compare. :func:`drive` boots the node and
runs the SYNC periods of :func:`ehss.firmware.canopen_cycles.period_frames`;
:func:`sdo_session` reads every entry of the EDS by SDO (expedited and segmented), writes a
segmented string, and asks for what must be aborted (a read-only entry, a missing object, an
unknown command)."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import canopen

from ehss import config
from ehss.codegen.build import Flavor
from ehss.firmware.canopen_cycles import boot_frames, period_frames
from ehss.hil.rig.canopen_node import build_canopen_python_node

Sent = list[tuple[int, int, bytes]]     # (period or -1, COB-ID, data)


class HostNode:
    """The device built for this machine, fed the way ArmNode is."""

    def __init__(self, gen: Path, flavor: Flavor = Flavor()) -> None:
        mod = build_canopen_python_node(gen, flavor)
        self.ffi, self.lib = mod.ffi, mod.lib
        self.node = self.ffi.new("co_node_t *")
        self.frame = self.ffi.new("ehss_frame_t *")
        self._id, self._len = self.ffi.new("uint32_t *"), self.ffi.new("uint8_t *")
        self._buf = self.ffi.new("uint8_t[8]")
        self.lib.ehss_shim_reset()
        self.lib.co_node_init(self.node, 0)

    def receive(self, cob: int, data: bytes, now_us: int) -> int:
        self.frame.id, self.frame.len = cob, len(data)
        self.frame.data[0:8] = list(data.ljust(8, b"\0"))
        self.lib.co_node_receive(self.node, self.frame, now_us)
        return 0

    def process(self, now_us: int) -> int:
        self.lib.co_node_process(self.node, now_us)
        return 0

    def sent(self) -> list[tuple[int, bytes]]:
        out = []
        while self.lib.ehss_shim_pop_tx(self._id, self._len, self._buf):
            out.append((int(self._id[0]), bytes(self.ffi.buffer(self._buf, self._len[0]))))
        return out


def drive(dev: Any, cfg: config.Config, gen: Path, periods: int) -> Sent:
    """Boot (NMT start), then ``periods`` SYNC periods; every frame the device sent."""
    frames: Sent = []
    for cob, data in boot_frames(cfg):
        dev.receive(cob, data, 0)
    frames += [(-1, c, d) for c, d in dev.sent()]
    for k in range(periods):
        now = k * cfg.controller.sample_period_us
        hb, measured = period_frames(cfg, gen, k)
        for cob, data in (*hb, *measured):
            dev.receive(cob, data, now)
        dev.process(now)
        frames += [(k, c, d) for c, d in dev.sent()]
    return frames


def _request(dev: Any, cob: int, data: bytes) -> bytes:
    dev.receive(cob, data.ljust(8, b"\0"), 0)
    replies = [d for c, d in dev.sent() if c == cob - 0x600 + 0x580]
    assert len(replies) == 1, replies
    return replies[0]


def sdo_session(dev: Any, cfg: config.Config, gen: Path) -> list[bytes]:
    """Every SDO answer of the session, in order (pre-operational: no PDOs in between)."""
    node_id = cfg.can.node_id
    rx = 0x600 + node_id
    od = canopen.import_od(str(gen / "ehss.eds"), node_id)
    out = []
    for obj in od.values():
        subs = obj.values() if isinstance(obj, (canopen.objectdictionary.Record,
                                                canopen.objectdictionary.ODArray)) else [obj]
        for var in subs:
            r = _request(dev, rx, struct.pack("<BHB", 0x40, var.index, var.subindex))
            out.append(r)
            if (r[0] & 0xE3) == 0x41:          # segmented: ask for segments until the last
                for toggle in (0, 1, 0, 1, 0, 1):
                    r = _request(dev, rx, bytes((0x60 | (toggle << 4),)))
                    out.append(r)
                    if r[0] & 0x01:
                        break
    tag = b"segmented tag, 20 B."
    out.append(_request(dev, rx, struct.pack("<BHBI", 0x21, 0x2130, 0, len(tag))))
    toggle = 0
    for i in range(0, len(tag), 7):
        part = tag[i:i + 7]
        last = 1 if i + 7 >= len(tag) else 0
        out.append(_request(dev, rx, bytes(((toggle << 4) | ((7 - len(part)) << 1) | last,))
                            + part))
        toggle ^= 1
    out.append(_request(dev, rx, struct.pack("<BHBI", 0x23, 0x1000, 0, 1)))    # read-only
    out.append(_request(dev, rx, struct.pack("<BHBI", 0x40, 0x5FFF, 0, 0)))    # no object
    out.append(_request(dev, rx, struct.pack("<BHBI", 0xE0, 0x1000, 0, 0)))    # bad command
    return out
