"""Over real SocketCAN (vcan0, in the VM tier): the CiA 408 device of examples/bench-cia408.toml
run by ``ehss node`` as a process of its own, and the ``canopen`` package's master in this one.
The master sees the boot-up, reads the identity 0x1018 (expedited SDO) and the device name
0x1008 (segmented), writes rw entries and reads them back, gets the abort for a write to a
read-only entry, reads the PDO mappings by SDO, starts the node by NMT, and per SYNC sends the
set-point and sensor RPDOs and gets the TPDOs with what the generated loop computes. can-utils'
candump records the whole dialogue, and its log decodes against the generated DBC: the boot-up,
the SDO frames, NMT, SYNC and the PDOs with their values. SIGTERM ends the node with exit
status 0 and its counters."""

from __future__ import annotations

import json
import os
import queue
import shutil
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import can
import canopen
import pytest

from ehss.codegen import dbc
from ehss.codegen.cache import generated_dir
from ehss.config import Config, load
from ehss.config.resources import example_config
from ehss.hil.rig.can_bus import socketcan_available
from ehss.hil.rig.canopen_node import build_canopen_python_node

CONFIG = example_config("bench-cia408.toml")
IFACE = os.environ.get("EHSS_VCAN", "vcan0")
MARK = 0x7FF                    # candump is listening once this frame of ours is in its log
START_S = 180.0                 # ehss node's start in the emulated VM: 40-75 s measured here
WAIT_S = 10.0                   # one answer from the node in the VM
CYCLE_US = 1_000_000            # 0x1006 written by the master: SYNC lost after 20 s
TAG = "axis 1, vcan0"           # 0x2130 written by the master (segmented: > 4 bytes)
OIL_DC = 400                    # 40.0 degC, as the RPDO3 sends it
STEPS = ((100_000, 99_000, 20_000, 25_000), (50_000, 52_000, 12_000, 25_000))  # ref, x, P_1, P_S

pytestmark = pytest.mark.vcan


@dataclass
class Dialogue:
    """What the master saw and what the node reported; the candump log of it all."""

    cfg: Config
    gen: Path
    heartbeats: list[int] = field(default_factory=list)
    identity: list[int] = field(default_factory=list)
    device_type: int = 0
    name: str = ""
    written: dict[int, Any] = field(default_factory=dict)
    ro_abort: int = 0
    tpdos: list[dict[int, dict[tuple[int, int], int]]] = field(default_factory=list)
    want: list[dict[str, int]] = field(default_factory=list)
    rc: int | None = None
    doc: dict[str, Any] = field(default_factory=dict)
    log: Path = Path()


def _mapped(pdo_map: Any, index: int, sub: int = 0) -> Any:
    for var in pdo_map.map:
        if (var.index, var.subindex) == (index, sub):
            return var
    raise AssertionError(f"0x{index:04X} sub {sub} is not mapped in {pdo_map.name}")


def _expected(cfg: Config, gen: Path) -> list[dict[str, int]]:
    """Each step of the generated loop for STEPS, from the same C built into this process."""
    mod = build_canopen_python_node(gen)
    loop = mod.ffi.new("ehss_loop_t *")
    mod.lib.ehss_loop_init(loop)
    out = []
    for ref, pos, p1, ps in STEPS:
        mod.lib.ehss_loop_set_oil_temp(loop, OIL_DC)
        u = mod.lib.ehss_loop_step(loop, ref, pos, p1, ps, 0)
        out.append({"u_cmd": u, "u_demand": loop.u_demand_q15, "flags": loop.flags,
                    "dp": loop.dp_counts, "ref": ref})
    return out


def _wait_for_mark(net: canopen.Network, log: Path) -> None:
    end = time.monotonic() + 30.0
    while time.monotonic() < end:
        net.send_message(MARK, b"ehss")
        time.sleep(0.2)
        if f"{MARK:03X}#" in log.read_text():
            return
    raise AssertionError("candump wrote nothing within 30 s")


