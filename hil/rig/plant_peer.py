"""The plant as a peer of a CAN run: a thread of the host, a process of its own, or the native
plant executable.

The Python plant (``plant="python"``; :func:`plant_node`: the EHSS_* frames'
:class:`~ehss.hil.rig.plant_on_bus.PlantNode`, or with ``can.profile = "cia408"`` the PDOs'
:class:`~ehss.hil.rig.pdo_plant.PdoPlant`): on python-can's ``virtual`` bus every party must share
the host's process, so :class:`PlantPeer` runs the :class:`~ehss.hil.rig.plant_on_bus.PlantNode` in
a thread; on the other buses it starts this module as a process::

    python -m ehss.hil.rig.plant_peer --spec SPEC.json --result RESULT.json

The host writes SPEC (:func:`spec_dict`: config, scenario, bus, mode, steps); the process
prints ``ready`` on stdout once its bus is open and writes its counters to RESULT (also after
a lost peer: exit status 3; and on SIGTERM or SIGINT, which end the run at once: exit status
5, ``"terminated": true``). The spec's ``inject`` list (:class:`~ehss.hil.native.plant_faults.
Injection` as ``{"kind", "period"}``) names the faults the plant injects.

The native plant (``plant="native"``, :class:`ehss.hil.rig.native_plant_peer.NativePlant`): the C
executable, on every bus (bridged through stdin/stdout where the bus is not SocketCAN).

Whichever it is, the host sees the same :class:`PlantPeer` interface and the same counters.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from collections.abc import Sequence
from typing import Any, Callable

from ehss.config import Config, from_dict, source_dir, to_dict, with_source_dir
from ehss.config.errors import EhssError

from .can_bus import BusSpec, parse_bus
from .native_plant_peer import NativePlant
from ..native.plant_faults import Injection, check_for, from_spec, to_spec
from .pdo_plant import PdoPlant
from .plant_on_bus import PlantNode
from ..sim.scenarios import Scenario

PLANTS = ("python", "native")


def plant_node(cfg: Config, sc: Scenario, bus: BusSpec, *, peer_timeout_s: float,
               inject: Sequence[Injection] = ()) -> PlantNode | PdoPlant:
    """The Python plant of the config's CAN profile: EHSS_* frames or the CANopen PDOs."""
    cls = PdoPlant if cfg.can.profile == "cia408" else PlantNode
    return cls(cfg, sc, bus, peer_timeout_s=peer_timeout_s, inject=inject)


def spec_dict(cfg: Config, sc: Scenario, bus: BusSpec, mode: str, steps: int,
              duration_s: float, peer_timeout_s: float,
              inject: Sequence[Injection] = ()) -> dict[str, Any]:
    """The run spec the host hands the plant process (JSON-ready)."""
    return {"config": to_dict(cfg), "config_dir": source_dir(cfg),
            "scenario": dataclasses.asdict(sc), "bus": str(bus),
            "mode": mode, "steps": steps, "duration_s": duration_s,
            "peer_timeout_s": peer_timeout_s, "inject": to_spec(inject)}


