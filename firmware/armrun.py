"""Unicorn: an ELF for one ARM target loaded into the emulator, its functions called from Python
with every executed instruction counted and the stack high-water mark measured.

:class:`ArmRunner` runs ``ehss_compensate`` over COMP_DTYPE vectors and ``ehss_loop_step`` over
STEP_DTYPE sequences (the struct laid out by :func:`loop_layout`), profiles where a call's
instructions go and checks the block-based count against counting every instruction.
Unicorn counts instructions, not cycles; with a :class:`.cycles.CycleModel` set
(:attr:`ArmRunner.cycle_model`) every call's executed blocks are priced as well, a cycle range
per call from the core's instruction timings (:mod:`.cycles`).
"""

from __future__ import annotations

import bisect
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import unicorn
from elftools.elf.elffile import ELFFile
from elftools.elf.sections import SymbolTableSection
from unicorn import arm_const

from .cycles import CycleModel
from .targets import Target
from .toolchain import FirmwareError

# mypy types unicorn.Uc from unicorn's Python 2 module (the package picks it by
# `sys.version_info.major`, which mypy does not evaluate), and that one lacks ctl_flush_tb:
# hence the `type: ignore[attr-defined]` on those calls.


def _i16(r: int) -> int:
    """The int16 a function returned in r0 (AAPCS: extended to 32 bits, either way)."""
    v = r & 0xFFFF
    return v - 0x10000 if v & 0x8000 else v


def _thumb_count(code: bytes) -> int:
    """Instructions in a run of Thumb code (32-bit encodings start 0b11101/0b11110/0b11111)."""
    n = i = 0
    while i + 1 < len(code):
        hw = code[i] | (code[i + 1] << 8)
        i += 4 if (hw >> 11) in (0x1D, 0x1E, 0x1F) else 2
        n += 1
    return n


