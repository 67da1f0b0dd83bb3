"""The CANopen device (firmware/core co_*.c, ehss_cia408.c over the generated object dictionary)
as a master sees it: the ``canopen`` package's RemoteNode, built from the generated EDS, on
python-can's virtual bus against the C hosted by hil/rig/canopen_node.py. NMT commands,
heartbeat, SDO reads and writes of every entry with its access rights, segmented transfers,
abort codes, PDO remapping, the CiA 408 state machine, EMCY for each fault and its inhibit time
0x1015, and a loop step whose valve command is the generated loop's.

The tests marked ``BOTH_NODES`` (and two of the faults) run against the native node too
(firmware/linux/main_canopen.c, bridged to the virtual bus over its stdio records): one of each
code path the two hosts do not share (the dispatch of every kind of frame, the timers on the
native clock, SDO segments)."""

from __future__ import annotations

import dataclasses
import itertools
import struct
import time
from pathlib import Path
from typing import Any, Iterator

import can
import canopen
import pytest

from ehss import config
from ehss.codegen.cache import generated_dir
from ehss.hil.rig.can_bus import parse_bus
from ehss.hil.rig.canopen_node import build_canopen_python_node
from ehss.hil.rig.controller_nodes import make_node

NODE = 16
_channels = itertools.count()


@pytest.fixture(scope="module")
def co_cfg(bench_cfg: config.Config) -> config.Config:
    can_ = dataclasses.replace(bench_cfg.can, profile="cia408", node_id=NODE)
    return bench_cfg.replace(can=can_)


@pytest.fixture(scope="module")
def gen(co_cfg: config.Config) -> Path:
    return generated_dir(co_cfg)


class Rig:
    """The device, a canopen master for it and a raw bus to send frames on."""

    def __init__(self, cfg: config.Config, gen: Path, kind: str = "python") -> None:
        ch = f"co-test-{next(_channels)}"
        self.cfg = cfg
        self.device = make_node(kind, cfg, gen, parse_bus(f"virtual:{ch}"),
                                compensator=cfg.controller.compensator, lockstep=False)
        self.net = canopen.Network()
        self.net.NOTIFIER_CYCLE = 0.05               # its stop waits one cycle
        self.net.connect(interface="virtual", channel=ch, receive_own_messages=False)
        self.node = self.net.add_node(NODE, str(gen / "ehss.eds"))
        self.node.sdo.RESPONSE_TIMEOUT = 2.0     # a loaded machine answers late, not never
        self.raw = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
        self.device.start()
        time.sleep(0.02)

    def send(self, cob: int, data: bytes = b"") -> None:
        self.raw.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))

    def wait_for(self, cob: int, timeout: float = 3.0) -> can.Message:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.raw.recv(0.05)
            if m is not None and m.arbitration_id == cob:
                return m
        raise AssertionError(f"no frame 0x{cob:03X} within {timeout} s")

    def drain(self) -> None:
        while self.raw.recv(0.0) is not None:
            pass

    def close(self) -> dict[str, Any]:
        stats = self.device.stop()
        self.net.disconnect()
        self.raw.shutdown()
        return stats


@pytest.fixture
def rig(request: pytest.FixtureRequest, co_cfg: config.Config, gen: Path) -> Iterator[Rig]:
    """The python node, or the node ``kind`` a test names with :data:`BOTH_NODES`."""
    r = Rig(co_cfg, gen, getattr(request, "param", "python"))
    yield r
    stats = r.close()
    assert stats["tx_failed"] == 0 and stats["rx_frames"] > 0


BOTH_NODES = pytest.mark.parametrize("rig", ["python", "native"], indirect=True)


def _abort(fn: Any) -> int:
    with pytest.raises(canopen.SdoAbortedError) as e:
        fn()
    return int(e.value.code)


# -- NMT and heartbeat -------------------------------------------------------------------------

