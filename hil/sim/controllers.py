"""The controller side of the simulated loop: the generated C or its double model.

Both take the quantised sensors (:class:`~ehss.hil.sim.sensors.Counts`) and return valve commands
as fractions of the full opening L:

* ``"fixed"``: the generated fixed-point C (``ehss_loop_step`` / ``ehss_compensate``) through
  cffi (:class:`FixedController`), built once per process and config;
* ``"double"``: the double-precision model (:class:`DoubleController`):
  u = clip(K_p (r - y) + u_ff, +-u_limit), then ``ehss.codegen.model.compensate_pressures``
  when on (each edge with its own parameters: P->A for u >= 0, A->T for u < 0); u_ff is
  ``ehss.codegen.model.feedforward_opening`` of the reference's change since the previous
  step with ``controller.feedforward``, else 0.

After each step both say what limited it and why it was refused, as the C's loop state does
(``flags``: EHSS_FLAG_* of ``ehss_ctrl.h``; ``fault``: EHSS_FAULT_*, 0 none); the double model
takes its fault checks from the golden model (:func:`ehss.codegen.golden.fault_code`), the one
Python statement of the C's.

With ``controller.oil_temp_schedule`` both follow :meth:`Controller.set_oil_temp` (the C through
``ehss_loop_set_oil_temp``, the double model at that temperature exactly).
"""

from __future__ import annotations

from typing import Any, Protocol

from ehss.codegen import golden
from ehss.codegen.build import build_for_config
from ehss.codegen.design import design
from ehss.config import Config, config_sha256
from ehss.config.errors import EhssError
from ehss.codegen.model import (COMPENSATED_EDGES, CompensatorParams, compensate_pressures,
                                compensator_from_config, feedforward_opening)
from ehss.codegen.qformat import Q15_ONE

from .sensors import Counts

KINDS = ("fixed", "double")


class Controller(Protocol):
    """The controller side of the loop; inputs are quantised sensor counts."""

    name: str
    flags: int      # EHSS_FLAG_* of the last step
    fault: int      # EHSS_FAULT_* of the last step (0: none)

    def set_compensator(self, on: bool) -> None: ...

    def set_oil_temp(self, temp_c: float) -> None:
        """The measured oil temperature (degC, e.g. Measurement.temp_c): the compensator
        follows it when the config schedules it (controller.oil_temp_schedule), else nothing."""
        ...

    def step(self, ref_counts: int, c: Counts) -> tuple[float, float]:
        """P loop (+ compensator): returns (demanded u, commanded u'), fractions of L."""
        ...

    def compensate(self, u: float, c: Counts) -> float:
        """The compensator alone (open loop) for demand u; returns u' (u if off)."""
        ...


