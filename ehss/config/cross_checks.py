"""The checks across the fields of a config (:func:`check`), run by :func:`ehss.config.from_dict`
after every value passed its own limits: supply above tank, sensor ranges that cover the bench,
CAN periods that match the control period, a SysTick and a CAN bit timing the target can
reach, a stable plant integrator step, a consistent oil viscosity law and temperature
schedule. Each failure is a :class:`~ehss.config.errors.ConfigError` naming the key to change.
"""

from __future__ import annotations

import math

from .canopen import (PDO_DEFAULTS, PDO_FRAME_BITS, PDO_MAP_MAX, PROCESS_BY_NAME,
                      TRANSMISSION_TYPES, transmission_type_ok)
from .errors import ConfigError
from .schema import (OIL_TEMP_STEPS_MAX, PERIODIC_MESSAGES, PLANT_EDGES, STATUS_EVERY_MAX,
                     Config, can_defaults, key, written)


def check(cfg: Config) -> None:
    """Every cross-field check of ``cfg``, in order."""
    _check_oil(cfg)
    _check_pressures(cfg)
    _check_geometry(cfg)
    _check_timing(cfg)
    _check_can(cfg)
    _check_canopen(cfg)
    _check_firmware(cfg)
    _check_plant_step(cfg)


def _check_oil(cfg: Config) -> None:
    oil, vis, c = cfg.oil, cfg.oil.viscosity, cfg.controller
    if vis.law == "fixed":
        if oil.nu == 0.0:
            raise ConfigError("oil.nu_m2_s", "missing; expected the kinematic viscosity "
                              "(m^2/s), or [oil.viscosity] law = \"walther\" with its points")
        given = [n for n in ("iso_vg", "viscosity_index", "nu1_m2_s", "nu2_m2_s")
                 if getattr(vis, n)]
        if given:
            raise ConfigError(f"oil.viscosity.{given[0]}", "given with law = \"fixed\"; "
                              "allowed: only with law = \"walther\"")
    else:
        if oil.nu:
            raise ConfigError("oil.nu_m2_s", f"got {oil.nu:g} m^2/s with oil.viscosity.law = "
                              "\"walther\"; allowed: 0 or left out (the law gives the "
                              "viscosity at oil.temperature_c)")
        grade = bool(vis.iso_vg or vis.viscosity_index)
        points = bool(vis.nu1_m2_s or vis.nu2_m2_s)
        if grade == points:
            raise ConfigError("oil.viscosity", "law walther needs either iso_vg and "
                              "viscosity_index or nu1_m2_s and nu2_m2_s (at t1_c, t2_c); got "
                              + ("both" if grade else "neither"))
        if grade and not (vis.iso_vg and vis.viscosity_index):
            missing = "iso_vg" if not vis.iso_vg else "viscosity_index"
            raise ConfigError(f"oil.viscosity.{missing}", "missing; an ISO VG grade needs "
                              "both iso_vg and viscosity_index")
        if points:
            missing = "nu1_m2_s" if not vis.nu1_m2_s else "nu2_m2_s"
            if not (vis.nu1_m2_s and vis.nu2_m2_s):
                raise ConfigError(f"oil.viscosity.{missing}", "missing; the two-point law "
                                  "needs nu1_m2_s and nu2_m2_s")
            if abs(vis.t1_c - vis.t2_c) < 1.0:
                raise ConfigError("oil.viscosity.t2_c", f"got {vis.t2_c:g} degC with t1_c = "
                                  f"{vis.t1_c:g} degC; allowed: points at least 1 degC apart")
            if (vis.t2_c - vis.t1_c) * (vis.nu2_m2_s - vis.nu1_m2_s) >= 0.0:
                raise ConfigError("oil.viscosity.nu2_m2_s", "the viscosity must fall as the "
                                  "temperature rises; got a point pair that does not")
    if c.oil_temp_schedule:
        if vis.law != "walther":
            raise ConfigError("controller.oil_temp_schedule", "true with oil.viscosity.law = "
                              "\"fixed\"; allowed: only with law = \"walther\" (a fixed "
                              "viscosity has nothing to adapt to)")
        if not c.oil_temp_min_c < c.oil_temp_max_c:
            raise ConfigError("controller.oil_temp_max_c", f"got {c.oil_temp_max_c:g} degC "
                              f"with oil_temp_min_c = {c.oil_temp_min_c:g} degC; allowed: "
                              "above oil_temp_min_c")
        if not c.oil_temp_min_c <= oil.temperature_c <= c.oil_temp_max_c:
            raise ConfigError("oil.temperature_c", f"got {oil.temperature_c:g} degC; allowed: "
                              f"within the schedule, {c.oil_temp_min_c:g} to "
                              f"{c.oil_temp_max_c:g} degC")
        n = (c.oil_temp_max_c - c.oil_temp_min_c) / c.oil_temp_step_c
        if n > OIL_TEMP_STEPS_MAX:
            raise ConfigError("controller.oil_temp_step_c", f"got {c.oil_temp_step_c:g} degC, "
                              f"{n:.0f} steps over the schedule; allowed: at most "
                              f"{OIL_TEMP_STEPS_MAX} steps (a table entry each)")
    laws = {cfg.plant.law} | {getattr(cfg.plant, e).law for e in PLANT_EDGES}
    if "table" in laws and not cfg.plant.flow_table:
        raise ConfigError("plant.flow_table", "missing; the law table needs the flow-test CSV "
                          "it interpolates")