def _talk(d: Dialogue, net: canopen.Network, node: Any) -> None:
    """The master's part: boot-up, SDO, NMT, PDOs."""
    nid = d.cfg.can.node_id
    end = time.monotonic() + START_S
    while len(d.heartbeats) < 2 and time.monotonic() < end:    # the boot-up, a heartbeat
        time.sleep(0.05)
    assert len(d.heartbeats) >= 2, f"no boot-up and heartbeat from node {nid} in {START_S} s"
    sdo = node.sdo
    sdo.RESPONSE_TIMEOUT = WAIT_S
    d.device_type = sdo[0x1000].raw
    d.identity = [sdo[0x1018][s].raw for s in range(1, 5)]
    d.name = sdo[0x1008].raw
    for index, value in ((0x1006, CYCLE_US), (0x2130, TAG)):
        sdo[index].raw = value
        d.written[index] = sdo[index].raw
    with pytest.raises(canopen.SdoAbortedError) as e:
        sdo.download(0x6041, 0, b"\x00\x00")
    d.ro_abort = int(e.value.code)
    node.rpdo.read()
    node.tpdo.read()
    got: queue.Queue[tuple[int, dict[tuple[int, int], int]]] = queue.Queue()
    for n in (1, 2):
        node.tpdo[n].add_callback(
            lambda m, n=n: got.put((n, {(v.index, v.subindex): v.raw for v in m.map})))
    node.nmt.state = "OPERATIONAL"
    end = time.monotonic() + WAIT_S
    while d.heartbeats[-1] != 5 and time.monotonic() < end:
        time.sleep(0.05)
    assert d.heartbeats[-1] == 5, f"no heartbeat in operational: {d.heartbeats[-5:]}"
    r1, r2, r3 = node.rpdo[1], node.rpdo[2], node.rpdo[3]
    for ref, pos, p1, ps in STEPS:
        _mapped(r1, 0x6040).raw = 0x7                   # D H M: ACTIVE
        _mapped(r1, 0x6600, 1).raw = ref
        for sub, p in ((1, p1), (2, p1), (3, ps), (4, 0)):
            _mapped(r2, 0x2100, sub).raw = p
        _mapped(r3, 0x6601, 1).raw = pos
        _mapped(r3, 0x2101).raw = OIL_DC
        for m in (r1, r2, r3):
            m.transmit()
        net.sync.transmit()
        step: dict[int, dict[tuple[int, int], int]] = {}
        end = time.monotonic() + WAIT_S
        while len(step) < 2 and time.monotonic() < end:
            try:
                n, values = got.get(timeout=0.1)
            except queue.Empty:
                continue
            step[n] = values
        assert len(step) == 2, f"TPDOs after SYNC {len(d.tpdos) + 1}: got {sorted(step)}"
        d.tpdos.append(step)


@pytest.fixture(scope="module")
def dialogue(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Dialogue]:
    """The node is started first: its start (the imports, the generated files' check, the
    cached build) is most of this module's time in the VM, and this process's own work overlaps
    it. The master listens to the heartbeats before, so the boot-up is not missed."""
    if not socketcan_available(IFACE):
        pytest.fail(f"no SocketCAN interface {IFACE}: tests/vm runs inside the VM "
                    "(tests/vm/run_vm_tier.sh, part of make test), which creates it")
    for tool in ("candump", "stdbuf"):
        if shutil.which(tool) is None:
            pytest.fail(f"{tool} not installed (candump: Debian's can-utils, which "
                        "tests/install_system_packages.sh installs)")
    cfg = load(CONFIG)
    tmp = tmp_path_factory.mktemp("canopen-vcan")
    d = Dialogue(cfg, Path(), log=tmp / "candump.log")
    dump = subprocess.Popen(["stdbuf", "-oL", "candump", "-L", IFACE], stdout=d.log.open("w"),
                            stderr=(tmp / "candump.err").open("w"))
    net = canopen.Network()
    net.connect(interface="socketcan", channel=IFACE)
    proc: subprocess.Popen[bytes] | None = None
    try:
        _wait_for_mark(net, d.log)
        net.subscribe(0x700 + cfg.can.node_id,
                      lambda cob, data, t: d.heartbeats.append(data[0] & 0x7F))
        proc = subprocess.Popen([sys.executable, "-m", "ehss", "--json", "node", "--config",
                                 str(CONFIG), "--bus", f"socketcan:{IFACE}"],
                                stdout=(tmp / "node.json").open("wb"),
                                stderr=(tmp / "node.err").open("wb"))
        d.gen = generated_dir(cfg)
        d.want = _expected(cfg, d.gen)
        _talk(d, net, net.add_node(cfg.can.node_id, str(d.gen / "ehss.eds")))
        proc.send_signal(signal.SIGTERM)
        d.rc = proc.wait(timeout=60)
        d.doc = json.loads((tmp / "node.json").read_text() or "{}")
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        net.disconnect()
        dump.terminate()
        dump.wait(timeout=10)
    yield d


def _frames(d: Dialogue) -> list[tuple[str, dict[str, int], bytes]]:
    """The candump log decoded against the generated DBC: (message, raw signals, data) in order,
    frames of identifiers the DBC does not know (our marker) left out."""
    db = dbc.load_dbc_file(d.gen / "ehss.dbc")
    known = {m.frame_id: m for m in db.messages}
    out = []
    for m in can.LogReader(str(d.log)):
        if m.arbitration_id in known:
            msg = known[m.arbitration_id]
            out.append((msg.name, msg.decode(bytes(m.data), scaling=False, decode_choices=False),
                        bytes(m.data)))
    return out


