"""Cortex-M firmware: every target builds under the strict flags with no output at all,
its sizes and stack are reported, the ARM code run instruction by instruction in Unicorn gives
the host's and the golden model's result on every vector, and the mps2 images boot in QEMU and
print what the host computes."""

from __future__ import annotations

import json
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from elftools.elf.elffile import ELFFile
from intelhex import IntelHex

from ehss.cli.main import main as cli_main
from ehss import config
from ehss.codegen import design, golden
from ehss.codegen.qformat import Q15_ONE
from ehss.firmware.armrun import ArmRunner, loop_layout
from ehss.firmware.cycles import TABLES as CYCLE_TABLES
from ehss.firmware.elf import arm_attributes, berkeley_sizes, code_symbols
from ehss.firmware.image import BuildResult, build
from ehss.firmware.linker import link, linker_script
from ehss.firmware.qemu import parse_qemu_output, run_qemu
from ehss.firmware.script import task_script
from ehss.firmware.sources import BENCH, CORE, CORTEXM, LINUX
from ehss.firmware.targets import MPS2_FLASH, MPS2_RAM, Settings, TARGETS, settings_from_config
from ehss.firmware.task_driver import ArmTask, HostTask, run_task_script, task_offsets
from ehss.firmware.toolchain import FirmwareError, compile_c
from ehss.firmware.vectors import comp_vectors, edge_comp_vectors, step_vectors
from ehss.firmware.wcet import static_worst_case

from .conftest import CONFIGS, host_for

# No skip markers: `make test` installs the ARM toolchain and QEMU
# (tests/install_system_packages.sh), so a missing tool fails with the FirmwareError that names it.

N_VECTORS = 100_000  # per target, compensator and loop step each
M0PLUS_COMP_BOUND = 250  # instructions per ehss_compensate on Cortex-M0+, worst case

_builds: dict[tuple[str, str], BuildResult] = {}


def build_for(cfg: config.Config, target: str, tmp_root: Path) -> BuildResult:
    key = (config.config_sha256(cfg), target)
    if key not in _builds:
        _builds[key] = build(cfg, target, tmp_root / f"{target}-{key[0][:8]}")
    return _builds[key]


@pytest.fixture(scope="module")
def fw_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("firmware")


@pytest.fixture(scope="module", params=list(TARGETS))
def built(request: pytest.FixtureRequest, bench_cfg: config.Config,
          fw_root: Path) -> BuildResult:
    return build_for(bench_cfg, request.param, fw_root)


# --------------------------------------------------------------------------------------------
# Builds


def test_every_target_builds_all_artifacts(built: BuildResult) -> None:
    img = built.flash
    for p in (img.elf, img.hex, img.bin, img.map, built.out_dir / "size.txt",
              built.out_dir / "size.json", built.out_dir / "stack.txt"):
        assert p.exists() and p.stat().st_size > 0, p
    # the binary starts with the vector table: initial SP = end of RAM, reset vector = Thumb
    # address of Reset_Handler
    sp, reset = struct.unpack("<II", img.bin.read_bytes()[:8])
    syms = _symbols(img.elf)
    st, tgt = built.settings, built.target
    assert sp == st.ram_origin + 1024 * (st.ram_kb or tgt.ram_kb)
    assert reset == syms["Reset_Handler"] | 1
    assert syms["ehss_vectors"] == st.flash_origin
    # the hex (read with intelhex) holds the ELF's load segments at their load addresses, the
    # bin the same bytes from the flash origin on (the gaps zero), and the entry point
    hx = IntelHex(str(img.hex))
    hx.padding = 0
    with img.elf.open("rb") as fh:
        ef = ELFFile(fh)
        segs = [(s["p_paddr"], s.data()) for s in ef.iter_segments()
                if s["p_type"] == "PT_LOAD" and s["p_filesz"]]
        entry = ef["e_entry"]
    assert segs and all(hx.tobinstr(start=a, size=len(d)) == d for a, d in segs)
    assert hx.minaddr() == st.flash_origin == min(a for a, _ in segs)
    assert hx.maxaddr() + 1 == max(a + len(d) for a, d in segs)
    assert hx.tobinstr(start=hx.minaddr(), end=hx.maxaddr()) == img.bin.read_bytes()
    assert hx.start_addr == {"EIP": entry} and entry == syms["Reset_Handler"] | 1