def _check_pressures(cfg: Config) -> None:
    s, p, c = cfg.supply, cfg.sensors.pressure, cfg.controller
    if not s.P_S > s.P_R:
        raise ConfigError(key("supply.P_S"), f"got {s.P_S:g} Pa with {key('supply.P_R')} = "
                          f"{s.P_R:g} Pa; allowed: supply above tank pressure")
    full = p.lsb_pa * p.max_counts
    if full * (1.0 + 1e-9) < s.P_S:
        raise ConfigError("sensors.pressure.max_counts",
                          f"got {p.max_counts} counts x {p.lsb_pa:g} Pa = {full:g} Pa full scale; "
                          f"allowed: full scale >= {key('supply.P_S')} = {s.P_S:g} Pa")
    if c.supply_min_pa and not s.P_R < c.supply_min_pa < s.P_S:
        raise ConfigError("controller.supply_min_pa",
                          f"got {c.supply_min_pa:g} Pa; allowed: 0 (half way from P_R to P_S) or "
                          f"between {key('supply.P_R')} = {s.P_R:g} Pa and {key('supply.P_S')} = "
                          f"{s.P_S:g} Pa")
    dn = (s.P_S - s.P_R) / p.lsb_pa
    if c.delta_min * dn < 1.0:
        raise ConfigError("controller.delta_min",
                          f"got {c.delta_min:g}, which is {c.delta_min * dn:.3g} pressure counts; "
                          f"allowed: at least one count, delta_min >= {1.0 / dn:.3g}")
    if cfg.plant.supply_pa and cfg.plant.supply_pa > full * (1.0 + 1e-9):
        raise ConfigError("plant.supply_pa", f"got {cfg.plant.supply_pa:g} Pa; allowed: at most "
                          f"the pressure sensor's full scale, {full:g} Pa")


def _check_geometry(cfg: Config) -> None:
    cyl, pos, pl = cfg.cylinder, cfg.sensors.position, cfg.plant
    if cyl.rod >= cyl.bore_diameter:
        raise ConfigError(key("cylinder.rod"), f"got {cyl.rod:g} m with a bore of "
                          f"{cyl.bore_diameter:g} m diameter; allowed: rod < bore")
    if pos.lsb_m * pos.max_counts * (1.0 + 1e-9) < cyl.stroke:
        raise ConfigError("sensors.position.max_counts",
                          f"got {pos.max_counts} counts x {pos.lsb_m:g} m = "
                          f"{pos.lsb_m * pos.max_counts:g} m; allowed: range >= "
                          f"{key('cylinder.stroke')} = {cyl.stroke:g} m")
    if pl.load_bore_m > 0.0 and pl.load_rod_m >= pl.load_bore_m:
        raise ConfigError("plant.load_rod_m", f"got {pl.load_rod_m:g} m with a load bore of "
                          f"{pl.load_bore_m:g} m; allowed: rod < bore")