class DoubleController:
    """The double-precision model of the controller (ehss.codegen.model), on quantised
    sensors."""

    name = "double"

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.cp: tuple[CompensatorParams, ...] = self._edges(None)
        self.on = cfg.controller.compensator
        self.kp = cfg.controller.K_p
        self.ulim = cfg.controller.u_limit
        self.plsb = cfg.sensors.pressure.lsb_pa
        self.xlsb = cfg.sensors.position.lsb_m
        self.design = design(cfg)
        self.flags = 0
        self.fault = 0
        self.ref_prev: int | None = None   # the last good step's reference (feedforward)
        self.p1_high_run = 0               # steps in a row with P_1 above its bound

    def _edges(self, temp_c: float | None) -> tuple[CompensatorParams, ...]:
        return tuple(compensator_from_config(self.cfg, edge=e, temp_c=temp_c)
                     for e in COMPENSATED_EDGES)

    def set_compensator(self, on: bool) -> None:
        self.on = on

    def set_oil_temp(self, temp_c: float) -> None:
        if self.cfg.controller.oil_temp_schedule:
            self.cp = self._edges(temp_c)

    def compensate(self, u: float, c: Counts) -> float:
        if not self.on:
            return u
        edge = self.cp[1] if u < 0 else self.cp[0]   # A->T for u < 0, P->A otherwise
        return float(compensate_pressures(edge, u, c.p1 * self.plsb, c.ps * self.plsb,
                                          c.pr * self.plsb))

    def step(self, ref_counts: int, c: Counts) -> tuple[float, float]:
        d = self.design
        code = int(golden.fault_code(d, [ref_counts], [c.position], [c.p1], [c.ps], [c.pr])[0][0])
        ranged = code in (golden.FAULT_PRESSURE_RANGE, golden.FAULT_POSITION_RANGE)
        high = not ranged and bool(golden.p1_high(d, c.p1, c.ps))
        self.p1_high_run = self.p1_high_run + 1 if high else 0
        self.fault = code if ranged else (golden.FAULT_P1_IMPLAUSIBLE
                                          if self.p1_high_run >= d.plausibility.periods else 0)
        if self.fault:
            self.flags = golden.FLAG_FAULT
            self.ref_prev = None
            return 0.0, 0.0
        raw = self.kp * (ref_counts - c.position) * self.xlsb
        if self.cfg.controller.feedforward and self.ref_prev is not None:
            raw += feedforward_opening(self.cfg, (ref_counts - self.ref_prev) * self.xlsb)
        self.ref_prev = ref_counts
        u = min(max(raw, -self.ulim), self.ulim)
        flags = (golden.FLAG_P_SAT if abs(raw) > self.ulim else 0) | (
            golden.FLAG_P1_HIGH if high else 0)
        u_cmd = self.compensate(u, c)
        if self.on:
            p1, ps, pr = c.p1 * self.plsb, c.ps * self.plsb, c.pr * self.plsb
            edge = self.cp[1] if u < 0 else self.cp[0]
            drop = (p1 - pr) if u < 0 else (ps - p1)
            if drop < edge.delta_min * edge.dp_nominal:
                flags |= golden.FLAG_DP_CLAMPED
            if abs(u_cmd) >= 1.0:
                flags |= golden.FLAG_COMP_SAT
        self.flags = flags
        return u, u_cmd


_FIXED: dict[str, Any] = {}


def _fixed_module(cfg: Config) -> Any:
    """The generated controller for cfg, built once per process (cached by config hash)."""
    key = config_sha256(cfg)
    if key not in _FIXED:
        _FIXED[key] = build_for_config(cfg)
    return _FIXED[key]


class FixedController:
    """The generated fixed-point C (ehss_loop_step / ehss_compensate) through cffi."""

    name = "fixed"

    def __init__(self, cfg: Config) -> None:
        mod = _fixed_module(cfg)
        self.ffi, self.lib = mod.ffi, mod.lib
        self.loop = self.ffi.new("ehss_loop_t *")
        self.lib.ehss_loop_init(self.loop)
        self.on = bool(self.loop.compensator_on)
        self.schedule = cfg.controller.oil_temp_schedule
        self.comp: Any = None   # the set of the last temperature (None: ehss_compensate's)
        self.flags = 0
        self.fault = 0

    def set_compensator(self, on: bool) -> None:
        self.on = on
        self.loop.compensator_on = 1 if on else 0

    def set_oil_temp(self, temp_c: float) -> None:
        if self.schedule:   # 0.1 degC, saturated to int16_t (the C clamps to its table)
            dc = int(min(max(round(temp_c * 10.0), -32768), 32767))
            self.lib.ehss_loop_set_oil_temp(self.loop, dc)
            self.comp = self.lib.ehss_comp_for_temp(dc)

    def compensate(self, u: float, c: Counts) -> float:
        uq = int(min(max(round(u * Q15_ONE), -Q15_ONE), Q15_ONE))
        if not self.on:
            return uq / Q15_ONE
        if self.comp is None:
            return int(self.lib.ehss_compensate(uq, c.p1, c.ps, c.pr)) / Q15_ONE
        return int(self.lib.ehss_compensate_with(self.comp, uq, c.p1, c.ps, c.pr)) / Q15_ONE

    def step(self, ref_counts: int, c: Counts) -> tuple[float, float]:
        out = int(self.lib.ehss_loop_step(self.loop, ref_counts, c.position, c.p1, c.ps, c.pr))
        self.flags, self.fault = int(self.loop.flags), int(self.loop.fault)
        return int(self.loop.u_demand_q15) / Q15_ONE, out / Q15_ONE


def make_controller(cfg: Config, kind: str) -> Controller:
    """The controller of that kind (one of :data:`KINDS`) for cfg."""
    if kind == "double":
        return DoubleController(cfg)
    if kind == "fixed":
        return FixedController(cfg)
    raise EhssError(f"controller: got {kind!r}; allowed: 'fixed', 'double'")
