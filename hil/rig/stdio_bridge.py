"""Frames between a python-can bus and a child process that speaks struct can_frame records on
its stdin and stdout (struct canfd_frame records for a CAN FD set): how the native controller
node and the native plant reach every bus that is not SocketCAN.
"""

from __future__ import annotations

import struct
import subprocess
import threading
from typing import Any

import can

REC = struct.Struct("<IB3x8s")      # the 16-byte struct can_frame record of --stdio
FD_REC = struct.Struct("<IBB2x64s")  # the 72-byte struct canfd_frame record (id, len, flags)
CANFD_BRS = 0x01                    # struct canfd_frame flags: bit-rate switch


def record(fd: bool) -> struct.Struct:
    """The record of a classic (16 bytes) or a CAN FD (72 bytes) message set."""
    return FD_REC if fd else REC


class StdioBridge:
    """Frames between a python-can bus and a child process that speaks 16-byte struct
    can_frame records (:data:`REC`) on its stdin and stdout, for a CAN FD set (``fd``) 72-byte
    struct canfd_frame records (:data:`FD_REC`; the frames sent with the bit-rate switch where
    ``brs``): the native controller node and the native plant
    (:mod:`ehss.hil.rig.native_plant_peer`) on every bus that is not SocketCAN.

    Two threads: bus -> child's stdin (only the identifiers in ``rx_ids``; None: every
    standard data frame of at most 8 bytes, for the CANopen node), child's stdout ->
    bus (until the child closes it). A failure is kept in :attr:`error` (``"<who> bridge:
    ..."``), never raised."""

    def __init__(self, bus: Any, rx_ids: set[int] | None, who: str, *, fd: bool = False,
                 brs: bool = False) -> None:
        self.bus, self.who = bus, who
        self.rx_ids = None if rx_ids is None else set(rx_ids)
        self.fd, self.brs, self.rec = fd, brs, record(fd)
        self.error: str | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._proc: subprocess.Popen[bytes] | None = None

    def start(self, proc: subprocess.Popen[bytes]) -> None:
        self._proc = proc
        for fn in (self._bus_to_proc, self._proc_to_bus):
            th = threading.Thread(target=fn, name=f"ehss-bridge-{self.who}-{fn.__name__}",
                                  daemon=True)
            th.start()
            self._threads.append(th)

    def halt(self) -> None:
        """Stop copying bus frames to the child (its output is copied until it ends)."""
        self._stop.set()

    def join(self, timeout: float = 5.0) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=timeout)

    def _bus_to_proc(self) -> None:
        assert self._proc is not None and self._proc.stdin is not None
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(0.05)
                if msg is None or msg.is_error_frame or msg.is_remote_frame:
                    continue
                if (msg.arbitration_id not in self.rx_ids if self.rx_ids is not None
                        else msg.is_extended_id or len(msg.data) > 8):
                    continue
                if self.fd:
                    data = bytes(msg.data)[:64]
                    flags = CANFD_BRS if msg.bitrate_switch else 0
                    self._proc.stdin.write(FD_REC.pack(msg.arbitration_id, len(data), flags,
                                                       data))
                else:
                    data = bytes(msg.data)[:8]
                    self._proc.stdin.write(REC.pack(msg.arbitration_id, len(data), data))
        except (BrokenPipeError, ValueError, OSError) as e:
            if not self._stop.is_set():
                self.error = f"{self.who} bridge: {e}"

    def _proc_to_bus(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        buf = b""
        out = self._proc.stdout
        size = self.rec.size
        while True:
            chunk = out.read(size * 4) if len(buf) < size else b""
            if not chunk and len(buf) < size:
                break
            buf += chunk
            while len(buf) >= size:
                fid, n, *rest = self.rec.unpack(buf[:size])
                data = rest[-1]
                buf = buf[size:]
                try:
                    self.bus.send(can.Message(arbitration_id=fid, is_extended_id=False,
                                              data=data[:n], is_fd=self.fd,
                                              bitrate_switch=self.fd and self.brs))
                except can.CanError as e:
                    self.error = f"{self.who} bridge: send failed: {e}"
