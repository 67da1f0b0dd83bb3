"""The GNU Arm cross toolchain: its tools, running them, compiling one C file for a target.

Every C file is compiled with the strict flags of :mod:`ehss.codegen.build` (warnings are
errors), and any output at all from a tool fails the step (:func:`run_tool`), with the command
and the output in the :class:`FirmwareError`.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from typing import Sequence

from ehss.codegen.build import STRICT_FLAGS
from ehss.config.errors import EhssError

from .targets import Settings, Target

CC = "arm-none-eabi-gcc"
OBJCOPY = "arm-none-eabi-objcopy"
OBJDUMP = "arm-none-eabi-objdump"

COMMON_CFLAGS: tuple[str, ...] = (
    "-ffunction-sections", "-fdata-sections", "-fstack-usage", "-fcallgraph-info=su", "-g",
    "-fno-common",
)


class FirmwareError(EhssError):
    """A firmware build, link, QEMU run or emulation failed (tool output attached)."""


def check_toolchain() -> None:
    """Raise a clear error when the cross compiler is missing."""
    for tool in (CC, OBJCOPY, OBJDUMP):
        if shutil.which(tool) is None:
            raise FirmwareError(f"{tool} not found on PATH; install Debian's gcc-arm-none-eabi, "
                                "binutils-arm-none-eabi and libnewlib-arm-none-eabi")


def run_tool(cmd: Sequence[str], what: str, *, allow_output: bool = False) -> str:
    """Run a tool; its stdout. Fails on a non-zero status, or on any output unless allowed."""
    r = subprocess.run(list(cmd), capture_output=True, text=True)
    out = (r.stdout + r.stderr).strip()
    if r.returncode != 0 or (out and not allow_output):
        raise FirmwareError(f"{what} failed:\n{' '.join(cmd)}\n{out}")
    return r.stdout


def compile_c(src: Path, obj: Path, tgt: Target, st: Settings, include: Sequence[Path],
              defines: Sequence[str] = ()) -> Path:
    """Compile ``src`` into ``obj`` for ``tgt`` at the settings' optimisation level."""
    obj.parent.mkdir(parents=True, exist_ok=True)
    cmd = [CC, *tgt.arch_flags, *STRICT_FLAGS, st.opt, *COMMON_CFLAGS,
           *[f"-I{i}" for i in include], *defines, "-c", str(src), "-o", str(obj)]
    run_tool(cmd, f"{CC} on {src.name}")
    return obj
