"""32-bit portability: the generated C built with gcc -m32 (PLC runtimes are often
32-bit x86 or ARM) passes the back-to-back test against the double model and gives the 64-bit
host build's and the golden model's result on every vector. A 32-bit object cannot be loaded
into this 64-bit Python, so it runs as a small executable (firmware/bench/vecrun.c) fed
through pipes. For 32-bit ARM runtimes the same C is also run in the A32 (ARM state) instruction
set in Unicorn (the Cortex-M tests cover Thumb)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.codegen import design, golden, verify
from ehss.codegen.build import Flavor, compile_objects
from ehss.codegen.cache import generated_dir
from ehss.firmware.armrun import ArmRunner, loop_layout
from ehss.firmware.elf import arm_attributes
from ehss.firmware.linker import link, linker_script
from ehss.firmware.sources import BENCH, CORE, CORTEXM, task_sources
from ehss.firmware.targets import A32_CHECK, Settings
from ehss.firmware.toolchain import compile_c
from ehss.firmware.vectors import COMP_DTYPE, comp_vectors, step_vectors

from .conftest import host_for, missing_tool


def _can_build_m32(tmp: Path) -> bool:
    src = tmp / "probe.c"
    src.write_text("#include <stdio.h>\nint main(void) { return (int)sizeof(void *); }\n")
    r = subprocess.run(["gcc", "-m32", str(src), "-o", str(tmp / "probe")],
                       capture_output=True)
    return r.returncode == 0


@pytest.fixture(scope="module")
def vecrun32(bench_cfg: config.Config, tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("m32")
    if not _can_build_m32(tmp):
        missing_tool("gcc -m32 cannot link (install Debian's gcc-multilib)")
    gen = generated_dir(bench_cfg)
    fl = Flavor(cc="gcc", m32=True)
    objs = compile_objects([gen / "ehss_ctrl.c", BENCH / "vecrun.c"], [gen], tmp / "obj", fl)
    exe = tmp / "vecrun32"
    subprocess.run(["gcc", "-m32", *map(str, objs), "-o", str(exe)], check=True,
                   capture_output=True)
    return exe


def _run(exe: Path, mode: str, data: bytes) -> bytes:
    r = subprocess.run([str(exe), mode], input=data, capture_output=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return r.stdout


def compensate32(exe: Path, u: np.ndarray, p1: np.ndarray, ps: np.ndarray,
                 pr: np.ndarray) -> np.ndarray:
    rec = np.zeros(len(u), dtype=COMP_DTYPE)
    rec["u"], rec["p1"], rec["ps"], rec["pr"] = u, p1, ps, pr
    out = _run(exe, "comp", rec.tobytes())
    return np.frombuffer(out, dtype="<i2").astype(np.int64)


def test_the_build_is_32_bit(vecrun32: Path) -> None:
    out = subprocess.run([str(vecrun32), "abi"], capture_output=True, text=True,
                         check=True).stdout
    assert out.startswith("pointer 4 long 4 ")


def test_generated_c_has_no_warning_at_32_bit(bench_cfg: config.Config, tmp_path: Path) -> None:
    """ehss_ctrl, the CAN pack/unpack and the control task: strict flags, -m32, no output."""
    if not _can_build_m32(tmp_path):
        missing_tool("gcc -m32 cannot link (install Debian's gcc-multilib)")
    gen = generated_dir(bench_cfg)
    srcs, _headers = task_sources(gen)
    for opt in ("-O0", "-O2", "-Os"):
        objs = compile_objects(srcs, [gen, CORE], tmp_path / opt,
                               Flavor(cc="gcc", m32=True, opt=opt))
        assert len(objs) == len(srcs)


def test_m32_back_to_back_with_the_double_model(vecrun32: Path,
                                                bench_cfg: config.Config) -> None:
    d = design.design(bench_cfg)
    rep = verify.envelope(d, lambda u, p1, ps, pr: compensate32(vecrun32, u, p1, ps, pr),
                          verify.pressure_grid(d, n_p1=16))  # `ehss verify`'s, p1 coarser
    assert rep.vectors >= 65536 * 16
    assert rep.ok, rep.table()


def test_m32_compensate_equals_64_bit_host_and_golden(vecrun32: Path,
                                                      bench_cfg: config.Config) -> None:
    vec = comp_vectors(bench_cfg, 100_000, seed=32)
    got = compensate32(vecrun32, vec["u"], vec["p1"], vec["ps"], vec["pr"])
    host = host_for(bench_cfg).compensate(vec["u"], vec["p1"], vec["ps"], vec["pr"])
    gold = golden.compensate(design.design(bench_cfg), vec["u"], vec["p1"], vec["ps"], vec["pr"])
    assert (got == host).all(), np.nonzero(got != host)[0][:5]
    assert (got == gold).all(), np.nonzero(got != gold)[0][:5]


def test_m32_loop_step_equals_64_bit_host_and_golden(vecrun32: Path,
                                                     bench_cfg: config.Config) -> None:
    steps = step_vectors(bench_cfg, 100_000, seed=33)
    on = ((np.arange(len(steps)) // 501) % 2).astype(np.uint8)
    rec = np.zeros(len(steps), dtype=np.dtype([("ref", "<i4"), ("pos", "<i4"), ("p1", "<u2"),
                                               ("ps", "<u2"), ("pr", "<u2"), ("on", "u1"),
                                               ("pad", "u1")]))
    for k in ("ref", "pos", "p1", "ps", "pr"):
        rec[k] = steps[k]
    rec["on"] = on
    out = np.frombuffer(_run(vecrun32, "loop", rec.tobytes()),
                        dtype=np.dtype([("u_cmd", "<i2"), ("u_demand", "<i2"), ("flags", "u1"),
                                        ("fault", "u1"), ("dp", "<u2"), ("steps", "<u4")]))
    assert len(out) == len(steps)
    host = host_for(bench_cfg)
    h = host.loop_run(host.new_loop(), on, steps["ref"], steps["pos"], steps["p1"],
                      steps["ps"], steps["pr"])
    g = golden.loop_step_vec(design.design(bench_cfg), on.astype(np.int64), steps["ref"],
                             steps["pos"], steps["p1"], steps["ps"], steps["pr"])
    for k in ("u_cmd", "u_demand", "flags", "fault", "dp"):
        assert (out[k].astype(np.int64) == h[k]).all(), k
        assert (out[k].astype(np.int64) == g[k]).all(), k
    assert (out["steps"] == np.arange(1, len(steps) + 1)).all()


def test_a32_arm_state_equals_host_and_golden(bench_cfg: config.Config, tmp_path: Path) -> None:
    """ARM Linux PLC runtimes run A32 code (not Thumb): the generated C built -marm for a
    Cortex-A7 and run in Unicorn in ARM state gives the golden result on every vector."""
    tgt = A32_CHECK
    gen = generated_dir(bench_cfg)
    st = Settings()
    objs = [compile_c(src, tmp_path / (src.stem + ".o"), tgt, st, [gen])
            for src in (CORTEXM / "startup.c", BENCH / "main_bench.c",
                        gen / "ehss_ctrl.c")]
    ld = linker_script(0x08000000, 1024, 0x20000000, 256, 4096)
    img = link("a32", objs, ld, tmp_path, tgt, keep=("ehss_compensate", "ehss_loop_step",
                                                      "ehss_loop_init"), images=False)
    attrs = arm_attributes(img.elf)            # v7, and ARM (A32) instructions allowed
    assert attrs["TAG_CPU_ARCH"] == 10 and attrs["TAG_ARM_ISA_USE"] == 1
    run = ArmRunner(img.elf, tgt)
    assert run.addr("ehss_compensate") & 1 == 0  # an ARM-state function
    vec = comp_vectors(bench_cfg, 30_000, seed=34)
    got, _n = run.compensate(vec)
    gold = golden.compensate(design.design(bench_cfg), vec["u"], vec["p1"], vec["ps"], vec["pr"])
    assert (got.astype(np.int64) == gold).all(), np.nonzero(got != gold)[0][:5]
    host = host_for(bench_cfg)
    layout, size = loop_layout(host.ffi)
    steps = step_vectors(bench_cfg, 10_000, seed=35)
    arm, _c, f = run.loop_run(steps, layout, size)
    h = host.loop_run(host.new_loop(), np.ones(len(steps), dtype=np.uint8), steps["ref"],
                      steps["pos"], steps["p1"], steps["ps"], steps["pr"])
    assert (arm.astype(np.int64) == h["u_cmd"]).all()
    assert (f["fault"].astype(np.int64) == h["fault"]).all()


def test_m32_per_edge_scheduled_compensate_equals_golden(
        tmp_path_factory: pytest.TempPathFactory) -> None:
    """The per-edge, scheduled config (two different edges, 81 constant sets) at 32 bits:
    ehss_compensate (the design set, each edge its own constants from the table) equals the
    golden model."""
    from .per_edge_and_schedule_configs import write_config
    tmp = tmp_path_factory.mktemp("m32sched")
    if not _can_build_m32(tmp):
        missing_tool("gcc -m32 cannot link (install Debian's gcc-multilib)")
    cfg = write_config(tmp, "scheduled", scheduled=True, per_edge=True)
    gen = generated_dir(cfg)
    objs = compile_objects([gen / "ehss_ctrl.c", BENCH / "vecrun.c"], [gen], tmp / "obj",
                           Flavor(cc="gcc", m32=True))
    exe = tmp / "vecrun32"
    subprocess.run(["gcc", "-m32", *map(str, objs), "-o", str(exe)], check=True,
                   capture_output=True)
    vec = comp_vectors(cfg, 50_000, seed=33)
    got = compensate32(exe, vec["u"], vec["p1"], vec["ps"], vec["pr"])
    d = design.design(cfg)
    assert d.design.edges[0].kp_q != d.design.edges[1].kp_q
    gold = golden.compensate(d, vec["u"], vec["p1"], vec["ps"], vec["pr"])
    assert (got == gold).all(), np.nonzero(got != gold)[0][:5]