@BOTH_NODES
def test_boot_up_and_every_nmt_command(rig: Rig) -> None:
    n = rig.node
    n.nmt.send_command(0x82)                        # reset communication: a boot-up
    n.nmt.wait_for_bootup(1.0)
    assert n.nmt.state == "PRE-OPERATIONAL"
    for command, state in (("OPERATIONAL", "OPERATIONAL"), ("STOPPED", "STOPPED"),
                           ("PRE-OPERATIONAL", "PRE-OPERATIONAL")):
        n.nmt.state = command
        n.nmt.wait_for_heartbeat(1.0)
        n.nmt.wait_for_heartbeat(1.0)              # the one after the command
        assert n.nmt.state == state
    n.sdo[0x2130].raw = "kept"
    n.nmt.send_command(0x81)                        # reset node: every value back
    n.nmt.wait_for_bootup(1.0)
    assert n.sdo[0x2130].raw == ""


def test_stopped_answers_no_sdo(rig: Rig) -> None:
    rig.node.nmt.state = "STOPPED"
    time.sleep(0.05)
    rig.node.sdo.RESPONSE_TIMEOUT = 0.2
    with pytest.raises(canopen.SdoCommunicationError):
        rig.node.sdo[0x1000].raw


@BOTH_NODES
def test_heartbeat_producer_follows_0x1017(rig: Rig) -> None:
    rig.node.sdo[0x1017].raw = 20
    rig.drain()
    t0 = time.monotonic()
    stamps = []
    while time.monotonic() - t0 < 0.5:
        m = rig.raw.recv(0.05)
        if m is not None and m.arbitration_id == 0x700 + NODE:
            stamps.append(m.timestamp)
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert len(stamps) >= 5 and (stamps[-1] - stamps[0]) / len(gaps) >= 0.019
    if rig.device.kind == "python":
        # (the native node's frames are stamped when the stdio bridge puts them on the bus,
        # each a pipe's latency late: only their mean gap is the node's)
        assert min(gaps) >= 0.019
    rig.node.sdo[0x1017].raw = 0
    rig.drain()
    time.sleep(0.2)
    assert all(m.arbitration_id != 0x700 + NODE for m in iter(lambda: rig.raw.recv(0.0), None))


# -- SDO ---------------------------------------------------------------------------------------

def _entries(node: Any) -> Iterator[tuple[int, int, Any]]:
    for obj in node.object_dictionary.values():
        if isinstance(obj, canopen.objectdictionary.ODVariable):
            yield obj.index, 0, obj
        else:
            for sub in obj.values():
                yield obj.index, sub.subindex, sub


@BOTH_NODES
def test_every_entry_reads_its_eds_default_and_keeps_its_access(rig: Rig) -> None:
    n = rig.node
    for index, sub, var in _entries(n):
        try:
            raw = n.sdo.upload(index, sub)
        except canopen.SdoAbortedError as e:
            raise AssertionError(f"0x{index:04X} sub {sub}: {e}") from None
        if var.default is not None and var.data_type != canopen.objectdictionary.VISIBLE_STRING:
            assert var.decode_raw(raw) == var.default, f"0x{index:04X} sub {sub}"
        if var.access_type in ("ro", "const"):
            # (a string's first bytes, expedited: the canopen client hangs when the initiate
            # of a segmented download is aborted and its stream is collected later)
            data = raw[:4] or b"x"
            try:
                code = _abort(lambda: n.sdo.download(index, sub, data))
            except canopen.SdoCommunicationError as e:
                raise AssertionError(f"0x{index:04X} sub {sub}: {e}") from None
            assert code == 0x06010002, f"0x{index:04X} sub {sub}"


def test_rw_entries_write_and_read_back(rig: Rig) -> None:
    n = rig.node
    n.sdo[0x1017].raw = 250
    assert n.sdo[0x1017].raw == 250
    n.sdo[0x2102].raw = 0
    assert n.sdo[0x2102].raw == 0
    n.sdo[0x6040].raw = 0x1
    assert n.sdo[0x6041].raw & 0xF == 0x9          # DISABLED


