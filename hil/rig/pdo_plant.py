"""The plant on a CANopen bus (``can.profile = "cia408"``): :class:`ehss.hil.sim.plant.Plant`
behind the device's sensor RPDOs, reading the valve command from its TPDO.

It plays the axis's sensors, as CiA 404 measuring devices would: the four pressures, the
position actual value and the oil temperature go out in the receive PDOs the config maps them
into (by default RPDO2: P_1, P_2, P_S, P_R in pressure counts; RPDO3: the position in position
counts and the oil temperature in 0.1 degC; docs/canopen.md), quantised exactly as
:func:`ehss.hil.sim.sensors.sense` and :func:`ehss.codegen.dbc.oil_temp_raw` quantise them for
the ehss profile, so both profiles' controllers see the same numbers. Raw frames
(:class:`~ehss.hil.rig.canopen_pdos.PdoLayout`): the plant is no CANopen node of its own.

Lockstep: the plant starts at the master's NMT start of the device and sends the sensor PDOs
of period 0; from then on it waits for the transmit PDO with the valve command (sent by the
device after the master's SYNC), holds that command over one period, and sends the next
period's sensors. The master waits for those before its next SYNC (master, plant, SYNC), so
every period is the same whatever the scheduling. A frame of the command's COB-ID whose length
is not its mapping's is counted and ignored; no command within ``peer_timeout_s`` ends the run
with :class:`~ehss.hil.rig.plant_on_bus.PeerLost`. Lockstep only (a real-time run of the
profile is refused before any peer starts: :mod:`ehss.hil.rig.canopen_run`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from typing import Any, Callable

import can

from ehss.codegen.dbc import OIL_TEMP_MIN_C, OIL_TEMP_PER_C, oil_temp_raw
from ehss.codegen.qformat import Q15_ONE
from ehss.config import Config
from ehss.config.errors import EhssError

from .can_bus import BusSpec, open_bus
from .canopen_pdos import rig_pdos
from .plant_on_bus import PeerLost, percentiles
from ..native.plant_faults import Injection
from ..sim.plant import Plant
from ..sim.scenarios import Scenario
from ..sim.sensors import sense

NMT_START = 0x01


def oil_temp_dc(temp_c: float) -> int:
    """The oil temperature object 0x2101 (0.1 degC) of a temperature: the ehss profile's
    OilTemp (:func:`~ehss.codegen.dbc.oil_temp_raw`, rounded and saturated alike) without its
    offset, the value the ehss node computes from it."""
    return oil_temp_raw(temp_c) + OIL_TEMP_MIN_C * OIL_TEMP_PER_C


class PdoPlant:
    """The plant's side of a CANopen bus (one Bus of its own, used from one thread); the
    interface of :class:`~ehss.hil.rig.plant_on_bus.PlantNode` that
    :class:`~ehss.hil.rig.plant_peer.PlantPeer` runs."""

    def __init__(self, cfg: Config, scenario: Scenario, bus: BusSpec, *,
                 peer_timeout_s: float = 2.0, inject: Sequence[Injection] = ()) -> None:
        if inject:
            raise EhssError(f"--inject: got {inject[0].kind}@{inject[0].period} with can.profile "
                            "= \"cia408\"; allowed: the profile's own kinds (the plant "
                            "injects none; ehss.hil.rig.canopen_faults)")
        self.cfg, self.sc = cfg, scenario
        self.pdos = rig_pdos(cfg)
        self.plant = Plant(cfg, scenario)
        self.T = cfg.controller.sample_period_s
        self.peer_timeout_s = peer_timeout_s
        self.node_id = cfg.can.node_id
        self.bus = open_bus(bus)
        self.sent = 0
        self.steps = 0
        self.accepted = 0
        self.rejected = 0                    # command frames of a wrong length
        self.latency_us: list[float] = []
        self.deadline_misses = 0
        self.stop_event = threading.Event()
        self.error: str | None = None
        self.terminated = False

    def terminate(self, why: str) -> None:
        """Stop the run at once (a signal, the host): the result says ``terminated``."""
        self.terminated = True
        if self.error is None:
            self.error = f"plant: stopped ({why}) at step {self.steps}"
        self.stop_event.set()

    def _wait(self, take: Callable[[Any], bool], what: str) -> bool:
        """Frames until ``take`` accepts one (True); False once stopped; PeerLost after the
        peer timeout."""
        deadline = time.monotonic() + self.peer_timeout_s
        while not self.stop_event.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                raise PeerLost(f"plant: no {what} within {self.peer_timeout_s:g} s at step "
                               f"{self.steps}: peer lost")
            msg = self.bus.recv(min(left, 0.1))
            if msg is not None and not msg.is_error_frame and not msg.is_remote_frame \
                    and take(msg):
                return True
        return False

    def _is_start(self, msg: Any) -> bool:
        d = bytes(msg.data)
        return (msg.arbitration_id == 0 and len(d) == 2 and d[0] == NMT_START
                and d[1] in (0, self.node_id))

    def _send_sensors(self) -> None:
        m = self.plant.measure()
        c = sense(self.cfg, m.p1, m.p2, m.ps, m.pr, m.position)
        values = {"pressure_a": c.p1, "pressure_b": c.p2, "pressure_supply": c.ps,
                  "pressure_tank": c.pr, "position_actual": c.position,
                  "oil_temperature": oil_temp_dc(m.temp_c)}
        for lay in self.pdos.plant:
            self.bus.send(can.Message(arbitration_id=lay.cob_id, data=lay.pack(values),
                                      is_extended_id=False))
            self.sent += 1

    def run(self, mode: str, n_steps: int, duration_s: float) -> None:
        """The run; a failure is kept in ``error``."""
        try:
            if mode != "lockstep":
                raise EhssError(f"--mode: got {mode!r} with can.profile = \"cia408\"; "
                                "allowed: lockstep")
            self.run_lockstep(n_steps)
        except PeerLost as e:
            self.error = str(e)
        except Exception as e:  # noqa: BLE001 (kept for the host, which reports it)
            self.error = f"plant: {type(e).__name__}: {e}"

    def run_lockstep(self, n_steps: int) -> None:
        """NMT start, then n_steps periods: sensors out, command in, advance."""
        if not self._wait(self._is_start, "NMT start of the device"):
            return
        cmd = self.pdos.command
        got: dict[str, int] = {}

        def take_command(msg: Any) -> bool:
            if msg.arbitration_id != cmd.cob_id:
                return False
            vals = cmd.unpack(bytes(msg.data))
            if vals is None:
                self.rejected += 1
                return False
            got.update(vals)
            return True

        for k in range(n_steps):
            ts = time.perf_counter()
            self._send_sensors()
            if not self._wait(take_command, f"TPDO 0x{cmd.cob_id:03X} (valve command)"):
                return
            lat = time.perf_counter() - ts
            self.latency_us.append(lat * 1e6)
            self.deadline_misses += lat > self.T
            self.accepted += 1
            self.steps += 1
            if k < n_steps - 1:
                self.plant.step(got["valve_command"] / Q15_ONE, self.T)

    def result(self) -> dict[str, Any]:
        """The counters (the keys of the ehss profile's plant where it measures the same)."""
        lat = percentiles(self.latency_us)
        return {"plant": "python", "profile": "cia408", "steps": self.steps,
                "frames_sent": self.sent, "commands_accepted": self.accepted,
                "commands_rejected": self.rejected, "deadline_misses": self.deadline_misses,
                "latency_us_p50": lat["p50"], "latency_us_p99": lat["p99"],
                "state": self.plant.state.tolist(), "error": self.error,
                "failsafe_since_period": None, "terminated": self.terminated}

    def close(self) -> None:
        self.bus.shutdown()