class PlantPeer:
    """The host's handle on the plant: a thread (virtual bus) or a process (other buses) for
    the Python plant; the native plant's executable (:class:`NativePlant`, any bus)."""

    def __init__(self, cfg: Config, sc: Scenario, bus: BusSpec, mode: str, steps: int,
                 duration_s: float, peer_timeout_s: float, workdir: Path, *,
                 plant: str = "python", cpu: int | None = None,
                 host_idle: Callable[[], bool] | None = None,
                 inject: Sequence[Injection] = ()) -> None:
        if plant not in PLANTS:
            raise EhssError(f"--plant: got {plant!r}; allowed: {', '.join(PLANTS)}")
        if cpu is not None and plant != "native":
            raise EhssError(f"--plant-cpu: got {cpu!r} with --plant {plant}; allowed: only "
                            "with --plant native")
        self.kind = plant
        inject = tuple(inject)
        check_for(cfg, inject)
        self.host_idle = host_idle
        self.native: NativePlant | None = None
        self.process = not bus.in_process
        self.proc: subprocess.Popen[str] | None = None
        if plant == "native":
            self.native = NativePlant(cfg, sc, bus, mode, steps, duration_s, peer_timeout_s,
                                      workdir, cpu=cpu, inject=inject)
        elif self.process:
            spec = workdir / "plant-spec.json"
            spec.write_text(json.dumps(spec_dict(cfg, sc, bus, mode, steps, duration_s,
                                                 peer_timeout_s, inject)))
            self.result_path = workdir / "plant-result.json"
            self.result_path.unlink(missing_ok=True)
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "ehss.hil.rig.plant_peer", "--spec", str(spec), "--result",
                 str(self.result_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                text=True)
            assert self.proc.stdout is not None
            line = self.proc.stdout.readline().strip()
            if line != "ready":
                err = self.proc.stderr.read() if self.proc.stderr else ""
                self.proc.wait()
                raise EhssError(f"plant process did not start: {err.strip() or line}")
        else:
            self.node = plant_node(cfg, sc, bus, peer_timeout_s=peer_timeout_s, inject=inject)
            self.thread = threading.Thread(
                target=self.node.run, args=(mode, steps, duration_s), name="ehss-plant",
                daemon=True)
            self.thread.start()

    def alive(self) -> str | None:
        """None while the plant runs, else why it stopped."""
        if self.native is not None:
            return self.native.alive()
        if self.process:
            assert self.proc is not None
            if self.proc.poll() is not None:
                return f"plant process exited with status {self.proc.returncode}"
            return None
        if self.node.error:
            return self.node.error
        if not self.thread.is_alive():
            return "plant thread ended"
        return None

    def finish(self, timeout: float) -> dict[str, Any]:
        """Wait (at most ``timeout`` s, then stop it) for the plant's end; its counters."""
        if self.native is not None:
            return self.native.finish(timeout)
        if self.process:
            assert self.proc is not None
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.terminate()
                self.proc.wait(timeout=5.0)
            if self.result_path.exists():
                return dict(json.loads(self.result_path.read_text()))
            err = self.proc.stderr.read() if self.proc.stderr else ""
            return {"error": f"plant process left no result: {err.strip()}"}
        self.thread.join(timeout=timeout)
        if self.thread.is_alive():
            self.node.stop_event.set()
            self.thread.join(timeout=5.0)
        res = self.node.result()
        self.node.close()
        return res

    def done_ok(self) -> bool:
        """The plant finished its run without an error. The native plant ends on the wall
        clock however far behind the host is (an emulated VM), so with ``host_idle`` given it
        counts as finished only once the host's last receive came back empty too: the host
        has read every frame of the run before it stops."""
        if self.native is not None:
            return self.native.done_ok() and (self.host_idle is None or self.host_idle())
        if self.process:
            assert self.proc is not None
            return self.proc.poll() == 0
        return not self.thread.is_alive() and not self.node.error

    def kill(self) -> None:
        if self.native is not None:
            self.native.kill()
        elif self.process and self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
        elif not self.process:
            self.node.terminate("killed by the host")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ehss.hil.rig.plant_peer", description=__doc__)
    ap.add_argument("--spec", required=True, help="run spec JSON written by the host")
    ap.add_argument("--result", required=True, help="where to write the counters (JSON)")
    a = ap.parse_args(argv)
    with open(a.spec) as fh:
        spec = json.load(fh)
    cfg = with_source_dir(from_dict(spec["config"]), spec["config_dir"])
    scd = spec["scenario"]
    sc_kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in scd.items()}
    sc = Scenario(**sc_kw)
    try:
        node = plant_node(cfg, sc, parse_bus(spec["bus"]),
                          peer_timeout_s=spec["peer_timeout_s"],
                          inject=from_spec(spec.get("inject", ())))
    except EhssError as e:
        print(f"plant: {e}", file=sys.stderr)
        return 2
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: node.terminate(
            f"by {signal.Signals(signum).name}"))
    print("ready", flush=True)
    try:
        node.run(spec["mode"], int(spec["steps"]), float(spec["duration_s"]))
    finally:
        res = node.result()
        node.close()
        with open(a.result + ".tmp", "w") as fh:
            json.dump(res, fh)
        os.replace(a.result + ".tmp", a.result)
    if node.error:
        print(node.error, file=sys.stderr)
        return 5 if node.terminated else 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