@BOTH_NODES
def test_segmented_transfers_both_ways(rig: Rig) -> None:
    n = rig.node
    assert n.sdo[0x1008].raw == f"ehss {rig.cfg.name}"    # segmented upload (> 4 bytes)
    text = "axis 3, press line 2 left side"                # segmented download
    n.sdo[0x2130].raw = text
    assert n.sdo[0x2130].raw == text
    n.sdo[0x2130].raw = "ab"                               # expedited, the rest cleared
    assert n.sdo[0x2130].raw == "ab"
    too_long = ("x" * 33).encode()
    assert _abort(lambda: n.sdo.download(0x2130, 0, too_long)) == 0x06070012


@BOTH_NODES
def test_abort_codes(rig: Rig) -> None:
    n = rig.node
    assert _abort(lambda: n.sdo.upload(0x5000, 0)) == 0x06020000      # no object
    assert _abort(lambda: n.sdo.upload(0x1018, 9)) == 0x06090011      # no sub-index
    assert _abort(lambda: n.sdo.download(0x1017, 0, b"\x01")) == 0x06070010   # wrong length
    assert _abort(lambda: n.sdo.download(0x6042, 0, b"\x02")) == 0x06090030   # value
    assert _abort(lambda: n.sdo.download(0x1003, 0, b"\x01")) == 0x06090030
    assert _abort(lambda: n.sdo.download(0x1400, 2, b"\xF5")) == 0x06090030   # type 245
    assert _abort(lambda: n.sdo.download(0x1800, 1, struct.pack("<I", 0x20000181))) \
        == 0x06090030                                                      # 29-bit
    rig.drain()
    rig.send(0x600 + NODE, bytes([0xC0, 0, 0x10, 0, 0, 0, 0, 0]))        # block download
    m = rig.wait_for(0x580 + NODE)
    assert m.data[0] == 0x80 and struct.unpack("<I", m.data[4:])[0] == 0x05040001
    rig.drain()
    rig.send(0x600 + NODE, bytes([0x60, 0, 0, 0, 0, 0, 0, 0]))           # stray segment
    m = rig.wait_for(0x580 + NODE)
    assert struct.unpack("<I", m.data[4:])[0] == 0x05040001


def test_segment_with_a_wrong_toggle_is_aborted(rig: Rig) -> None:
    rig.drain()
    rig.send(0x600 + NODE, bytes([0x40, 0x08, 0x10, 0, 0, 0, 0, 0]))     # upload 0x1008
    assert rig.wait_for(0x580 + NODE).data[0] == 0x41
    rig.send(0x600 + NODE, bytes([0x70, 0, 0, 0, 0, 0, 0, 0]))           # toggle 1 first
    m = rig.wait_for(0x580 + NODE)
    assert m.data[0] == 0x80 and struct.unpack("<I", m.data[4:])[0] == 0x05030000


# -- PDOs, the state machine and the loop ------------------------------------------------------

def _sensors(rig: Rig, p1: int, ps: int, pr: int, pos: int, temp_dc: int = 400) -> None:
    rig.send(0x300 + NODE, struct.pack("<HHHH", p1, p1, ps, pr))
    rig.send(0x400 + NODE, struct.pack("<ih", pos, temp_dc))


def _activate(rig: Rig) -> None:
    n = rig.node
    n.nmt.state = "OPERATIONAL"
    time.sleep(0.02)
    for cw in (0x1, 0x3, 0x7):
        n.sdo[0x6040].raw = cw
    assert n.sdo[0x6041].raw & 0xF == 0xF          # ACTIVE


def _tpdo1(rig: Rig) -> tuple[int, int, int, int, int]:
    m = rig.wait_for(0x180 + NODE)
    return struct.unpack("<HhhBB", bytes(m.data))


@BOTH_NODES
def test_a_sync_step_commands_what_the_generated_loop_computes(rig: Rig, gen: Path) -> None:
    _activate(rig)
    mod = build_canopen_python_node(gen)       # the generated loop, as the reference
    lib, ffi = mod.lib, mod.ffi
    loop = ffi.new("ehss_loop_t *")
    lib.ehss_loop_init(loop)
    lib.ehss_loop_set_oil_temp(loop, 400)
    for ref, pos, p1 in ((100_000, 99_000, 20_000), (50_000, 52_000, 12_000)):
        rig.drain()
        rig.send(0x200 + NODE, struct.pack("<Hi", 0x7, ref))
        _sensors(rig, p1, 25_000, 0, pos)
        rig.send(0x080)
        status, u_cmd, u_dem, flags, fault = _tpdo1(rig)
        want = lib.ehss_loop_step(loop, ref, pos, p1, 25_000, 0)
        assert (status & 0xF, fault) == (0xF, 0)
        assert (u_cmd, u_dem, flags) == (want, loop.u_demand_q15, loop.flags)


