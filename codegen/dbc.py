"""The CAN message set: config -> DBC (with cantools) -> C pack/unpack. Pure.

The DBC is the single source of truth. :func:`build_database` lays the frames out from the
config (IDs, periods, E2E data IDs, sensor widths and scales) as a cantools database;
:func:`render_dbc` dumps it; :func:`render_files` re-reads that DBC text with cantools and
derives every C fact of ``ehss_can.[ch]`` from the *loaded* database (a view model in the
style of cantools' own generator: C type, raw limits, which clamps are needed), so the C can
only say what the DBC says. Unlike cantools' generator, our encoders saturate to each signal's
declared range instead of wrapping, and the decoders reject raw values outside it.

Every frame carries the E2E protection of :mod:`ehss.codegen.e2e` (CRC in byte 0, alive
counter in byte 1); the runtime codec of the Python nodes is :mod:`ehss.codegen.protocol`.

The sensor data do not fit one classic frame at the sensors' resolution (3 pressures of up to
16 bits, a position of up to 25 bits and the oil temperature's 11, plus 12 E2E bits), so the
plant sends two frames each period with the same alive counter: ``EHSS_Sensor`` (P_1, P_2, P_S)
at ``can.sensor.id`` and ``EHSS_Position`` (position, P_R, oil temperature) as ``can.position``
(by default id 0x102, data ID 0x0102). The oil temperature (:func:`oil_temp_signal`) goes with
the position because that frame has the room: three 16-bit pressures leave EHSS_Sensor 4 bits.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from ehss import __version__

from ehss.config import Config, config_sha256
from .bus_load import FD_LENGTHS, fd_length
from .e2e import ALIVE_MAX, CRC8_TABLE, CRC16_TABLE, E2E_CODES, FRAME_LEN, PROFILES, Profile
from ehss.config.errors import ConfigError, EhssError
from .qformat import Q15_ONE
from .templating import banner_lines, environment

ECU_HOST, ECU_PLANT, ECU_CTRL = "Host", "Plant", "Controller"


# --------------------------------------------------------------------------------------------
# The message layout (from the config) as a cantools database


@dataclass(frozen=True)
class SigSpec:
    name: str
    length: int
    signed: bool = False
    scale: float = 1.0
    offset: float = 0.0
    raw_min: int = 0
    raw_max: int = 0
    unit: str = ""
    comment: str = ""
    start: int = -1         # -1: placed by the layout
    choices: tuple[tuple[int, str], ...] = ()   # the DBC value table (VAL_)


@dataclass(frozen=True)
class MsgSpec:
    key: str                # config key (sensor, position, setpoint, command, status)
    name: str               # DBC name
    frame_id: int
    period_s: float
    data_id: int
    sender: str
    receivers: tuple[str, ...]
    comment: str
    signals: tuple[SigSpec, ...]
    length: int = FRAME_LEN  # data bytes

    @property
    def period_us(self) -> int:
        """The period in whole microseconds (every ehss period is one: ehss.config)."""
        return round(self.period_s * 1e6)


def _tidy(x: float) -> float:
    """A scale without binary noise (200 Pa in MPa is 0.0002, not 0.00019999999999999998)."""
    return float(f"{x:.12g}")


def _bits(n: int) -> int:
    return max(1, int(n).bit_length())


def _e2e_signals(profile: Profile) -> list[SigSpec]:
    """The CRC and the counter of a frame of ``profile`` (ehss.codegen.e2e)."""
    if profile.crc_bits == 8:
        crc = SigSpec("CRC", 8, start=0, raw_max=255,
                      comment="E2E CRC-8 SAE J1850 over data ID lo, hi and bytes 1..7")
    else:
        crc = SigSpec("CRC", 16, start=0, raw_max=0xFFFF,
                      comment="E2E profile 5 CRC-16 CCITT over bytes 2 to the end, then data "
                      "ID lo, hi")
    return [crc, SigSpec("AliveCounter", profile.alive_bits, start=profile.alive_bit,
                         raw_max=profile.alive_max,
                         comment=f"E2E alive counter, 0..{profile.alive_max}, +1 per frame")]


def _layout(signals: list[SigSpec], header: int, align: bool) -> tuple[list[SigSpec], int]:
    """The signals from bit ``header`` on, and the first bit after them. Aligned: signals of
    up to 4 bits in what is left of the header's last byte, the rest from the next byte on,
    byte-aligned from 8 bits; else one after the other from ``header``."""
    first = -(-header // 8) * 8
    out, pos, small = [], (first if align else header), header
    for s in signals:
        if s.start >= 0:
            out.append(s)
            continue
        if align and s.length <= 4 and small + s.length <= first:
            out.append(_with_start(s, small))
            small += s.length
            continue
        if align and s.length >= 8 and pos % 8:
            pos += 8 - pos % 8
        out.append(_with_start(s, pos))
        pos += s.length
    return out, pos


def _place(key: str, signals: Iterable[SigSpec], profile: Profile, fd: bool
           ) -> tuple[tuple[SigSpec, ...], int]:
    """(the frame's signals, its length in bytes): the E2E header first (:func:`_e2e_signals`),
    then the signals, byte-aligned where that fits (classic: 8 bytes; CAN FD: no longer a
    frame than packing them would take); a CAN FD frame has the shortest FD length that holds
    them."""
    sigs = list(signals)
    header = profile.header_bits
    fixed = _e2e_signals(profile)
    aligned, end_a = _layout(sigs, header, True)
    packed, end_p = _layout(sigs, header, False)
    if not fd:
        for out, end in ((aligned, end_a), (packed, end_p)):
            if end <= 8 * FRAME_LEN:
                return tuple(fixed + out), FRAME_LEN
        total = header + sum(s.length for s in sigs)
        raise ConfigError(f"can.{key}", f"the signals need {total} bits; allowed: at most 64 "
                          f"(classic CAN, 8 bytes, {header} of them E2E); lower the sensor "
                          "max_counts")
    if end_p > 8 * FD_LENGTHS[-1]:
        raise ConfigError(f"can.{key}", f"the signals need {end_p} bits; allowed: at most "
                          f"{8 * FD_LENGTHS[-1]} (CAN FD, {FD_LENGTHS[-1]} bytes, {header} of "
                          "them E2E)")
    n_a, n_p = fd_length(-(-end_a // 8)), fd_length(-(-end_p // 8))
    return (tuple(fixed + aligned), n_a) if n_a <= n_p else (tuple(fixed + packed), n_p)


def _with_start(s: SigSpec, start: int) -> SigSpec:
    return dataclasses.replace(s, start=start)


# Fault codes of EHSS_Status.FaultCode: the DBC's value table. 1..3 are the loop's EHSS_FAULT_*
# (ehss_ctrl.h), 4.. the task's EHSS_TASK_FAULT_* (firmware/core/ehss_task.h); the tests check
# that both headers define these numbers. Reactions: firmware/README.md, "Faults".
FAULT_CODES = ((0, "NONE"), (1, "PRESSURE_RANGE"), (2, "POSITION_RANGE"), (3, "P1_IMPLAUSIBLE"),
               (4, "SENSOR_TIMEOUT"), (5, "SETPOINT_TIMEOUT"), (6, "SUPPLY_LOSS"))

# EHSS_Command.LoopFlags bits (EHSS_FLAG_* of ehss_ctrl.h; checked by the tests likewise).
LOOP_FLAGS = ((1, "P loop saturated"), (2, "compensator saturated"),
              (4, "valve drop clamped to delta_min"), (8, "fault: command forced to 0"),
              (16, "P_1 above its bound, not yet a fault"))

_PRESSURE_UNITS = (("MPa", 1e6), ("kPa", 1e3), ("Pa", 1.0))
_LENGTH_UNITS = (("mm", 1e-3), ("um", 1e-6), ("nm", 1e-9))


def _unit_scale(lsb: float, units: tuple[tuple[str, float], ...]) -> tuple[str, float]:
    """(unit, scale) for a signal of one sensor count = lsb (SI): the largest unit in which a
    count is a whole number, so the scale is an integer and decoded values are exact integers
    (cantools decodes float scales with binary noise: 0.0002 MPa x 15001 is
    3.0002000000000004); without one, the last unit and a float scale."""
    for unit, size in units:
        n = lsb / size
        if n >= 1.0 and abs(n - round(n)) <= 1e-9 * n:
            return unit, int(round(n))
    unit, size = units[-1]
    return unit, _tidy(lsb / size)


def supply_min_counts(cfg: Config) -> int:
    """The supply-loss threshold in P_S sensor counts: measured P_S below it latches fault 6.

    ``controller.supply_min_pa`` 0 means half way from the tank to the nominal supply pressure,
    P_R + (P_S - P_R) / 2; a given value lies strictly between P_R and P_S (the config checks).
    """
    s, lsb = cfg.supply, cfg.sensors.pressure.lsb_pa
    pa = cfg.controller.supply_min_pa or s.P_R + 0.5 * (s.P_S - s.P_R)
    return max(1, math.ceil(pa / lsb - 1e-9))


# EHSS_Position.OilTemp: the measured oil temperature in deci-degrees (0.1 degC a count, the
# unit the controller's C takes it in), sent offset by OIL_TEMP_MIN_C like the temperatures of
# SAE J1939, so that 11 bits hold the range: raw = deci-degrees - 10 * OIL_TEMP_MIN_C, 0..1900
# for -40..150 degC (every temperature a config can give, ehss.config: oil.temperature_c,
# controller.oil_temp_min_c/max_c). A signed field would need 12, one more than EHSS_Position
# has left with the largest position sensor (25 bits) and a 16-bit P_R. No "not available"
# value: a plant without an oil sensor sends the config's temperature, and a controller
# without controller.oil_temp_schedule does not use it.
OIL_TEMP_PER_C = 10                         # counts per degC (deci-degrees)
OIL_TEMP_MIN_C, OIL_TEMP_MAX_C = -40, 150
OIL_TEMP_BITS = 11


def oil_temp_raw(temp_c: float) -> int:
    """The raw OilTemp of a temperature (degC): its deci-degrees round(temp_c * 10), half to
    even (as the C plant's nearbyint), offset, and saturated to the declared range (as pack
    saturates)."""
    dc = int(round(temp_c * OIL_TEMP_PER_C))
    hi = (OIL_TEMP_MAX_C - OIL_TEMP_MIN_C) * OIL_TEMP_PER_C
    return min(max(dc - OIL_TEMP_MIN_C * OIL_TEMP_PER_C, 0), hi)


def oil_temp_c(raw: int) -> float:
    """The temperature (degC) of a raw OilTemp: deci-degrees / 10, the nearest double."""
    return (int(raw) + OIL_TEMP_MIN_C * OIL_TEMP_PER_C) / OIL_TEMP_PER_C


def oil_temp_signal() -> SigSpec:
    """EHSS_Position.OilTemp (the layout: the comment of :data:`OIL_TEMP_PER_C`)."""
    return SigSpec("OilTemp", OIL_TEMP_BITS, scale=_tidy(1.0 / OIL_TEMP_PER_C),
                   offset=float(OIL_TEMP_MIN_C),
                   raw_max=(OIL_TEMP_MAX_C - OIL_TEMP_MIN_C) * OIL_TEMP_PER_C, unit="degC",
                   comment=f"measured oil temperature, {OIL_TEMP_MIN_C}..{OIL_TEMP_MAX_C} "
                   f"degC; raw = 0.1 degC counts above {OIL_TEMP_MIN_C} degC")


_ON_OFF = ((0, "Off"), (1, "On"))
_NO_YES = ((0, "No"), (1, "Yes"))


def message_specs(cfg: Config) -> tuple[MsgSpec, ...]:
    """The frames of the message set, laid out from the config (pure)."""
    c = cfg.can
    pr, px = cfg.sensors.pressure, cfg.sensors.position
    pbits, xbits = _bits(pr.max_counts), _bits(px.max_counts)
    p_unit, p_scale = _unit_scale(pr.lsb_pa, _PRESSURE_UNITS)
    x_unit, x_scale = _unit_scale(px.lsb_m, _LENGTH_UNITS)

    def press(name: str, what: str) -> SigSpec:
        return SigSpec(name, pbits, scale=p_scale, raw_max=pr.max_counts, unit=p_unit,
                       comment=f"{what}; raw = sensor counts of {pr.lsb_pa:g} Pa")

    def posn(name: str, what: str) -> SigSpec:
        return SigSpec(name, xbits, scale=x_scale, raw_max=px.max_counts, unit=x_unit,
                       comment=f"{what}; raw = sensor counts of {px.lsb_m:g} m")

    def opening(name: str, what: str) -> SigSpec:
        return SigSpec(name, 16, signed=True, raw_min=-Q15_ONE, raw_max=Q15_ONE,
                       unit=f"1/{Q15_ONE}",
                       comment=f"{what}, signed fraction of full opening x {Q15_ONE} "
                       f"({Q15_ONE}: fully open)")

    profile, fd = PROFILES[c.fd], c.fd

    def msg(key: str, name: str, sender: str, receivers: tuple[str, ...], comment: str,
            signals: list[SigSpec]) -> MsgSpec:
        m = getattr(c, key)
        placed, length = _place(key, signals, profile, fd)
        return MsgSpec(key, name, m.id, m.period_s, m.data_id, sender, receivers, comment,
                       placed, length)

    pressures = [press("P_1", "rodless-chamber pressure"), press("P_2", "rod-chamber pressure"),
                 press("P_S", "supply pressure")]
    rest = [posn("Position", "piston position"), press("P_R", "tank (return) pressure"),
            oil_temp_signal()]
    flags = ", ".join(f"{bit} {what}" for bit, what in LOOP_FLAGS)
    if fd:
        sensors = [msg("sensor", "EHSS_Sensor", ECU_PLANT, (ECU_CTRL, ECU_HOST),
                       "pressures, piston position and oil temperature, every period: the "
                       "controller's whole input in one CAN FD frame", pressures + rest)]
    else:
        sensors = [
            msg("sensor", "EHSS_Sensor", ECU_PLANT, (ECU_CTRL, ECU_HOST),
                "chamber and supply pressures, every period", pressures),
            msg("position", "EHSS_Position", ECU_PLANT, (ECU_CTRL, ECU_HOST),
                "piston position, tank pressure and oil temperature, every period, after "
                "EHSS_Sensor with the same alive counter; completes the controller's input",
                rest)]
    msgs = sensors + [
        msg("setpoint", "EHSS_Setpoint", ECU_HOST, (ECU_CTRL,), "position reference and mode", [
            SigSpec("Enable", 1, raw_max=1, choices=_ON_OFF,
                    comment="1: run the loop; 0: command 0, and re-arm a latched fault"),
            SigSpec("CompensatorOn", 1, raw_max=1, choices=_ON_OFF,
                    comment="1: laminar-flow compensator on"),
            posn("PositionRef", "position reference")]),
        msg("command", "EHSS_Command", ECU_CTRL, (ECU_PLANT, ECU_HOST),
            "valve command, once per sensor period", [
                SigSpec("SensorAlive", profile.alive_bits, raw_max=profile.alive_max,
                        comment="alive counter of the sensor frames this command answers"),
                opening("UCmd", "commanded opening (after the compensator)"),
                opening("UDemand", "uncompensated demand of the P loop"),
                SigSpec("Saturated", 1, raw_max=1, choices=_NO_YES,
                        comment="P loop or compensator saturated"),
                SigSpec("Fault", 1, raw_max=1, choices=_NO_YES,
                        comment="a fault is latched: UCmd is 0 (EHSS_Status.FaultCode "
                        "says which)"),
                SigSpec("LoopFlags", 8, raw_max=255,
                        comment=f"bits of the loop (EHSS_FLAG_*): {flags}")]),
        msg("status", "EHSS_Status", ECU_CTRL, (ECU_HOST,), "controller status, slow", [
            SigSpec("Enabled", 1, raw_max=1, choices=_NO_YES, comment="loop enabled"),
            SigSpec("CompensatorOn", 1, raw_max=1, choices=_ON_OFF, comment="compensator on"),
            SigSpec("Faulted", 1, raw_max=1, choices=_NO_YES, comment="fault latched"),
            SigSpec("FaultCode", 8, raw_max=255, choices=FAULT_CODES,
                    comment="the latched fault, 0: none (value table; reactions in "
                    "firmware/README.md)"),
            press("DpInUse", "valve pressure drop the compensator used"),
            SigSpec("LoopCounter", 16, raw_max=65535, comment="control steps run, modulo 65536"),
            SigSpec("RxRejected", 8, raw_max=255,
                    comment="frames the controller rejected (E2E, length, range, counter "
                    "jump), saturating at 255")]),
    ]
    return tuple(msgs)


def build_database(cfg: Config) -> Any:
    """The message set as a cantools database (``cantools.database.can.Database``)."""
    from cantools.database.can import Database, Message, Node, Signal
    from cantools.database.can.formats.dbc.dbc_attribute import DbcAttribute
    from cantools.database.can.formats.dbc.dbc_attribute_definition import (
        DbcAttributeDefinition)
    from cantools.database.can.formats.dbc.dbc_specifics import DbcSpecifics
    from cantools.database.conversion import BaseConversion

    defs: OrderedDict[str, Any] = OrderedDict()
    defs["GenMsgCycleTime"] = DbcAttributeDefinition(
        "GenMsgCycleTime", default_value=0, kind="BO_", type_name="INT", minimum=0,
        maximum=65535)
    defs[CYCLE_TIME_US] = DbcAttributeDefinition(
        CYCLE_TIME_US, default_value=0, kind="BO_", type_name="INT", minimum=0,
        maximum=CYCLE_TIME_US_MAX)
    defs["EHSS_E2EDataID"] = DbcAttributeDefinition(
        "EHSS_E2EDataID", default_value=0, kind="BO_", type_name="INT", minimum=0,
        maximum=65535)
    profile = PROFILES[cfg.can.fd]
    defs["EHSS_E2EProfile"] = DbcAttributeDefinition(
        "EHSS_E2EProfile", default_value=profile.name, kind="BO_", type_name="STRING")
    defs["EHSS_TimeoutPeriods"] = DbcAttributeDefinition(
        "EHSS_TimeoutPeriods", default_value=0, kind="BU_", type_name="INT", minimum=0,
        maximum=1000)
    defs["EHSS_SupplyMinCounts"] = DbcAttributeDefinition(
        "EHSS_SupplyMinCounts", default_value=0, kind="BU_", type_name="INT", minimum=0,
        maximum=65535)
    defs["EHSS_MaxDeltaCounter"] = DbcAttributeDefinition(
        "EHSS_MaxDeltaCounter", default_value=ALIVE_MAX, kind=None, type_name="INT",
        minimum=1, maximum=ALIVE_MAX)
    net_attrs: OrderedDict[str, Any] = OrderedDict()
    brs = cfg.can.data_bitrate != 0
    if cfg.can.fd:
        # cantools marks each frame CAN FD (VFrameFormat) on a bus of this type
        defs["BusType"] = DbcAttributeDefinition("BusType", default_value="CAN",
                                                 type_name="STRING")
        net_attrs["BusType"] = DbcAttribute("CAN FD", defs["BusType"])
        defs["CANFD_BRS"] = DbcAttributeDefinition("CANFD_BRS", default_value="1", kind="BO_",
                                                   type_name="ENUM", choices=["0", "1"])
    messages = []
    for m in message_specs(cfg):
        sigs = []
        for s in m.signals:
            sigs.append(Signal(
                s.name, s.start, s.length, byte_order="little_endian", is_signed=s.signed,
                conversion=BaseConversion.factory(
                    scale=s.scale, offset=s.offset, is_float=False,
                    choices=OrderedDict(s.choices) if s.choices else None),
                minimum=_tidy(s.raw_min * s.scale + s.offset),
                maximum=_tidy(s.raw_max * s.scale + s.offset),
                unit=s.unit or None, comment=s.comment or None,
                receivers=list(m.receivers)))
        attrs: OrderedDict[str, Any] = OrderedDict()
        attrs["EHSS_E2EDataID"] = DbcAttribute(m.data_id, defs["EHSS_E2EDataID"])
        attrs[CYCLE_TIME_US] = DbcAttribute(m.period_us, defs[CYCLE_TIME_US])
        if cfg.can.fd and not brs:
            attrs["CANFD_BRS"] = DbcAttribute("0", defs["CANFD_BRS"])
        messages.append(Message(
            m.frame_id, m.name, m.length, sigs, comment=m.comment, senders=[m.sender],
            cycle_time=m.period_us // 1000 if m.period_us % 1000 == 0 else None,
            is_fd=cfg.can.fd, dbc_specifics=DbcSpecifics(attributes=attrs), strict=True))
    ctrl_attrs: OrderedDict[str, Any] = OrderedDict()
    ctrl_attrs["EHSS_TimeoutPeriods"] = DbcAttribute(cfg.can.timeout_periods,
                                                     defs["EHSS_TimeoutPeriods"])
    ctrl_attrs["EHSS_SupplyMinCounts"] = DbcAttribute(supply_min_counts(cfg),
                                                      defs["EHSS_SupplyMinCounts"])
    net_attrs["EHSS_MaxDeltaCounter"] = DbcAttribute(cfg.can.max_delta_counter,
                                                     defs["EHSS_MaxDeltaCounter"])
    nodes = [Node(ECU_HOST, comment="test host: setpoints, logging"),
             Node(ECU_PLANT, comment="simulated plant process"),
             Node(ECU_CTRL, comment="ehss controller node",
                  dbc_specifics=DbcSpecifics(attributes=ctrl_attrs))]
    return Database(messages=messages, nodes=nodes, version=" ".join(banner(cfg)),
                    dbc_specifics=DbcSpecifics(attributes=net_attrs,
                                               attribute_definitions=defs))


def banner(cfg: Config) -> tuple[str, ...]:
    """The generated files' banner (:func:`ehss.codegen.templating.banner_lines`) for cfg."""
    return banner_lines(__version__, config_sha256(cfg))


# Every periodic message's exact period: GenMsgCycleTime holds whole milliseconds only (and is
# left out where the period is not one), this attribute the microseconds.
CYCLE_TIME_US = "EHSS_CycleTimeUs"
CYCLE_TIME_US_MAX = 2 ** 31 - 1


def period_us(msg: Any) -> int | None:
    """The period of a loaded DBC message (cantools) in microseconds: its EHSS_CycleTimeUs,
    else its GenMsgCycleTime in ms, else None (not periodic, or a DBC that does not say)."""
    attrs = msg.dbc.attributes if msg.dbc is not None else {}
    us = attrs[CYCLE_TIME_US].value if CYCLE_TIME_US in attrs else None
    if isinstance(us, int) and us > 0:
        return us
    ms = msg.cycle_time
    return 1000 * ms if isinstance(ms, int) and ms > 0 else None


def render_dbc(cfg: Config) -> str:
    text = build_database(cfg).as_dbc_string()
    return text.replace("\r\n", "\n")


def load_dbc(text: str) -> Any:
    import cantools
    return cantools.database.load_string(text, database_format="dbc", strict=True)


def load_dbc_file(path: str | Path) -> Any:
    import cantools
    try:
        return cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except Exception as e:  # cantools raises several types
        raise EhssError(f"{path}: not a valid DBC: {e}") from None


# --------------------------------------------------------------------------------------------
# C view model, derived from the *loaded* DBC


@dataclass(frozen=True)
class CSignal:
    """Every C fact of one signal, worked out here so the template only substitutes."""

    name: str               # DBC name
    member: str             # C struct member
    start: int              # little-endian start bit (LSB) in the 64-bit frame word
    length: int
    signed: bool
    ctype: str              # struct member type
    tmp: str                # working type in pack/unpack (int32_t or uint32_t)
    lo_lit: str             # raw_min as a C literal
    hi_lit: str
    pack_lo: bool           # pack must clamp below (raw_min above the member type's minimum)
    pack_hi: bool
    unpack_lo: bool         # unpack must check below (raw_min above the bit field's minimum)
    unpack_hi: bool
    mask_lit: str           # (1 << length) - 1
    sign_lit: str           # 1 << (length - 1), signed only
    offset_counts: int      # offset / scale: physical / scale = raw + offset_counts
    comment: str


@dataclass(frozen=True)
class CMessage:
    name: str               # DBC name
    lname: str              # c identifier part: sensor, position, ...
    uname: str
    frame_id: int
    period_us: int
    data_id: int
    sender: str
    comment: str
    signals: tuple[CSignal, ...]    # without CRC and AliveCounter
    length: int = FRAME_LEN         # data bytes


_CTYPES = [("uint8_t", False, 0, 255), ("uint16_t", False, 0, 65535),
           ("uint32_t", False, 0, 2 ** 32 - 1), ("int8_t", True, -128, 127),
           ("int16_t", True, -32768, 32767), ("int32_t", True, -(2 ** 31), 2 ** 31 - 1)]


def _snake(name: str) -> str:
    out = []
    for i, ch in enumerate(name):
        if ch.isupper() and i and (name[i - 1].islower() or name[i - 1].isdigit()):
            out.append("_")
        out.append(ch.lower())
    return "".join(out).replace("__", "_")


def _lit(v: int, signed: bool) -> str:
    if signed:
        return f"{v}" if v >= 0 else f"({v})"
    return f"{v}u"


def c_view(db: Any) -> tuple[CMessage, ...]:
    """The C view model of a loaded DBC (messages by ID, signals by start bit)."""
    out = []
    for msg in sorted(db.messages, key=lambda m: m.frame_id):
        sigs = []
        for s in sorted(msg.signals, key=lambda s: s.start):
            if s.name in ("CRC", "AliveCounter"):
                continue
            if s.byte_order != "little_endian" or not 1 <= s.length <= 31:
                raise EhssError(f"{msg.name}.{s.name}: only little-endian signals of 1..31 "
                                "bits are supported")
            raw_min = int(round((s.minimum - s.offset) / s.scale))
            raw_max = int(round((s.maximum - s.offset) / s.scale))
            ctype, _, tmin, tmax = next(t for t in _CTYPES if t[1] == s.is_signed
                                        and t[2] <= raw_min and raw_max <= t[3])
            fmin, fmax = ((-(1 << (s.length - 1)), (1 << (s.length - 1)) - 1) if s.is_signed
                          else (0, (1 << s.length) - 1))
            if not fmin <= raw_min <= raw_max <= fmax:
                raise EhssError(f"{msg.name}.{s.name}: range {raw_min}..{raw_max} does not fit "
                                f"{s.length} bits")
            unit = f" {s.unit}" if s.unit else ""
            sign = "-" if s.offset < 0 else "+"
            phys = (f"raw {raw_min}..{raw_max}; physical = raw * {s.scale:g}{unit} "
                    f"{sign} {abs(s.offset):g}{unit}")
            offset_counts = round(s.offset / s.scale)
            if abs(offset_counts * s.scale - s.offset) > 1e-9 * max(1.0, abs(s.offset)):
                raise EhssError(f"{msg.name}.{s.name}: offset {s.offset:g} is not a whole "
                                f"number of {s.scale:g} counts")
            sigs.append(CSignal(
                s.name, _snake(s.name), s.start, s.length, s.is_signed, ctype,
                "int32_t" if s.is_signed else "uint32_t",
                _lit(raw_min, s.is_signed), _lit(raw_max, s.is_signed),
                raw_min > tmin, raw_max < tmax, raw_min > fmin, raw_max < fmax,
                f"0x{(1 << s.length) - 1:X}u", f"0x{1 << (s.length - 1):X}u",
                offset_counts, f"{phys}; {s.comment}" if s.comment else phys))
        lname = _snake(msg.name.removeprefix("EHSS_"))
        data_id = msg.dbc.attributes["EHSS_E2EDataID"].value
        us = period_us(msg)
        if us is None:
            raise EhssError(f"{msg.name}: no period ({CYCLE_TIME_US} or GenMsgCycleTime)")
        out.append(CMessage(msg.name, lname, lname.upper(), msg.frame_id, us, int(data_id),
                            msg.senders[0], msg.comment or "", tuple(sigs), msg.length))
    return tuple(out)


def render_files(cfg: Config) -> dict[str, str]:
    """{"ehss.dbc", "ehss_can.c", "ehss_can.h"}: pure, byte-stable."""
    dbc = render_dbc(cfg)
    db = load_dbc(dbc)
    msgs = c_view(db)
    ctrl = db.get_node_by_name(ECU_CTRL).dbc.attributes
    profile = PROFILES[cfg.can.fd]
    ctx = dict(banner=banner(cfg), messages=msgs, frame_len=max(m.length for m in msgs),
               alive_max=profile.alive_max, fd=cfg.can.fd, profile=profile,
               brs=cfg.can.fd and cfg.can.data_bitrate != 0,
               crc_table=[f"0x{v:02X}u" for v in CRC8_TABLE],
               crc16_table=[f"0x{v:04X}u" for v in CRC16_TABLE],
               e2e_codes=E2E_CODES,
               timeout_periods=int(ctrl["EHSS_TimeoutPeriods"].value),
               supply_min_counts=int(ctrl["EHSS_SupplyMinCounts"].value),
               max_delta_counter=int(db.dbc.attributes["EHSS_MaxDeltaCounter"].value),
               dbc_sha256=hashlib.sha256(dbc.encode()).hexdigest(),
               status_every=max(1, int(round(cfg.can.status.period_s
                                              / cfg.controller.sample_period_s))),
               version_guard=CAN_API_VERSION)
    env = environment()
    return {"ehss.dbc": dbc,
            "ehss_can.h": env.get_template("ehss_can.h.j2").render(**ctx),
            "ehss_can.c": env.get_template("ehss_can.c.j2").render(**ctx)}


CAN_API_VERSION = 2     # bump when ehss_can.h's API changes; ehss_task.c checks it


E2E_MANIFEST = {
    False: {"profile": "AUTOSAR E2E profile 1 (= 11), data ID mode both",
            "crc": "CRC-8 SAE J1850, poly 0x1D, start 0x00, no final xor, over data ID lo, hi, "
                   "bytes 1..7; in byte 0",
            "alive_counter": "low nibble of byte 1, 0..14"},
    True: {"profile": "AUTOSAR E2E profile 5",
           "crc": "CRC-16 CCITT, poly 0x1021, start 0xFFFF, no final xor, over bytes 2 to the "
                  "end, then data ID lo, hi; in bytes 0 (low) and 1 (high)",
           "alive_counter": "byte 2, 0..255"},
}


def manifest_entry(cfg: Config) -> dict[str, Any]:
    """The ``"can"`` value of manifest.json."""
    return {
        "dbc": "ehss.dbc",
        "fd": cfg.can.fd,
        "e2e": E2E_MANIFEST[cfg.can.fd],
        "timeout_periods": cfg.can.timeout_periods,
        "max_delta_counter": cfg.can.max_delta_counter,
        "supply_min_counts": supply_min_counts(cfg),
        "messages": [{"name": m.name, "id": m.frame_id, "period_s": m.period_s,
                      "period_us": m.period_us, "data_id": m.data_id, "length": m.length,
                      "sender": m.sender,
                      "receivers": list(m.receivers)} for m in message_specs(cfg)],
    }
