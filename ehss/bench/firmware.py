"""Firmware benchmark: instructions and cycles per call on each Cortex-M core, flash and RAM,
stack.

:func:`bench` builds every target of :data:`ehss.firmware.targets.TARGETS` (into
the cache's ``bench/firmware/<target>``), runs each call in Unicorn on the target's own machine code
and counts its instructions (every instruction issued from the function's entry to its return,
a conditional instruction skipped inside an IT block included): ``ehss_compensate`` and
``ehss_loop_step`` beside the same formula in single-precision float (firmware/bench/
comp_float.c, the same flags: soft float on M0+ and M3, the FPU on M4F and M7). Unicorn counts
instructions, not cycles; each call's cycles are estimated from the instructions it executed
and the branches it took, with the cores' published timings (:mod:`ehss.firmware.cycles`: a
range lo-hi where a timing has one, zero-wait-state memory). Printed, never asserted.

Run alone: ``python -m ehss.bench.firmware [--config CONFIG] [-n N]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import RenderableType
from rich.text import Text

from ehss.codegen.cache import cache_dir
from ehss.config.resources import example_config
from ehss.config.tables import table
from ehss.firmware.armrun import ArmRunner, loop_layout, summarize, summarize_cycles
from ehss.firmware.cycles import TABLES as CYCLE_TABLES, count_muls
from ehss.firmware.image import build
from ehss.firmware.script import task_script
from ehss.firmware.sources import LINUX, task_sources
from ehss.firmware.stack import exception_frame_bytes
from ehss.firmware.targets import TARGETS
from ehss.firmware.task_driver import ArmTask, run_task_script, task_offsets
from ehss.firmware.toolchain import check_toolchain
from ehss.firmware.vectors import comp_vectors, step_vectors
from ehss.firmware.wcet import static_worst_case

from .result import Result

OUT = cache_dir("bench") / "firmware"
# The firmware aims, each judged by goals() from what was measured:
AIM_M3_COMP = 80  # instructions per ehss_compensate on Cortex-M3, worst case
AIM_M3_SCHEDULE = 1.25  # ehss_compensate_with (a per-edge or scheduled set) within 1.25 x 80
AIM_M0PLUS_COMP = 250  # instructions per ehss_compensate on Cortex-M0+, worst case
AIM_M3_CYCLES = 1.25  # Cortex-M3 worst call at most this times the reference cycles below
AIM_M4F_VS_FLOAT = 1.5  # Cortex-M4F cycles at most this times the hard-float formula
# The reference for the Cortex-M3 cycles: the worst ehss_compensate call of the 32-bit
# arithmetic path (the one every core but the M0+ runs; the M0+ has a narrow path of its own),
# estimated with the same cycle table, lo-hi. The M3 aim holds that path to it.
REFERENCE_M3_WORST_CYCLES = (119.0, 165.0)
AIM_CORE_FLASH = 2048  # bytes of flash for the controller core (ehss_ctrl.o)
# the oil-temperature update functions, whose cost is reported beside the calls
UPDATE_FUNCTIONS = ("ehss_comp_for_temp", "ehss_loop_set_oil_temp", "ehss_compensate_with")
TASK_ROOT = "ehss_task_poll"  # the control task's entry whose worst-case stack is reported


def _host_layout(cfg: Any) -> tuple[dict[str, tuple[int, str]], int]:
    from ehss.codegen.host import HostController

    return loop_layout(HostController(cfg).ffi)


def _task_offsets(gen: Path) -> dict[str, int]:
    """ehss_task_t counter offsets from a host cffi build of the task (as hil.node builds it)."""
    from ehss.codegen.build import build as build_host

    src, hdr = task_sources(gen)
    return task_offsets(build_host([*src, LINUX / "ehss_port_shim.c"],
                                   [*hdr, LINUX / "ehss_port_shim.h"]).ffi)


def _update_costs(run: ArmRunner, cfg: Any) -> dict[str, tuple[int, float, int]]:
    """Instructions of the oil-temperature update calls over temperatures across (and beyond)
    the table's range (0.1 degC), and of ehss_compensate_with with a set from it."""
    c = cfg.controller
    lo, hi = round(c.oil_temp_min_c * 10) - 200, round(c.oil_temp_max_c * 10) + 200
    temps = [-32768, 32767, *range(lo, hi + 1, 7)]
    state = run.scratch
    run.call(run.addr("ehss_loop_init"), (state,))
    out: dict[str, tuple[int, float, int]] = {}
    for fn, args in (("ehss_comp_for_temp", lambda t: (t & 0xFFFF,)),
                     ("ehss_loop_set_oil_temp", lambda t: (state, t & 0xFFFF))):
        f = run.addr(fn)
        out[fn] = summarize([run.call(f, args(t))[1] for t in temps])
    k, _n = run.call(run.addr("ehss_comp_for_temp"), (round(c.oil_temp_min_c * 10),))
    vec = comp_vectors(cfg, 2000)
    f = run.addr("ehss_compensate_with")
    out["ehss_compensate_with"] = summarize(
        [run.call(f, (k, int(r["u"]), int(r["p1"]), int(r["ps"]), int(r["pr"])))[1]
         for r in vec])
    return out


