"""A config's message set against its bus: the analysis of :mod:`ehss.codegen.bus_load` for the
frames of :mod:`ehss.codegen.dbc` (or, with ``can.profile = "cia408"``, the CANopen device's
periodic frames) at ``firmware.can_bitrate`` (and, on CAN FD, their data phase at
``can.data_bitrate``), and what the generator does with it. Pure (a warning is the one thing it
may raise besides an error).

:func:`check` refuses a set that needs more than the whole bus in the worst case, or a frame
that may wait longer than its period for the bus, and warns where the worst case is above
``can.max_bus_load``; each message names the bit rate, the periods (under the keys the user
wrote: a period that follows the control period is ``controller.sample_period_s``'s) and the
load.

The CANopen set (docs/canopen.md, "Bus load"): the five PDOs, a synchronous one every
transmission-type-th SYNC (0, acyclic, and the event-driven 254/255 counted every SYNC, as
often as the device steps), the SYNC every control period, the device's heartbeat every
``can.heartbeat_ms`` (none at 0) and its EMCY at its shortest spacing, the inhibit time
``can.emcy_inhibit_ms`` (0x1015: the device sends no EMCY sooner after the previous one; at 0,
no inhibit time, counted every control period, as often as a step latches or clears a fault).
NMT, SDO and the master's heartbeat are the other traffic ``can.max_bus_load`` leaves room for.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from ehss.config import Config, written
from ehss.config.canopen import PDO_DEFAULTS, PROCESS_BY_NAME
from ehss.config.cross_checks import pdo_cob_id, pdo_map
from ehss.config.errors import BusLoadWarning, ConfigError

from . import bus_load
from .bus_load import BusLoad, Frame
from .dbc import message_specs

SYNC_ID, EMCY_BASE, HEARTBEAT_BASE = 0x080, 0x080, 0x700
EMCY_BYTES, HEARTBEAT_BYTES = 8, 1


@dataclass(frozen=True)
class Sent:
    """A periodic frame of the set with the keys behind it: the one its period comes from and
    the one that sets its identifier."""

    frame: Frame
    period_key: str
    id_key: str


def _period_key(cfg: Config, key: str) -> str:
    """The key an ehss message's period comes from: its own where the user wrote it, else the
    control period's for the frames sent every period, else its own default."""
    own = f"can.{key}.period_s"
    if written(cfg, own) or key == "status":
        return own
    return "controller.sample_period_s"


def _canopen(cfg: Config) -> list[Sent]:
    c, period_us = cfg.can, round(cfg.controller.sample_period_s * 1e6)
    step = "controller.sample_period_s"
    sent = []
    for key, _, _, _, _ in PDO_DEFAULTS:
        t = getattr(c.pdo, key).transmission_type
        every = t if 1 <= t <= 240 else 1
        bits = sum(PROCESS_BY_NAME[n].bits for n in pdo_map(cfg, key))
        sent.append(Sent(Frame(f"CO_{key.upper()}", pdo_cob_id(cfg, key), (bits + 7) // 8,
                               every * period_us),
                         f"can.pdo.{key}.transmission_type" if every > 1 else step,
                         f"can.pdo.{key}.cob_id"))
    sent.append(Sent(Frame("CO_SYNC", SYNC_ID, 0, period_us), step, "can.profile"))
    if c.emcy_inhibit_ms:
        sent.append(Sent(Frame("CO_EMCY", EMCY_BASE + c.node_id, EMCY_BYTES,
                               1000 * c.emcy_inhibit_ms), "can.emcy_inhibit_ms", "can.node_id"))
    else:
        sent.append(Sent(Frame("CO_EMCY", EMCY_BASE + c.node_id, EMCY_BYTES, period_us), step,
                         "can.node_id"))
    if c.heartbeat_ms:
        sent.append(Sent(Frame("CO_HEARTBEAT", HEARTBEAT_BASE + c.node_id, HEARTBEAT_BYTES,
                               1000 * c.heartbeat_ms), "can.heartbeat_ms", "can.node_id"))
    return sent


