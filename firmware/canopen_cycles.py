"""The CANopen device (``can.profile = "cia408"``) driven frame by frame on a Cortex-M
target: the cost of one SYNC period, with the test image of :func:`ehss.firmware.image.build`
run in Unicorn (:class:`.armrun.ArmRunner`) and priced with the core's cycle table
(:mod:`.cycles`), and the canned frames of its mps2 image (:func:`canopen_script`).

:func:`sync_period_cost` boots the device as a master would (NMT start, the control word D,
then D H, then D H M through RPDO1), and then, each period, hands it the frames of one SYNC
period through ``co_node_receive``: RPDO1 (control word, position set-point), RPDO2 (the four
pressures), RPDO3 (position, oil temperature) and the SYNC, on which the RPDOs are applied, the
loop steps and the TPDOs are queued. A period's cost is the sum of those four calls; the
device's timers (``co_node_process``) are priced apart. Every measured period is checked to
have run in the state ACTIVE (the status word of TPDO1), so a faulted device cannot be what is
measured.
"""

from __future__ import annotations

import configparser
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ehss.config import Config

from .armrun import ArmRunner, summarize, summarize_cycles
from .toolchain import FirmwareError

NODE_BYTES = 8192         # room for co_node_t in the runner's scratch RAM
FRAME_BYTES = 72          # ehss_frame_t: id (4), len (1), data (64), padding
CW_ACTIVE = 0x0007        # control word D H M
STATUS_ACTIVE = 0x000F    # status word bits R M H D


def _eds_default(eds: Path, index: int) -> int:
    p = configparser.ConfigParser()
    p.read(eds, encoding="utf-8")
    return int(p[f"{index:04X}"]["DefaultValue"], 0)


class ArmNode:
    """The CANopen device on the ARM code in Unicorn, fed frames as co_node_receive takes
    them; the frames it sends are drained from the in-memory port."""

    def __init__(self, run: ArmRunner) -> None:
        self.run = run
        self.node = run.scratch
        self.frame = self.node + NODE_BYTES
        self.buf = self.frame + FRAME_BYTES
        if self.buf + 64 > run.ram_top - 1024:
            raise FirmwareError(f"{run.elf.name}: no room for co_node_t below the stack")
        run.uc.mem_write(self.node, bytes(NODE_BYTES))
        self.f = {n: run.addr(n) for n in ("co_node_init", "co_node_receive", "co_node_process",
                                           "ehss_shim_reset", "ehss_shim_pop_tx")}
        run.call(self.f["ehss_shim_reset"], ())
        run.call(self.f["co_node_init"], (self.node, 0))

    def receive(self, cob: int, data: bytes, now_us: int) -> int:
        """co_node_receive of one frame; the instructions it took."""
        self.run.uc.mem_write(self.frame, struct.pack("<IB64s3x", cob, len(data), data))
        return self.run.call(self.f["co_node_receive"], (self.node, self.frame, now_us))[1]

    def process(self, now_us: int) -> int:
        return self.run.call(self.f["co_node_process"], (self.node, now_us))[1]

    def sent(self) -> list[tuple[int, bytes]]:
        out = []
        b = self.buf
        while self.run.call(self.f["ehss_shim_pop_tx"], (b + 16, b + 20, b + 24))[0] == 1:
            raw = bytes(self.run.uc.mem_read(b + 16, 16))
            out.append((int.from_bytes(raw[:4], "little"), raw[8:8 + raw[4]]))
        return out


Frame = tuple[int, bytes]


