"""Worst-case stack: the compiler's records (``-fstack-usage``/``-fcallgraph-info=su``) for our
C, the machine code for library functions that have none, the deepest path from each root,
and the exception frame an interrupt adds; :func:`format_stack` is ``stack.txt``."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Sequence

from rich.console import RenderableType
from rich.text import Text

from ehss.config.tables import plain, table

from .elf import code_symbols
from .reglist import reglist_words
from .targets import Settings, Target
from .toolchain import OBJDUMP, FirmwareError, run_tool

# The functions whose worst-case stack the report gives: the controller, the control task, main
# and the tick interrupt.
STACK_ROOTS = ("ehss_compensate", "ehss_loop_step", "ehss_task_poll", "ehss_task_tick", "main",
               "SysTick_Handler")
# ... of the CANopen device's images (can.profile = "cia408")
CANOPEN_STACK_ROOTS = ("ehss_compensate", "ehss_loop_step", "co_node_receive", "co_node_process",
                       "main", "SysTick_Handler")


def disasm_frames(elfs: Sequence[Path]) -> tuple[dict[str, tuple[int, str]],
                                                dict[str, set[str]]]:
    """Stack bytes and calls of every function in linked images, read from the machine code:
    every push/stmdb sp!/vpush and `sub sp` in the body is added (an upper bound when several
    paths push), bl/blx and tail-call branches to another function are calls. Used for the
    library functions (libgcc, newlib) that have no -fstack-usage record."""
    frames: dict[str, tuple[int, str]] = {}
    calls: dict[str, set[str]] = {}
    head = re.compile(r"^[0-9a-f]+ <([^>]+)>:$")
    ins = re.compile(r"^\s*[0-9a-f]+:\s+(\S+)\s*(.*)$")
    for elf in elfs:
        text = run_tool([OBJDUMP, "-d", "--no-show-raw-insn", str(elf)], "objdump",
                        allow_output=True)
        fn: str | None = None
        at: dict[int, str] = {}
        for ln in text.splitlines():
            h = head.match(ln)
            if h:
                fn = h.group(1)
                at[int(ln.split()[0], 16)] = fn
                frames[fn] = (0, "disassembly")
                continue
            m = ins.match(ln)
            if not m or fn is None:
                continue
            op, ops = m.group(1), m.group(2)
            add = 0
            qual = frames[fn][1]
            if op in ("push", "push.w", "vpush", "vpush.64", "vpush.32") or (
                    op.startswith("stmdb") and ops.startswith("sp!")):
                add = 4 * reglist_words(ops)
            elif op.startswith("sub") and re.match(r"sp,\s*(sp,\s*)?", ops):
                k = re.search(r"#(\d+)", ops)
                if k:
                    add = int(k.group(1))
                else:
                    qual = "disassembly,dynamic"
            elif op.split(".")[0] in ("bl", "blx", "b"):
                t = re.search(r"<([^>+]+)>", ops)
                if t and t.group(1) != fn and (op.split(".")[0] != "b" or "+" not in ops):
                    calls.setdefault(fn, set()).add(t.group(1))
            if add or qual != frames[fn][1]:
                frames[fn] = (frames[fn][0] + add, qual)
        # aliases (__aeabi_uidiv = __udivsi3): objdump labels an address with one name only
        for addr, name in code_symbols(elf):
            base = at.get(addr & ~1)
            if name not in frames and base is not None:
                frames[name] = frames[base]
                calls[name] = {base}
    return frames, calls


def parse_callgraph(obj_dir: Path) -> tuple[dict[str, tuple[int, str]], dict[str, set[str]]]:
    """Per-function (static stack bytes, qualifier) and call edges from every .ci file."""
    frames: dict[str, tuple[int, str]] = {}
    calls: dict[str, set[str]] = {}
    node = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
    edge = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
    for ci in sorted(Path(obj_dir).rglob("*.ci")):
        for ln in ci.read_text().splitlines():
            m = node.search(ln)
            if m:
                name, label = m.group(1), m.group(2)
                s = re.search(r"\\n(\d+) bytes \((\w+(?:,\w+)*)\)", label)
                if s:
                    frames[name.split(":")[-1]] = (int(s.group(1)), s.group(2))
                continue
            m = edge.search(ln)
            if m:
                calls.setdefault(m.group(1).split(":")[-1], set()).add(m.group(2).split(":")[-1])
    return frames, calls


def worst_stack(root: str, frames: Mapping[str, tuple[int, str]],
                calls: Mapping[str, set[str]]) -> dict[str, Any]:
    """Deepest path from ``root``: bytes, the path, helpers assumed and functions unknown."""
    unknown: set[str] = set()
    dynamic: set[str] = set()
    memo: dict[str, tuple[int, list[str]]] = {}

    def walk(fn: str, active: tuple[str, ...]) -> tuple[int, list[str]]:
        if fn in active:
            raise FirmwareError(f"stack: recursion through {' -> '.join((*active, fn))}")
        if fn in memo:
            return memo[fn]
        if fn in frames:
            own, qual = frames[fn]
            if "dynamic" in qual:
                dynamic.add(fn)
        else:
            unknown.add(fn)
            own = 0
        best: tuple[int, list[str]] = (0, [])
        for callee in sorted(calls.get(fn, ())):
            c = walk(callee, (*active, fn))
            if c[0] > best[0]:
                best = c
        memo[fn] = (own + best[0], [fn, *best[1]])
        return memo[fn]

    total, path = walk(root, ())
    lib = sorted(f for f in memo if "disassembly" in frames.get(f, (0, ""))[1])
    return {"root": root, "bytes": total, "path": path, "unknown": sorted(unknown),
            "dynamic": sorted(dynamic), "from_machine_code": lib}


def stack_report(obj_dir: Path, roots: Sequence[str] = STACK_ROOTS, elfs: Sequence[Path] = ()
                 ) -> dict[str, Any]:
    """Worst-case stack from each root: the compiler's records (.su/.ci) for our C, the machine
    code (:func:`disasm_frames`) for library functions that have none."""
    frames, calls = parse_callgraph(obj_dir)
    dframes, dcalls = disasm_frames(elfs) if elfs else ({}, {})
    from_code = sorted(set(dframes) - set(frames))
    for fn in from_code:
        frames[fn] = dframes[fn]
        calls[fn] = dcalls.get(fn, set())
    out: dict[str, Any] = {"functions": {k: v[0] for k, v in sorted(frames.items())}}
    for r in roots:
        if r in frames:
            out[r] = worst_stack(r, frames, calls)
    return out


def exception_frame_bytes(tgt: Target) -> int:
    """What M-profile exception entry stacks: 8 words (32 bytes), 26 (104) with an FPU frame."""
    return 104 if tgt.fpu else 32


def stack_tables(stack: Mapping[str, Any], tgt: Target, st: Settings) -> list[RenderableType]:
    """The stack report for people: the worst case from each root, the exception frame and
    the worst case with the tick interrupt."""
    rows = []
    for r in dict.fromkeys((*STACK_ROOTS, *CANOPEN_STACK_ROOTS)):
        w = stack.get(r)
        if not w:
            continue
        notes = []
        if w["unknown"]:
            notes.append(f"unknown (counted 0): {', '.join(w['unknown'])}")
        if w["dynamic"]:
            notes.append(f"dynamic frames: {', '.join(w['dynamic'])}")
        if w.get("from_machine_code"):
            notes.append(f"from the machine code: {', '.join(w['from_machine_code'])}")
        rows.append((r, w["bytes"], " -> ".join(w["path"]), "; ".join(notes) or "-"))
    frame = exception_frame_bytes(tgt)
    lines = [f"exception entry frame: {frame} B (+ SysTick_Handler above) on top of the "
             "deepest thread-mode path"]
    m, t = stack.get("main"), stack.get("SysTick_Handler")
    if m and t:
        total = m["bytes"] + frame + t["bytes"]
        lines.append(f"worst case with the tick interrupt: {total} B of {st.stack_bytes} B "
                     "reserved")
    return [table(("root", "bytes", "deepest path", "notes"), rows, right=(1,),
                  title=f"worst-case stack ({tgt.name}, from -fstack-usage/-fcallgraph-info; "
                        "library functions from their machine code)"),
            *(Text(line) for line in lines)]


def format_stack(stack: Mapping[str, Any], tgt: Target, st: Settings) -> str:
    """The stack report as text (``stack.txt``)."""
    return plain(*stack_tables(stack, tgt, st))