def _check_timing(cfg: Config) -> None:
    T = cfg.controller.sample_period_s
    us = T * 1e6
    if abs(us - round(us)) > 1e-6 * us:
        raise ConfigError("controller.sample_period_s", f"got {T:g} s = {us:.6g} us; allowed: a "
                          "whole number of microseconds (the C and the nodes count in us)")


def _check_can(cfg: Config) -> None:
    T = cfg.controller.sample_period_s
    for n in PERIODIC_MESSAGES:
        per = getattr(cfg.can, n).period_s
        if abs(per - T) > 1e-9 * T:
            raise ConfigError(f"can.{n}.period_s", f"got {per:g} s with controller."
                              f"sample_period_s = {T:g} s; allowed: the control period (the "
                              "frame is sent once per period; leave it out to follow it)")
    st = cfg.can.status.period_s
    k = st / T
    if abs(k - round(k)) > 1e-6 * k or not 1 <= round(k) <= STATUS_EVERY_MAX:
        allowed = (f"a whole multiple of the control period, 1 to {STATUS_EVERY_MAX} of them")
        if written(cfg, "can.status.period_s"):
            raise ConfigError("can.status.period_s", f"got {st:g} s, {k:.6g} control periods "
                              f"of {T:g} s; allowed: {allowed}")
        raise ConfigError("controller.sample_period_s", f"got {T:g} s, and the status frame's "
                          f"period can.status.period_s, not given, is {st:g} s by default: "
                          f"{k:.6g} control periods; allowed: a control period that divides "
                          f"{st:g} s, or can.status.period_s given as {allowed}")
    c, rate = cfg.can, cfg.firmware.can_bitrate
    if c.data_bitrate and not c.fd:
        raise ConfigError("can.data_bitrate", f"got {c.data_bitrate} bit/s with can.fd = false; "
                          "allowed: only with can.fd = true (classic CAN has one bit rate, "
                          "firmware.can_bitrate)")
    if c.data_bitrate and c.data_bitrate < rate:
        raise ConfigError("can.data_bitrate", f"got {c.data_bitrate} bit/s with "
                          f"firmware.can_bitrate = {rate} bit/s; allowed: at least the "
                          "arbitration rate, or 0 for no bit-rate switch")
    if c.fd and c.position != can_defaults(T).position:
        raise ConfigError("can.position", "set with can.fd = true; allowed: only on classic CAN "
                          "(CAN FD sends the position in EHSS_Sensor, can.sensor)")
    names = ("sensor", "setpoint", "command", "status") if c.fd else \
        ("sensor", "position", "setpoint", "command", "status")
    for attr, what in (("id", "identifiers"), ("data_id", "E2E data IDs")):
        seen: dict[int, str] = {}
        for n in names:
            i = getattr(getattr(cfg.can, n), attr)
            if i in seen:
                raise ConfigError(f"can.{n}.{attr}", f"got {i:#x}, already used by "
                                  f"can.{seen[i]}; allowed: distinct {what}")
            seen[i] = n


def pdo_cob_id(cfg: Config, key: str) -> int:
    """The COB-ID of PDO ``key`` (rpdo1, ..., tpdo2) as the device boots: the config's, or the
    pre-defined connection set's base + node ID."""
    base = next(d[4] for d in PDO_DEFAULTS if d[0] == key)
    return getattr(cfg.can.pdo, key).cob_id or base + cfg.can.node_id


def pdo_map(cfg: Config, key: str) -> list[str]:
    """The object names PDO ``key`` maps, in frame order (the config's, or the default)."""
    default = next(d[2] for d in PDO_DEFAULTS if d[0] == key)
    return (getattr(cfg.can.pdo, key).map or default).split()