def period_frames(cfg: Config, gen_dir: Path, k: int) -> tuple[list[Frame], list[Frame]]:
    """The frames of SYNC period ``k``: (the master's heartbeat, unmeasured; RPDO1, RPDO2,
    RPDO3 and the SYNC). The control word is D in period 0, D H in period 1, D H M after;
    the sensors hold the axis at mid stroke under a set-point a little above it."""
    node_id = cfg.can.node_id
    p = cfg.sensors.pressure
    ps = min(p.max_counts, round(cfg.supply.P_S / p.lsb_pa))
    pr = min(ps, round(cfg.supply.P_R / p.lsb_pa))
    pa = (ps + pr) // 2
    pos = cfg.sensors.position.max_counts // 2
    cw = (0x0001, 0x0003)[k] if k < 2 else CW_ACTIVE
    ref = pos + 500 + (k % 7) * 100
    hb = ([(0x700 + cfg.can.master_node_id, b"\x05")] if cfg.can.master_heartbeat_ms > 0
          else [])
    return hb, [(0x200 + node_id, struct.pack("<Hi", cw, ref)),
                (0x300 + node_id, struct.pack("<4H", pa, pa, ps, pr)),
                (0x400 + node_id, struct.pack("<ih", pos, _eds_default(gen_dir / "ehss.eds",
                                                                       0x2101))),
                (0x080, b"")]


def boot_frames(cfg: Config) -> list[Frame]:
    """What the master sends before the first period: NMT start of the node."""
    return [(0x000, bytes((0x01, cfg.can.node_id)))]


def canopen_script(cfg: Config, gen_dir: Path, periods: int) -> list[tuple[int, int, bytes]]:
    """The canned frames of the mps2 image (main_qemu_canopen.c), as (period, COB-ID, data):
    in period 0 an SDO upload of 0x1000 (answered in pre-operational) and NMT start, then in
    every period its heartbeat, RPDOs and SYNC (:func:`period_frames`)."""
    sdo = (0x600 + cfg.can.node_id, bytes((0x40, 0x00, 0x10, 0x00, 0, 0, 0, 0)))
    out = [(0, *sdo), *((0, cob, data) for cob, data in boot_frames(cfg))]
    for k in range(periods):
        hb, measured = period_frames(cfg, gen_dir, k)
        out += [(k, cob, data) for cob, data in (*hb, *measured)]
    return out


def sync_period_cost(cfg: Config, test_elf: Path, gen_dir: Path, tgt: Any, periods: int = 50,
                     boot_periods: int = 6) -> dict[str, Any]:
    """Instructions and estimated cycles of one SYNC period (and of co_node_process), over
    ``periods`` periods in ACTIVE after ``boot_periods`` of boot."""
    period_us = cfg.controller.sample_period_us
    tpdo1_cob = 0x180 + cfg.can.node_id
    run = ArmRunner(test_elf, tgt)
    dev = ArmNode(run)
    for cob, data in boot_frames(cfg):
        dev.receive(cob, data, 0)
    dev.sent()
    instr: list[int] = []
    proc_instr: list[int] = []
    lo_all: list[float] = []
    hi_all: list[float] = []
    plo: list[float] = []
    phi: list[float] = []
    run.with_cycles()
    for k in range(boot_periods + periods):
        now = k * period_us
        unmeasured, measured = period_frames(cfg, gen_dir, k)
        for cob, data in unmeasured:
            dev.receive(cob, data, now)
        run.take_cycles()
        n = sum(dev.receive(cob, data, now) for cob, data in measured)
        lo, hi = run.take_cycles()
        pn = dev.process(now)
        pl, ph = run.take_cycles()
        tpdo1 = dict(dev.sent()).get(tpdo1_cob)
        if k < boot_periods:
            continue
        if tpdo1 is None or (int.from_bytes(tpdo1[:2], "little") & 0xF) != STATUS_ACTIVE:
            raise FirmwareError(f"{test_elf.name}: the device is not ACTIVE in period {k} "
                                f"(TPDO1 {tpdo1.hex() if tpdo1 else 'not sent'})")
        instr.append(n)
        lo_all.append(float(lo.sum()))
        hi_all.append(float(hi.sum()))
        proc_instr.append(pn)
        plo.append(float(pl.sum()))
        phi.append(float(ph.sum()))
    return {"periods": periods,
            "sync_period_instructions": summarize(instr),
            "sync_period_cycles": summarize_cycles(np.asarray(lo_all), np.asarray(hi_all)),
            "process_instructions": summarize(proc_instr),
            "process_cycles": summarize_cycles(np.asarray(plo), np.asarray(phi))}