@BOTH_NODES
def test_pdo_remapping_in_pre_operational_only(rig: Rig) -> None:
    n = rig.node
    n.tpdo.read()
    t2 = n.tpdo[2]
    t2.clear()
    t2.add_variable(0x2110, 4)                     # dp_in_use
    t2.add_variable(0x6041)                        # status word
    t2.trans_type = 1
    t2.enabled = True
    t2.save()
    _activate(rig)
    _sensors(rig, 20_000, 25_000, 0, 100_000)
    rig.send(0x200 + NODE, struct.pack("<Hi", 0x7, 100_000))
    rig.drain()
    rig.send(0x080)
    m = rig.wait_for(0x280 + NODE)
    assert len(m.data) == 4 and struct.unpack("<HH", bytes(m.data))[1] & 0xF == 0xF
    code = _abort(lambda: n.sdo.download(0x1A01, 0, b"\x00"))
    assert code == 0x08000022                      # operational: no remapping
    n.nmt.state = "PRE-OPERATIONAL"
    time.sleep(0.02)
    assert _abort(lambda: n.sdo.download(0x1A01, 0, b"\x00")) == 0x06010000   # still valid
    n.sdo.download(0x1801, 1, struct.pack("<I", 0x80000000 | (0x280 + NODE)))
    n.sdo.download(0x1A01, 0, b"\x00")
    n.sdo.download(0x1A01, 1, struct.pack("<I", 0x60410010))
    assert _abort(lambda: n.sdo.download(0x1A01, 1, struct.pack("<I", 0x60400010))) \
        == 0x06040041                              # 0x6040 is an input, not for a TPDO
    assert _abort(lambda: n.sdo.download(0x1A01, 1, struct.pack("<I", 0x50000010))) \
        == 0x06020000
    for s in range(1, 4):
        n.sdo.download(0x1A01, s, struct.pack("<I", 0x66100120))
    assert _abort(lambda: n.sdo.download(0x1A01, 0, b"\x03")) == 0x06040042   # 96 bits


def test_fault_reset_needs_the_state_machine_raised_again(rig: Rig) -> None:
    _activate(rig)
    n = rig.node
    rig.drain()
    _sensors(rig, 60_000, 25_000, 0, 100_000)      # above the pressure full scale
    rig.send(0x200 + NODE, struct.pack("<Hi", 0x7, 100_000))
    rig.send(0x080)
    emcy = rig.wait_for(0x080 + NODE)
    assert struct.unpack("<H", bytes(emcy.data[:2]))[0] == 0x7310 and emcy.data[3] == 1
    assert n.sdo[0x6041].raw & 0xF == 0x1          # FAULT_DISABLED
    assert n.sdo[0x1001].raw & 0x21 == 0x21 and n.sdo[0x1003][1].raw == 0x7310
    n.sdo[0x6040].raw = 0xF                        # R rising
    assert n.sdo[0x6041].raw & 0xF == 0x9          # capped at DISABLED
    n.sdo[0x6040].raw = 0x1
    n.sdo[0x6040].raw = 0x7
    assert n.sdo[0x6041].raw & 0xF == 0xF
    n.sdo[0x1003][0].raw = 0
    assert n.sdo[0x1003][0].raw == 0


