"""The simulated bench of the paper (Fig. 1): a servo valve driving an asymmetric cylinder
against a relief-valve load cylinder, Merritt style, integrated at a fixed step. Its valve need
not be the compensator's model: each metering edge has its own orifice law and parameters
(docs/plant.md).

Stepping API (used by :mod:`ehss.hil.sim.loop_stepped` and by the CAN plant,
:mod:`ehss.hil.rig.plant_on_bus`)::

    plant = Plant(cfg, scenario)          # scenario: ehss.hil.sim.scenarios.Scenario or None
    plant.step(u_cmd, dt)                 # hold the valve command u_cmd (fraction of L, -1..1)
                                          # for dt seconds (ceil(dt/step_s) RK4 steps)
    s = plant.measure()                   # Measurement(p1, p2, ps, pr [Pa], position [m], ...)
    plant.set_load(relief_extend_pa=..., relief_retract_pa=..., force_n=...)
    plant.reset(y=..., v=..., p1=..., p2=...)

``Plant.t`` is the simulated time, ``Plant.state`` the raw state vector (layout ``STATE``).
The inner loop runs in C (``hil/sim/plant_core.c`` through cffi, ``cfg.plant.backend = "c"``) or in
numpy (``"numpy"``, the reference: :func:`derivatives` and :func:`rk4_step`); tests hold them
equal.

Equations (SI units, pressures in the config's scale: P_R = 0 is the tank, and 0 is also the
cavitation floor, so no pressure ever goes below 0):

Spool, a second-order lag of the command (frequency f_v, damping zeta_v)::

    x_v'' = w_v^2 (u_cmd L - x_v) - 2 zeta_v w_v x_v',    w_v = 2 pi f_v,
    s = clip(x_v / L, -1, 1)

Four metering edges e = PA, AT, PB, BT (``ehss.codegen.model.plant_edges``: law, C_dt, R_c,
p_cr, underlap U_e, leakage K_e of each; w, L, rho of the plant, ``plant_orifice``). An edge
opens with sigma_e s, sigma = +1 for PA and BT, -1 for AT and PB, by
``ehss.codegen.model.edge_opening``: sharp edges (``plant.underlap_edges = "sharp"``) add U to
the opening at every spool position; real edges are rounded and the clearance flow fades as the
edge opens, so the default ``"rounded"`` edge is the hyperbola asymptotic to the critical-centre
opening max(s, 0), open by U/2 at null (flow gain doubled there, the effect gone beyond |s| of a
few U, as the paper's Fig. 6 shows); an overlap (U < 0) opens once sigma s passes |U|::

    rounded, U >= 0:  x_e = (sqrt(s^2 + U_e^2) + sigma_e s) L / 2
    sharp or U < 0:   x_e = max(sigma_e s + U_e, 0) L

Each edge's flow under its drop dp (signed with dp) by its law, plus its laminar leakage::

    paper:  Q = 8 (C_dt w x)^2 |dp| / rho / (b + sqrt(b^2 + 32 (C_dt w x)^2 |dp| / rho)),
            b = R_c (w + x) nu                               (orifice_flow, docs/math.md)
    pcr:    Q = C_dt w x sqrt(2 / rho) dp / (dp^2 + p_cr^2)^(1/4)     (orifice_flow_pcr)
    table:  Q = the measured flow map at (s, dp), bilinear (ehss.hil.sim.flow_table)
    Q_e(s, dp) = Q + K_e dp

    Q_A = Q_PA(s, P_S - P_1) - Q_AT(s, P_1 - P_R) - C_l (P_1 - P_2)
    Q_B = Q_PB(s, P_S - P_2) - Q_BT(s, P_2 - P_R) + C_l (P_1 - P_2)

Oil: the viscosity nu is ``ehss.codegen.oil.nu_at(oil, T)`` (``plant.nu_m2_s`` overrides it)
at the oil temperature T, a state that follows the scenario's profile (``oil_temp_start_c`` to
``oil_temp_end_c``, linear over the run, then held; without one, ``oil.temperature_c``)::

    T' = (T_end - T_start) / t_run   until T reaches T_end

nu is updated from T once per ``Plant.step`` (a control period in every loop), in C and numpy
alike; with a fixed viscosity law it is a constant.

Chambers: the state is the oil each chamber holds, as a volume at zero pressure (m_1, m_2),
so that conservation is exact and cavitation needs no special case. With the constant bulk
modulus beta (dp = beta dV/V), a chamber of geometric volume V holding m is at::

    V_1 = V_h + A_1 y,   V_2 = V_h + A_2 (stroke - y),    m_i' = Q_i
    P_i = beta ln(m_i / V_i)  if m_i > V_i, else 0 (the chamber cavitates, oil short of V_i)

which gives the Merritt equation P_i' = beta / V_i (Q_i - V_i') to first order in P/beta.
Supply pressure is constant (``plant.supply_pa`` or ``supply.P_S``).

Load: the paper's load cylinder, rod to rod with the driving one. Driving out (y' > 0) pushes
oil out of its chamber L1 (area A_L1, its piston side), driving in empties L2 (annulus A_L2);
each chamber flows out through a relief valve set by the scenario and refills through a check
valve from a charge pressure P_c::

    V_L1 = V_Lh + A_L1 (stroke - y),   V_L2 = V_Lh + A_L2 y,   P_Lk = beta ln(m_Lk / V_Lk)^+
    m_Lk' = K_ck max(P_c - P_Lk, 0) - K_rv max(P_Lk - P_set,k, 0)

Piston and load, one moving mass M with viscous and tanh-smoothed Coulomb friction, and an
optional force F_ext from the scenario (positive opposes extension)::

    M y'' = A_1 P_1 - A_2 P_2 - (A_L1 P_L1 - A_L2 P_L2) - F_ext - b y' - F_c tanh(y' / v_c)

End stops at 0 and the stroke are inelastic: after each step the position is clamped and a
velocity into the stop is zeroed. Two more states integrate the net flows into the chambers
(q_A = int Q_A dt, q_B) for the volume-balance check.

Integrator: classical RK4 at a fixed step (``plant.step_s``); the valve command is held over the
control period (zero-order hold).
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ehss.config import PLANT_EDGES, Config
from ehss.config.errors import EhssError
from ehss.codegen.model import (Orifice, edge_opening, orifice_flow, orifice_flow_pcr,
                                plant_edges, plant_orifice)
from ehss.codegen.oil import nu_at, viscosity_points, walther_constants
from ehss.config.resources import package_dir

from .flow_table import EdgeGrid, load_grids
from .plant_layout import EDGE_FIELDS, LAWS, PARAMS, SCALARS, STATE
from .scenarios import Scenario

Array = NDArray[np.float64]

# State vector indices (the layout: plant_layout.STATE)
XV, VV, Y, V, M1, M2, ML1, ML2, QA, QB, TEMP = range(len(STATE))
NSTATE = len(STATE)

OPENS_WITH_S = {"pa": 1.0, "at": -1.0, "pb": -1.0, "bt": 1.0}   # sigma_e

_SCALAR_GETTER = operator.attrgetter(*SCALARS)
_EDGE_GETTER = operator.attrgetter(*EDGE_FIELDS)


@dataclass(frozen=True)
class EdgeLaw:
    """One metering edge as the parameter vector holds it (law as its code in LAWS; table_at:
    where its grid starts in the table, for law table)."""

    law: float
    C_dt: float
    R_c: float
    p_cr: float
    underlap: float
    leakage: float
    table_at: float = 0.0


@dataclass
class PlantParams:
    """Every number the plant equations use (SI), derived from the config; ``table`` the packed
    grids of the edges of law table (``grids``), the inner loop's second array."""

    walther_A: float
    walther_B: float
    nu: float
    rho: float
    w: float
    L: float
    nu_walther: float
    lap_sharp: float
    P_S: float
    P_R: float
    wv: float
    zeta: float
    A1: float
    A2: float
    stroke: float
    Vh: float
    beta: float
    M: float
    b: float
    Fc: float
    vc: float
    Cl: float
    AL1: float
    AL2: float
    VLh: float
    Krv: float
    Kck: float
    Pc: float
    edges: dict[str, EdgeLaw]
    grids: dict[str, EdgeGrid] = field(default_factory=dict)
    table: Array = field(default_factory=lambda: np.zeros(0))
    relief_ext: float = 0.0
    relief_ret: float = 0.0
    F_ext: float = 0.0
    temp_rate: float = 0.0
    temp_end: float = 0.0

    @classmethod
    def from_config(cfg_cls, cfg: Config) -> "PlantParams":
        p, cyl, oil = cfg.plant, cfg.cylinder, cfg.oil
        o = plant_orifice(cfg, "pa")
        if p.load_rod_m >= p.load_bore_m > 0.0:
            raise EhssError(f"plant.load_rod_m: got {p.load_rod_m:g} m with a load bore of "
                            f"{p.load_bore_m:g} m; allowed: rod < bore")
        al1 = math.pi / 4.0 * p.load_bore_m ** 2
        al2 = math.pi / 4.0 * (p.load_bore_m ** 2 - p.load_rod_m ** 2) if al1 > 0 else 0.0
        walther = oil.viscosity.law == "walther" and not p.nu
        wa, wb = walther_constants(*viscosity_points(oil)) if walther else (0.0, 0.0)
        grids = load_grids(cfg)
        edges, parts, at = {}, [], 0
        for name, e in plant_edges(cfg).items():
            table_at = 0.0
            if e.law == "table":
                table_at = float(at)
                parts.append(grids[name].packed())
                at += len(parts[-1])
            edges[name] = EdgeLaw(law=float(LAWS.index(e.law)), C_dt=e.C_dt, R_c=e.R_c,
                                  p_cr=e.p_cr, underlap=e.underlap, leakage=e.leakage,
                                  table_at=table_at)
        return cfg_cls(walther_A=wa, walther_B=wb, nu=o.nu, rho=o.rho, w=o.w, L=o.L,
                       nu_walther=float(walther), lap_sharp=float(p.underlap_edges == "sharp"),
                       P_S=p.supply_pa or cfg.supply.P_S,
                       P_R=cfg.supply.P_R, wv=2.0 * math.pi * p.spool_freq_hz,
                       zeta=p.spool_damping, A1=cyl.area_a, A2=cyl.area_b, stroke=cyl.stroke,
                       Vh=p.hose_volume_m3, beta=oil.bulk_modulus, M=p.mass_kg,
                       b=p.viscous_n_s_m, Fc=p.coulomb_n, vc=p.coulomb_velocity_m_s,
                       Cl=p.leakage_m3_s_pa, AL1=al1, AL2=al2, VLh=p.load_hose_volume_m3,
                       Krv=p.relief_gain_m3_s_pa, Kck=p.check_gain_m3_s_pa, Pc=p.load_charge_pa,
                       edges=edges, grids=grids,
                       table=np.concatenate(parts) if parts else np.zeros(0),
                       temp_end=oil.temperature_c)

    def orifice(self, edge: str) -> Orifice:
        """The orifice of one edge of law paper or pcr at the present viscosity."""
        e = self.edges[edge]
        return Orifice(C_dt=e.C_dt, R_c=e.R_c, nu=self.nu, rho=self.rho, w=self.w, L=self.L)

    def vector(self) -> tuple[float, ...]:
        """The parameter vector, layout PARAMS."""
        out: tuple[float, ...] = _SCALAR_GETTER(self)
        for name in PLANT_EDGES:
            out += _EDGE_GETTER(self.edges[name])
        return out

    def volumes(self, y: Any) -> tuple[Any, Any, Any, Any]:
        """Geometric volumes V_1, V_2, V_L1, V_L2 (m^3) at piston position y."""
        return (self.Vh + self.A1 * y, self.Vh + self.A2 * (self.stroke - y),
                self.VLh + self.AL1 * (self.stroke - y), self.VLh + self.AL2 * y)

    def natural_frequency(self, y: float) -> float:
        """Small-signal hydraulic natural frequency (rad/s) at y, valve closed, no load:
        w_h^2 = beta / M (A_1^2 / V_1 + A_2^2 / V_2)."""
        v1, v2, _, _ = self.volumes(y)
        return math.sqrt(self.beta / self.M * (self.A1 ** 2 / v1 + self.A2 ** 2 / v2))