def test_boot_up_identity_and_device_name(dialogue: Dialogue) -> None:
    d, ident = dialogue, dialogue.cfg.can.identity
    assert d.heartbeats[:2] == [0, 127]                # the boot-up, then pre-operational
    assert d.heartbeats[-1] == 5
    assert d.device_type & 0xFFFF == 408
    assert d.identity == [ident.vendor_id, ident.product_code, ident.revision, ident.serial]
    assert d.name == f"ehss {d.cfg.name}"


def test_rw_entries_read_back_and_a_read_only_one_aborts(dialogue: Dialogue) -> None:
    assert dialogue.written == {0x1006: CYCLE_US, 0x2130: TAG}
    assert dialogue.ro_abort == 0x06010002


def test_each_sync_gets_the_tpdos_of_the_generated_loop(dialogue: Dialogue) -> None:
    assert len(dialogue.tpdos) == len(STEPS)
    for step, want in zip(dialogue.tpdos, dialogue.want):
        t1, t2 = step[1], step[2]
        assert t1[(0x6041, 0)] & 0xF == 0xF and t1[(0x2111, 0)] == 0      # ACTIVE, no fault
        assert (t1[(0x2110, 1)], t1[(0x2110, 2)], t1[(0x2110, 3)]) == \
            (want["u_cmd"], want["u_demand"], want["flags"])
        assert (t2[(0x6610, 1)], t2[(0x2110, 4)], t2[(0x1001, 0)]) == (want["ref"], want["dp"], 0)
    assert dialogue.want[0]["u_cmd"] > 0 > dialogue.want[1]["u_cmd"]      # extend, retract


def test_the_candump_log_decodes_against_the_generated_dbc(dialogue: Dialogue) -> None:
    d = dialogue
    nid = d.cfg.can.node_id
    frames = _frames(d)
    names = [n for n, _, _ in frames]
    first = names.index("CO_HEARTBEAT")
    assert frames[first][1]["State"] == 0
    # SDO: the identity's vendor ID expedited, the name in segments, the read-only abort
    tx = [(s, data) for n, s, data in frames if n == "CO_SDO_TX"]
    assert (0x43, 0x1018, 1, d.cfg.can.identity.vendor_id) in \
        [(s["Command"], s["Index"], s["SubIndex"], s["Data"]) for s, _ in tx]
    assert (0x80, 0x6041, 0, 0x06010002) in \
        [(s["Command"], s["Index"], s["SubIndex"], s["Data"]) for s, _ in tx]
    at = next(i for i, (s, _) in enumerate(tx) if (s["Command"], s["Index"]) == (0x41, 0x1008))
    size = struct.unpack("<I", tx[at][1][4:])[0]
    text = b""
    for _, data in tx[at + 1:]:
        text += data[1:8 - ((data[0] >> 1) & 7)]
        if data[0] & 1:                                 # the last segment
            break
    assert size == len(text) and text.decode() == d.name
    # NMT start, then per SYNC the RPDOs' values and the TPDOs the loop computed
    assert ("CO_NMT", {"Command": 1, "NodeId": nid}) in [(n, s) for n, s, _ in frames]
    assert names.count("CO_SYNC") == len(STEPS)
    rpdo1 = [s for n, s, _ in frames if n == "CO_RPDO1"]
    assert [(s["ControlWord"], s["PositionSetpoint"]) for s in rpdo1] == \
        [(0x7, ref) for ref, _, _, _ in STEPS]
    assert [s["PositionActual"] for n, s, _ in frames if n == "CO_RPDO3"] == \
        [pos for _, pos, _, _ in STEPS]
    tpdo1 = [s for n, s, _ in frames if n == "CO_TPDO1"]
    tpdo2 = [s for n, s, _ in frames if n == "CO_TPDO2"]
    assert [(s["StatusWord"] & 0xF, s["ValveCommand"], s["ValveDemand"], s["LoopFlags"])
            for s in tpdo1] == [(0xF, w["u_cmd"], w["u_demand"], w["flags"]) for w in d.want]
    assert [(s["PositionDemand"], s["DpInUse"]) for s in tpdo2] == \
        [(w["ref"], w["dp"]) for w in d.want]
    assert "CO_EMCY" not in names


def test_sigterm_ends_the_node_cleanly(dialogue: Dialogue) -> None:
    d = dialogue
    assert d.rc == 0
    assert d.doc["signal"] == "SIGTERM" and d.doc["died"] is None
    assert d.doc["profile"] == "cia408" and d.doc["bus"] == f"socketcan:{IFACE}"
    c = d.doc["counters"]
    assert c["steps"] == len(STEPS) and c["fault"] == 0 and c["tx_failed"] == 0
    assert c["emcy_sent"] == 0 and c["nmt_state"] == 5
