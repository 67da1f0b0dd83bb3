"""The native plant executable as the plant of one CAN run (the ``native`` kind of
:class:`ehss.hil.rig.plant_peer.PlantPeer`): built, given its parameter file, started, watched
and finished.

On ``socketcan:`` the executable opens a raw CAN socket itself; on the other buses it speaks
struct can_frame records on stdin/stdout through :class:`~ehss.hil.rig.stdio_bridge.StdioBridge`,
the native controller node's bridge. Its counters and histograms come back in its result file
(:mod:`ehss.hil.native.result_file`).

With ``can.profile = "cia408"`` the plant is the PDO plant of a CANopen run
(hil/native/plant_canopen.c, :func:`ehss.hil.native.build.build_canopen_plant`): lockstep on
the master's SYNC, the device's sensor PDOs out, its command PDO in
(:mod:`ehss.hil.native.plant_pdos`; docs/canopen.md), with the same counters and result file.
"""

from __future__ import annotations

import json
import subprocess
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehss.codegen.cache import generated_dir
from ehss.codegen.protocol import Codec
from ehss.config import Config
from ehss.config.errors import EhssError

from ..native.build import build_canopen_plant, build_native_plant
from ..native.params_file import params_text
from ..native.plant_faults import Injection, check_for, cli_arg
from ..native.plant_pdos import pdo_layout
from ..native.result_file import result_dict
from ..sim.scenarios import Scenario
from .can_bus import BusSpec, open_bus
from .stdio_bridge import StdioBridge


class NativePlant:
    """The native plant as the plant of one run (the host's side: start, watch, finish)."""

    def __init__(self, cfg: Config, sc: Scenario, bus: BusSpec, mode: str, steps: int,
                 duration_s: float, peer_timeout_s: float, workdir: Path, *,
                 cpu: int | None = None, rt: bool = True,
                 inject: Sequence[Injection] = ()) -> None:
        T = cfg.controller.sample_period_s
        check_for(cfg, inject)
        canopen = cfg.can.profile == "cia408"
        if canopen and (mode != "lockstep" or inject):
            raise EhssError(f"native plant with can.profile = \"cia408\": got mode {mode!r}"
                            f"{' with injected faults' if inject else ''}; allowed: lockstep "
                            "without injections (the PDO plant steps on its master's SYNC)")
        periods = steps if mode == "lockstep" else int(round(duration_s / T))
        self.exe = build_canopen_plant() if canopen else build_native_plant(generated_dir(cfg))
        params = workdir / "plant-params.txt"
        params.write_text(params_text(cfg, sc, mode=mode, periods=periods,
                                      peer_timeout_s=peer_timeout_s))
        self.result_path = workdir / "plant-result.json"
        self.result_path.unlink(missing_ok=True)
        cmd = [str(self.exe), "--params", str(params), "--result", str(self.result_path)]
        socketcan = bus.interface == "socketcan"
        cmd += ["--can", bus.channel] if socketcan else ["--stdio"]
        if cpu is not None:
            cmd += ["--cpu", str(cpu)]
        if not rt:
            cmd.append("--no-rt")
        if inject:
            cmd += ["--inject", cli_arg(inject)]
        self.cmd = cmd
        self.bus = None if socketcan else open_bus(bus)
        if canopen:
            pdos = pdo_layout(cfg)
            rx_ids = {pdos.setpoint_cob, pdos.sync_cob, pdos.command_cob}
            fd = brs = False
        else:
            codec = Codec(cfg)
            rx_ids = {codec.id("command"), codec.id("setpoint")}
            fd, brs = codec.fd, codec.brs
        self.bridge = (StdioBridge(self.bus, rx_ids, "native plant", fd=fd, brs=brs)
                       if self.bus is not None else None)
        self.stderr: list[str] = []
        self._ready = threading.Event()
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE if self.bridge else
                                     subprocess.DEVNULL,
                                     stdout=subprocess.PIPE if self.bridge else
                                     subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, bufsize=0)
        self._err_thread = threading.Thread(target=self._read_stderr, name="ehss-plant-stderr",
                                            daemon=True)
        self._err_thread.start()
        if self.bridge is not None:
            self.bridge.start(self.proc)
        if not self._ready.wait(max(10.0, peer_timeout_s)):
            why = self.alive() or "no ready line within the timeout"
            self.kill()
            self.finish(timeout=5.0)
            raise EhssError(f"native plant did not start: {why}")

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for raw in self.proc.stderr:
            line = raw.decode(errors="replace").strip()
            self.stderr.append(line)
            if '"ready"' in line and '"ehss_plant"' in line:
                self._ready.set()

    def _tail(self) -> str:
        return "; ".join(ln for ln in self.stderr[-3:] if '"ready"' not in ln)

    def alive(self) -> str | None:
        """None while the plant runs, else why it stopped."""
        if self.proc.poll() is not None:
            self._err_thread.join(timeout=1.0)
            return f"native plant exited with status {self.proc.returncode}: {self._tail()}"
        if self.bridge is not None and self.bridge.error:
            return self.bridge.error
        return None

    def done_ok(self) -> bool:
        return self.proc.poll() == 0

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()

    def finish(self, timeout: float) -> dict[str, Any]:
        """Wait (at most ``timeout`` s, then stop it) for the plant's end; its counters."""
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.terminate()           # the plant writes its result and exits
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.bridge is not None:
            self.bridge.halt()
            if self.proc.stdin is not None:
                try:
                    self.proc.stdin.close()
                except OSError:
                    pass
            self.bridge.join()
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None
        self._err_thread.join(timeout=2.0)
        res: dict[str, Any] = {}
        if self.result_path.exists():
            try:
                res = result_dict(json.loads(self.result_path.read_text()))
            except (ValueError, TypeError, AttributeError) as e:
                res = {"error": f"native plant: unreadable result file: {e}"}
        else:
            res = {"error": f"native plant left no result (exit status "
                            f"{self.proc.returncode}): {self._tail()}"}
        if self.proc.returncode not in (0, None) and not res.get("error"):
            res["error"] = (f"native plant exited with status {self.proc.returncode}: "
                            f"{self._tail()}")
        res["stderr"] = [ln for ln in self.stderr if '"ready"' not in ln]
        return res
