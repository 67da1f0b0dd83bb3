"""The native plant executable: its sources and flags, built and cached.

:func:`build_native_plant` compiles the plant's C (``plant_main.c``, its main, and the
``plant_*.c`` beside it, one job a file: :data:`SOURCES`), the simulation's plant core
(``hil/sim/plant_core.c``), the Linux CAN transport and real-time set-up it shares with the
native controller node (:func:`ehss.firmware.sources.linux_sources`) and the generated
``ehss_can.c`` with the strict flags into ``cache_dir("native")/<hash>/ehss-plant`` (the hash
covers the sources, the flags and the compiler), as the native controller node is built.
:func:`build_canopen_plant` builds the plant of a CANopen run (``can.profile = "cia408"``: the
device's PDOs, ``plant_canopen.c``) the same way.
"""

from __future__ import annotations

from pathlib import Path

from ehss.codegen.build import STRICT_FLAGS, build_executable
from ehss.config.resources import package_dir
from ehss.firmware.sources import linux_sources

PLANT_DIR = package_dir("ehss.hil.native")
CORE_DIR = package_dir("ehss.hil.sim")
# this folder: main, parameter file, clock and signals, histograms, receiving, protocol,
# injected faults, loops, result
SOURCES = ("plant_main.c", "plant_params.c", "plant_time.c", "plant_hist.c", "plant_rx.c",
           "plant_protocol.c", "plant_faults.c", "plant_loops.c", "plant_result.c")
HEADERS = ("plant_params.h", "plant_params_fields.h", "plant_time.h", "plant_hist.h",
           "plant_rx.h", "plant_protocol.h", "plant_faults.h", "plant_loops.h", "plant_result.h")
CORE = ("plant_core.c", "plant_core.h", "plant_layout.h")   # the plant's inner loop, in hil/sim/
FLAGS = (*STRICT_FLAGS, "-O2", "-ffp-contract=off", "-pthread")


# the plant of a CANopen run (can.profile = "cia408"): its main and PDO side instead of the
# ehss profile's main, protocol, receiving, faults' effects and loops; the PDOs come from the
# parameter file, so it needs no generated file
CANOPEN_SOURCES = ("plant_canopen_main.c", "plant_canopen.c", "plant_params.c", "plant_time.c",
                   "plant_hist.c", "plant_faults.c", "plant_result.c")
CANOPEN_HEADERS = ("plant_canopen.h", *HEADERS)


def build_canopen_plant(cc: str = "gcc") -> Path:
    """The native plant executable of a CANopen run (cached)."""
    lsrc, lhdr = linux_sources()
    src = [PLANT_DIR / n for n in CANOPEN_SOURCES] + [CORE_DIR / CORE[0]] + lsrc
    hdr = [PLANT_DIR / n for n in CANOPEN_HEADERS] + [CORE_DIR / n for n in CORE[1:]] + lhdr
    return build_executable("ehss-plant", src, hdr, FLAGS, libs=("-lm",), cc=cc)


def build_native_plant(gen: Path, cc: str = "gcc") -> Path:
    """The native plant executable for the generated files in ``gen`` (cached)."""
    lsrc, lhdr = linux_sources()
    src = [PLANT_DIR / n for n in SOURCES] + [CORE_DIR / CORE[0]] + lsrc + [gen / "ehss_can.c"]
    hdr = ([PLANT_DIR / n for n in HEADERS] + [CORE_DIR / n for n in CORE[1:]] + lhdr
           + [gen / "ehss_can.h"])
    return build_executable("ehss-plant", src, hdr, FLAGS, libs=("-lm",), cc=cc)
