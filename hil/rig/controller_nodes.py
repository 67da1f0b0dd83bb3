"""The two controller nodes: the same generated C and the same task, two hosts for it.

``python``: the generated controller (ehss_ctrl.c), the generated pack/unpack (ehss_can.c), the
portable task (firmware/core/ehss_task.c) and an in-memory port (firmware/linux/ehss_port_shim.c)
built into one cffi module; a thread moves frames between a python-can bus and the port's
queues and calls ``ehss_task_poll``/``ehss_task_tick``.

``native``: the same C plus the Linux port (firmware/linux) linked into an executable with the
strict flags; it opens a raw AF_CAN socket itself on ``socketcan:``, and elsewhere speaks
struct can_frame records (CAN FD: struct canfd_frame) on stdin/stdout, bridged to the bus by
:class:`~ehss.hil.rig.stdio_bridge.StdioBridge` (which the native plant,
:mod:`ehss.hil.rig.native_plant_peer`, uses too: the two programs share the C transport and the
real-time set-up, :func:`ehss.firmware.sources.linux_sources`). Free-running (not lockstep) it
locks its memory and asks for SCHED_FIFO priority 40, below the native plant's 50
(``--no-rt``: neither); ``cpu`` pins it, as ``--plant-cpu`` pins the plant.

Both report the task's counters in :meth:`Node.stop` (a dict: steps, rx_ok, rx_rejected, ...).
With ``can.profile = "cia408"`` both host the CANopen device instead (:func:`make_node`).
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path
from typing import Any


from ehss.codegen.build import STRICT_FLAGS, Flavor, build, build_executable
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec
from ehss.firmware.sources import LINUX, linux_sources, task_sources

from .can_bus import BusSpec, open_bus
from .canopen_node import CanopenPythonNode, build_canopen_native_node
from .node_base import Node
from .shim_thread import ShimThreadNode
from .stdio_bridge import StdioBridge

NODES = ("python", "native")


def build_python_node(gen: Path, flavor: Flavor = Flavor()) -> Any:
    """The cffi module hosting the task with the in-memory port."""
    src, hdr = task_sources(gen)
    return build([*src, LINUX / "ehss_port_shim.c"],
                 [*hdr, LINUX / "ehss_port_shim.h"], flavor)


def build_native_node(gen: Path, cc: str = "gcc") -> Path:
    """The native node executable (cached by a hash of its sources and flags)."""
    src, hdr = task_sources(gen)
    lsrc, lhdr = linux_sources()
    src += [*lsrc, LINUX / "ehss_port_linux.c", LINUX / "main.c"]
    hdr += [*lhdr, LINUX / "ehss_port_linux.h"]
    return build_executable("ehss-node", src, hdr, [*STRICT_FLAGS, "-O2"], cc=cc)


class PythonNode(ShimThreadNode, Node):
    kind = "python"
    thread_name = "python node"

    def __init__(self, cfg: Config, gen: Path, bus: BusSpec, *, compensator: bool,
                 lockstep: bool) -> None:
        super().__init__(build_python_node(gen), bus, fd=cfg.can.fd,
                         brs=cfg.can.fd and cfg.can.data_bitrate != 0)
        self.cfg, self.spec, self.lockstep = cfg, bus, lockstep
        self.task = self.ffi.new("ehss_task_t *")
        self.lib.ehss_shim_reset()
        self.lib.ehss_task_init(self.task, 1 if compensator else 0)
        self.task.lockstep = 1 if lockstep else 0

    def _run(self) -> None:
        lib, ffi = self.lib, self.ffi
        T = self.cfg.controller.sample_period_s
        t0 = time.perf_counter()
        next_tick = t0 + T
        try:
            while not self._stop.is_set():
                now = time.perf_counter()
                timeout = 0.05 if self.lockstep else max(0.0, next_tick - now)
                msg = self.bus.recv(timeout)
                now = time.perf_counter()
                lib.ehss_shim_set_micros(int((now - t0) * 1e6) & 0xFFFFFFFF)
                if msg is not None and not msg.is_error_frame and not msg.is_remote_frame:
                    data = bytes(msg.data)[:64]
                    if lib.ehss_shim_push_rx(msg.arbitration_id, len(data),
                                             ffi.from_buffer("uint8_t[]", data.ljust(64, b"\0"))):
                        self.task.rx_errors += 1
                    lib.ehss_task_poll(self.task)
                    self._flush()
                if not self.lockstep:  # in lockstep the task counts the host's setpoints
                    while now >= next_tick:
                        lib.ehss_task_tick(self.task)
                        next_tick += T
                    self._flush()
        except Exception as e:  # a bus failure ends the node; the host reports it
            self._err = f"python node: {type(e).__name__}: {e}"

    def stop(self) -> dict[str, Any]:
        self._halt()
        t = self.task
        return {k: int(getattr(t, k)) for k in (
            "steps", "rx_ok", "rx_rejected", "rx_lost", "rx_unpaired", "rx_ignored", "tx_ok",
            "tx_failed", "rx_errors", "exec_us_max")} | {"fault": int(t.fault)}


class NativeNode(Node):
    kind = "native"

    def __init__(self, cfg: Config, gen: Path, bus: BusSpec, *, compensator: bool,
                 lockstep: bool, idle_timeout_s: float = 0.0, cpu: int | None = None,
                 rt: bool = True) -> None:
        self.cfg, self.spec = cfg, bus
        canopen = cfg.can.profile == "cia408"     # the CANopen device: SYNC is its lockstep
        self.exe = build_canopen_native_node(gen) if canopen else build_native_node(gen)
        self.cmd = [str(self.exe)]
        self.cmd += (["--can", bus.channel] if bus.interface == "socketcan" else ["--stdio"])
        self.cmd += ["--compensator", "on" if compensator else "off"]
        if lockstep and not canopen:
            self.cmd.append("--lockstep")
        if idle_timeout_s > 0:
            self.cmd += ["--idle-timeout-ms", str(int(idle_timeout_s * 1000))]
        if cpu is not None:
            self.cmd += ["--cpu", str(cpu)]
        if not rt:
            self.cmd.append("--no-rt")
        self.bridge = bus.interface != "socketcan"
        self.bus = open_bus(bus) if self.bridge else None
        codec = Codec(cfg)
        # the CANopen device takes every identifier (a master may move its PDOs by SDO)
        self.rx_ids = (None if canopen else
                       {codec.id(k) for k in ("sensor", "position", "setpoint")
                        if k in codec.specs})
        self._bridge = (StdioBridge(self.bus, self.rx_ids, "native node", fd=codec.fd,
                                    brs=codec.brs)
                        if self.bus is not None else None)
        self.proc: subprocess.Popen[bytes] | None = None
        self._stderr: list[str] = []
        self._ready = threading.Event()
        self._threads: list[threading.Thread] = []

    def start(self) -> None:
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, bufsize=0)
        self._spawn(self._read_stderr)
        if self._bridge is not None:
            self._bridge.start(self.proc)
        if not self._ready.wait(10.0):
            why = self.alive() or "no ready line within 10 s"
            self.stop()
            raise EhssError(f"native node did not start: {why}")

    def _spawn(self, fn: Any) -> None:
        th = threading.Thread(target=fn, name=f"ehss-native-{fn.__name__}", daemon=True)
        th.start()
        self._threads.append(th)

    def _read_stderr(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for raw in self.proc.stderr:
            line = raw.decode(errors="replace").strip()
            self._stderr.append(line)
            if '"ready"' in line:
                self._ready.set()

    @property
    def _err(self) -> str | None:
        return self._bridge.error if self._bridge is not None else None

    def alive(self) -> str | None:
        if self.proc is not None and self.proc.poll() is None and self._err:
            time.sleep(0.05)      # a broken pipe usually means the process just died
        if self.proc is not None and self.proc.poll() is not None:
            tail = "; ".join(self._stderr[-3:])
            return f"native node exited with status {self.proc.returncode}: {tail}"
        return self._err

    def stop(self) -> dict[str, Any]:
        if self._bridge is not None:
            self._bridge.halt()
        p = self.proc
        if p is not None:
            if p.poll() is None:
                if self.bridge and p.stdin is not None:
                    try:
                        p.stdin.close()   # end of input: the node prints its counters
                    except OSError:
                        pass
                else:
                    p.terminate()
            try:
                p.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for th in self._threads:
            th.join(timeout=5.0)
        if self._bridge is not None:
            self._bridge.join()
        if self.bus is not None:
            self.bus.shutdown()
        stats: dict[str, Any] = {}
        for line in reversed(self._stderr):
            if line.startswith("{") and '"ehss_node"' in line and '"ready"' not in line:
                stats = json.loads(line)
                break
        if not stats:
            raise EhssError("native node: no counters on exit; its stderr: "
                            + " | ".join(self._stderr[-5:]))
        stats["exit_status"] = p.returncode if p is not None else None
        if isinstance(stats.get("rt"), dict) and stats["rt"].get("cpu", -1) < 0:
            stats["rt"]["cpu"] = None
        return stats


def make_node(kind: str, cfg: Config, gen: Path, bus: BusSpec, *, compensator: bool,
              lockstep: bool, cpu: int | None = None) -> Node:
    """The controller node ``kind`` of the config's CAN profile; ``cpu`` pins the native one
    (none: not pinned). With ``can.profile = "cia408"`` the CANopen device
    (:mod:`ehss.hil.rig.canopen_node`, the native one :class:`NativeNode` over
    firmware/linux/main_canopen.c), whose lockstep is its master's SYNC, ``compensator`` the
    value of 0x2102 after boot."""
    if kind == "python":
        if cpu is not None:
            raise EhssError(f"node cpu: got {cpu!r} with the python node; allowed: only with "
                            "the native node")
        if cfg.can.profile == "cia408":
            return CanopenPythonNode(cfg, gen, bus, compensator=compensator)
        return PythonNode(cfg, gen, bus, compensator=compensator, lockstep=lockstep)
    if kind == "native":
        return NativeNode(cfg, gen, bus, compensator=compensator, lockstep=lockstep, cpu=cpu)
    raise EhssError(f"--node: got {kind!r}; allowed: {', '.join(NODES)}")