def test_elf_reading_matches_binutils(built: BuildResult) -> None:
    """pyelftools reads the symbols nm prints as code (T/t) and the sizes size -B prints."""
    for elf in (built.flash.elf, built.test.elf):
        nm = subprocess.run(["arm-none-eabi-nm", str(elf)], capture_output=True, text=True,
                            check=True).stdout
        want = sorted((int(f[0], 16), f[2]) for f in map(str.split, nm.splitlines())
                      if len(f) == 3 and f[1] in "Tt")
        # nm prints a Thumb function's address without bit 0
        assert sorted((a & ~1, n) for a, n in code_symbols(elf)) == want and want
        size = subprocess.run(["arm-none-eabi-size", "-B", str(elf)], capture_output=True,
                              text=True, check=True).stdout.splitlines()[1].split()
        got = berkeley_sizes(elf)
        assert [got["text"], got["data"], got["bss"]] == [int(v) for v in size[:3]]


def test_image_uses_the_control_task_and_bxcan(built: BuildResult) -> None:
    syms = _symbols(built.flash.elf)
    for name in ("ehss_loop_step", "ehss_port_can_send", "ehss_port_can_recv",
                 "ehss_port_fault", "ehss_port_micros", "SysTick_Handler", "ehss_bxcan_init"):
        assert name in syms, name
    assert {"ehss_task_poll", "ehss_task_tick", "ehss_task_init"} <= set(syms)
    # objects were built for the target's core (the ARM build attributes, read with
    # pyelftools; Tag_CPU_arch 12 is v6S-M, 10 v7, 13 v7E-M)
    attrs = arm_attributes(built.flash.elf)
    want = {"cortex-m0plus": 12, "cortex-m3": 10, "cortex-m4f": 13,
            "cortex-m7": 13}[built.target.name]
    assert attrs["TAG_CPU_ARCH"] == want and attrs["TAG_CPU_ARCH_PROFILE"] == ord("M")
    assert ("TAG_FP_ARCH" in attrs) == built.target.fpu


def test_size_report_adds_up(built: BuildResult) -> None:
    rep = json.loads((built.out_dir / "size.json").read_text())
    objs, total = rep["objects"], rep["total"]
    assert "ehss_ctrl.o" in objs and "startup.o" in objs and "bxcan.o" in objs
    # per-object text/data from the map equals what arm-none-eabi-size reads from the ELF
    assert sum(o["text"] for o in objs.values()) == total["text"]
    assert sum(o["data"] for o in objs.values()) == total["data"]
    assert sum(o["bss"] for o in objs.values()) == total["bss"]
    reserve = objs["(stack reserve)"]["bss"]  # the stack, 8-byte aligned
    assert built.settings.stack_bytes <= reserve < built.settings.stack_bytes + 8
    core = rep["controller_core"]
    assert core["text"] == objs["ehss_ctrl.o"]["text"] > 0
    # the aim: controller core under 2 KB of flash (the object; libgcc helpers that
    # ARMv6-M needs for division and 64-bit products are reported beside it)
    assert core["text"] + core["data"] < 2048
    assert core["flash"] == core["text"] + core["data"] + core["helpers_text"]
    assert core["data"] == 0 and core["bss"] == 0  # only constant tables, no state
    # ARMv6-M: the compensator calls no libgcc helper (the loop step's 64-bit product is the
    # only one left); ARMv7-M needs none
    allowed = {"libgcc.a(_muldi3.o)"} if built.target.name == "cortex-m0plus" else set()
    assert set(core["helpers"]) <= allowed
    assert "controller core alone" in (built.out_dir / "size.txt").read_text()


def test_stack_report_covers_the_control_task(built: BuildResult) -> None:
    root = "ehss_task_poll"
    w = built.stack[root]
    assert w["bytes"] > 0 and w["unknown"] == [] and w["dynamic"] == []
    assert w["path"][0] == root
    assert built.stack["main"]["bytes"] >= w["bytes"]
    assert built.stack["main"]["unknown"] == []
    assert built.stack["main"]["bytes"] + 200 < built.settings.stack_bytes
    assert root in (built.out_dir / "stack.txt").read_text()


def test_a_warning_fails_the_build(tmp_path: Path) -> None:
    src = tmp_path / "warn.c"
    src.write_text("#include <stdint.h>\nint8_t f(int32_t x);\n"
                   "int8_t f(int32_t x) { return x; }\n")  # -Wconversion
    with pytest.raises(FirmwareError, match="Wconversion"):
        compile_c(src, tmp_path / "warn.o", TARGETS["cortex-m3"], Settings(), [])


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("target,opt,extra", [
    ("cortex-m0plus", "-O0", []), ("cortex-m0plus", "-Os", []), ("cortex-m0plus", "-O3", []),
    ("cortex-m0plus", "-O2", ["-DEHSS_NARROW_ARITH=0"]),
    ("cortex-m3", "-O2", ["-DEHSS_NARROW_ARITH=1"]),
    ("cortex-m4f", "-Os", ["-DEHSS_NARROW_ARITH=1"]),
])
def test_both_paths_compile_silently_for_arm(name: str, target: str, opt: str,
                                             extra: list[str], tmp_path: Path) -> None:
    """The generated controller under arm-none-eabi-gcc's strict flags, either arithmetic path
    (the default for the core, or forced), at other optimisation levels than the build's: any
    compiler output fails."""
    from ehss.codegen.cache import generated_dir

    gen = generated_dir(config.load(CONFIGS[name]))
    compile_c(gen / "ehss_ctrl.c", tmp_path / "ctrl.o", TARGETS[target], Settings(opt=opt),
              [gen], [*extra, "-Wundef", "-Wcast-align", "-Wstrict-prototypes",
                      "-Wmissing-prototypes"])