def pressure(m: Any, vol: Any, beta: float) -> Any:
    """Chamber pressure from the oil held (m, volume at zero pressure) and the volume:
    beta ln(m / V), floored at 0 (cavitation)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.maximum(beta * np.log(np.maximum(m, 1e-300) / vol), 0.0)


def oil_for_pressure(p: Any, vol: Any, beta: float) -> Any:
    """Inverse of :func:`pressure` for p >= 0: m = V exp(p / beta)."""
    return vol * np.exp(np.asarray(p, dtype=np.float64) / beta)


def spool_position(pp: PlantParams, xv: Any) -> Array:
    """s = clip(x_v / L, -1, 1)."""
    return np.clip(np.asarray(xv, dtype=np.float64) / pp.L, -1.0, 1.0)


def edge_flow(pp: PlantParams, edge: str, s: Any, dp: Any) -> Array:
    """Signed flow (m^3/s) through one edge at spool position s under the drop dp (Pa): its
    law, plus its laminar leakage."""
    e = pp.edges[edge]
    dp = np.asarray(dp, dtype=np.float64)
    law = LAWS[int(e.law)]
    if law == "table":
        q = pp.grids[edge].flow(s, dp)
    else:
        x = edge_opening(OPENS_WITH_S[edge] * np.asarray(s), e.underlap,
                         bool(pp.lap_sharp)) * pp.L
        o = pp.orifice(edge)
        q = orifice_flow(o, x, dp) if law == "paper" else orifice_flow_pcr(o, e.p_cr, x, dp)
    return q + e.leakage * dp


def valve_flows(pp: PlantParams, xv: Any, p1: Any, p2: Any) -> tuple[Array, Array]:
    """Net flows (m^3/s) into chamber A and chamber B (valve edges and internal leakage)."""
    s = spool_position(pp, xv)
    leak = pp.Cl * (np.asarray(p1) - p2)
    qa = edge_flow(pp, "pa", s, pp.P_S - p1) - edge_flow(pp, "at", s, p1 - pp.P_R) - leak
    qb = edge_flow(pp, "pb", s, pp.P_S - p2) - edge_flow(pp, "bt", s, p2 - pp.P_R) + leak
    return qa, qb


def pressures(pp: PlantParams, x: Array) -> tuple[Array, Array, Array, Array]:
    """P_1, P_2, P_L1, P_L2 (Pa) of state x (shape (NSTATE,) or (NSTATE, n))."""
    v1, v2, vl1, vl2 = pp.volumes(x[Y])
    return (pressure(x[M1], v1, pp.beta), pressure(x[M2], v2, pp.beta),
            pressure(x[ML1], vl1, pp.beta), pressure(x[ML2], vl2, pp.beta))


def derivatives(pp: PlantParams, x: Array, u_cmd: float) -> Array:
    """dx/dt of the plant at the viscosity pp.nu (the numpy reference of
    ``hil/sim/plant_core.c``)."""
    p1, p2, pl1, pl2 = pressures(pp, x)
    qa, qb = valve_flows(pp, x[XV], p1, p2)
    ql1 = (pp.Kck * np.maximum(pp.Pc - pl1, 0.0)
           - pp.Krv * np.maximum(pl1 - pp.relief_ext, 0.0))
    ql2 = (pp.Kck * np.maximum(pp.Pc - pl2, 0.0)
           - pp.Krv * np.maximum(pl2 - pp.relief_ret, 0.0))
    v = x[V]
    force = (pp.A1 * p1 - pp.A2 * p2 - (pp.AL1 * pl1 - pp.AL2 * pl2) - pp.F_ext - pp.b * v
             - pp.Fc * np.tanh(v / pp.vc))
    d = np.empty_like(x)
    d[XV] = x[VV]
    d[VV] = pp.wv * pp.wv * (u_cmd * pp.L - x[XV]) - 2.0 * pp.zeta * pp.wv * x[VV]
    d[Y] = v
    d[V] = force / pp.M
    d[M1] = qa
    d[M2] = qb
    d[ML1] = ql1
    d[ML2] = ql2
    d[QA] = qa
    d[QB] = qb
    d[TEMP] = pp.temp_rate
    return d


def end_stops(pp: PlantParams, x: Array) -> None:
    """Inelastic end stops, in place: clamp y to [0, stroke], zero a velocity into the stop."""
    if x[Y] < 0.0:
        x[Y] = 0.0
        x[V] = max(x[V], 0.0)
    elif x[Y] > pp.stroke:
        x[Y] = pp.stroke
        x[V] = min(x[V], 0.0)


def profile_end(pp: PlantParams, x: Array) -> None:
    """The oil temperature held, in place, once it has reached the profile's end."""
    if (pp.temp_rate > 0.0 and x[TEMP] > pp.temp_end) or (pp.temp_rate < 0.0
                                                          and x[TEMP] < pp.temp_end):
        x[TEMP] = pp.temp_end