def _check_canopen(cfg: Config) -> None:
    """The CANopen device's identifiers and PDOs (checked whatever the profile, so that a
    config switched to cia408 is already sound)."""
    c = cfg.can
    if c.fd and c.profile == "cia408":
        raise ConfigError("can.fd", 'true with can.profile = "cia408"; allowed: can.fd = false '
                          "for the CANopen device (CANopen FD, CiA 1301, is not implemented), "
                          'or can.profile = "ehss" on CAN FD')
    if c.master_node_id == c.node_id:
        raise ConfigError("can.master_node_id", f"got {c.master_node_id}, the device's own "
                          "can.node_id; allowed: another node ID (1..127)")
    # (a PDO's COB-ID is in 0x181..0x57F, where no other object of CiA 301 is: only two PDOs
    # can collide)
    seen: dict[int, str] = {}
    for pdo, rx, _, _, _ in PDO_DEFAULTS:
        where = f"can.pdo.{pdo}"
        cob = pdo_cob_id(cfg, pdo)
        if cob in seen:
            raise ConfigError(f"{where}.cob_id", f"got 0x{cob:03X}, already used by "
                              f"can.pdo.{seen[cob]}; allowed: a COB-ID no other PDO uses")
        seen[cob] = pdo
        t = getattr(c.pdo, pdo).transmission_type
        if not transmission_type_ok(t):
            raise ConfigError(f"{where}.transmission_type", f"got {t}; allowed: "
                              f"{TRANSMISSION_TYPES}")
        names = pdo_map(cfg, pdo)
        if len(names) > PDO_MAP_MAX:
            raise ConfigError(f"{where}.map", f"got {len(names)} objects; allowed: at most "
                              f"{PDO_MAP_MAX}")
        bits = 0
        for n in names:
            obj = PROCESS_BY_NAME.get(n)
            if obj is None:
                raise ConfigError(f"{where}.map", f"unknown object {n[:40]!r}; allowed: "
                                  + ", ".join(o for o, v in PROCESS_BY_NAME.items()
                                              if v.rx == rx))
            if obj.rx != rx:
                raise ConfigError(f"{where}.map", f"{n} is an {'output' if rx else 'input'} "
                                  f"of the device; a {'receive' if rx else 'transmit'} PDO "
                                  "maps only " + ("inputs" if rx else "outputs"))
            bits += obj.bits
        if bits > PDO_FRAME_BITS:
            raise ConfigError(f"{where}.map", f"maps {bits} bits; allowed: at most "
                              f"{PDO_FRAME_BITS} (8 data bytes)")


# SysTick (firmware/cortexm/systick.c): a 24-bit reload of at least 2 clocks per period, from
# core_hz / 1000 * period_us in 32 bits. bxCAN (firmware/cortexm/bxcan.c): 8 to 16 time quanta
# per bit and a prescaler of 1 to 1024 that divides the peripheral clock exactly.
SYSTICK_RELOAD_MAX = 1 << 24
BXCAN_QUANTA = range(16, 7, -1)
BXCAN_PRESCALER_MAX = 1024


def bxcan_timing(pclk_hz: int, bitrate: int) -> tuple[int, int] | None:
    """(quanta per bit, prescaler) as firmware/cortexm/bxcan.c picks them, or None."""
    for ntq in BXCAN_QUANTA:
        per_bit = bitrate * ntq
        if per_bit < (1 << 32) and pclk_hz % per_bit == 0:
            brp = pclk_hz // per_bit
            if 1 <= brp <= BXCAN_PRESCALER_MAX:
                return ntq, brp
    return None