class ArmRunner:
    """An ELF for one Cortex-M target loaded into Unicorn, its functions callable from Python.

    Every call counts the instructions executed from the function's entry to its return
    (basic-block hook; each block's instructions decoded once) and tracks the lowest stack
    pointer reached (stack painted with a pattern, checked after each batch).
    """

    STOP = 0x0F000000  # a mapped, never-executed page: LR points here
    STACK_PAINT = 0xDEADBEEF

    def __init__(self, elf: Path, tgt: Target) -> None:
        self._uc_mod = unicorn
        self.tgt = tgt
        self.elf = Path(elf)
        self.thumb = tgt.mclass
        mode = unicorn.UC_MODE_THUMB | unicorn.UC_MODE_MCLASS if tgt.mclass else \
            unicorn.UC_MODE_ARM
        uc = unicorn.Uc(unicorn.UC_ARCH_ARM, mode)
        uc.ctl_set_cpu_model(getattr(arm_const, tgt.uc_cpu))
        self.uc = uc
        self.A = arm_const
        with open(elf, "rb") as fh:
            ef = ELFFile(fh)
            segs = [(s["p_paddr"], s["p_vaddr"], s.data(), s["p_memsz"])
                    for s in ef.iter_segments() if s["p_type"] == "PT_LOAD"]
            symtab = ef.get_section_by_name(".symtab")
            if not isinstance(symtab, SymbolTableSection):
                raise FirmwareError(f"{elf}: no symbol table (.symtab)")
            self.symbols = {s.name: s["st_value"] for s in symtab.iter_symbols()
                            if s.name and s["st_info"]["type"] in ("STT_FUNC", "STT_OBJECT",
                                                                   "STT_NOTYPE")}
            self.functions = sorted((s["st_value"] & ~1, s["st_size"], s.name)
                                    for s in symtab.iter_symbols()
                                    if s["st_info"]["type"] == "STT_FUNC" and s["st_size"])
        self.ram_lo = self.symbols["_sdata"] & ~0xFFF
        self.ram_top = self.symbols["_estack"]
        self.flash_lo = min(p for p, _v, _d, _m in segs if p < self.ram_lo) & ~0xFFF
        flash_hi = max(p + len(d) for p, _v, d, _m in segs if p < self.ram_lo)
        uc.mem_map(self.flash_lo, (flash_hi - self.flash_lo + 0xFFFF) & ~0xFFF)
        uc.mem_map(self.ram_lo, (self.ram_top - self.ram_lo + 0xFFF) & ~0xFFF)
        uc.mem_map(self.STOP, 0x1000)
        for paddr, vaddr, data, memsz in segs:
            uc.mem_write(paddr, data)  # load image (flash)
            if vaddr != paddr:
                uc.mem_write(vaddr, data)  # .data initialised, as Reset_Handler does
        # .bss zero (fresh mapping is zero)
        self.scratch = (self.symbols["_ebss"] + 63) & ~63   # loop state etc. after .bss
        self.stack_floor = self.scratch + 256
        if tgt.fpu:  # what Reset_Handler does: CP10/CP11 full access, FPU enabled
            uc.reg_write(arm_const.UC_ARM_REG_C1_C0_2, 0xF << 20)
            uc.reg_write(arm_const.UC_ARM_REG_FPEXC, 0x40000000)
        self._block_len: dict[tuple[int, int], int] = {}
        self.count = 0
        uc.hook_add(unicorn.UC_HOOK_BLOCK, self._on_block)
        self.min_sp = self.ram_top
        # cycle estimates: set cycle_model and every call appends its (lo, hi) to cycle_log
        self.cycle_model: CycleModel | None = None
        self.cycle_log: list[tuple[float, float]] = []
        self._trace: list[tuple[int, int]] | None = None

    def _on_block(self, uc: Any, address: int, size: int, _user: Any) -> None:
        key = (address, size)
        n = self._block_len.get(key)
        if n is None:
            n = _thumb_count(bytes(uc.mem_read(address, size))) if self.thumb else size // 4
            self._block_len[key] = n
        self.count += n
        if self._trace is not None:
            self._trace.append(key)

    def addr(self, name: str) -> int:
        try:
            return self.symbols[name]
        except KeyError:
            raise FirmwareError(f"{name} not in the image") from None

    def paint_stack(self) -> None:
        n = (self.ram_top - self.stack_floor) // 4
        self.uc.mem_write(self.stack_floor, self.STACK_PAINT.to_bytes(4, "little") * n)

    def stack_used(self) -> int:
        """Bytes of stack touched since :meth:`paint_stack` (highest-water mark)."""
        data = bytes(self.uc.mem_read(self.stack_floor, self.ram_top - self.stack_floor))
        pat = self.STACK_PAINT.to_bytes(4, "little")
        for off in range(0, len(data), 4):
            if data[off:off + 4] != pat:
                return self.ram_top - (self.stack_floor + off)
        return 0

    def call(self, fn: int, args: Sequence[int]) -> tuple[int, int]:
        """Call the Thumb function at ``fn`` with up to 6 integer arguments (AAPCS);
        returns (r0, instructions executed)."""
        uc, A = self.uc, self.A
        regs = (A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3)
        sp = self.ram_top - 16
        stacked = list(args[4:])
        if stacked:
            uc.mem_write(sp, b"".join((int(a) & 0xFFFFFFFF).to_bytes(4, "little")
                                      for a in stacked))
        for r, a in zip(regs, args[:4]):
            uc.reg_write(r, int(a) & 0xFFFFFFFF)
        uc.reg_write(A.UC_ARM_REG_SP, sp)
        t = 1 if self.thumb else 0
        uc.reg_write(A.UC_ARM_REG_LR, self.STOP | t)
        self.count = 0
        if self.cycle_model is not None:
            self._trace = []
        elif self._trace is not None:
            self._trace.clear()
        uc.emu_start((fn & ~1) | t, self.STOP, count=100000)
        if uc.reg_read(A.UC_ARM_REG_PC) != self.STOP:
            raise FirmwareError(f"call at {fn:#x} did not return (pc "
                                f"{uc.reg_read(A.UC_ARM_REG_PC):#x})")
        if self._trace is not None and self.cycle_model is not None:
            self.cycle_log.append(self.cycle_model.cycles(self._trace, self.STOP))
            self._trace = None
        return uc.reg_read(A.UC_ARM_REG_R0), self.count

    def with_cycles(self) -> CycleModel:
        """Price every following call (``cycle_log``) with this target's cycle table."""
        if self.cycle_model is None:
            self.cycle_model = CycleModel(self.elf, self.tgt.name)
        self.cycle_log = []
        return self.cycle_model

    def trace(self, fn: str, args: Sequence[int]) -> list[tuple[int, int]]:
        """The blocks (address, size) one call of ``fn`` executes, in order."""
        self._trace = []
        model, self.cycle_model = self.cycle_model, None
        try:
            self.call(self.addr(fn), args)
            return self._trace or []
        finally:
            self._trace = None
            self.cycle_model = model

    def take_cycles(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) cycle estimates of the calls since :meth:`with_cycles` (or the last take)."""
        log, self.cycle_log = self.cycle_log, []
        a = np.asarray(log, dtype=np.float64).reshape(-1, 2)
        return a[:, 0], a[:, 1]

    def compensate(self, vec: np.ndarray, fn: str = "ehss_compensate"
                   ) -> tuple[np.ndarray, np.ndarray]:
        """ehss_compensate (or the float anchor) on every row of a COMP_DTYPE array:
        (results int16, instructions per call)."""
        f = self.addr(fn)
        out = np.empty(len(vec), dtype=np.int16)
        cnt = np.empty(len(vec), dtype=np.int32)
        u = vec["u"].astype(np.int64)
        p1 = vec["p1"].tolist()
        ps = vec["ps"].tolist()
        pr = vec["pr"].tolist()
        ul = u.tolist()
        for i in range(len(vec)):
            r, c = self.call(f, (ul[i], p1[i], ps[i], pr[i]))
            out[i] = _i16(r)
            cnt[i] = c
        return out, cnt

    def loop_run(self, steps: np.ndarray, layout: Mapping[str, tuple[int, str]],
                 size: int, comp_on: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """ehss_loop_init, then ehss_loop_step over a STEP_DTYPE sequence, as the host's
        ehss_loop_batch does (``compensator_on`` set from ``comp_on`` before each step when
        given). ``layout`` gives each ehss_loop_t field's (offset, numpy dtype), from the host's
        cffi (the ARM EABI lays the struct out the same way). Returns (results, instructions per
        step, every field after each step)."""
        state = self.scratch
        self.uc.mem_write(state, bytes(size))
        self.call(self.addr("ehss_loop_init"), (state,))
        f = self.addr("ehss_loop_step")
        n = len(steps)
        out = np.empty(n, dtype=np.int16)
        cnt = np.empty(n, dtype=np.int32)
        raws = bytearray(size * n)
        ref = steps["ref"].tolist()
        pos = steps["pos"].tolist()
        p1 = steps["p1"].tolist()
        ps = steps["ps"].tolist()
        pr = steps["pr"].tolist()
        on = None if comp_on is None else [int(x) & 0xFF for x in comp_on]
        con = layout["compensator_on"][0]
        mw, mr = self.uc.mem_write, self.uc.mem_read
        for i in range(n):
            if on is not None:
                mw(state + con, bytes((on[i],)))
            r, c = self.call(f, (state, ref[i], pos[i], p1[i], ps[i], pr[i]))
            out[i] = _i16(r)
            cnt[i] = c
            raws[i * size:(i + 1) * size] = mr(state, size)
        rec = np.frombuffer(bytes(raws), dtype=np.uint8).reshape(n, size)
        fields = {k: rec[:, o:o + np.dtype(dt).itemsize].copy().view(dt).reshape(n)
                  for k, (o, dt) in layout.items()}
        return out, cnt, fields

    def profile(self, vec: np.ndarray, fn: str = "ehss_compensate") -> dict[str, float]:
        """Mean instructions per call of ``fn`` on COMP_DTYPE vectors, split by the function
        the instructions belong to (where a call's time goes)."""
        starts = [f[0] for f in self.functions]
        acc: dict[str, int] = {}

        def blk(uc: Any, a: int, s: int, _u: Any) -> None:
            i = bisect.bisect_right(starts, a) - 1
            name = self.functions[i][2] if i >= 0 and a < starts[i] + self.functions[i][1] \
                else f"{a:#x}"
            n = self._block_len.get((a, s))
            if n is None:
                n = _thumb_count(bytes(uc.mem_read(a, s)))
            acc[name] = acc.get(name, 0) + n

        h = self.uc.hook_add(self._uc_mod.UC_HOOK_BLOCK, blk)
        # blocks translated before the hook was added would skip it
        self.uc.ctl_flush_tb()  # type: ignore[attr-defined]  # see imports
        try:
            self.compensate(vec, fn)
        finally:
            self.uc.hook_del(h)
            self.uc.ctl_flush_tb()  # type: ignore[attr-defined]  # see imports
        return {k: v / max(1, len(vec)) for k, v in sorted(acc.items(), key=lambda kv: -kv[1])}

    def count_by_instruction(self, fn: str, args: Sequence[int]) -> int:
        """Instructions of one call counted one by one (UC_HOOK_CODE), a check of the
        block-based count of :meth:`call`. QEMU does not report a conditional instruction of an
        IT block whose condition fails (the core still issues it, in one cycle); those are
        added back, and any other instruction of an executed block that was not reported is an
        error."""
        events: list[tuple[int, int]] = []  # (address, block size) or (address, -1)

        def one(_uc: Any, a: int, _s: int, _u: Any) -> None:
            events.append((a, -1))

        def blk(_uc: Any, a: int, s: int, _u: Any) -> None:
            events.append((a, s))

        h1 = self.uc.hook_add(self._uc_mod.UC_HOOK_CODE, one)
        h2 = self.uc.hook_add(self._uc_mod.UC_HOOK_BLOCK, blk)
        # code already translated has no per-instruction hook
        self.uc.ctl_flush_tb()  # type: ignore[attr-defined]  # see imports
        try:
            self.call(self.addr(fn), args)
        finally:
            self.uc.hook_del(h1)
            self.uc.hook_del(h2)
            self.uc.ctl_flush_tb()  # type: ignore[attr-defined]  # see imports
        seen = [a for a, s in events if s < 0]
        skipped = 0
        k = 0
        while k < len(events):
            a, s = events[k]
            k += 1
            if s < 0:
                continue
            executed = set()
            while k < len(events) and events[k][1] < 0:
                executed.add(events[k][0])
                k += 1
            code = bytes(self.uc.mem_read(a, s))
            i = 0
            it_left = 0
            while i + 1 < len(code):
                hw = code[i] | (code[i + 1] << 8)
                size = 4 if (hw >> 11) in (0x1D, 0x1E, 0x1F) else 2
                if a + i not in executed:
                    if it_left == 0:
                        raise FirmwareError(f"{a + i:#x} in an executed block was not executed")
                    skipped += 1
                if it_left:
                    it_left -= 1
                if size == 2 and (hw & 0xFF00) == 0xBF00 and (hw & 0xF) != 0:  # IT
                    mask = hw & 0xF
                    it_left = 4 - ((mask & -mask).bit_length() - 1)
                i += size
        return len(seen) + skipped


def loop_layout(ffi: Any) -> tuple[dict[str, tuple[int, str]], int]:
    """ehss_loop_t field offsets and dtypes from the host build's cffi (the ARM EABI lays the
    struct out the same way: natural alignment of uint8/int16/uint16/uint32 members)."""
    dts = {"uint8_t": "<u1", "int8_t": "<i1", "int16_t": "<i2", "uint16_t": "<u2",
           "int32_t": "<i4", "uint32_t": "<u4"}
    t = ffi.typeof("ehss_loop_t")
    layout = {}
    for name, fld in t.fields:
        cname = fld.type.cname
        if cname in dts:
            layout[name] = (fld.offset, dts[cname])
    return layout, ffi.sizeof("ehss_loop_t")


def summarize(counts: Iterable[int] | np.ndarray) -> tuple[int, float, int]:
    """(min, mean, max) of instruction counts."""
    a = np.asarray(counts)
    return int(a.min()), float(a.mean()), int(a.max())


def summarize_cycles(lo: np.ndarray, hi: np.ndarray) -> dict[str, tuple[float, float]]:
    """min / mean / max of per-call cycle ranges: each a (lo, hi) pair (the fewest cycles any
    call can take, ... the most)."""
    return {"min": (float(lo.min()), float(hi.min())),
            "mean": (float(lo.mean()), float(hi.mean())),
            "max": (float(lo.max()), float(hi.max()))}
