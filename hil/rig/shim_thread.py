"""A generated-C node hosted on a thread of this process: the life cycle both Python-hosted
controller nodes share (the ehss profile's task, :class:`ehss.hil.rig.controller_nodes.PythonNode`,
and the CANopen device, :class:`ehss.hil.rig.canopen_node.CanopenPythonNode`).

The C runs in a cffi module over the in-memory port (firmware/linux/ehss_port_shim.c): frames
it sends wait in the port's queue until :meth:`ShimThreadNode._flush` puts them on the bus; the
subclass's ``_run`` (the thread's body) feeds it frames and time and keeps a failure, which
ends the thread, for :meth:`ShimThreadNode.alive`, which the host polls.
"""

from __future__ import annotations

import abc
import threading
from typing import Any

from .can_bus import BusSpec, message, open_bus


class ShimThreadNode(abc.ABC):
    """The thread, the bus and the port's transmit queue of a node hosted in Python."""

    kind = "python"
    thread_name = "ehss-node"

    def __init__(self, mod: Any, bus: BusSpec, *, fd: bool = False, brs: bool = False) -> None:
        """``fd``: the frames go out as CAN FD frames (``brs``: with the bit-rate switch)."""
        self.mod = mod
        self.ffi, self.lib = mod.ffi, mod.lib
        self._stop = threading.Event()
        self._err: str | None = None
        self._thread: threading.Thread | None = None
        self._buf = self.ffi.new("uint8_t[64]")     # EHSS_FRAME_DATA_MAX
        self._fd = fd, brs
        self._id = self.ffi.new("uint32_t *")
        self._len = self.ffi.new("uint8_t *")
        self.bus = open_bus(bus)

    @abc.abstractmethod
    def _run(self) -> None:
        """The thread's body: until ``_stop``, frames and time into the C; a failure is kept
        in ``_err`` (the thread then ends)."""

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name=self.thread_name,
                                        daemon=True)
        self._thread.start()

    def _flush(self) -> None:
        """Every frame the C queued, onto the bus."""
        lib = self.lib
        while lib.ehss_shim_pop_tx(self._id, self._len, self._buf):
            n = int(self._len[0])
            self.bus.send(message(int(self._id[0]), bytes(self.ffi.buffer(self._buf, n)),
                                  *self._fd))

    def alive(self) -> str | None:
        """None while running, else why it stopped."""
        if self._err:
            return self._err
        if self._thread is not None and not self._thread.is_alive():
            return f"{self.thread_name} thread ended"
        return None

    def _halt(self) -> None:
        """End the thread and close the bus (the subclass's ``stop`` then reads the C's
        counters)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.bus.shutdown()