def _check_firmware(cfg: Config) -> None:
    fw = cfg.firmware
    if fw.stack_bytes % 8:
        raise ConfigError("firmware.stack_bytes", f"got {fw.stack_bytes}; allowed: a multiple of 8")
    for name in ("flash_origin", "ram_origin"):
        if getattr(fw, name) % 4:
            raise ConfigError(f"firmware.{name}", f"got {getattr(fw, name):#x}; allowed: "
                              "word-aligned addresses")
    us = cfg.controller.sample_period_us
    khz = fw.core_hz // 1000
    clocks = khz * us // 1000
    if khz * us > 0xFFFFFFFF or not 2 <= clocks <= SYSTICK_RELOAD_MAX:
        raise ConfigError("firmware.core_hz", f"got {fw.core_hz} Hz, {clocks} clocks per "
                          f"control period of {us} us; allowed: 2 to {SYSTICK_RELOAD_MAX} "
                          "(the 24-bit SysTick reload)")
    if bxcan_timing(fw.can_pclk_hz, fw.can_bitrate) is None:
        raise ConfigError("firmware.can_bitrate", f"got {fw.can_bitrate} bit/s from "
                          f"can_pclk_hz = {fw.can_pclk_hz} Hz; allowed: a bit rate for which "
                          f"can_pclk_hz / (bit rate x 8..16 quanta) is a whole prescaler of 1 "
                          f"to {BXCAN_PRESCALER_MAX}")


# The plant's RK4 (hil.plant) is stable while step x rate stays inside its stability region
# (2.78 on the real axis, 2.83 on the imaginary one); the margin keeps it accurate too.
RK4_STEP_RATE_MAX = 2.0
PLANT_SUBSTEPS_MAX = 10_000


def plant_fastest_rate(cfg: Config) -> float:
    """An upper bound (1/s) on the fastest linear mode of the plant equations (hil.plant):
    the spool, the hydraulic spring at the end of the stroke, the leakage between the
    chambers, the load chambers against their valves, and the friction."""
    p, cyl, oil = cfg.plant, cfg.cylinder, cfg.oil
    beta = oil.bulk_modulus
    spool = 2.0 * math.pi * p.spool_freq_hz * (p.spool_damping + 1.0)
    al1 = math.pi / 4.0 * p.load_bore_m ** 2
    al2 = max(0.0, math.pi / 4.0 * (p.load_bore_m ** 2 - p.load_rod_m ** 2))
    spring = math.sqrt(beta / p.mass_kg * ((cyl.area_a ** 2 + cyl.area_b ** 2)
                                           / p.hose_volume_m3
                                           + (al1 ** 2 + al2 ** 2) / p.load_hose_volume_m3))
    # The chamber against its metering edges is left out on purpose: the orifice's gain falls
    # as 1/sqrt(dp) beyond its laminar range near dp = 0, so a step above that range's limit
    # gives a bounded ripple there, not a divergence; the modes below are linear and unbounded.
    leak = beta / p.hose_volume_m3 * 2.0 * p.leakage_m3_s_pa
    load = beta / p.load_hose_volume_m3 * max(p.relief_gain_m3_s_pa, p.check_gain_m3_s_pa)
    friction = (p.viscous_n_s_m + p.coulomb_n / p.coulomb_velocity_m_s) / p.mass_kg
    return max(spool, spring, leak, load if al1 > 0 else 0.0, friction)


def _check_plant_step(cfg: Config) -> None:
    T, step = cfg.controller.sample_period_s, cfg.plant.step_s
    n = max(1, math.ceil(T / step - 1e-9))
    if n > PLANT_SUBSTEPS_MAX:
        raise ConfigError("plant.step_s", f"got {step:g} s, {n} steps per control period of "
                          f"{T:g} s; allowed: at most {PLANT_SUBSTEPS_MAX} steps per period")
    rate = plant_fastest_rate(cfg)
    h = T / n
    if h * rate > RK4_STEP_RATE_MAX:
        raise ConfigError("plant.step_s", f"got {step:g} s (steps of {h:.3g} s); the plant's "
                          f"fastest mode is {rate:.3g} 1/s; allowed: step <= "
                          f"{RK4_STEP_RATE_MAX / rate:.3g} s, or a slower plant (larger "
                          "hose_volume_m3, mass_kg, smaller bulk modulus, valve or gains)")