def _emcys(rig: Rig, seconds: float) -> list[tuple[int, float]]:
    """The EMCYs (error code, time stamp) heard within ``seconds``."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = rig.raw.recv(0.02)
        if m is not None and m.arbitration_id == 0x080 + NODE:
            out.append((struct.unpack("<H", bytes(m.data[:2]))[0], m.timestamp))
    return out


def test_the_emcy_inhibit_time_is_0x1015_rw(rig: Rig) -> None:
    n = rig.node
    assert n.sdo[0x1015].raw == 10 * rig.cfg.can.emcy_inhibit_ms        # 100 us units
    assert n.object_dictionary[0x1015].access_type == "rw"
    for value in (0, 65535, 250):
        n.sdo[0x1015].raw = value
        assert n.sdo[0x1015].raw == value
    assert _abort(lambda: n.sdo.download(0x1015, 0, b"\x01")) == 0x06070010   # 1 byte
    n.nmt.send_command(0x82)                        # reset communication: the boot value
    n.nmt.wait_for_bootup(1.0)
    assert n.sdo[0x1015].raw == 10 * rig.cfg.can.emcy_inhibit_ms


@BOTH_NODES
def test_an_emcy_within_the_inhibit_time_is_held_then_sent(rig: Rig) -> None:
    """0x1015 = 100 ms: of an RPDO too short, one too long and that one again, the first EMCY
    goes out at once, the second is held until 100 ms after the first and then sent, the third
    (the same frame as the one held) is not held twice. With 0x1015 = 0 both go at once."""
    n = rig.node
    n.sdo[0x1015].raw = 1000
    n.nmt.state = "OPERATIONAL"
    time.sleep(0.05)
    rig.drain()
    short, long_ = b"\x07\x00", bytes(7)          # RPDO1 maps 6 bytes
    for data in (short, long_, long_):
        rig.send(0x200 + NODE, data)
    heard = _emcys(rig, 0.8)
    assert [c for c, _ in heard] == [0x8210, 0x8220]
    gap = heard[1][1] - heard[0][1]
    assert 0.08 <= gap <= 0.6                       # (the native node's stamps: a pipe late)
    n.sdo[0x1015].raw = 0
    time.sleep(0.05)
    rig.drain()
    for data in (short, long_):
        rig.send(0x200 + NODE, data)
    heard = _emcys(rig, 0.3)
    assert [c for c, _ in heard] == [0x8210, 0x8220] and heard[1][1] - heard[0][1] < 0.08


@pytest.mark.parametrize("fault, emcy_code, rig", [
    ("sync lost", 0x8100, "python"), ("setpoint missing", 0x8251, "python"),
    ("sensors missing", 0x8250, "python"), ("master heartbeat lost", 0x8130, "python"),
    ("pdo too short", 0x8210, "python"), ("supply loss", 0xFF01, "python"),
    ("sync lost", 0x8100, "native"), ("master heartbeat lost", 0x8130, "native"),
], indirect=["rig"])
def test_each_fault_sends_its_emcy(rig: Rig, fault: str, emcy_code: int) -> None:
    n = rig.node
    T = rig.cfg.controller.sample_period_s
    if fault == "master heartbeat lost":
        n.sdo[0x1016][1].raw = (127 << 16) | 50
        rig.send(0x700 + 127, b"\x05")
    _activate(rig)
    rig.drain()
    k = rig.cfg.can.timeout_periods + 2
    for j in range(k):
        if fault != "sensors missing":
            _sensors(rig, 20_000, 1_000 if fault == "supply loss" else 25_000, 0, 100_000)
        if fault != "setpoint missing":
            rig.send(0x200 + NODE, struct.pack("<Hi", 0x7, 100_000))
        if fault == "pdo too short":
            rig.send(0x200 + NODE, b"\x07\x00")
        if fault != "sync lost" or j < 2:
            rig.send(0x080)
        time.sleep(T)
    if fault in ("sync lost", "master heartbeat lost"):
        time.sleep(0.2)
    codes = []
    end = time.monotonic() + 1.0
    while time.monotonic() < end and emcy_code not in codes:
        m = rig.raw.recv(0.05)
        if m is not None and m.arbitration_id == 0x080 + NODE:
            codes.append(struct.unpack("<H", bytes(m.data[:2]))[0])
    assert emcy_code in codes
    if fault != "pdo too short":                   # a length error is reported, not latched
        assert n.sdo[0x6041].raw & 0xF == 0x1 and n.sdo[0x2111].raw != 0