def rk4_step(pp: PlantParams, x: Array, u_cmd: float, h: float) -> Array:
    """One classical Runge-Kutta step of size h, then the end stops and the profile's end."""
    k1 = derivatives(pp, x, u_cmd)
    k2 = derivatives(pp, x + 0.5 * h * k1, u_cmd)
    k3 = derivatives(pp, x + 0.5 * h * k2, u_cmd)
    k4 = derivatives(pp, x + h * k3, u_cmd)
    out = x + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    end_stops(pp, out)
    profile_end(pp, out)
    return out


class Measurement(NamedTuple):
    """What the bench's sensors see (unquantised): pressures in Pa, position in m, the oil's
    temperature in degC."""

    p1: float
    p2: float
    ps: float
    pr: float
    position: float
    velocity: float
    temp_c: float


_C_LIB: Any = None


def _c_lib() -> Any:
    """The compiled inner loop (built once per process, cached on disk by ehss.codegen.build)."""
    global _C_LIB
    if _C_LIB is None:
        from ehss.codegen.build import build
        here = package_dir("ehss.hil.sim")
        _C_LIB = build([here / "plant_core.c"], [here / "plant_core.h", here / "plant_layout.h"])
    return _C_LIB


class Plant:
    """One simulated bench; see the module docstring for the API and the equations."""

    def __init__(self, cfg: Config, scenario: Scenario | None = None, *,
                 backend: str | None = None, step_s: float | None = None) -> None:
        self.cfg = cfg
        self.params = PlantParams.from_config(cfg)
        self.backend = backend or cfg.plant.backend
        if self.backend not in ("c", "numpy"):
            raise EhssError(f"plant backend: got {self.backend!r}; allowed: 'c', 'numpy'")
        self.step_s = step_s or cfg.plant.step_s
        self.t = 0.0
        self._lib: Any = None
        self._cvec: tuple[float, ...] = ()
        if self.backend == "c":
            mod = _c_lib()
            self._ffi, self._lib = mod.ffi, mod.lib
            self._cparams = self._ffi.new("double[]", len(PARAMS))
            self._ctable = self._ffi.new("double[]", max(1, len(self.params.table)))
            self._ctable[0:len(self.params.table)] = self.params.table.tolist()
            self._cstate = self._ffi.new("double[]", NSTATE)
            # the state array is a view of the C buffer: no copies per step
            self._x = np.frombuffer(self._ffi.buffer(self._cstate), dtype=np.float64)
        else:
            self._x = np.zeros(NSTATE)
        y0 = self.params.stroke / 2.0
        self.temp_start_c = cfg.oil.temperature_c
        if scenario is not None:
            self.set_load(relief_extend_pa=scenario.relief_extend_pa,
                          relief_retract_pa=scenario.relief_retract_pa,
                          force_n=scenario.force_n)
            y0 = scenario.start_m
            start, end = scenario.oil_temp_profile(cfg.oil.temperature_c)
            self.temp_start_c = start
            self.params.temp_end = end
            run = scenario.run_s
            self.params.temp_rate = (end - start) / run if run > 0.0 else 0.0
        self.reset(y=y0)

    @property
    def state(self) -> Array:
        """The state vector (layout ``STATE``); assigning copies the values in."""
        return self._x

    @state.setter
    def state(self, x: Array) -> None:
        self._x[:] = x

    # -- set-up ---------------------------------------------------------------------------
    def reset(self, *, y: float, v: float = 0.0, p1: float | None = None,
              p2: float | None = None, xv: float = 0.0, t: float = 0.0) -> None:
        """Put the plant at rest-like initial conditions: position y, velocity v, chamber
        pressures (default: half supply), load chambers at the charge pressure, the oil at
        the temperature of the profile at time t."""
        pp = self.params
        half = 0.5 * (pp.P_S + pp.P_R)
        v1, v2, vl1, vl2 = pp.volumes(y)
        x = np.zeros(NSTATE)
        x[XV], x[Y], x[V] = xv, y, v
        x[M1] = oil_for_pressure(half if p1 is None else p1, v1, pp.beta)
        x[M2] = oil_for_pressure(half if p2 is None else p2, v2, pp.beta)
        x[ML1] = oil_for_pressure(pp.Pc, vl1, pp.beta)
        x[ML2] = oil_for_pressure(pp.Pc, vl2, pp.beta)
        x[TEMP] = self.temp_start_c + pp.temp_rate * t
        profile_end(pp, x)
        self.state = x
        self.t = t
        self._viscosity_now()

    def set_load(self, *, relief_extend_pa: float | None = None,
                 relief_retract_pa: float | None = None, force_n: float | None = None) -> None:
        """Relief set pressures of the load cylinder (resisting extension / retraction) and
        the external force (N, positive opposes extension)."""
        if relief_extend_pa is not None:
            self.params.relief_ext = float(relief_extend_pa)
        if relief_retract_pa is not None:
            self.params.relief_ret = float(relief_retract_pa)
        if force_n is not None:
            self.params.F_ext = float(force_n)

    def _viscosity_now(self) -> None:
        """params.nu at the present oil temperature (a Walther law; the C inner loop computes
        the same at the start of each advance, ``ehss_plant_viscosity``)."""
        if self.params.nu_walther:
            self.params.nu = float(nu_at(self.cfg.oil, float(self._x[TEMP])))

    # -- stepping -------------------------------------------------------------------------
    def substeps(self, dt: float) -> int:
        return max(1, math.ceil(dt / self.step_s - 1e-9))

    def step(self, u_cmd: float, dt: float) -> None:
        """Advance dt seconds with the valve command u_cmd (fraction of L) held; the
        viscosity follows the oil temperature from one call to the next."""
        if not dt > 0.0:
            raise EhssError(f"plant step: got dt = {dt!r} s; allowed: dt > 0")
        u = min(max(float(u_cmd), -1.0), 1.0)
        n = self.substeps(dt)
        h = dt / n
        if self._lib is not None:
            vec = self.params.vector()
            if vec != self._cvec:
                self._cparams[0:len(PARAMS)] = vec
                self._cvec = vec
            self._lib.ehss_plant_advance(self._cparams, self._ctable, self._cstate, u, h, n)
        else:
            self._viscosity_now()
            x = self._x.copy()
            for _ in range(n):
                x = rk4_step(self.params, x, u, h)
            self._x[:] = x
        self.t += dt

    def c_arrays(self) -> tuple[Any, Any, Any]:
        """The C inner loop's buffers (params, with the present parameters written in; table;
        state, which :attr:`state` views) for C code that steps this plant itself
        (:mod:`ehss.hil.sim.loop_in_c`); a plant of backend "c" only."""
        if self._lib is None:
            raise EhssError(f"plant backend {self.backend!r} has no C buffers; allowed: 'c'")
        self._cparams[0:len(PARAMS)] = self.params.vector()
        self._cvec = ()
        return self._cparams, self._ctable, self._cstate

    # -- outputs --------------------------------------------------------------------------
    def pressures(self) -> tuple[float, float, float, float]:
        """P_1, P_2, P_L1, P_L2 (Pa); scalar arithmetic, the same formula as :func:`pressure`."""
        pp, x = self.params, self.state.tolist()
        beta, log = pp.beta, math.log
        out = []
        for m, vol in zip((x[M1], x[M2], x[ML1], x[ML2]), pp.volumes(x[Y])):
            out.append(beta * log(m / vol) if m > vol else 0.0)
        return out[0], out[1], out[2], out[3]

    def measure(self) -> Measurement:
        p1, p2, _, _ = self.pressures()
        pp = self.params
        return Measurement(p1=p1, p2=p2, ps=pp.P_S, pr=pp.P_R, position=float(self.state[Y]),
                           velocity=float(self.state[V]), temp_c=float(self.state[TEMP]))

    def flows(self) -> tuple[float, float]:
        """Net flows into chambers A and B (m^3/s) at the present state."""
        p1, p2, _, _ = self.pressures()
        self._viscosity_now()
        qa, qb = valve_flows(self.params, self.state[XV], p1, p2)
        return float(qa), float(qb)
