"""The flash image itself, run from its reset vector on an emulated STM32F4 (Unicorn).

Nothing else executes the product image: QEMU has no STM32F4 board with bxCAN. Here the image
boots as on the part (SP and PC from the vector table, RAM full of garbage), so the startup code
must copy .data and zero .bss; the board file's RCC/GPIO writes land in plain memory except the
fault pin; the bxCAN registers are a small model of the peripheral (init-mode handshake, three
always-free transmit mailboxes, a three-deep receive FIFO fed from the canned CAN script as it
frees up); SysTick's exception is the tick counter advanced once per control period. The
frames the image sends, and its fault output, must equal the host build of the task fed the
same script.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import pytest

from ehss import config
from ehss.firmware.armrun import ArmRunner
from ehss.firmware.image import BuildResult, build
from ehss.firmware.script import task_script
from ehss.firmware.targets import TARGETS
from ehss.firmware.task_driver import HostTask

CAN1 = 0x40006400
GPIOD_BSRR = 0x40020C18


class BxCanModel:
    """The bxCAN registers the driver touches (RM0090 layout), as far as the driver needs."""

    def __init__(self) -> None:
        self.regs: dict[int, int] = {}
        self.mcr = 0x00010002  # reset value: SLEEP set, DBF set
        self.rx: deque[tuple[int, bytes]] = deque()     # in the FIFO (at most 3)
        self.pending: deque[tuple[int, bytes]] = deque()  # still on the bus
        self.visible = False
        self.tx: list[tuple[int, bytes]] = []
        self.idle_reads = 0
        self.errors: list[str] = []

    def _refill(self) -> None:
        while self.visible and self.pending and len(self.rx) < 3:
            self.rx.append(self.pending.popleft())

    def read(self, off: int) -> int:
        if off == 0x000:
            return self.mcr
        if off == 0x004:  # MSR: INAK follows INRQ, SLAK follows SLEEP
            return (1 if self.mcr & 1 else 0) | (2 if self.mcr & 2 else 0)
        if off == 0x008:  # TSR: all three mailboxes empty
            return 7 << 26
        if off == 0x00C:  # RF0R
            self._refill()
            if not self.rx:
                self.idle_reads += 1
            return len(self.rx)
        if off == 0x018:  # ESR: error-active, no bus-off
            return 0
        if self.rx and off in (0x1B0, 0x1B4, 0x1B8, 0x1BC):
            fid, data = self.rx[0]
            d = data.ljust(8, b"\0")
            return {0x1B0: fid << 21, 0x1B4: len(data),
                    0x1B8: int.from_bytes(d[:4], "little"),
                    0x1BC: int.from_bytes(d[4:], "little")}[off]
        return self.regs.get(off, 0)

    def write(self, off: int, value: int) -> None:
        if off == 0x000:
            self.mcr = value
        elif off == 0x00C:
            if value & (1 << 5):  # RFOM0: release the output mailbox
                if not self.rx:
                    self.errors.append("RFOM0 with an empty FIFO")
                else:
                    self.rx.popleft()
                self._refill()
        elif 0x180 <= off < 0x1B0 and (off - 0x180) % 16 == 0 and value & 1:  # TIxR with TXRQ
            base = off
            n = self.regs.get(base + 4, 0) & 0xF
            if self.mcr & 1:
                self.errors.append("transmit request in init mode")
            data = (self.regs.get(base + 8, 0).to_bytes(4, "little")
                    + self.regs.get(base + 12, 0).to_bytes(4, "little"))[:n]
            self.tx.append(((value >> 21) & 0x7FF, data))
            self.regs[off] = value & ~1
            return
        elif off in (0x1B0, 0x1B4, 0x1B8, 0x1BC):
            self.errors.append(f"write to read-only RX mailbox register {off:#x}")
        self.regs[off] = value


class Stm32Board:
    """The flash image on Unicorn with the peripherals above."""

    def __init__(self, res: BuildResult) -> None:
        self.run = ArmRunner(res.flash.elf, res.target)
        uc = self.run.uc
        self.can = BxCanModel()
        self.fault_pin = None
        self.fault_writes = 0
        uc.mem_map(0xE000E000, 0x1000)            # SysTick/SCB registers as plain memory
        uc.mem_map(0x40023000, 0x1000)            # RCC as plain memory
        uc.mmio_map(0x40006000, 0x1000, self._can_read, None, self._can_write, None)
        uc.mmio_map(0x40020000, 0x1000, self._gpio_read, None, self._gpio_write, None)
        # RAM full of garbage: the startup code has to set .data and .bss up itself
        uc.mem_write(self.run.ram_lo, b"\xA5" * (self.run.ram_top - self.run.ram_lo))
        vec = bytes(uc.mem_read(res.settings.flash_origin, 8))
        self.sp0 = int.from_bytes(vec[:4], "little")
        self.pc = int.from_bytes(vec[4:], "little")
        self.syms = self.run.symbols
        uc.hook_add(__import__("unicorn").UC_HOOK_CODE, self._on_tick_call,
                    begin=self.syms["ehss_task_tick"] & ~1, end=self.syms["ehss_task_tick"] & ~1)
        uc.reg_write(self.run.A.UC_ARM_REG_SP, self.sp0)
        self.gpiod: dict[int, int] = {}

    def _can_read(self, _uc: Any, off: int, _size: int, _ud: Any) -> int:
        if off < 0x400:
            return 0
        return self.can.read(off - 0x400)

    def _can_write(self, _uc: Any, off: int, _size: int, value: int, _ud: Any) -> None:
        if off >= 0x400:
            self.can.write(off - 0x400, value)

    def _gpio_read(self, _uc: Any, off: int, _size: int, _ud: Any) -> int:
        return self.gpiod.get(off, 0)

    def _gpio_write(self, _uc: Any, off: int, _size: int, value: int, _ud: Any) -> None:
        """GPIOA..D (0x40020000 + 0x400 each); only GPIOD's BSRR (PD14 = fault) is watched."""
        if off == 0xC18:  # GPIOD_BSRR
            if value & (1 << 14):
                self.fault_pin = 1
            if value & (1 << 30):
                self.fault_pin = 0
            self.fault_writes += 1
        else:
            self.gpiod[off] = value

    def _on_tick_call(self, _uc: Any, _a: int, _s: int, _u: Any) -> None:
        self.can.visible = True

    def run_until_idle(self, budget: int) -> None:
        """Run until the main loop has polled an empty FIFO with nothing left on the bus."""
        uc = self.run.uc
        start = self.can.idle_reads
        done = 0
        while done < budget:
            uc.emu_start(self.pc | 1, 0xFFFFFFFF, count=2000)
            self.pc = uc.reg_read(self.run.A.UC_ARM_REG_PC)
            done += 2000
            if self.can.visible and not self.can.pending and not self.can.rx and \
                    self.can.idle_reads > start + 1:
                return
            if not self.can.visible and self.can.idle_reads > start + 1 and \
                    not self.can.pending:
                return
        raise AssertionError(f"the image did not go idle within {budget} instructions "
                             f"(pc {self.pc:#x})")

    def tick(self) -> None:
        """The SysTick exception: what SysTick_Handler does (count one period)."""
        a = self.syms["systick_count"]
        n = int.from_bytes(bytes(self.run.uc.mem_read(a, 4)), "little")
        self.run.uc.mem_write(a, ((n + 1) & 0xFFFFFFFF).to_bytes(4, "little"))


