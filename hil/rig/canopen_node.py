"""The controller as a CANopen device on a bus (``can.profile = "cia408"``), hosted in Python.

:class:`CanopenPythonNode` builds the generated controller and object dictionary with the
CANopen services of firmware/core (:func:`ehss.firmware.sources.canopen_sources`) and the
in-memory port into one cffi module, and runs it on a thread (the life cycle of
:class:`~ehss.hil.rig.shim_thread.ShimThreadNode`): every received frame goes to
``co_node_receive``, the timers (``co_node_process``) run at least every millisecond, and the
frames the device sends go to the bus. The device is the C: NMT, SDO, PDOs, SYNC, EMCY and the
CiA 408 state machine all run there, so a master on the bus talks to exactly what a Cortex-M
image or the native node runs (the ``canopen`` package's own LocalNode, which does not link
PDOs to its dictionary, is not used).

The native node of the profile is :func:`build_canopen_native_node`'s executable
(firmware/linux/main_canopen.c), hosted like the ehss profile's by
:class:`ehss.hil.rig.controller_nodes.NativeNode`; ``compensator`` (both) is the value of 0x2102
after boot, None: the config's.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

from ehss.codegen.build import STRICT_FLAGS, Flavor, build, build_executable
from ehss.config import Config
from ehss.firmware.sources import LINUX, canopen_sources, linux_sources

from .can_bus import BusSpec
from .node_base import Node
from .shim_thread import ShimThreadNode

PROCESS_EVERY_S = 0.001


def build_canopen_python_node(gen: Path, flavor: Flavor = Flavor()) -> Any:
    """The cffi module of the CANopen device over the in-memory port."""
    src, hdr = canopen_sources(gen)
    return build([*src, LINUX / "ehss_port_shim.c"],
                 [*hdr, LINUX / "ehss_port_shim.h", LINUX / "co_node_shim.h"], flavor)


def build_canopen_native_node(gen: Path, cc: str = "gcc") -> Path:
    """The native CANopen node executable (firmware/linux/main_canopen.c over its Linux port,
    ehss_port_canopen.c; cached by a hash of its sources and flags): the native node of the
    cia408 profile."""
    src, hdr = canopen_sources(gen)
    lsrc, lhdr = linux_sources()
    src += [*lsrc, LINUX / "ehss_port_canopen.c", LINUX / "main_canopen.c"]
    hdr += [*lhdr, LINUX / "ehss_port_canopen.h"]
    return build_executable("ehss-canopen-node", src, hdr, [*STRICT_FLAGS, "-O2"], cc=cc)


class CanopenPythonNode(ShimThreadNode, Node):
    """The CANopen device on a python-can bus, on a thread of this process."""

    thread_name = "python CANopen node"

    def __init__(self, cfg: Config, gen: Path, bus: BusSpec, *,
                 compensator: bool | None = None) -> None:
        super().__init__(build_canopen_python_node(gen), bus)
        self.cfg, self.compensator = cfg, compensator
        self.node = self.ffi.new("co_node_t *")
        self._frame = self.ffi.new("ehss_frame_t *")
        self._t0 = time.perf_counter()
        self._lock = threading.Lock()

    def now_us(self) -> int:
        return int((time.perf_counter() - self._t0) * 1e6) & 0xFFFFFFFF

    def start(self) -> None:
        with self._lock:
            self.lib.ehss_shim_reset()
            self.lib.co_node_init(self.node, self.now_us())
            if self.compensator is not None:        # 0x2102 after boot (native: --compensator)
                self.node.od.compensator_on = 1 if self.compensator else 0
            self._flush()
        super().start()

    def _run(self) -> None:
        lib, f = self.lib, self._frame
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(PROCESS_EVERY_S)
                with self._lock:
                    now = self.now_us()
                    if (msg is not None and not msg.is_error_frame and not msg.is_remote_frame
                            and not msg.is_extended_id and len(msg.data) <= 8):
                        f.id = msg.arbitration_id
                        f.len = len(msg.data)
                        for i, b in enumerate(bytes(msg.data)):
                            f.data[i] = b
                        lib.co_node_receive(self.node, f, now)
                    lib.co_node_process(self.node, now)
                    self._flush()
        except Exception as e:  # a bus failure ends the node; whoever runs it reports it
            self._err = f"python CANopen node: {type(e).__name__}: {e}"

    def stop(self) -> dict[str, Any]:
        self._halt()
        n = self.node
        return {"tx_ok": int(n.tx_ok), "tx_failed": int(n.tx_failed),
                "rx_frames": int(n.rx_frames), "rx_ignored": int(n.rx_ignored),
                "emcy_sent": int(n.emcy_sent), "steps": int(n.app.steps),
                "fault": int(n.app.fault), "state": int(n.app.state),
                "nmt_state": int(self.lib.co_node_nmt_state(n))}
