"""The image build: a config into every image of one Cortex-M target, with its reports.

:func:`build` turns a config into, for one target core (:data:`.targets.TARGETS`), in
``out_dir``:

* ``ehss_<target>.elf/.hex/.bin/.map/.ld`` - the flash image: ``firmware/cortexm`` startup,
  SysTick tick, bxCAN port, board file and main, the generated controller and CAN code and the
  control task (``firmware/core``), linked for the part's memory (config ``[firmware]`` or the
  target's defaults) with ``--gc-sections``;
* ``ehss_<target>_test.elf`` - the same controller object with the float anchor
  (``firmware/bench``), the task and the in-memory port, run by :class:`.armrun.ArmRunner`;
* for cortex-m3 / cortex-m4f ``ehss_<target>_mps2.elf`` - a whole image for QEMU's
  mps2-an385 / mps2-an386 that boots from its vector table, runs canned inputs and reports
  through semihosting (:func:`.qemu.run_qemu`);
* ``size.txt``/``size.json`` (text, data, bss per object, the controller core alone) and
  ``stack.txt`` (worst-case stack of the control step and the task).

With ``can.profile = "cia408"`` the images carry the CANopen device instead of the control
task (:func:`.sources.canopen_sources`): the flash image runs ``main_stm32_canopen.c`` on the
bxCAN port, the test image links the device with the in-memory port for the cycle cost of one
SYNC period (:mod:`.canopen_cycles`), and the mps2 image runs ``main_qemu_canopen.c`` over a
canned script of CANopen frames (:func:`.canopen_cycles.canopen_script`).

The generated C comes from the one cache (:func:`ehss.codegen.cache.generated_dir`).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ehss.codegen.cache import generated_dir
from ehss.config import Config

from .canopen_cycles import canopen_script
from .linker import Image, link, linker_script
from .script import ScriptFrame, script_header, task_script
from .size import format_sizes, size_report
from .sources import BENCH, CORE, CORTEXM, LINUX, canopen_sources, task_sources
from .stack import CANOPEN_STACK_ROOTS, STACK_ROOTS, format_stack, stack_report
from .targets import MPS2_CORE_HZ, MPS2_FLASH, MPS2_RAM, Settings, Target, check_config, \
    settings_from_config, target
from .toolchain import check_toolchain, compile_c
from .vectors import comp_vectors, edge_comp_vectors, float_defines, step_vectors, \
    vectors_header

# Kept from --gc-sections in the test image: what the Unicorn runs call.
TEST_ENTRY_POINTS = ("ehss_compensate", "ehss_loop_step", "ehss_loop_init", "ehss_compensate_f32",
                     "ehss_compensate_with", "ehss_comp_for_temp", "ehss_loop_set_oil_temp",
                     "ehss_loop_step_f32", "ehss_task_init", "ehss_task_poll", "ehss_task_tick",
                     "ehss_task_fault", "ehss_shim_push_rx", "ehss_shim_pop_tx",
                     "ehss_shim_set_micros", "ehss_shim_reset")
# ... and what the CANopen device's runs call (:mod:`.canopen_cycles`).
CANOPEN_ENTRY_POINTS = ("co_node_init", "co_node_receive", "co_node_process",
                        "co_node_nmt_state", "ehss_shim_push_rx", "ehss_shim_pop_tx",
                        "ehss_shim_set_micros", "ehss_shim_reset")


@dataclass
class BuildResult:
    """Every image of one target, where they are and what was measured about them."""

    target: Target
    settings: Settings
    out_dir: Path
    gen_dir: Path
    flash: Image
    test: Image
    mps2: Image | None
    sizes: dict[str, Any] = field(default_factory=dict)
    stack: dict[str, Any] = field(default_factory=dict)
    comp_vectors: np.ndarray | None = None
    step_vectors: np.ndarray | None = None
    script: list[ScriptFrame] | None = None
    script_periods: int = 0


def build(cfg: Config, target_name: str, out_dir: Path, *, n_qemu_comp: int = 600,
          n_qemu_steps: int = 400, n_script_periods: int = 300) -> BuildResult:
    """Build every image of one target into ``out_dir`` and write the size and stack reports."""
    tgt = target(target_name)
    check_config(cfg, tgt)
    check_toolchain()
    st = settings_from_config(cfg)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gen_dir = generated_dir(cfg)
    obj_dir = out_dir / "obj"
    if obj_dir.exists():
        shutil.rmtree(obj_dir)

    inc = [gen_dir, CORE, CORTEXM, BENCH, LINUX]
    period_us = cfg.controller.sample_period_us
    comp_on = f"-DEHSS_COMPENSATOR_ON={1 if cfg.controller.compensator else 0}u"
    defs = [f"-DEHSS_CORE_HZ={st.core_hz}u", f"-DEHSS_CAN_PCLK_HZ={st.can_pclk_hz}u",
            f"-DEHSS_CAN_BITRATE={st.can_bitrate}u", f"-DEHSS_PERIOD_US={period_us}u", comp_on]

    def cc(src: Path, sub: str, extra: Sequence[str] = ()) -> Path:
        return compile_c(src, obj_dir / sub / (src.stem + ".o"), tgt, st, inc, [*defs, *extra])

    if cfg.can.profile == "cia408":
        return _build_canopen(cfg, tgt, st, out_dir, gen_dir, cc, n_script_periods)
    task_c, _headers = task_sources(gen_dir)
    task_objs = [cc(s, "common") for s in task_c]
    ctrl = next(o for o in task_objs if o.name == "ehss_ctrl.o")
    can_and_task = [o for o in task_objs if o != ctrl]
    startup = cc(CORTEXM / "startup.c", "common")
    systick = cc(CORTEXM / "systick.c", "common")
    flash_objs = [startup, cc(CORTEXM / "main_stm32.c", "flash"), systick,
                  cc(CORTEXM / "bxcan.c", "flash"), cc(CORTEXM / "board_stm32f4.c", "flash"),
                  ctrl, *can_and_task]
    flash_kb = st.flash_kb or tgt.flash_kb
    ram_kb = st.ram_kb or tgt.ram_kb
    ld = linker_script(st.flash_origin, flash_kb, st.ram_origin, ram_kb, st.stack_bytes)
    flash = link(f"ehss_{tgt.name}", flash_objs, ld, out_dir, tgt, libs=("-lc_nano", "-lgcc"))

    fl = cc(BENCH / "comp_float.c", "test", float_defines(cfg))
    shim = cc(LINUX / "ehss_port_shim.c", "test")
    test_objs = [startup, cc(BENCH / "main_bench.c", "test"), ctrl, fl, *can_and_task, shim]
    test = link(f"ehss_{tgt.name}_test", test_objs, ld, out_dir, tgt, keep=TEST_ENTRY_POINTS,
                libs=("-lm", "-lc_nano", "-lgcc"), images=False)

    res = BuildResult(target=tgt, settings=st, out_dir=out_dir, gen_dir=gen_dir, flash=flash,
                      test=test, mps2=None)
    if tgt.qemu_machine:
        # half the edge table (every k-th row) and as many seeded random vectors
        edge = edge_comp_vectors(cfg)
        half = n_qemu_comp // 2
        rnd = comp_vectors(cfg, len(edge) + half, seed=11)[len(edge):]
        comp = np.concatenate([edge[:: max(1, len(edge) // half)], rnd])
        steps = step_vectors(cfg, n_qemu_steps, seed=13)
        script = task_script(cfg, n_script_periods)
        vdir = obj_dir / "mps2"
        vdir.mkdir(parents=True, exist_ok=True)
        (vdir / "ehss_vectors.h").write_text(vectors_header(cfg, comp, steps))
        (vdir / "ehss_script.h").write_text(script_header(cfg, script, n_script_periods))
        qdefs = [f"-DEHSS_CORE_HZ={MPS2_CORE_HZ}u", f"-DEHSS_PERIOD_US={period_us}u", comp_on,
                 "-DEHSS_SYSTICK_NO_PORT_MICROS"]
        qobjs = [startup,
                 compile_c(CORTEXM / "main_qemu.c", vdir / "main_qemu.o", tgt, st,
                           [vdir, *inc], qdefs),
                 compile_c(CORTEXM / "systick.c", vdir / "systick.o", tgt, st, inc, qdefs),
                 cc(CORTEXM / "semihost.c", "mps2"), ctrl, *can_and_task, shim]
        qld = linker_script(MPS2_FLASH[0], MPS2_FLASH[1], MPS2_RAM[0], MPS2_RAM[1],
                            st.stack_bytes)
        res.mps2 = link(f"ehss_{tgt.name}_mps2", qobjs, qld, out_dir, tgt, images=False,
                        libs=("-lc_nano", "-lgcc"))
        res.comp_vectors = comp
        res.step_vectors = steps
        res.script = script
        res.script_periods = n_script_periods

    res.sizes = size_report(flash, ctrl)
    res.stack = stack_report(obj_dir, roots=STACK_ROOTS, elfs=[flash.elf, test.elf])
    write_reports(res)
    return res


def _build_canopen(cfg: Config, tgt: Target, st: Settings, out_dir: Path, gen_dir: Path,
                   cc: Callable[..., Path], n_script_periods: int) -> BuildResult:
    """The flash, test and (QEMU targets) mps2 images of the CANopen device
    (can.profile = "cia408")."""
    co_c, _headers = canopen_sources(gen_dir)
    co_objs = [cc(s, "common") for s in co_c]
    ctrl = next(o for o in co_objs if o.name == "ehss_ctrl.o")
    startup = cc(CORTEXM / "startup.c", "common")
    flash_objs = [startup, cc(CORTEXM / "main_stm32_canopen.c", "flash"),
                  cc(CORTEXM / "systick.c", "common"), cc(CORTEXM / "bxcan.c", "flash"),
                  cc(CORTEXM / "board_stm32f4.c", "flash"), *co_objs]
    ld = linker_script(st.flash_origin, st.flash_kb or tgt.flash_kb, st.ram_origin,
                       st.ram_kb or tgt.ram_kb, st.stack_bytes)
    flash = link(f"ehss_{tgt.name}", flash_objs, ld, out_dir, tgt, libs=("-lc_nano", "-lgcc"))
    # a SYNC period or an SDO request leaves at most a few frames queued before they are read
    shim = cc(LINUX / "ehss_port_shim.c", "test", ["-DEHSS_SHIM_QUEUE=16u"])
    test_objs = [startup, cc(BENCH / "main_bench.c", "test"), *co_objs, shim]
    test = link(f"ehss_{tgt.name}_test", test_objs, ld, out_dir, tgt,
                keep=CANOPEN_ENTRY_POINTS, libs=("-lc_nano", "-lgcc"), images=False)
    res = BuildResult(target=tgt, settings=st, out_dir=out_dir, gen_dir=gen_dir, flash=flash,
                      test=test, mps2=None)
    if tgt.qemu_machine:
        script = canopen_script(cfg, gen_dir, n_script_periods)
        vdir = out_dir / "obj" / "mps2"
        vdir.mkdir(parents=True, exist_ok=True)
        (vdir / "ehss_script.h").write_text(script_header(cfg, script, n_script_periods))
        qdefs = [f"-DEHSS_CORE_HZ={MPS2_CORE_HZ}u",
                 f"-DEHSS_PERIOD_US={cfg.controller.sample_period_us}u",
                 "-DEHSS_SYSTICK_NO_PORT_MICROS"]
        inc = [gen_dir, CORE, CORTEXM, BENCH, LINUX]
        qobjs = [startup,
                 compile_c(CORTEXM / "main_qemu_canopen.c", vdir / "main_qemu_canopen.o", tgt,
                           st, [vdir, *inc], qdefs),
                 compile_c(CORTEXM / "systick.c", vdir / "systick.o", tgt, st, inc, qdefs),
                 cc(CORTEXM / "semihost.c", "mps2"), *co_objs, shim]
        qld = linker_script(MPS2_FLASH[0], MPS2_FLASH[1], MPS2_RAM[0], MPS2_RAM[1],
                            st.stack_bytes)
        res.mps2 = link(f"ehss_{tgt.name}_mps2", qobjs, qld, out_dir, tgt, images=False,
                        libs=("-lc_nano", "-lgcc"))
        res.script = script
        res.script_periods = n_script_periods
    res.sizes = size_report(flash, ctrl)
    res.stack = stack_report(out_dir / "obj", roots=CANOPEN_STACK_ROOTS,
                             elfs=[flash.elf, test.elf])
    write_reports(res)
    return res


def size_text(res: BuildResult) -> str:
    """``size.txt`` of a build."""
    return format_sizes(res.sizes, res.target, res.settings)


def stack_text(res: BuildResult) -> str:
    """``stack.txt`` of a build."""
    return format_stack(res.stack, res.target, res.settings)


def write_reports(res: BuildResult) -> None:
    """size.txt, size.json and stack.txt in the output folder."""
    (res.out_dir / "size.json").write_text(json.dumps(
        {"target": res.target.name, **res.sizes, "stack": res.stack}, indent=2) + "\n")
    (res.out_dir / "size.txt").write_text(size_text(res))
    (res.out_dir / "stack.txt").write_text(stack_text(res))
