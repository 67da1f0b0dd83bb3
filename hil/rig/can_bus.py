"""Bus specs (``INTERFACE:CHANNEL[,key=value...]``) and opening python-can buses for the rig.

A spec names any interface python-can knows (``can.interfaces.VALID_INTERFACES``: socketcan,
virtual, udp_multicast, pcan, kvaser, gs_usb, slcan, ...), its channel, and keyword arguments
for that interface's Bus (``bitrate``, ``data_bitrate``, ``fd``, ``host``, ``port``, ...; each
value converted with python-can's own ``cast_from_string``: int, float, true/false, else text).
``udp_multicast`` without a channel gets this run's own group. A :class:`BusSpec` prints back as
the same text, so the plant process reopens exactly the bus the host opened; buses are opened
with that spec alone (``ignore_config``), and never receive their own frames. A run's spec
follows its config (:func:`for_config`): the bit rate, and on a CAN FD set ``fd=true`` and the
data bit rate; a spec that says otherwise is refused.

Without ``--bus`` (:func:`default_bus`): python-can's configuration when it names an interface
(``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``/``CAN_CONFIG`` in the environment, then
``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc``, as ``can.util.load_config`` reads
them); else ``socketcan:vcan0`` where that interface exists; else ``virtual:ehss``.

Where each party runs: on ``virtual`` every party is a thread of the host process (python-can's
virtual channels are module-level objects, so a second process would see an empty bus); the
plant keeps its own thread and its own Bus instance, and talks to the others only in frames.
On every other interface the plant is a separate OS process (``python -m
ehss.hil.rig.plant_peer``) that opens the same spec. The native node and plant are always processes
of their own: on ``socketcan`` they open a raw AF_CAN socket themselves; elsewhere they speak
struct can_frame records (CAN FD: struct canfd_frame) on stdin/stdout and a bridge thread here
copies them to and from a Bus of their own (:class:`ehss.hil.rig.stdio_bridge.StdioBridge`).
So a hardware adapter is opened once per party (log, host, plant, node): a driver that allows
one open per channel needs its channel exposed as SocketCAN (most Linux adapters are) instead.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import socket
import sys
from dataclasses import dataclass
from typing import Any, Iterator

import can
import can.interfaces
import can.util

from ehss.config import Config
from ehss.config.errors import EhssError

DEFAULT_VIRTUAL = "virtual:ehss"
# interfaces whose bit rate is not the Bus's to set (the kernel's, or no wire at all)
NO_BITRATE = ("socketcan", "virtual", "udp_multicast", "socketcand")
# keys the rig sets itself, or that are not Bus keyword arguments
RESERVED_KEYS = ("interface", "bustype", "channel", "receive_own_messages", "ignore_config",
                 "config_context", "timing")
_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# where python-can looks for its configuration, for messages
CONFIG_SOURCES = ("python-can's configuration (CAN_INTERFACE, CAN_CHANNEL, CAN_BITRATE, "
                  "CAN_CONFIG; " + ", ".join(can.util.CONFIG_FILES) + ")")

# what a missing driver needs, for the common interfaces (python-can's own extras where it has
# one); any other interface gets the library's message alone
DRIVERS = {
    "pcan": "PEAK's PCAN-Basic library (libpcanbasic, from peak-system.com; "
            "pip install 'python-can[pcan]' for its timestamps)",
    "kvaser": "Kvaser CANlib (libcanlib, the linuxcan driver from kvaser.com)",
    "gs_usb": "pip install 'python-can[gs-usb]' (gs-usb and pyusb) and the libusb-1.0 library",
    "serial": "pip install 'python-can[serial]' (pyserial)",
    "slcan": "pip install 'python-can[serial]' (pyserial)",
    "robotell": "pip install 'python-can[serial]' (pyserial)",
    "seeedstudio": "pip install 'python-can[seeedstudio]' (pyserial)",
    "cantact": "pip install 'python-can[cantact]'",
    "canalystii": "pip install 'python-can[canalystii]'",
    "neovi": "pip install 'python-can[neovi]' (python-ics) and Intrepid's libicsneo",
    "nixnet": "NI-XNET and pip install 'python-can[nixnet]' (Windows only)",
    "vector": "Vector's XL Driver Library (Windows only)",
    "ixxat": "IXXAT's VCI driver (Windows only)",
    "nican": "NI-CAN (Windows, 32-bit Python only)",
    "systec": "SYSTEC's USB-CANmodul driver (Windows only)",
    "usb2can": "8devices' USB2CAN driver and pip install pywin32 (Windows only)",
    "etas": "ETAS BOA (Windows only)",
    "iscan": "the IS-CAN driver library (iscandrv)",
    "udp_multicast": "pip install 'python-can[multicast]' (msgpack)",
}


def default_udp_group() -> str:
    """This run's own multicast group (from the process id): two runs on udp_multicast without
    a group do not hear each other."""
    pid = os.getpid()
    return f"239.74.{(pid >> 8) & 0xFF}.{pid & 0xFF}"


@dataclass(frozen=True)
class BusSpec:
    """A python-can interface, its channel and its Bus keyword arguments (as given, text)."""

    interface: str
    channel: str
    options: tuple[tuple[str, str], ...] = ()

    def __str__(self) -> str:
        return f"{self.interface}:{self.channel}" + "".join(f",{k}={v}" for k, v in self.options)

    @property
    def in_process(self) -> bool:
        """Parties must share this process (python-can's virtual bus)."""
        return self.interface == "virtual"

    def kwargs(self) -> dict[str, Any]:
        """The options as python-can converts configuration text (int, float, bool, text)."""
        return {k: can.util.cast_from_string(v) for k, v in self.options}

    def option(self, key: str) -> str | None:
        return dict(self.options).get(key)


def interfaces() -> list[str]:
    """Every interface name python-can accepts here (its own and plug-ins)."""
    return sorted(can.interfaces.VALID_INTERFACES)


def _allowed() -> str:
    return (f"allowed: INTERFACE:CHANNEL[,key=value...] with INTERFACE one of "
            f"{', '.join(interfaces())} (e.g. socketcan:vcan0, virtual:NAME, "
            "udp_multicast[:GROUP], pcan:PCAN_USBBUS1,bitrate=500000)")


def parse_bus(spec: str, what: str = "--bus") -> BusSpec:
    """``INTERFACE:CHANNEL[,key=value...]`` -> BusSpec, or an EhssError naming what is allowed."""
    if not isinstance(spec, str) or not spec:
        raise EhssError(f"{what}: got {spec!r}; {_allowed()}")
    head, *opts = spec.split(",")
    iface, _, chan = head.partition(":")
    if iface not in can.interfaces.VALID_INTERFACES:
        raise EhssError(f"{what}: got {spec!r}: unknown interface {iface!r}; {_allowed()}")
    if iface == "udp_multicast":
        chan = chan or default_udp_group()
    if not chan or any(c.isspace() for c in chan):
        raise EhssError(f"{what}: got {spec!r}: missing or bad channel; {_allowed()}")
    if iface == "socketcan" and (len(chan) > 15 or "/" in chan):
        raise EhssError(f"{what}: got {spec!r}: {chan!r} is not an interface name; "
                        f"{_allowed()}")
    options: list[tuple[str, str]] = []
    for opt in opts:
        key, eq, val = opt.partition("=")
        if not eq or not _KEY.match(key) or not val or any(c.isspace() for c in val):
            raise EhssError(f"{what}: got {spec!r}: option {opt!r} is not key=value; "
                            f"{_allowed()}")
        if key in RESERVED_KEYS:
            raise EhssError(f"{what}: got {spec!r}: option {key!r} is not allowed (the rig "
                            f"sets it or it is no Bus argument; reserved: "
                            f"{', '.join(RESERVED_KEYS)})")
        if key in dict(options):
            raise EhssError(f"{what}: got {spec!r}: option {key!r} given twice")
        options.append((key, val))
    bs = BusSpec(iface, chan, tuple(options))
    rate = bs.option("bitrate")
    if rate is not None and not isinstance(can.util.cast_from_string(rate), int):
        raise EhssError(f"{what}: got {spec!r}: bitrate={rate} is not a whole number of bit/s")
    return bs


def with_bitrate(bs: BusSpec, bitrate: int) -> BusSpec:
    """``bs`` at the config's bit rate (``firmware.can_bitrate``): added where the interface
    sets one and the spec gives none; a spec that gives another rate is an EhssError (the
    controller would not hear it)."""
    given = bs.option("bitrate")
    if given is not None:
        if int(given) != bitrate:
            raise EhssError(f"--bus {bs}: bitrate={given} differs from the config's "
                            f"firmware.can_bitrate {bitrate}; allowed: bitrate={bitrate} "
                            "or none (the config's is used)")
        return bs
    if bs.interface in NO_BITRATE:
        return bs
    return BusSpec(bs.interface, bs.channel, (*bs.options, ("bitrate", str(bitrate))))


def message(frame_id: int, data: bytes, fd: bool = False, brs: bool = False) -> Any:
    """A data frame of the rig (11-bit identifier), CAN FD with or without the bit-rate switch
    on a CAN FD set (:attr:`ehss.codegen.protocol.Codec.fd`, ``.brs``)."""
    return can.Message(arbitration_id=frame_id, data=data, is_extended_id=False, is_fd=fd,
                       bitrate_switch=brs)


def with_can_fd(bs: BusSpec, fd: bool, data_bitrate: int) -> BusSpec:
    """``bs`` for the config's CAN FD setting (``can.fd``, ``can.data_bitrate``): ``fd=true``
    added on a CAN FD set where the spec gives no ``fd`` (SocketCAN and the adapters' drivers
    take CAN FD frames only then), the data bit rate where the interface sets bit rates and the
    spec gives none; an ``fd`` or ``data_bitrate`` that disagrees with the config is an
    EhssError naming both."""
    given = bs.option("fd")
    if given is not None:
        value = can.util.cast_from_string(given)
        if not isinstance(value, bool) or value != fd:
            want = "true" if fd else "false"
            raise EhssError(f"--bus {bs}: fd={given} differs from the config's can.fd = "
                            f"{want}; allowed: fd={want} or none (the config's is used)")
    rate = bs.option("data_bitrate")
    if rate is not None:
        value = can.util.cast_from_string(rate)
        want_rate = data_bitrate if fd and data_bitrate else None
        if value != want_rate:
            allowed = f"data_bitrate={want_rate} or none" if want_rate else "none"
            raise EhssError(f"--bus {bs}: data_bitrate={rate} differs from the config's "
                            f"can.data_bitrate {data_bitrate if fd else '(classic CAN: none)'};"
                            f" allowed: {allowed}")
    opts = list(bs.options)
    if fd and given is None:
        opts.append(("fd", "true"))
    if fd and data_bitrate and rate is None and bs.interface not in NO_BITRATE:
        opts.append(("data_bitrate", str(data_bitrate)))
    return BusSpec(bs.interface, bs.channel, tuple(opts))


def for_config(bs: BusSpec, cfg: Config) -> BusSpec:
    """``bs`` at the config's bit rates and CAN FD setting (:func:`with_bitrate`,
    :func:`with_can_fd`)."""
    return with_can_fd(with_bitrate(bs, cfg.firmware.can_bitrate), cfg.can.fd,
                       cfg.can.data_bitrate)


RCVBUF_BYTES = 8 << 20   # ~10,000 CAN frames of kernel buffer (truesize ~ 800 B a frame)


def deep_rcvbuf(bus: Any) -> None:
    """Give a SocketCAN bus of the host a deep receive buffer: a host slower than the run
    (Python in the emulated VM beside two native peers) then falls behind instead of losing
    frames in the kernel (the default buffer holds a few hundred). A no-op elsewhere."""
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return
    # SO_RCVBUFFORCE (Linux 33, absent from Python's socket module) passes rmem_max as root
    force = getattr(socket, "SO_RCVBUFFORCE", 33 if sys.platform.startswith("linux") else None)
    try:
        sock.setsockopt(socket.SOL_SOCKET, force or socket.SO_RCVBUF, RCVBUF_BYTES)
    except OSError:             # not root: as deep as net.core.rmem_max allows
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
        except OSError:
            pass


def socketcan_available(ifname: str = "vcan0") -> bool:
    """True when this kernel has AF_CAN and the interface exists."""
    if not os.path.exists(f"/sys/class/net/{ifname}"):
        return False
    try:
        s = socket.socket(socket.PF_CAN, socket.SOCK_RAW, socket.CAN_RAW)  # type: ignore[attr-defined]
    except (OSError, AttributeError):
        return False
    s.close()
    return True


def configured_bus() -> BusSpec | None:
    """The bus python-can's configuration names (see the module docstring), or None when it
    names no interface."""
    try:
        # the interface each source names, in python-can's order (the first one wins)
        named = [n for src in (can.rc, can.util.load_environment_config(),
                               can.util.load_file_config())
                 if (n := src.get("interface") or src.get("bustype"))]
        if not named:
            return None
        conf = dict(can.util.load_config())
    except ValueError as e:      # CAN_CONFIG that is no JSON, a bad port, a bad state
        raise EhssError(f"{CONFIG_SOURCES}: {e}") from None
    except can.CanInterfaceNotImplementedError:
        raise EhssError(f"{CONFIG_SOURCES}: unknown interface {named[0]!r}; allowed: "
                        f"{', '.join(interfaces())}") from None
    iface, chan = conf.pop("interface"), conf.pop("channel", None)
    if chan is None:
        chan = {"virtual": DEFAULT_VIRTUAL.partition(":")[2],
                "udp_multicast": default_udp_group()}.get(iface)
        if chan is None:
            raise EhssError(f"{CONFIG_SOURCES} names interface {iface!r} but no channel; "
                            "allowed: CAN_CHANNEL or channel = ... beside it, or --bus")
    opts = "".join(f",{k}={v}" for k, v in conf.items()
                   if k not in RESERVED_KEYS and isinstance(v, (str, int, float, bool)))
    return parse_bus(f"{iface}:{chan}{opts}", what=CONFIG_SOURCES)


def default_bus() -> str:
    """The bus of a run without ``--bus``: python-can's configuration, else
    ``socketcan:vcan0`` where it exists, else the in-process virtual bus."""
    conf = configured_bus()
    if conf is not None:
        return str(conf)
    return "socketcan:vcan0" if socketcan_available("vcan0") else DEFAULT_VIRTUAL


@contextlib.contextmanager
def _quiet_can_logging() -> Iterator[None]:
    """python-can's interface modules log warnings while they load ("library not found"):
    the error raised after them says it once."""
    log = logging.getLogger("can")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _driver_missing(e: Exception) -> bool:
    """The error of a driver that did not load (a module or shared library missing), not of a
    device or address that is not there (an OSError with an errno)."""
    return (isinstance(e, (ImportError, NameError, can.CanInterfaceNotImplementedError))
            or (isinstance(e, OSError) and e.errno is None))


def open_bus(spec: BusSpec | str) -> Any:
    """A python-can Bus on ``spec`` alone (no configuration file merged in) that does not
    receive its own frames; an EhssError of one line when it cannot be opened, naming what a
    missing driver needs."""
    bs = parse_bus(spec) if isinstance(spec, str) else spec
    try:
        with _quiet_can_logging():
            return can.Bus(interface=bs.interface, channel=bs.channel, ignore_config=True,
                           **bs.kwargs(), receive_own_messages=False)
    # a driver fails as it likes (OSError, ImportError, NameError, TypeError for an option it
    # does not take, ...): each is one line naming the bus
    except Exception as e:  # noqa: BLE001
        why = " ".join(str(e).split()) or type(e).__name__
        hint = ""
        if bs.interface == "socketcan":
            hint = (" (this kernel has no SocketCAN or no such interface: run `make vcan` on "
                    "an ordinary Linux host, tests/vm/run_vm_tier.sh here, or use "
                    f"--bus {DEFAULT_VIRTUAL})")
        elif bs.interface in DRIVERS and _driver_missing(e):
            hint = f" (the {bs.interface} interface needs {DRIVERS[bs.interface]})"
        raise EhssError(f"--bus {bs}: cannot open: {why}{hint}") from None
