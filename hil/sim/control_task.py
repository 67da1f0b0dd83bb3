"""The control task's fault handling, as the simulation runs it: what the firmware's task does
around ``ehss_loop_step`` (firmware/core/ehss_task.c; codes and reactions in firmware/README.md,
"Faults"), so that a simulated run meets a fault as the deployed controller does.

Each period, while no fault is latched: a measured P_S below the supply-loss threshold
(``controller.supply_min_pa``, :func:`ehss.codegen.dbc.supply_min_counts`) latches fault 6 and
the loop does not run; else the loop steps, and a fault it reports latches. The first fault
wins. From the period it latches in to the end of the run the command and the demand are 0
and the flags those of the loop's last step with EHSS_FLAG_FAULT added (as the task's
EHSS_Command carries them). Nothing in a run re-arms the latch (a setpoint with Enable = 0
would, and no scenario sends one). The timeouts of the task (codes 4 and 5) are about
frames, which a run without CAN has not.
"""

from __future__ import annotations

from typing import NamedTuple

from typing import Any

from ehss.codegen.dbc import supply_min_counts
from ehss.codegen.golden import (FAULT_P1_IMPLAUSIBLE, FAULT_POSITION_RANGE,
                                 FAULT_PRESSURE_RANGE, FLAG_FAULT)
from ehss.codegen.protocol import FAULT_SENSOR_TIMEOUT, FAULT_SETPOINT_TIMEOUT, FAULT_SUPPLY_LOSS
from ehss.config import Config

from .controllers import Controller
from .sensors import Counts

# the controller's fault codes (EHSS_Status.FaultCode) by the names runs report them with
FAULT_NAMES = {FAULT_PRESSURE_RANGE: "pressure range", FAULT_POSITION_RANGE: "position range",
               FAULT_P1_IMPLAUSIBLE: "P_1 implausible", FAULT_SENSOR_TIMEOUT: "sensor timeout",
               FAULT_SETPOINT_TIMEOUT: "setpoint timeout", FAULT_SUPPLY_LOSS: "supply loss"}


def controller_fault(code: int, period: int) -> dict[str, Any]:
    """A controller fault as a run's summary lists it."""
    return {"node": "controller", "code": code, "name": FAULT_NAMES.get(code, "?"),
            "period": period}


class TaskStep(NamedTuple):
    """One period's outcome: demand and command (fractions of full opening), the loop's flags
    (with EHSS_FLAG_FAULT while a fault is latched) and the latched fault code (0: none)."""

    u_demand: float
    u_cmd: float
    flags: int
    fault: int


class ControlTask:
    """The fault latch around one controller for one run."""

    def __init__(self, cfg: Config, ctrl: Controller) -> None:
        self.ctrl = ctrl
        self.supply_min = supply_min_counts(cfg)
        self.fault = 0
        self.flags = 0      # the flags of the loop's last step
        self.steps = 0      # periods run
        self.since: int | None = None   # the period (from 0) the fault latched in

    def faults(self) -> list[dict[str, Any]]:
        """The latched fault as the run's summary lists it (empty: none)."""
        return [] if self.since is None else [controller_fault(self.fault, self.since)]

    def step(self, ref_counts: int, c: Counts) -> TaskStep:
        """One period: the loop on these inputs unless a fault is latched."""
        self.steps += 1
        if not self.fault and c.ps < self.supply_min:
            self._latch(FAULT_SUPPLY_LOSS)
        if self.fault:
            return TaskStep(0.0, 0.0, self.flags | FLAG_FAULT, self.fault)
        u, u_cmd = self.ctrl.step(ref_counts, c)
        self.flags = self.ctrl.flags
        if self.ctrl.fault:
            self._latch(self.ctrl.fault)
            return TaskStep(0.0, 0.0, self.flags | FLAG_FAULT, self.fault)
        return TaskStep(u, u_cmd, self.flags, 0)

    def _latch(self, code: int) -> None:
        self.fault, self.since = code, self.steps - 1