def test_linker_script_rejects_an_image_that_does_not_fit(bench_cfg: config.Config,
                                                          tmp_path: Path) -> None:
    small = Settings(ram_kb=1, stack_bytes=2048)
    cfg = _with_firmware(bench_cfg, small)
    with pytest.raises(FirmwareError, match="RAM"):
        build(cfg, "cortex-m3", tmp_path / "small")


def test_zero_memory_size_means_the_targets_part(bench_cfg: config.Config) -> None:
    st = settings_from_config(_with_firmware(bench_cfg, Settings(flash_kb=0, ram_kb=0)))
    assert st.flash_kb is None and st.ram_kb is None


def test_flash_and_ram_sizes_come_from_the_config(bench_cfg: config.Config,
                                                  tmp_path: Path) -> None:
    cfg = _with_firmware(bench_cfg, Settings(flash_kb=64, ram_kb=20, stack_bytes=768))
    res = build(cfg, "cortex-m4f", tmp_path / "cfg")
    ld = res.flash.elf.with_suffix(".ld").read_text()
    assert "LENGTH = 64K" in ld and "LENGTH = 20K" in ld and "_stack_bytes = 768" in ld
    sp = struct.unpack("<I", res.flash.bin.read_bytes()[:4])[0]
    assert sp == 0x20000000 + 20 * 1024