_nodes: dict[str, Any] = {}


@pytest.fixture(scope="module", params=list(TARGETS))
def image(request: pytest.FixtureRequest, bench_cfg: config.Config,
          tmp_path_factory: pytest.TempPathFactory) -> BuildResult:
    return build(bench_cfg, request.param, tmp_path_factory.mktemp(request.param))


def test_flash_image_boots_and_runs_the_task_on_an_emulated_stm32f4(
        image: BuildResult, bench_cfg: config.Config) -> None:
    from ehss.hil.rig.controller_nodes import build_python_node

    board = Stm32Board(image)
    # boot: startup, board init, bxCAN init (handshake), SysTick set-up, task init, first poll
    board.run_until_idle(200_000)
    uc, syms = board.run.uc, board.syms
    can = board.can
    assert can.errors == []
    assert can.mcr & 1 == 0 and can.mcr & 2 == 0          # left init and sleep: on the bus
    assert can.mcr & (1 << 6) and can.mcr & (1 << 2)      # ABOM, TXFP
    # the config's bit rate (1 Mbit/s) from 16 MHz: prescaler 1, 16 quanta, sample point at
    # 14/16 = 87.5 %
    btr = can.regs[0x01C]
    brp, ts1, ts2 = (btr & 0x3FF) + 1, ((btr >> 16) & 0xF) + 1, ((btr >> 20) & 0x7) + 1
    assert bench_cfg.firmware.can_bitrate == 1_000_000 and (brp, 1 + ts1 + ts2) == (1, 16)
    assert 16_000_000 == bench_cfg.firmware.can_bitrate * brp * (1 + ts1 + ts2)
    assert (1 + ts1) * 8 == 7 * (1 + ts1 + ts2)
    assert can.regs[0x21C] & 1 and can.regs[0x240] == 0 and can.regs[0x244] == 0  # accept all
    assert can.regs[0x200] & 1 == 0                        # filters out of init mode
    # SysTick: 1 ms at 16 MHz, exception enabled, core clock
    rvr = int.from_bytes(bytes(uc.mem_read(0xE000E014, 4)), "little")
    csr = int.from_bytes(bytes(uc.mem_read(0xE000E010, 4)), "little")
    period_us = bench_cfg.controller.sample_period_us
    assert rvr + 1 == 16 * period_us and csr & 7 == 7
    # .bss was zeroed by the startup code (RAM started as 0xA5)
    assert bytes(uc.mem_read(syms["bxcan_stats"], 12)) == bytes(12)
    assert board.fault_pin == 0  # task init released the fault output

    script, periods = task_script(bench_cfg), 300
    key = str(image.gen_dir)
    if key not in _nodes:
        _nodes[key] = build_python_node(image.gen_dir)
    host = HostTask(_nodes[key], int(bench_cfg.controller.compensator))
    j = 0
    sent = 0
    for k in range(periods):
        host.set_micros(k * period_us)
        host.tick()
        board.can.visible = False
        board.tick()
        while j < len(script) and script[j][0] == k:
            host.push(script[j][1], script[j][2])
            board.can.pending.append((script[j][1], script[j][2]))
            j += 1
        host.poll()
        want = host.pop()
        board.can.tx.clear()
        board.run_until_idle(400_000)
        assert board.can.tx == want, f"period {k}"
        sent += len(want)
        assert board.fault_pin == host.lib.ehss_shim_fault_output(), f"period {k}"
    assert can.errors == []
    assert host.counters()[1] > 200 and sent > 200  # control steps ran, commands went out