def _fmt(s: tuple[int, float, int]) -> str:
    return f"{s[0]} / {s[1]:.1f} / {s[2]}"


def measure(cfg: Any, target: str, n: int, out_root: Path = OUT) -> dict[str, Any]:
    """Build one target and measure it; a dict of the numbers :func:`bench` prints."""
    res = build(cfg, target, out_root / target)
    run = ArmRunner(res.test.elf, res.target)
    vec = comp_vectors(cfg, n)
    prof = run.profile(vec[: min(len(vec), 5000)])
    steps = step_vectors(cfg, n)
    layout, size = _host_layout(cfg)
    run.paint_stack()
    _o, _s, _f = run.loop_run(steps, layout, size)
    stack_seen = run.stack_used() - 16
    run.with_cycles()
    _o, c_fix = run.compensate(vec)
    cy_fix = summarize_cycles(*run.take_cycles())
    _o, c_flt = run.compensate(vec, "ehss_compensate_f32")
    cy_flt = summarize_cycles(*run.take_cycles())
    _o, s_fix, _f = run.loop_run(steps, layout, size)
    lo, hi = run.take_cycles()
    cy_step = summarize_cycles(lo[1:], hi[1:])  # the first call is ehss_loop_init
    flt = np.empty(len(steps), dtype=np.int32)
    f = run.addr("ehss_loop_step_f32")
    for i, r in enumerate(steps.tolist()):
        _r, flt[i] = run.call(f, r)
    cy_step_f32 = summarize_cycles(*run.take_cycles())
    model = run.cycle_model
    run.cycle_model = None
    # MULs of the longest compensator call (a small-multiplier M0+ adds 31 cycles to each)
    k = int(np.argmax(c_fix))
    worst_args = tuple(int(vec[key][k]) for key in ("u", "p1", "ps", "pr"))
    muls = count_muls(model, run.trace("ehss_compensate", worst_args)) if model else 0
    script, periods = task_script(cfg), 300
    t = ArmTask(ArmRunner(res.test.elf, res.target), _task_offsets(res.gen_dir),
                int(cfg.controller.compensator))
    r = run_task_script(t, script, periods, cfg.controller.sample_period_us)
    # periods in which the poll ran exactly one control step (setpoint + sensor pair in,
    # command out)
    prev = 0
    cs = []
    for k in range(periods):
        st = r["periods"][k][1]
        if st == prev + 1:
            cs.append(r["polls"][k])
        prev = st
    task_step = summarize(cs)
    static = {f: static_worst_case(res.test.elf, f)
              for f in ("ehss_compensate", "ehss_loop_step", "ehss_compensate_f32",
                        "ehss_loop_step_f32", *UPDATE_FUNCTIONS)}
    updates = _update_costs(run, cfg)
    core = res.sizes["controller_core"]
    return {
        "target": target, "n": len(vec), "n_steps": len(steps), "updates": updates,
        "comp": summarize(c_fix), "comp_f32": summarize(c_flt), "profile": prof,
        "cycles": {"comp": cy_fix, "comp_f32": cy_flt, "step": cy_step,
                   "step_f32": cy_step_f32}, "muls_worst": muls,
        "static": static, "step": summarize(s_fix), "step_f32": summarize(flt),
        "task_step": task_step,
        "core_text": core["text"], "core_data": core["data"], "core_bss": core["bss"],
        "core_flash": core["flash"], "core_ram": core["ram"], "helpers": core["helpers"],
        "image": res.sizes["total"], "stack_task": res.stack[TASK_ROOT]["bytes"],
        "stack_loop": res.stack["ehss_loop_step"]["bytes"],
        "stack_loop_seen": stack_seen, "stack_main": res.stack["main"]["bytes"],
        "exc_frame": exception_frame_bytes(res.target),
    }


def _fmt_cyc(c: dict[str, tuple[float, float]]) -> str:
    def one(lo: float, hi: float) -> str:
        return f"{lo:.0f}" if round(lo) == round(hi) else f"{lo:.0f}-{hi:.0f}"

    return " / ".join(one(*c[k]) for k in ("min", "mean", "max"))


