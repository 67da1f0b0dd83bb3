"""A config's message set against its bus: the analysis of :mod:`ehss.codegen.bus_load` for the
frames of :mod:`ehss.codegen.dbc` at ``firmware.can_bitrate`` (and, on CAN FD, their data
phase at ``can.data_bitrate``), and what the generator does with it. Pure (a warning is the
one thing it may raise besides an error).

:func:`check` refuses a set that needs more than the whole bus in the worst case, or a frame
that may wait longer than its period for the bus, and warns where the worst case is above
``can.max_bus_load``; each message names the bit rate, the periods (under the keys the user
wrote: a period that follows the control period is ``controller.sample_period_s``'s) and the
load.
"""

from __future__ import annotations

import warnings

from ehss.config import Config, written
from ehss.config.errors import BusLoadWarning, ConfigError

from . import bus_load
from .bus_load import BusLoad, Frame
from .dbc import MsgSpec, message_specs


def frames(cfg: Config) -> list[Frame]:
    """The periodic frames of the config's message set."""
    return [Frame(m.name, m.frame_id, m.length, m.period_us, fd=cfg.can.fd)
            for m in message_specs(cfg)]


def analyse(cfg: Config) -> BusLoad:
    """At ``firmware.can_bitrate``; CAN FD frames' data phase at ``can.data_bitrate`` (0: the
    same rate)."""
    return bus_load.analyse(frames(cfg), cfg.firmware.can_bitrate,
                            cfg.can.data_bitrate if cfg.can.fd else None)


def _period_key(cfg: Config, m: MsgSpec) -> str:
    """The key a message's period comes from: its own where the user wrote it, else the
    control period's for the frames sent every period, else its own default."""
    own = f"can.{m.key}.period_s"
    if written(cfg, own) or m.key == "status":
        return own
    return "controller.sample_period_s"


def _ms(us: int | float) -> str:
    return f"{us / 1000:g} ms"


def periods_text(cfg: Config) -> str:
    """Which frame is sent how often and which key says so, e.g. "EHSS_Sensor, EHSS_Position
    every 1 ms (controller.sample_period_s), EHSS_Status every 100 ms (can.status.period_s,
    by default)"."""
    groups: dict[tuple[int, str], list[str]] = {}
    for m in message_specs(cfg):
        groups.setdefault((m.period_us, _period_key(cfg, m)), []).append(m.name)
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
    if worst > 1.0:
        raise ConfigError("firmware.can_bitrate", f"the CAN message set needs {100 * worst:.1f} "
                          f"% of the bus in the worst case ({100 * nominal:.1f} % without stuff "
                          f"bits) at {_rate_text(cfg)}: {periods_text(cfg)}; allowed: at most "
                          "100 %: a higher bit rate or a longer control period"
                          + ("" if cfg.can.fd else ", or can.fd = true"))
    specs = {m.name: m for m in message_specs(cfg)}
    for r in load.rows:
        if not r.meets_period:
            m = specs[r.frame.name]
            wait = ("may never get the bus" if r.response_worst is None
                    else f"may take {float(r.response_worst) * 1e6:.1f} us from queued to sent")
            raise ConfigError(_period_key(cfg, m), f"{m.name} (id 0x{m.frame_id:03X}) {wait}, "
                              f"longer than its period of {_ms(m.period_us)}, at "
                              f"{_rate_text(cfg)} with the set at {100 * worst:.1f} % of the "
                              f"bus worst case ({periods_text(cfg)}); allowed: a response "
                              "time within the period: a higher bit rate, a longer period or "
                              f"a lower identifier (can.{m.key}.id)")
    budget = cfg.can.max_bus_load
    if worst > budget:
        warnings.warn(BusLoadWarning(
            f"the CAN message set needs {100 * worst:.1f} % of the bus in the worst case at "
            f"{_rate_text(cfg)} ({periods_text(cfg)}), more than can.max_bus_load = {budget:g}: "
            f"{100 * (1 - worst):.1f} % is left for other traffic"), stacklevel=2)
    return load
