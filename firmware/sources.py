"""Where the firmware's C sources are, the one list of the control task's sources, and the one
list of the Linux sources the two native programs share.

The task (firmware/core) is the same C on every port: the Linux nodes of the HIL rig, the
cffi module of the Python node and the Cortex-M images all compile :func:`task_sources`. The
native controller node (``ehss-node``, :mod:`ehss.hil.rig.controller_nodes`) and the native plant
(``ehss-plant``, :mod:`ehss.hil.native.build`) both compile :func:`linux_sources`: the CAN
transport (SocketCAN socket or stdio records) and the real-time set-up.
"""

from __future__ import annotations

from pathlib import Path

from ehss.config.resources import package_dir

FIRMWARE = package_dir("ehss.firmware")
CORE = FIRMWARE / "core"          # the portable control task and its port interface
LINUX = FIRMWARE / "linux"        # CAN transport, real time, ports (SocketCAN, shim), node's main
CORTEXM = FIRMWARE / "cortexm"    # startup, linker script, SysTick, bxCAN, boards
BENCH = FIRMWARE / "bench"        # the float anchor and the vector runners of the test images


def task_sources(gen: Path) -> tuple[list[Path], list[Path]]:
    """(C sources, headers) of the control task over the generated files in ``gen``."""
    return ([gen / "ehss_ctrl.c", gen / "ehss_can.c", CORE / "ehss_task.c"],
            [gen / "ehss_ctrl.h", gen / "ehss_can.h", CORE / "ehss_port.h",
             CORE / "ehss_task.h"])


def linux_sources() -> tuple[list[Path], list[Path]]:
    """(C sources, headers) shared by the two native Linux programs: the CAN transport
    (``ehss_linux_can``) and the real-time set-up (``ehss_linux_rt``)."""
    names = ("ehss_linux_can", "ehss_linux_rt")
    return [LINUX / f"{n}.c" for n in names], [LINUX / f"{n}.h" for n in names]