def goals(rows: list[dict[str, Any]]) -> list[str]:
    """Whether the firmware aims are met, one line each named by what it holds, from the rows
    measured (a target not measured: said)."""
    by = {r["target"]: r for r in rows}
    out = []
    m3 = by.get("cortex-m3")
    if m3:
        worst = m3["static"]["ehss_compensate"]
        w = worst if worst is not None else m3["comp"][2]
        ok = "met" if w <= AIM_M3_COMP else "NOT met"
        out.append(f"M3 static bound <= {AIM_M3_COMP} instructions per ehss_compensate: {ok} "
                   f"(worst case from the code {worst}, seen {m3['comp'][2]}, mean "
                   f"{m3['comp'][1]:.1f})")
    if m3:
        worst = max(w for w in (m3["static"][f] for f in ("ehss_compensate",
                                                          "ehss_compensate_with")) if w)
        limit = AIM_M3_SCHEDULE * AIM_M3_COMP
        ok = "met" if worst <= limit else "NOT met"
        out.append(f"M3 static bound with per-edge or scheduled constant sets <= "
                   f"{AIM_M3_SCHEDULE} x {AIM_M3_COMP} = {limit:g} instructions "
                   f"(ehss_compensate and ehss_compensate_with): {ok} "
                   f"(worst case from the code {m3['static']['ehss_compensate']} and "
                   f"{m3['static']['ehss_compensate_with']}; the updates "
                   f"ehss_comp_for_temp {m3['static']['ehss_comp_for_temp']}, "
                   f"ehss_loop_set_oil_temp {m3['static']['ehss_loop_set_oil_temp']})")
    m0 = by.get("cortex-m0plus")
    if m0:
        worst = m0["static"]["ehss_compensate"]
        ok = "met" if worst is not None and worst <= AIM_M0PLUS_COMP else "NOT met"
        out.append(f"M0+ static bound <= {AIM_M0PLUS_COMP} instructions per ehss_compensate: "
                   f"{ok} (worst case from the code {worst if worst else '-'}, seen "
                   f"{m0['comp'][2]}, mean {m0['comp'][1]:.1f})")
    else:
        out.append(f"M0+ static bound <= {AIM_M0PLUS_COMP} instructions: not measured")
    if m3:
        lo, hi = m3["cycles"]["comp"]["max"]
        b_lo, b_hi = REFERENCE_M3_WORST_CYCLES
        ratio = max(lo / b_lo, hi / b_hi)
        ok = "met" if ratio <= AIM_M3_CYCLES else "NOT met"
        out.append(f"M3 worst call <= {AIM_M3_CYCLES} x the reference {b_lo:.0f}-{b_hi:.0f} "
                   f"cycles (the 32-bit path): {ok} (worst call {lo:.0f}-{hi:.0f} cycles: "
                   f"{ratio:.2f}x)")
    else:
        out.append(f"M3 worst call <= {AIM_M3_CYCLES} x the reference cycles: not measured")
    m4 = by.get("cortex-m4f")
    if m4:
        cy = m4["cycles"]
        parts, worst_ratio = [], 0.0
        for k in ("mean", "max"):
            (flo, fhi), (glo, ghi) = cy["comp"][k], cy["comp_f32"][k]
            ratio = max(flo / glo, fhi / ghi)
            worst_ratio = max(worst_ratio, ratio)
            parts.append(f"{k} {flo:.0f}-{fhi:.0f} against {glo:.0f}-{ghi:.0f}: {ratio:.2f}x")
        ok = "met" if worst_ratio <= AIM_M4F_VS_FLOAT else "NOT met"
        out.append(f"M4F cycles <= {AIM_M4F_VS_FLOAT} x the hard-float formula: {ok} "
                   f"({'; '.join(parts)}; the ratio of the low ends and of the high ends, "
                   "the larger)")
    else:
        out.append(f"M4F cycles <= {AIM_M4F_VS_FLOAT} x the hard-float formula: not "
                   "measured")
    return out


