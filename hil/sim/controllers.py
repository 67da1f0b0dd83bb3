"""The controller side of the simulated loop: the generated C or its double model.

Both take the quantised sensors (:class:`~ehss.hil.sim.sensors.Counts`) and return valve commands
as fractions of the full opening L:

* ``"fixed"``: the generated fixed-point C (``ehss_loop_step`` / ``ehss_compensate``) through
  cffi (:class:`FixedController`), built once per process and config;
* ``"double"``: the double-precision model (:class:`DoubleController`):
  u = clip(K_p (r - y), +-u_limit), then ``ehss.codegen.model.compensate_pressures`` when on
  (each edge with its own parameters: P->A for u >= 0, A->T for u < 0).

With ``controller.oil_temp_schedule`` both follow :meth:`Controller.set_oil_temp` (the C through
``ehss_loop_set_oil_temp``, the double model at that temperature exactly).
"""

from __future__ import annotations

from typing import Any, Protocol

from ehss.codegen.build import build_for_config
from ehss.config import Config, config_sha256
from ehss.config.errors import EhssError
from ehss.codegen.model import (COMPENSATED_EDGES, CompensatorParams, compensate_pressures,
                                compensator_from_config)
from ehss.codegen.qformat import Q15_ONE

from .sensors import Counts

KINDS = ("fixed", "double")


class Controller(Protocol):
    """The controller side of the loop; inputs are quantised sensor counts."""

    name: str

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
        u = min(max(self.kp * (ref_counts - c.position) * self.xlsb, -self.ulim), self.ulim)
        return u, self.compensate(u, c)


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
        return int(self.loop.u_demand_q15) / Q15_ONE, out / Q15_ONE


def make_controller(cfg: Config, kind: str) -> Controller:
    """The controller of that kind (one of :data:`KINDS`) for cfg."""
    if kind == "double":
        return DoubleController(cfg)
    if kind == "fixed":
        return FixedController(cfg)
    raise EhssError(f"controller: got {kind!r}; allowed: 'fixed', 'double'")