def test_cli_firmware(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    rc = cli_main(["firmware", "--target", "cortex-m0plus", "--config", str(CONFIGS["bench"]),
                   "-o", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert (out / "ehss_cortex-m0plus.elf").exists() and (out / "ehss_cortex-m0plus.hex").exists()
    assert "controller core alone" in text and "worst-case stack" in text


@pytest.mark.parametrize("argv,msg", [
    (["firmware", "--target", "cortex-m9"], "--target: invalid choice: 'cortex-m9'"),
    (["firmware"], "--target"),
    (["firmware", "--target", "cortex-m3", "--config", "/nonexistent.toml"], "cannot read"),
])
def test_cli_firmware_bad_input(argv: list[str], msg: str,
                                capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# --------------------------------------------------------------------------------------------
# Execution on the ARM instruction set (Unicorn)


@pytest.mark.slow
def test_arm_compensate_equals_host_and_golden(built: BuildResult,
                                               bench_cfg: config.Config) -> None:
    vec = comp_vectors(bench_cfg, N_VECTORS)
    assert len(vec) >= N_VECTORS
    runner = ArmRunner(built.test.elf, built.target)
    arm, counts = runner.compensate(vec)
    host = host_for(bench_cfg).compensate(vec["u"], vec["p1"], vec["ps"], vec["pr"])
    gold = golden.compensate(design.design(bench_cfg), vec["u"], vec["p1"], vec["ps"],
                             vec["pr"])
    _assert_equal(arm, host, vec, "ARM vs host")
    _assert_equal(arm, gold, vec, "ARM vs golden")
    assert (counts > 0).all()
    # the worst case known from the code bounds every call on every core: the generated code
    # has no loop (on M0+ the narrow path: no libgcc product or looping division either);
    # instruction counts are deterministic, so this is exact, not a timing
    worst = static_worst_case(built.test.elf, "ehss_compensate")
    assert worst is not None
    assert counts.max() <= worst
    if built.target.name == "cortex-m0plus":
        assert worst <= M0PLUS_COMP_BOUND


@pytest.mark.slow
def test_m0plus_compensate_worst_case_within_the_bound(any_cfg: config.Config,
                                                       fw_root: Path) -> None:
    """For each example config: on Cortex-M0+ the static worst case of
    ehss_compensate (the longest path through its machine code) is at most 250 instructions,
    and every call measured in Unicorn (the edge table, then seeded random vectors), with the
    golden model's result, stays within it. Instruction counts are deterministic: exact, not
    timings."""
    res = build_for(any_cfg, "cortex-m0plus", fw_root)
    worst = static_worst_case(res.test.elf, "ehss_compensate")
    assert worst is not None, "no static bound: a loop or a computed jump"
    assert worst <= M0PLUS_COMP_BOUND
    vec = comp_vectors(any_cfg, 20_000, seed=13)
    arm, counts = ArmRunner(res.test.elf, res.target).compensate(vec)
    gold = golden.compensate(design.design(any_cfg), vec["u"], vec["p1"], vec["ps"], vec["pr"])
    _assert_equal(arm, gold, vec, "ARM vs golden (M0+)")
    assert (counts > 0).all() and int(counts.max()) <= worst


@pytest.mark.slow
def test_arm_loop_step_equals_host_and_golden(built: BuildResult,
                                              bench_cfg: config.Config) -> None:
    steps = step_vectors(bench_cfg, N_VECTORS)
    on = ((np.arange(len(steps)) // 997) % 3 != 0).astype(np.uint8)
    host = host_for(bench_cfg)
    layout, size = loop_layout(host.ffi)
    runner = ArmRunner(built.test.elf, built.target)
    arm, counts, f = runner.loop_run(steps, layout, size, on)
    h = host.loop_run(host.new_loop(), on, steps["ref"], steps["pos"], steps["p1"],
                      steps["ps"], steps["pr"])
    g = golden.loop_step_vec(design.design(bench_cfg), on.astype(np.int64), steps["ref"],
                             steps["pos"], steps["p1"], steps["ps"], steps["pr"])
    for name, ref in (("host", h), ("golden", g)):
        _assert_equal(arm, ref["u_cmd"], steps, f"u_cmd ARM vs {name}")
        _assert_equal(f["u_cmd_q15"], ref["u_cmd"], steps, f"state u_cmd ARM vs {name}")
        _assert_equal(f["u_demand_q15"], ref["u_demand"], steps, f"u_demand ARM vs {name}")
        _assert_equal(f["flags"], ref["flags"], steps, f"flags ARM vs {name}")
        _assert_equal(f["fault"], ref["fault"], steps, f"fault ARM vs {name}")
        _assert_equal(f["dp_counts"], ref["dp"], steps, f"dp ARM vs {name}")
    assert (f["steps"] == np.arange(1, len(steps) + 1)).all()
    # the sequence exercises every fault code and both modes
    assert set(np.unique(f["fault"]).tolist()) == {0, 1, 2, 3}
    assert (counts > 0).all()
    worst = static_worst_case(built.test.elf, "ehss_loop_step")
    if worst is not None:
        assert counts.max() <= worst


def test_static_worst_case_sees_loops_and_branches(tmp_path: Path) -> None:
    """The longest-path analysis: a branch takes the longer arm, a loop gives no bound."""
    src = tmp_path / "paths.c"
    src.write_text(
        "#include <stdint.h>\n"
        "uint32_t pick(uint32_t x);\nuint32_t spin(uint32_t n);\nint main(void);\n"
        "uint32_t pick(uint32_t x) { if (x > 7u) { x = x * 3u + 1u; x ^= x >> 3; "
        "x += 0x55u; } return x; }\n"
        "uint32_t spin(uint32_t n) { uint32_t s = 0; while (n--) { s += n; } return s; }\n"
        "int main(void) { for (;;) { } }\n")
    tgt = TARGETS["cortex-m3"]
    obj = compile_c(src, tmp_path / "paths.o", tgt, Settings(), [])
    start = compile_c(CORTEXM / "startup.c", tmp_path / "startup.o", tgt, Settings(), [])
    ld = linker_script(0x08000000, 64, 0x20000000, 16, 1024)
    img = link("paths", [start, obj], ld, tmp_path, tgt, keep=("pick", "spin"), images=False)
    worst = static_worst_case(img.elf, "pick")
    assert worst is not None
    run = ArmRunner(img.elf, tgt)
    short = run.call(run.addr("pick"), (3,))[1]
    long_ = run.call(run.addr("pick"), (9,))[1]
    assert short < long_ <= worst
    assert static_worst_case(img.elf, "spin") is None


def test_cycle_estimate_brackets_every_call(built: BuildResult,
                                            bench_cfg: config.Config) -> None:
    """Every executed instruction of the compensator, the float anchor and the loop step is
    priced (the disassembly decodes each), and each call's estimate is a range lo <= hi at
    least as long as the call's issue (one cycle an instruction; half on the dual-issue M7,
    none for a folded IT on M3/M4)."""
    run = ArmRunner(built.test.elf, built.target)
    model = run.with_cycles()
    vec = edge_comp_vectors(bench_cfg)
    for fn in ("ehss_compensate", "ehss_compensate_f32"):
        _o, counts = run.compensate(vec, fn)
        lo, hi = run.take_cycles()
        assert len(lo) == len(counts) and np.all(lo <= hi)
        per = 0.5 if built.target.name == "cortex-m7" else 1.0
        its = 0 if built.target.name == "cortex-m0plus" else 1
        assert np.all(lo >= per * counts * (1 - 0.2 * its))
        if built.target.name == "cortex-m0plus":
            # the M0+ table has no ranges (fast multiplier): every call an exact figure
            assert np.array_equal(lo, hi) and np.all(lo >= counts)
    layout, size = loop_layout(host_for(bench_cfg).ffi)
    run.loop_run(step_vectors(bench_cfg, 500), layout, size)
    lo, hi = run.take_cycles()
    assert len(lo) == 501 and np.all(lo <= hi)
    assert model.core is CYCLE_TABLES[built.target.name]


@pytest.mark.parametrize("target", ["cortex-m0plus", "cortex-m3", "cortex-m4f", "cortex-m7"])
def test_cycle_table_on_known_code(target: str, tmp_path: Path) -> None:
    """Functions that differ in one instruction differ by that instruction's figure: UDIV
    against ADD, UMULL against MUL (where the core has them), VDIV against VADD and VSQRT
    added (M4F/M7); and a one-instruction function costs its instruction plus the return."""
    tgt = TARGETS[target]
    v7 = target != "cortex-m0plus"
    body = ["uint32_t f_add(uint32_t a, uint32_t b) { return a + b; }"]
    if v7:
        body += ["uint32_t f_div(uint32_t a, uint32_t b) { return a / b; }",
                 "uint32_t f_mulhi(uint32_t a, uint32_t b) "
                 "{ return (uint32_t)(((uint64_t)a * b) >> 32); }",
                 "uint32_t f_mul(uint32_t a, uint32_t b) { return a * b; }"]
    if tgt.fpu:
        body += [f"float f_{n}(int32_t a, int32_t b); float f_{n}(int32_t a, int32_t b) "
                 f"{{ return {e}; }}"
                 for n, e in (("vadd", "(float)a + (float)b"), ("vdiv", "(float)a / (float)b"),
                              ("vsqrt", "__builtin_sqrtf((float)a) + (float)b"))]
    protos = "".join(f"uint32_t {b.split('(')[0].split()[-1]}(uint32_t a, uint32_t b);\n"
                     for b in body if b.startswith("uint32_t"))
    src = tmp_path / "known.c"
    src.write_text("#include <stdint.h>\n" + protos + "\n".join(body) + "\nint main(void);\n"
                   "int main(void) { for (;;) { } }\n")
    names = [b.split("(")[0].split()[-1] for b in body]
    obj = compile_c(src, tmp_path / "known.o", tgt, Settings(opt="-O2"), [],
                    ["-fno-math-errno"])
    start = compile_c(CORTEXM / "startup.c", tmp_path / "startup.o", tgt, Settings(), [])
    ld = linker_script(0x08000000, 64, 0x20000000, 16, 1024)
    img = link("known", [start, obj], ld, tmp_path, tgt, keep=tuple(names), images=False)
    run = ArmRunner(img.elf, tgt)
    run.with_cycles()
    cyc = {}
    for n in names:
        run.call(run.addr(n), (7, 3))
        cyc[n] = run.take_cycles()
        cyc[n] = (float(cyc[n][0][0]), float(cyc[n][1][0]))
    core = CYCLE_TABLES[target]
    bx = core.classes["bx"]
    ret = (bx[0] + core.refill[0], bx[1] + core.refill[1])  # BX LR: issue + refill
    add = core.classes["alu"]
    assert cyc["f_add"] == (add[0] + ret[0], add[1] + ret[1])
    if v7:
        d, m, lm = core.classes["div"], core.classes["mul"], core.classes["lmul"]
        assert cyc["f_div"][0] - cyc["f_add"][0] == d[0] - add[0]
        assert cyc["f_div"][1] - cyc["f_add"][1] == d[1] - add[1]
        assert cyc["f_mulhi"][1] - cyc["f_mul"][1] == lm[1] - m[1]
    if tgt.fpu:
        # f_vdiv has VDIV where f_vadd has VADD; f_vsqrt has VSQRT besides the same VADD
        fp1 = core.classes["fp1"][1]
        for n, extra in (("vdiv", 14 - fp1), ("vsqrt", 14)):
            assert core.classes["fdiv" if n == "vdiv" else "fsqrt"] == (14, 14)
            assert cyc[f"f_{n}"][1] - cyc["f_vadd"][1] == extra, n


def test_startup_code_sets_up_data_and_bss(built: BuildResult) -> None:
    """From the reset vector with RAM full of garbage: Reset_Handler copies .data, zeroes .bss
    (and enables the FPU where there is one), then main runs and checks both probes."""
    run = ArmRunner(built.test.elf, built.target)
    uc, A = run.uc, run.A
    uc.mem_map(0xE000E000, 0x1000)  # System Control Space (CPACR) as plain memory
    uc.mem_write(run.ram_lo, b"\xA5" * (run.ram_top - run.ram_lo))
    vec = bytes(uc.mem_read(built.settings.flash_origin, 8))
    sp, pc = struct.unpack("<II", vec)
    uc.reg_write(A.UC_ARM_REG_SP, sp)
    uc.emu_start(pc, 0xFFFFFFFF, count=20_000)  # ends in main's idle loop
    word = lambda name: struct.unpack("<I", bytes(uc.mem_read(run.addr(name), 4)))[0]  # noqa
    assert word("ehss_bench_boot") == 1
    assert word("ehss_bench_data_probe") == 0x5EED1234 and word("ehss_bench_bss_probe") == 0
    if built.target.fpu:
        assert struct.unpack("<I", bytes(uc.mem_read(0xE000ED88, 4)))[0] & (0xF << 20) == \
            0xF << 20


def test_arm_instruction_count_is_exact(built: BuildResult, bench_cfg: config.Config) -> None:
    """The per-call count from basic blocks equals counting every instruction with a code
    hook, on the edge table's first vectors and a few loop steps."""
    runner = ArmRunner(built.test.elf, built.target)
    vec = edge_comp_vectors(bench_cfg)[::37][:60]
    _out, counts = runner.compensate(vec)
    for row, c in zip(vec, counts):
        args = (int(row["u"]), int(row["p1"]), int(row["ps"]), int(row["pr"]))
        assert runner.count_by_instruction("ehss_compensate", args) == c
    _fl, fl_counts = runner.compensate(vec[:10], "ehss_compensate_f32")
    for row, c in zip(vec[:10], fl_counts):
        args = (int(row["u"]), int(row["p1"]), int(row["ps"]), int(row["pr"]))
        assert runner.count_by_instruction("ehss_compensate_f32", args) == c


def test_arm_stack_within_static_bound(built: BuildResult, bench_cfg: config.Config) -> None:
    """What the code really pushes (painted stack, Unicorn) stays inside the reported bound."""
    runner = ArmRunner(built.test.elf, built.target)
    host = host_for(bench_cfg)
    layout, size = loop_layout(host.ffi)
    runner.paint_stack()
    runner.compensate(edge_comp_vectors(bench_cfg))
    used_comp = runner.stack_used()
    runner.paint_stack()
    runner.loop_run(step_vectors(bench_cfg, 2000), layout, size)
    used_loop = runner.stack_used()
    call_frame = 16  # ArmRunner.call starts each call 16 bytes below the top
    assert 0 < used_comp - call_frame <= built.stack["ehss_compensate"]["bytes"]
    assert 0 < used_loop - call_frame <= built.stack["ehss_loop_step"]["bytes"]


def test_float_anchor_is_the_model_formula(bench_cfg: config.Config, fw_root: Path) -> None:
    """The benchmark's float anchor computes codegen.model's compensator (to float rounding)."""
    from ehss.codegen.model import compensator_from_config, compensate_pressures

    res = build_for(bench_cfg, "cortex-m4f", fw_root)
    runner = ArmRunner(res.test.elf, res.target)
    vec = comp_vectors(bench_cfg, 3000)
    vec = vec[(vec["u"] != -32768)]
    lsb = bench_cfg.sensors.pressure.lsb_pa
    ok = np.maximum.reduce([vec["p1"], vec["ps"], vec["pr"]]) <= \
        bench_cfg.sensors.pressure.max_counts
    vec = vec[ok]
    out, _c = runner.compensate(vec, "ehss_compensate_f32")
    p = compensator_from_config(bench_cfg)
    ref = compensate_pressures(p, vec["u"] / Q15_ONE, vec["p1"] * lsb, vec["ps"] * lsb,
                               vec["pr"] * lsb) * Q15_ONE
    assert np.abs(out - ref).max() <= 2.0


def test_arm_control_task_equals_host(built: BuildResult, bench_cfg: config.Config) -> None:
    """The control task (CAN unpack, E2E checks, loop, pack, send) on the ARM code sends the
    same frames and counts the same as the host build, period by period, through every event
    of the script (corrupted and short frames, lost pair, timeout latch, loop fault, recovery)."""
    script, periods = task_script(bench_cfg), 300
    mod = _python_node(built)
    on = int(bench_cfg.controller.compensator)
    period_us = bench_cfg.controller.sample_period_us
    want = run_task_script(HostTask(mod, on), script, periods, period_us)
    run = ArmRunner(built.test.elf, built.target)
    got = run_task_script(ArmTask(run, task_offsets(mod.ffi), on), script, periods, period_us)
    assert got["frames"] == want["frames"]
    assert got["periods"] == want["periods"]
    faults = {p[0] for p in want["periods"].values()}
    assert {0, 3, 4} <= faults  # none, a loop fault (P_1 implausible), the sensor timeout
    last = want["periods"][periods - 1]
    assert last[0] == 0 and last[3] > 0 and last[4] > 0 and last[5] > 0  # recovered; counted
    assert min(got["polls"]) > 0


# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("target", ["cortex-m0plus", "cortex-m3", "cortex-m4f"])
def test_arm_feedforward_loop_equals_golden(target: str, bench_cfg: config.Config,
                                            fw_root: Path) -> None:
    """The loop step with controller.feedforward on, the target's own machine code (the narrow
    path on M0+), against the golden model step for step, and the P_1 fault after its count."""
    doc = config.to_dict(bench_cfg)
    doc["controller"]["feedforward"] = True
    cfg = config.from_dict(doc)
    d = design.design(cfg)
    steps = step_vectors(cfg, 6000)
    # a reference that moves as a sine does, so the feedforward acts in both directions
    steps["ref"][:2000] = (100_000 + 4000 * np.sin(np.arange(2000) / 60.0)).astype(np.int32)
    host = host_for(cfg)
    layout, size = loop_layout(host.ffi)
    runner = ArmRunner(build_for(cfg, target, fw_root).test.elf, TARGETS[target])
    on = np.ones(len(steps), dtype=np.uint8)
    arm, _counts, f = runner.loop_run(steps, layout, size, on)
    g = golden.loop_step_vec(d, on.astype(np.int64), steps["ref"], steps["pos"], steps["p1"],
                             steps["ps"], steps["pr"])
    _assert_equal(arm, g["u_cmd"], steps, "u_cmd ARM vs golden")
    for field, key in (("u_demand_q15", "u_demand"), ("u_ff_q15", "u_ff"), ("flags", "flags"),
                       ("fault", "fault")):
        _assert_equal(f[field], g[key], steps, f"{field} ARM vs golden")
    assert np.any(g["u_ff"] > 0) and np.any(g["u_ff"] < 0)
    assert golden.FAULT_P1_IMPLAUSIBLE in set(g["fault"].tolist())


# Whole images in QEMU


@pytest.mark.parametrize("target", [t for t, v in TARGETS.items() if v.qemu_machine])
def test_qemu_image_boots_and_matches_host(target: str, bench_cfg: config.Config,
                                           fw_root: Path) -> None:
    res = build_for(bench_cfg, target, fw_root)
    assert res.mps2 is not None and res.comp_vectors is not None and res.step_vectors is not None
    rc, text = run_qemu(res.mps2.elf, res.target.qemu_machine or "", timeout=120)
    assert rc == 0, text[-2000:]
    got = parse_qemu_output(text)
    comp, steps = res.comp_vectors, res.step_vectors
    host = host_for(bench_cfg)
    want_c = host.compensate(comp["u"], comp["p1"], comp["ps"], comp["pr"])
    assert len(got["comp"]) == len(comp)
    assert [got["comp"][i] for i in range(len(comp))] == want_c.tolist()
    h = host.loop_run(host.new_loop(), np.full(len(steps), int(bench_cfg.controller.compensator),
                                               dtype=np.uint8),
                      steps["ref"], steps["pos"], steps["p1"], steps["ps"], steps["pr"])
    assert len(got["steps"]) == len(steps)
    for i in range(len(steps)):
        assert got["steps"][i] == [int(h["u_cmd"][i]), int(h["fault"][i]), int(h["flags"][i]),
                                   int(h["u_demand"][i]), int(h["dp"][i]), i + 1], i
    assert got["end"] is not None
    n_comp, n_steps, ticks = got["end"]
    assert (n_comp, n_steps) == (len(comp), len(steps))
    assert ticks >= n_steps + res.script_periods  # one step per SysTick period: the tick ran
    # the control task over the canned CAN script: every frame it sent and its counters after
    # every period equal the host build's
    assert res.script
    want = run_task_script(HostTask(_python_node(res), int(bench_cfg.controller.compensator)),
                           res.script, res.script_periods, bench_cfg.controller.sample_period_us)
    assert len(got["periods"]) == res.script_periods
    assert got["frames"] == want["frames"]
    assert got["periods"] == want["periods"]


def test_qemu_exit_status_reaches_the_host(tmp_path: Path, bench_cfg: config.Config,
                                           fw_root: Path) -> None:
    """A failing image is seen as failing: an impossible SysTick period exits with status 3."""
    res = build_for(bench_cfg, "cortex-m3", fw_root)
    assert res.mps2 is not None
    tgt = res.target
    vdir = res.out_dir / "obj" / "mps2"
    inc = [vdir, res.gen_dir, CORE, CORTEXM, BENCH, LINUX]
    bad_main = compile_c(CORTEXM / "main_qemu.c", tmp_path / "main_qemu.o", tgt, res.settings,
                         inc, ["-DEHSS_CORE_HZ=25000000u", "-DEHSS_PERIOD_US=4000000u",
                               "-DEHSS_SYSTICK_NO_PORT_MICROS"])
    objs = [bad_main if o.name == "main_qemu.o" else o for o in res.mps2.objects]
    assert bad_main in objs
    ld = linker_script(MPS2_FLASH[0], MPS2_FLASH[1], MPS2_RAM[0], MPS2_RAM[1], 1024)
    img = link("bad_period", objs, ld, tmp_path, tgt, images=False, libs=("-lc_nano", "-lgcc"))
    rc, text = run_qemu(img.elf, "mps2-an385", timeout=60)
    assert rc == 3 and "SysTick: period does not fit" in text


# --------------------------------------------------------------------------------------------
# The second example config: nothing is tuned to the first


@pytest.mark.slow
def test_alt_config_on_arm(alt_cfg: config.Config, fw_root: Path) -> None:
    res = build_for(alt_cfg, "cortex-m0plus", fw_root)
    vec = comp_vectors(alt_cfg, 10_000, seed=99)
    arm, _c = ArmRunner(res.test.elf, res.target).compensate(vec)
    gold = golden.compensate(design.design(alt_cfg), vec["u"], vec["p1"], vec["ps"], vec["pr"])
    _assert_equal(arm, gold, vec, "ARM vs golden (alt config)")


# --------------------------------------------------------------------------------------------
# helpers


_nodes: dict[str, object] = {}


def _python_node(res: BuildResult) -> object:
    """The host build of the task with the in-memory port (hil.node), for res's generated C."""
    from ehss.hil.rig.controller_nodes import build_python_node

    key = str(res.gen_dir)
    if key not in _nodes:
        _nodes[key] = build_python_node(res.gen_dir)
    return _nodes[key]


def _assert_equal(got: np.ndarray, want: np.ndarray, vec: np.ndarray, what: str) -> None:
    got = np.asarray(got, dtype=np.int64)
    want = np.asarray(want, dtype=np.int64)
    bad = np.nonzero(got != want)[0]
    if len(bad):
        i = int(bad[0])
        raise AssertionError(f"{what}: {len(bad)} of {len(got)} differ; first at {i}: "
                             f"input {vec[i]}, got {got[i]}, want {want[i]}")


def _symbols(elf: Path) -> dict[str, int]:
    """Every named symbol's value (pyelftools)."""
    with elf.open("rb") as fh:
        return {s.name: s["st_value"]
                for s in ELFFile(fh).get_section_by_name(".symtab").iter_symbols() if s.name}


def _with_firmware(cfg: config.Config, st: Settings) -> config.Config:
    """A copy of cfg whose [firmware] section carries the given settings, at cfg's CAN bit
    rate (its message set must fit the bus: docs/can.md, "Bus load")."""
    import dataclasses

    kw = {k: (0 if v is None else v) for k, v in dataclasses.asdict(st).items()}
    kw.update(can_bitrate=cfg.firmware.can_bitrate, can_pclk_hz=cfg.firmware.can_pclk_hz)
    return cfg.replace(firmware=config.Firmware(**kw))


@pytest.mark.parametrize("field,value,msg", [
    ("opt", "-O9", "firmware.opt"),
    ("stack_bytes", 100, "firmware.stack_bytes"),
    ("ram_kb", True, "firmware.ram_kb"),
    ("flash_kb", -4, "firmware.flash_kb"),
    ("core_hz", 1.5, "firmware.core_hz"),
])
def test_bad_firmware_settings_name_the_key(bench_cfg: config.Config, field: str, value: object,
                                            msg: str) -> None:
    import tomllib

    from .conftest import CONFIGS

    data = tomllib.loads(CONFIGS["bench"].read_text())
    data["firmware"] = {field: value}
    with pytest.raises(config.ConfigError, match=msg):
        config.from_dict(data)


