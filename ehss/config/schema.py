"""The bench configuration's schema: every section as a frozen dataclass whose fields carry
their TOML key, unit, engineering limits and meaning (:func:`_f`), the derived properties of
the sections, and the mapping between attribute paths and TOML keys (:func:`key`).

Reading, validating and writing a config is :mod:`ehss.config`; the checks across fields
are :mod:`ehss.config.cross_checks`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .canopen import PDO_DEFAULTS


# Config text that reaches the generated C (comments) and the manifest: a safe character set
# only, so that no config can close a comment, start a preprocessor line or smuggle bytes in.
SAFE_TEXT = (r"[A-Za-z0-9][A-Za-z0-9 _.+-]{0,63}",
             "1 to 64 of the characters A-Z a-z 0-9 space _ . + -, starting with a letter or "
             "digit (it is printed into the generated C)")


def _f(doc: str, unit: str = "", *, gt: float | None = None, ge: float | None = None,
       lt: float | None = None, le: float | None = None, choices: tuple[str, ...] = (),
       pattern: tuple[str, str] | None = None, default: Any = dataclasses.MISSING,
       toml: str | None = None, old: str | None = None, zero: str | None = None,
       as_hex: bool = False) -> Any:
    """A config field: its meaning, unit, limits; ``pattern`` is (regex, its description).

    ``toml`` is the TOML key when it differs from the attribute name, ``old`` a deprecated
    TOML key still accepted, ``zero`` what the value 0 means when 0 is allowed besides the
    limits (e.g. "as the controller's"); ``as_hex`` prints an integer in hexadecimal (CAN
    identifiers, addresses)."""
    meta = {"doc": doc, "unit": unit, "gt": gt, "ge": ge, "lt": lt, "le": le, "choices": choices,
            "pattern": pattern, "toml": toml, "old": old, "zero": zero, "as_hex": as_hex}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Viscosity:
    """How the oil's viscosity follows its temperature (codegen/oil.py, docs/oil.md).

    `law = "fixed"`: `oil.nu_m2_s` at every temperature. `law = "walther"`: the Walther
    equation of ASTM D341 through two (temperature, viscosity) points, given either as the
    points (`nu1_m2_s` at `t1_c`, `nu2_m2_s` at `t2_c`) or as an ISO VG grade with its
    viscosity index (`iso_vg`, `viscosity_index`), never both."""

    law: str = _f("viscosity-temperature law", "", choices=("fixed", "walther"),
                  default="fixed")
    iso_vg: float = _f("ISO VG grade (the kinematic viscosity at 40 degC in mm^2/s)", "", ge=2.0,
                       le=3200.0, default=0.0, zero="not given (use the two points)")
    viscosity_index: float = _f("viscosity index (ASTM D2270) of the ISO VG oil", "",
                                ge=0.0, le=400.0, default=0.0, zero="not given")
    t1_c: float = _f("temperature of the first point", "degC", ge=-60.0, le=250.0,
                     default=40.0)
    nu1_m2_s: float = _f("kinematic viscosity at t1_c", "m^2/s", ge=1e-7, le=1e-2,
                         default=0.0, zero="not given (use iso_vg)")
    t2_c: float = _f("temperature of the second point", "degC", ge=-60.0, le=250.0,
                     default=100.0)
    nu2_m2_s: float = _f("kinematic viscosity at t2_c", "m^2/s", ge=1e-7, le=1e-2,
                         default=0.0, zero="not given (use iso_vg)")


@dataclass(frozen=True)
class Oil:
    rho: float = _f("oil density", "kg/m^3", ge=500.0, le=2000.0, toml="rho_kg_m3", old="rho")
    nu: float = _f("kinematic viscosity (law fixed)", "m^2/s", ge=1e-7, le=1e-2, default=0.0,
                   toml="nu_m2_s", old="nu",
                   zero="from oil.viscosity at oil.temperature_c (law walther)")
    bulk_modulus: float = _f("effective bulk modulus (plant)", "Pa", ge=1e8, le=1e10,
                             default=1.4e9, toml="bulk_modulus_pa", old="bulk_modulus")
    temperature_c: float = _f("oil temperature the fixed design is for (and the plant's, "
                              "unless the scenario gives a profile)", "degC", ge=-40.0,
                              le=150.0, default=40.0)
    viscosity: Viscosity = field(default_factory=Viscosity,
                                   metadata={"doc": "viscosity-temperature law", "unit": ""})


@dataclass(frozen=True)
class ValveEdge:
    """One metering edge as the compensator inverts it; 0 means "as the valve's"."""

    C_dt: float = _f("turbulent discharge coefficient of this edge", "", ge=0.1, le=1.0,
                     default=0.0, toml="c_dt", zero="as valve.c_dt")
    R_c: float = _f("critical Reynolds number of this edge", "", ge=1.0, le=1e5, default=0.0,
                    toml="r_c", zero="as valve.r_c")


@dataclass(frozen=True)
class Valve:
    C_dt: float = _f("turbulent discharge coefficient", "", ge=0.1, le=1.0, toml="c_dt",
                     old="C_dt")
    R_c: float = _f("critical Reynolds number", "", ge=1.0, le=1e5, toml="r_c", old="R_c")
    w: float = _f("orifice area gradient (port width)", "m", ge=1e-4, le=0.1, toml="w_m",
                  old="w")
    L: float = _f("maximum spool opening x_vmax", "m", ge=1e-5, le=1e-2, toml="x_max_m",
                  old="L")
    pa: ValveEdge = field(default_factory=ValveEdge,
                          metadata={"doc": "edge P->A, inverted for u >= 0", "unit": ""})
    at: ValveEdge = field(default_factory=ValveEdge,
                          metadata={"doc": "edge A->T, inverted for u < 0", "unit": ""})


@dataclass(frozen=True)
class Supply:
    P_S: float = _f("nominal supply pressure", "Pa", ge=1e5, le=70e6, toml="p_s_pa", old="P_S")
    P_R: float = _f("nominal tank (return) pressure", "Pa", ge=0.0, le=35e6, toml="p_r_pa",
                    old="P_R")


@dataclass(frozen=True)
class Cylinder:
    bore: float = _f("bore, read as `bore_means` says", "m", ge=1e-3, le=1.0, toml="bore_m",
                     old="bore")
    rod: float = _f("rod diameter", "m", ge=1e-3, le=1.0, toml="rod_m", old="rod")
    stroke: float = _f("stroke", "m", ge=1e-3, le=10.0, default=0.2, toml="stroke_m",
                       old="stroke")
    bore_means: str = _f("whether `bore_m` is the diameter or the radius", "",
                         choices=("diameter", "radius"), default="diameter")
    max_external_force_n: float = _f(
        "largest force on the rod besides the chamber pressures (load, its inertia, friction), "
        "either direction; bounds the chamber pressures the P_1 check allows", "N", gt=0.0,
        le=1e8, default=0.0, zero="the largest load the axis can hold, supply.p_s_pa times "
        "the bore area")

    @property
    def bore_diameter(self) -> float:
        return self.bore if self.bore_means == "diameter" else 2.0 * self.bore

    @property
    def area_a(self) -> float:
        """Piston area of the rodless chamber (A side), m^2."""
        return math.pi / 4.0 * self.bore_diameter ** 2

    @property
    def area_b(self) -> float:
        """Annulus area of the rod chamber (B side), m^2."""
        return math.pi / 4.0 * (self.bore_diameter ** 2 - self.rod ** 2)


@dataclass(frozen=True)
class PressureSensor:
    lsb_pa: float = _f("pressure per sensor count", "Pa", ge=1.0, le=1e6)
    max_counts: int = _f("largest count the sensor reports (full scale)", "counts", ge=255,
                         le=65535)


@dataclass(frozen=True)
class PositionSensor:
    lsb_m: float = _f("position per sensor count", "m", ge=1e-9, le=1e-3)
    max_counts: int = _f("largest count the sensor reports (full scale)", "counts",
                         ge=255, le=1 << 24)


@dataclass(frozen=True)
class Sensors:
    pressure: PressureSensor
    position: PositionSensor


@dataclass(frozen=True)
class Controller:
    K_p: float = _f("position gain: opening fraction per metre of error", "1/m", ge=1e-2,
                    le=1e5, toml="k_p_per_m", old="K_p")
    sample_period_s: float = _f("control period, a whole number of microseconds", "s",
                                ge=20e-6, le=0.1, default=1e-3)
    delta_min: float = _f("smallest normalised valve drop the compensator uses", "",
                          ge=1e-4, le=0.5, default=0.02)
    u_limit: float = _f("output limit, fraction of full opening", "", ge=0.01, le=1.0,
                        default=1.0)
    compensator: bool = _f("compensator on at start-up", "", default=True)
    p1_margin_pa: float = _f("how far P_1 may read above the highest pressure the cylinder's "
                             "force balance allows (sensor error, supply ripple) before it is "
                             "implausible", "Pa", ge=0.0, le=70e6, default=0.5e6)
    p1_implausible_periods: int = _f("consecutive control periods P_1 must read implausible "
                                     "before the fault P1_IMPLAUSIBLE", "", ge=1, le=1000,
                                     default=3)
    feedforward: bool = _f("add the velocity feedforward of the reference to the P loop's "
                           "demand (before the compensator)", "", default=False)
    supply_min_pa: float = _f("measured P_S below this is a supply-loss fault", "Pa",
                              ge=1e5, le=70e6, default=0.0,
                              zero="half way from supply.p_r_pa to supply.p_s_pa")
    oil_temp_schedule: bool = _f("adapt the compensator to the measured oil temperature "
                                 "(needs oil.viscosity.law = walther)", "", default=False)
    oil_temp_min_c: float = _f("coldest oil the schedule covers", "degC", ge=-40.0, le=150.0,
                               default=20.0)
    oil_temp_max_c: float = _f("warmest oil the schedule covers", "degC", ge=-40.0, le=150.0,
                               default=60.0)
    oil_temp_step_c: float = _f("temperature step of the schedule's table", "degC", ge=0.1,
                                le=10.0, default=0.5)

    @property
    def sample_period_us(self) -> int:
        """The control period in whole microseconds (at least 1), as the C and the nodes use it."""
        return max(1, round(self.sample_period_s * 1e6))


PLANT_LAWS = ("paper", "pcr", "table")
PLANT_EDGES = ("pa", "at", "pb", "bt")
OIL_TEMP_STEPS_MAX = 400     # entries of the compensator's temperature table, less one


@dataclass(frozen=True)
class PlantEdge:
    """One metering edge of the simulated valve; 0 (or "") means "as the plant's"."""

    law: str = _f("orifice law of this edge (\"\": as plant.law)", "",
                  choices=("",) + PLANT_LAWS, default="")
    C_dt: float = _f("turbulent discharge coefficient", "", ge=0.1, le=1.0, default=0.0,
                     toml="c_dt", zero="as plant.c_dt")
    R_c: float = _f("critical Reynolds number (law paper)", "", ge=1.0, le=1e5, default=0.0,
                    toml="r_c", zero="as plant.r_c")
    p_cr_pa: float = _f("critical pressure (law pcr)", "Pa", ge=1e3, le=50e6, default=0.0,
                        zero="as plant.p_cr_pa")
    underlap: float = _f("underlap of this edge, fraction of x_max_m (negative: overlap)", "",
                         ge=-0.5, le=0.5, default=0.0, zero="as plant.underlap")
    leakage_m3_s_pa: float = _f("laminar leakage through this edge, flow per Pa of its drop",
                                "m^3/(s Pa)", ge=0.0, le=1e-9, default=0.0)


def _edge(doc: str) -> Any:
    return field(default_factory=PlantEdge, metadata={"doc": doc, "unit": ""})


@dataclass(frozen=True)
class Plant:
    """Simulated plant (used by `ehss sim`/`ehss hil`); may differ from the controller's model.

    A value of 0 for `nu_m2_s`, `r_c`, `c_dt`, `w_m`, `x_max_m`, `rho_kg_m3` or `supply_pa`
    means "same as the controller's config". Each metering edge (`[plant.pa]`, `at`, `pb`,
    `bt`) may have its own law and parameters; `law = "table"` interpolates the flow map of
    the flow-test CSV `flow_table` (a path relative to the config file; docs/flowtest.md).
    The equations are in the docstring of :mod:`hil.plant`; the load cylinder's relief
    settings belong to the scenario (``hil/sim/scenarios/*.toml``), not here.
    """

    spool_freq_hz: float = _f("spool natural frequency", "Hz", ge=1.0, le=2000.0, default=100.0)
    spool_damping: float = _f("spool damping ratio", "", ge=0.05, le=5.0, default=0.7)
    underlap: float = _f("valve underlap, fraction of x_max_m", "", ge=0.0, lt=0.5,
                         default=0.02)
    underlap_edges: str = _f("edge shape of the underlap (see hil.plant)", "",
                             choices=("rounded", "sharp"), default="rounded")
    leakage_m3_s_pa: float = _f("internal leakage coefficient A<->B", "m^3/(s Pa)", ge=0.0,
                                le=1e-9, default=1e-14)
    hose_volume_m3: float = _f("dead volume per chamber (hoses, ports)", "m^3", ge=1e-7,
                               le=0.1, default=5e-5)
    mass_kg: float = _f("moving mass (both rods and the coupling)", "kg", ge=0.1, le=1e5,
                        default=60.0)
    viscous_n_s_m: float = _f("viscous friction", "N s/m", ge=0.0, le=1e7, default=2000.0)
    coulomb_n: float = _f("Coulomb friction", "N", ge=0.0, le=1e6, default=100.0)
    coulomb_velocity_m_s: float = _f("velocity over which Coulomb friction is smoothed (tanh)",
                                     "m/s", ge=1e-6, le=1.0, default=1e-3)
    nu: float = _f("plant viscosity", "m^2/s", ge=1e-7, le=1e-2, default=0.0,
                   toml="nu_m2_s", old="nu", zero="as oil.nu_m2_s")
    R_c: float = _f("plant critical Reynolds number", "", ge=1.0, le=1e5, default=0.0,
                    toml="r_c", old="R_c", zero="as valve.r_c")
    C_dt: float = _f("plant discharge coefficient", "", ge=0.1, le=1.0, default=0.0,
                     toml="c_dt", old="C_dt", zero="as valve.c_dt")
    supply_pa: float = _f("constant supply pressure of the plant", "Pa", ge=1e5, le=70e6,
                          default=0.0, zero="as supply.p_s_pa")
    law: str = _f("orifice law of the valve's edges: the paper's laminar-turbulent one, the "
                  "critical-pressure form, or a measured flow map", "", choices=PLANT_LAWS,
                  default="paper")
    p_cr_pa: float = _f("critical pressure of the law pcr", "Pa", ge=1e3, le=50e6,
                        default=0.2e6)
    flow_table: str = _f("flow-test CSV the law table interpolates (relative to the config "
                         "file; \"\": none)", "", default="",
                         pattern=(r"[^\x00-\x1f\x7f]{0,4096}", "a file path of up to 4096 "
                                  "characters, no control characters; \"\" for none"))
    w: float = _f("plant port width", "m", ge=1e-4, le=0.1, default=0.0, toml="w_m",
                  zero="as valve.w_m")
    L: float = _f("plant maximum spool opening", "m", ge=1e-5, le=1e-2, default=0.0,
                  toml="x_max_m", zero="as valve.x_max_m")
    rho: float = _f("plant oil density", "kg/m^3", ge=500.0, le=2000.0, default=0.0,
                    toml="rho_kg_m3", zero="as oil.rho_kg_m3")
    pa: PlantEdge = _edge("edge P->A")
    at: PlantEdge = _edge("edge A->T")
    pb: PlantEdge = _edge("edge P->B")
    bt: PlantEdge = _edge("edge B->T")
    load_bore_m: float = _f("load cylinder bore diameter", "m", ge=1e-3, le=1.0,
                            default=0.05, zero="no load cylinder")
    load_rod_m: float = _f("load cylinder rod diameter", "m", ge=0.0, le=1.0, default=0.028)
    load_hose_volume_m3: float = _f("dead volume per load-cylinder chamber", "m^3", ge=1e-7,
                                    le=0.1, default=5e-5)
    relief_gain_m3_s_pa: float = _f("load relief valves: flow per Pa above the set pressure",
                                    "m^3/(s Pa)", ge=1e-14, le=1e-6, default=1e-10)
    check_gain_m3_s_pa: float = _f("load check valves: refill flow per Pa below the charge "
                                   "pressure", "m^3/(s Pa)", ge=1e-14, le=1e-6, default=3e-10)
    load_charge_pa: float = _f("charge pressure the load chambers refill from", "Pa", ge=0.0,
                               le=10e6, default=0.1e6)
    step_s: float = _f("fixed integrator (RK4) step; the control period is split into "
                       "ceil(period/step) equal steps", "s", ge=1e-7, le=1e-2, default=1e-4)
    backend: str = _f("plant inner loop: compiled C or the numpy reference", "",
                      choices=("c", "numpy"), default="c")
    command_timeout_periods: int = _f("periods without a valid command after which the valve "
                                      "goes to its fail-safe opening", "", ge=1, le=1000,
                                      default=10)
    failsafe_opening: float = _f("fail-safe opening of the valve, signed fraction of full "
                                 "opening", "", ge=-1.0, le=1.0, default=0.0)


@dataclass(frozen=True)
class CanMessage:
    id: int = _f("11-bit CAN identifier", "", ge=0, le=0x7FF, as_hex=True)
    period_s: float = _f("transmit period", "s", ge=20e-6, le=10.0)
    data_id: int = _f("E2E data ID folded into the CRC", "", ge=0, le=0xFFFF, as_hex=True)


def _msg(id_: int, period: float, data_id: int, doc: str) -> Any:
    return field(default_factory=lambda: CanMessage(id=id_, period_s=period, data_id=data_id),
                 metadata={"doc": doc, "unit": ""})


# The frames sent once per control period: their period is the control period (by default
# and checked), the status frame's a whole multiple of it.
PERIODIC_MESSAGES = ("sensor", "position", "setpoint", "command")
STATUS_EVERY_MAX = 100_000     # control periods per status frame


@dataclass(frozen=True)
class CanIdentity:
    """The CANopen identity object 0x1018 (can.profile = "cia408"): each a 32-bit value."""

    vendor_id: int = _f("CiA-assigned vendor ID (0x1018 sub 1)", "", ge=0, le=0xFFFFFFFF,
                        default=0, as_hex=True)
    product_code: int = _f("product code (0x1018 sub 2)", "", ge=0, le=0xFFFFFFFF, default=0,
                           as_hex=True)
    revision: int = _f("revision number (0x1018 sub 3): major << 16 | minor", "", ge=0,
                       le=0xFFFFFFFF, default=0x00010000, as_hex=True)
    serial: int = _f("serial number (0x1018 sub 4)", "", ge=0, le=0xFFFFFFFF, default=0,
                     as_hex=True)


@dataclass(frozen=True)
class CanPdo:
    """One PDO of the CANopen device: identifier, transmission type and mapping."""

    cob_id: int = _f("11-bit COB-ID", "", ge=0x181, le=0x57F, default=0, as_hex=True,
                     zero="the pre-defined connection set's, base + can.node_id")
    transmission_type: int = _f("transmission type: 0..240 synchronous (every n-th SYNC; an "
                                "RPDO acts at the next SYNC), 254/255 event-driven", "", ge=0,
                                le=255, default=1)
    map: str = _f("the mapped objects, by name, in frame order (docs/canopen.md)", "",
                  default="", pattern=(r"[a-z_ ]{0,400}", "object names separated by spaces "
                                       "(docs/canopen.md lists them); \"\": the default"))


def _pdo(key: str) -> Any:
    _, rx, mapping, ttype, base = next(d for d in PDO_DEFAULTS if d[0] == key)
    doc = (f"{'R' if rx else 'T'}PDO{key[-1]}: {mapping.replace(' ', ', ')} (pre-defined "
           f"COB-ID 0x{base:03X} + node ID)")
    return field(default_factory=lambda: CanPdo(transmission_type=ttype, map=mapping),
                 metadata={"doc": doc, "unit": ""})


@dataclass(frozen=True)
class CanPdos:
    """The PDOs of the CANopen device (can.profile = "cia408"), as the device boots; a master
    may remap them by SDO in pre-operational."""

    rpdo1: CanPdo = _pdo("rpdo1")
    rpdo2: CanPdo = _pdo("rpdo2")
    rpdo3: CanPdo = _pdo("rpdo3")
    tpdo1: CanPdo = _pdo("tpdo1")
    tpdo2: CanPdo = _pdo("tpdo2")


CAN_PROFILES = ("ehss", "cia408")


@dataclass(frozen=True)
class Can:
    sensor: CanMessage = _msg(0x101, 1e-3, 0x0101, "EHSS_Sensor: P_1, P_2, P_S (plant to "
                              "controller)")
    position: CanMessage = _msg(0x102, 1e-3, 0x0102, "EHSS_Position: position, P_R, sent "
                                "after sensor")
    setpoint: CanMessage = _msg(0x201, 1e-3, 0x0201, "EHSS_Setpoint: reference and enable "
                                "(host to controller)")
    command: CanMessage = _msg(0x111, 1e-3, 0x0111, "EHSS_Command: valve command (controller "
                               "to plant)")
    status: CanMessage = _msg(0x301, 0.1, 0x0301, "EHSS_Status: flags and counters (controller "
                              "to host)")
    timeout_periods: int = _f("frames missing this many periods in a row is a fault", "",
                              ge=1, le=1000, default=20)
    max_delta_counter: int = _f("largest alive-counter step accepted (AUTOSAR MaxDeltaCounter; "
                                "1: no frame may be lost)", "", ge=1, le=14, default=3)
    profile: str = _f("the controller's frames: ehss (the EHSS_* set with E2E) or cia408 (a "
                      "CANopen device, CiA 408 fluid power profile; docs/canopen.md)", "",
                      choices=CAN_PROFILES, default="ehss")
    node_id: int = _f("CANopen node ID (cia408)", "", ge=1, le=127, default=16)
    heartbeat_ms: int = _f("heartbeat producer time 0x1017 (cia408)", "ms", ge=1, le=65535,
                           default=100, zero="no heartbeat")
    emcy_inhibit_ms: int = _f("EMCY inhibit time 0x1015 (cia408): an EMCY due sooner after the "
                              "previous one is held until this time has passed", "ms", ge=1,
                              le=6553, default=10, zero="no inhibit time")
    master_node_id: int = _f("node ID of the CANopen master whose heartbeat is consumed "
                             "(cia408)", "", ge=1, le=127, default=127)
    master_heartbeat_ms: int = _f("consumer heartbeat time of the master, 0x1016 (cia408); "
                                  "its heartbeat missing this long is a fault", "ms", ge=1,
                                  le=65535, default=0,
                                  zero="not monitored until a master sets 0x1016")
    identity: CanIdentity = field(default_factory=CanIdentity,
                                  metadata={"doc": "identity object 0x1018 (cia408)",
                                            "unit": ""})
    pdo: CanPdos = field(default_factory=CanPdos,
                         metadata={"doc": "PDO communication and mapping (cia408)", "unit": ""})
    fd: bool = _f("CAN FD: the sensor frames merge into one, FD payload lengths, AUTOSAR E2E "
                  "profile 5 (firmware.can_bitrate is the arbitration rate)", "", default=False)
    data_bitrate: int = _f("CAN FD data-phase bit rate (bit-rate switch), at least "
                           "firmware.can_bitrate", "bit/s", ge=10_000, le=8_000_000, default=0,
                           zero="no bit-rate switch: the data phase at firmware.can_bitrate")
    max_bus_load: float = _f("share of the bus the message set may take in the worst case "
                             "(the rest is other traffic's); above it is a warning, above 1 "
                             "an error", "", gt=0.0, le=1.0, default=0.7)


@dataclass(frozen=True)
class Firmware:
    """Cortex-M builds (`ehss firmware`); 0 KiB means the target's default part."""

    flash_kb: int = _f("flash size", "KiB", ge=16, le=65536, default=0,
                       zero="the target's default part")
    ram_kb: int = _f("RAM size", "KiB", ge=4, le=65536, default=0,
                     zero="the target's default part")
    flash_origin: int = _f("flash start address, word-aligned", "", ge=0, le=0xFFFFFFFF,
                           default=0x08000000, as_hex=True)
    ram_origin: int = _f("RAM start address, word-aligned", "", ge=0, le=0xFFFFFFFF,
                         default=0x20000000, as_hex=True)
    stack_bytes: int = _f("main stack size, a multiple of 8", "bytes", ge=256, le=1 << 20,
                          default=1024)
    core_hz: int = _f("core clock (feeds SysTick)", "Hz", ge=1_000_000, le=1_000_000_000,
                      default=16_000_000)
    can_pclk_hz: int = _f("CAN peripheral clock", "Hz", ge=1_000_000, le=1_000_000_000,
                          default=16_000_000)
    can_bitrate: int = _f("CAN bit rate", "bit/s", ge=10_000, le=1_000_000, default=500_000)
    opt: str = _f("optimisation level", "", choices=("-O0", "-O1", "-O2", "-O3", "-Os", "-Og"),
                  default="-O2")


def _default_section(cls: type) -> Any:
    return field(default_factory=cls, metadata={"doc": (cls.__doc__ or "").split("\n")[0],
                                                "unit": ""})


@dataclass(frozen=True)
class Config:
    oil: Oil
    valve: Valve
    supply: Supply
    cylinder: Cylinder
    sensors: Sensors
    controller: Controller
    plant: Plant = _default_section(Plant)
    can: Can = _default_section(Can)
    firmware: Firmware = _default_section(Firmware)
    name: str = _f("bench name, printed into the generated files' comments", "",
                   pattern=SAFE_TEXT, default="bench")

    def replace(self, **changes: Any) -> "Config":
        """A copy with whole sections replaced (``cfg.replace(plant=...)``); paths in it
        still resolve against the same directory (:func:`input_path`), and the keys the user
        wrote stay written (:func:`written`)."""
        new = with_source_dir(dataclasses.replace(self, **changes), source_dir(self))
        return with_written(new, getattr(self, "_written", None))


def source_dir(cfg: Config) -> str | None:
    """The folder the config file was read from (None: not read from a file)."""
    return getattr(cfg, "_source_dir", None)


def with_source_dir(cfg: Config, folder: str | None) -> Config:
    """``cfg``, its paths resolving against ``folder`` (a config handed to another process)."""
    object.__setattr__(cfg, "_source_dir", folder)
    return cfg


def with_written(cfg: Config, keys: frozenset[str] | None) -> Config:
    """``cfg``, remembering the dotted TOML keys its document gave (None: not known, as for
    a config built in code): errors then name the key the user wrote rather than a default
    derived from it. Like the source folder, not a config value."""
    object.__setattr__(cfg, "_written", keys)
    return cfg


def written(cfg: Config, dotted: str) -> bool:
    """Whether the user wrote the key ``dotted`` (True where that is not known)."""
    keys = getattr(cfg, "_written", None)
    return keys is None or dotted in keys


def input_path(cfg: Config, written: str) -> Path:
    """A path written in the config (``plant.flow_table``), resolved against the directory of
    the config file it was read from (the working directory for a config not read from a
    file). The directory is not a config value: it is not in the hash or in :func:`to_dict`."""
    p = Path(written)
    base = source_dir(cfg)
    return p if p.is_absolute() or base is None else Path(base) / p


SECTIONS: dict[str, type] = {c.__name__: c for c in (
    Viscosity, Oil, ValveEdge, Valve, PlantEdge, Supply, Cylinder, PressureSensor,
    PositionSensor, Sensors, Controller, Plant, CanMessage, CanIdentity, CanPdo, CanPdos, Can,
    Firmware, Config)}
SCALARS: dict[str, type] = {"float": float, "int": int, "bool": bool, "str": str}


# --------------------------------------------------------------------------------------------
# Keys


def field_type(f: dataclasses.Field[Any]) -> type:
    """The Python type of a field: float, int, bool, str or a section's dataclass."""
    name = f.type if isinstance(f.type, str) else f.type.__name__
    return SCALARS.get(name) or SECTIONS[name]


def toml_name(f: dataclasses.Field[Any]) -> str:
    """The TOML key of a field (its attribute name unless renamed)."""
    return f.metadata.get("toml") or f.name


def old_name(f: dataclasses.Field[Any]) -> str | None:
    """The deprecated TOML key of a renamed field, still accepted (None: never renamed)."""
    return f.metadata.get("old")


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def key(path: str) -> str:
    """The dotted TOML key of an attribute path: ``key("supply.P_S") == "supply.p_s_pa"``."""
    cls: type = Config
    out = []
    for part in path.split("."):
        f = next(f for f in dataclasses.fields(cls) if f.name == part)
        out.append(toml_name(f))
        cls = field_type(f)
    return ".".join(out)


def can_defaults(period_s: float) -> Can:
    """The [can] defaults for a control period: the periodic frames at that period."""
    c = Can()
    return dataclasses.replace(c, **{n: dataclasses.replace(getattr(c, n), period_s=period_s)
                                     for n in PERIODIC_MESSAGES})