def tables(rows: list[dict[str, Any]]) -> list[RenderableType]:
    """The benchmark's tables (and the aims met or not) from the rows measured."""
    n = rows[0]["n"]
    calls = ("ehss_compensate", "float anchor", "ehss_loop_step", "float loop step")
    out: list[RenderableType] = [
        table(("target", *calls),
              [(r["target"], _fmt(r["comp"]), _fmt(r["comp_f32"]), _fmt(r["step"]),
                _fmt(r["step_f32"])) for r in rows],
              title=f"Instructions per call on the ARM instruction set (Unicorn, the target's "
                    f"own machine code; {n:,} compensator vectors: edge table + seeded random, "
                    f"{rows[0]['n_steps']:,} loop steps; min / mean / max)"),
        Text(""),
        table(("target", *calls),
              [(r["target"], _fmt_cyc(r["cycles"]["comp"]), _fmt_cyc(r["cycles"]["comp_f32"]),
                _fmt_cyc(r["cycles"]["step"]), _fmt_cyc(r["cycles"]["step_f32"]))
               for r in rows],
              title="Cycles per call, estimated from the executed instruction mix "
                    "(ehss.firmware.cycles: each call's instructions and taken branches priced "
                    "with the core's published timings, zero-wait-state memory; min / mean / "
                    "max over the same calls, each lo-hi where a timing is a range)")]
    for r in rows:
        core = CYCLE_TABLES[r["target"]]
        note = f"; {core.note}" if core.note else ""
        if r["target"] == "cortex-m0plus":
            note += f" (the longest ehss_compensate call has {r['muls_worst']} MULS)"
        out.append(Text(f"  {r['target']}: {core.source}{note}"))

    def cell(st: dict[str, Any], k: str) -> str:
        return "-" if st[k] is None else str(st[k])

    out += [
        Text(""),
        table(("target", *calls),
              [(r["target"], *(cell(r["static"], k) for k in (
                  "ehss_compensate", "ehss_compensate_f32", "ehss_loop_step",
                  "ehss_loop_step_f32"))) for r in rows],
              title="Worst case from the code (longest path through the linked machine code, "
                    "callees included; '-' where a loop, e.g. in a library helper, leaves it "
                    "unbounded)"),
        Text(""),
        table(("target", *UPDATE_FUNCTIONS),
              [(r["target"], *(f"{_fmt(r['updates'][f])} (worst {cell(r['static'], f)})"
                               for f in UPDATE_FUNCTIONS)) for r in rows],
              title="Oil-temperature updates: instructions per call, min / mean / "
                    "max over temperatures across and beyond the table (ehss_compensate_with: "
                    "the coldest set, the compensator vectors), and the worst case from the "
                    "code"),
        Text(""),
        table(("target", "instructions min / mean / max"),
              [(r["target"], _fmt(r["task_step"])) for r in rows],
              title="Full control period through the control task (ehss_task_poll taking a "
                    "setpoint and a sensor pair from the in-memory port: unpack, E2E checks, "
                    "loop step, command packed and queued; canned CAN script, 300 periods)"),
        Text(""),
        table(("target", "mean instructions per call, by function"),
              [(r["target"], ", ".join(f"{k} {v:.1f}" for k, v in r["profile"].items()))
               for r in rows], numeric_from=2,
              title="Where an ehss_compensate call's instructions go (mean per call, by "
                    "function)"),
        *(Text(g) for g in goals(rows)),
        Text(""),
        table(("target", "core text", "+helpers", "core RAM", "image text", "data", "bss",
               "helpers"),
              [(r["target"], r["core_text"], r["core_flash"], r["core_ram"], r["image"]["text"],
                r["image"]["data"], r["image"]["bss"], ", ".join(r["helpers"]) or "-")
               for r in rows], right=range(1, 7),
              title="Flash and RAM (bytes; controller core = ehss_ctrl.o, + the libgcc helpers "
                    "it needs; image = the whole flash image, bss includes the reserved stack)"),
        Text(f"controller core < {AIM_CORE_FLASH} B of flash: "
             + ", ".join(f"{r['target']} "
                         f"{'met' if r['core_flash'] < AIM_CORE_FLASH else 'NOT met'}"
                         f"{'' if r['core_flash'] < AIM_CORE_FLASH else ' with helpers'}"
                         for r in rows)),
        Text(""),
        table(("target", "loop step", "seen", "control task", "main", "+exception"),
              [(r["target"], r["stack_loop"], r["stack_loop_seen"], r["stack_task"],
                r["stack_main"], r["exc_frame"]) for r in rows],
              title="Worst-case stack (bytes, static: -fstack-usage call graph, library code "
                    "from its machine code; 'seen' = painted stack in Unicorn over the loop "
                    "steps)"),
        Text(f"control task = {TASK_ROOT}")]
    return out


def bench(cfg: Any, n: int = 20_000) -> Result:
    """The firmware benchmark for ``cfg`` (builds and runs every target): rows and tables."""
    check_toolchain()
    rows = [measure(cfg, t, n) for t in TARGETS]
    return Result(rows, tables(rows))


def main(argv: list[str] | None = None) -> int:
    from ehss.config import load
    from ehss.config.errors import EhssError

    p = argparse.ArgumentParser(prog="python -m ehss.bench.firmware",
                                description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--config", default=str(example_config()))
    p.add_argument("-n", type=int, default=20_000, help="vectors per measurement")
    a = p.parse_args(argv)
    try:
        print(bench(load(a.config), n=a.n).text(), end="")
    except EhssError as e:
        print(f"ehss: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