def sent_frames(cfg: Config) -> list[Sent]:
    """The periodic frames of the config's message set, with their keys."""
    if cfg.can.profile == "cia408":
        return _canopen(cfg)
    return [Sent(Frame(m.name, m.frame_id, m.length, m.period_us, fd=cfg.can.fd),
                 _period_key(cfg, m.key), f"can.{m.key}.id") for m in message_specs(cfg)]


def frames(cfg: Config) -> list[Frame]:
    """The periodic frames of the config's message set."""
    return [s.frame for s in sent_frames(cfg)]


def analyse(cfg: Config) -> BusLoad:
    """At ``firmware.can_bitrate``; CAN FD frames' data phase at ``can.data_bitrate`` (0: the
    same rate)."""
    return bus_load.analyse(frames(cfg), cfg.firmware.can_bitrate,
                            cfg.can.data_bitrate if cfg.can.fd else None)


def _ms(us: int | float) -> str:
    return f"{us / 1000:g} ms"


def periods_text(cfg: Config) -> str:
    """Which frame is sent how often and which key says so, e.g. "EHSS_Sensor, EHSS_Position
    every 1 ms (controller.sample_period_s), EHSS_Status every 100 ms (can.status.period_s,
    by default)"."""
    groups: dict[tuple[int, str], list[str]] = {}
    for s in sent_frames(cfg):
        groups.setdefault((s.frame.period_us, s.period_key), []).append(s.frame.name)
    parts = []
    for (us, k), names in groups.items():
        how = k if written(cfg, k) else f"{k}, by default"
        parts.append(f"{', '.join(names)} every {_ms(us)} ({how})")
    return "; ".join(parts)


def _rate_text(cfg: Config) -> str:
    given = "" if written(cfg, "firmware.can_bitrate") else ", by default"
    text = f"firmware.can_bitrate = {cfg.firmware.can_bitrate} bit/s{given}"
    if cfg.can.fd:
        data = (f"can.data_bitrate = {cfg.can.data_bitrate} bit/s" if cfg.can.data_bitrate
                else "no bit-rate switch (can.data_bitrate = 0)")
        text += f", CAN FD data phase at {data}"
    return text


def check(cfg: Config) -> BusLoad:
    """The analysis of ``cfg``'s set; a :class:`ConfigError` where it cannot work on its bus,
    a :class:`BusLoadWarning` where it leaves less than the budget's room for other traffic."""
    load = analyse(cfg)
    worst, nominal = float(load.load_worst), float(load.load_nominal)
    fd_helps = not cfg.can.fd and cfg.can.profile != "cia408"
    if worst > 1.0:
        raise ConfigError("firmware.can_bitrate", f"the CAN message set needs {100 * worst:.1f} "
                          f"% of the bus in the worst case ({100 * nominal:.1f} % without stuff "
                          f"bits) at {_rate_text(cfg)}: {periods_text(cfg)}; allowed: at most "
                          "100 %: a higher bit rate or a longer control period"
                          + (", or can.fd = true" if fd_helps else ""))
    keys = {s.frame.name: s for s in sent_frames(cfg)}
    for r in load.rows:
        if not r.meets_period:
            m, s = r.frame, keys[r.frame.name]
            wait = ("may never get the bus" if r.response_worst is None
                    else f"may take {float(r.response_worst) * 1e6:.1f} us from queued to sent")
            raise ConfigError(s.period_key, f"{m.name} (id 0x{m.frame_id:03X}) {wait}, "
                              f"longer than its period of {_ms(m.period_us)}, at "
                              f"{_rate_text(cfg)} with the set at {100 * worst:.1f} % of the "
                              f"bus worst case ({periods_text(cfg)}); allowed: a response "
                              "time within the period: a higher bit rate, a longer period or "
                              f"a lower identifier ({s.id_key})")
    budget = cfg.can.max_bus_load
    if worst > budget:
        warnings.warn(BusLoadWarning(
            f"the CAN message set needs {100 * worst:.1f} % of the bus in the worst case at "
            f"{_rate_text(cfg)} ({periods_text(cfg)}), more than can.max_bus_load = {budget:g}: "
            f"{100 * (1 - worst):.1f} % is left for other traffic"), stacklevel=2)
    return load
