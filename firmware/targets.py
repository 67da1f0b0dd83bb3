"""The Cortex-M targets, the QEMU boards and the `[firmware]` settings a build links for.

:data:`TARGETS` names the four firmware cores and the representative part (bxCAN, STM32 memory
map) each links for by default, whose CAN is classic (:func:`check_config` refuses a CAN FD
config); :data:`A32_CHECK` is the ARMv7-A core of the A32 portability
check, not a firmware target. :class:`Settings` are the config's `[firmware]` values as the
build uses them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ehss.config import Config
from ehss.config.errors import EhssError


@dataclass(frozen=True)
class Target:
    """One Cortex-M core and the representative part whose memory it links for by default."""

    name: str
    arch_flags: tuple[str, ...]
    uc_cpu: str            # unicorn.arm_const CPU model name
    fpu: bool
    part: str
    flash_kb: int
    ram_kb: int
    qemu_machine: str | None = None
    mclass: bool = True    # False: an A-profile core run in the A32 (ARM) instruction set
    can: str = "bxCAN"     # the part's CAN controller (firmware/cortexm drives bxCAN)
    can_fd: bool = False   # whether it speaks CAN FD (bxCAN: classic CAN only)


TARGETS: dict[str, Target] = {t.name: t for t in (
    Target("cortex-m0plus", ("-mcpu=cortex-m0plus", "-mthumb", "-mfloat-abi=soft"),
           "UC_CPU_ARM_CORTEX_M0", False, "STM32F072-class (ARMv6-M, bxCAN)", 128, 16),
    Target("cortex-m3", ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"),
           "UC_CPU_ARM_CORTEX_M3", False, "STM32F103xC-class (bxCAN)", 256, 48, "mps2-an385"),
    Target("cortex-m4f", ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard",
                          "-mfpu=fpv4-sp-d16"),
           "UC_CPU_ARM_CORTEX_M4", True, "STM32F407-class (bxCAN)", 1024, 128, "mps2-an386"),
    Target("cortex-m7", ("-mcpu=cortex-m7", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv5-d16"),
           "UC_CPU_ARM_CORTEX_M7", True, "STM32F746-class (bxCAN)", 1024, 320),
)}

# Not a firmware target: the ARMv7-A A32 instruction set of ARM Linux PLC runtimes, for the
# portability check (the generated C run bit-exact in ARM state, not Thumb).
A32_CHECK = Target("armv7a-a32", ("-marm", "-mcpu=cortex-a7", "-mfloat-abi=soft"),
                   "UC_CPU_ARM_CORTEX_A7", False, "ARMv7-A, A32 state", 1024, 1024, mclass=False)

# QEMU's mps2 boards: 4 MiB at 0 (boot, vector table) and 4 MiB of SRAM at 0x20000000.
MPS2_FLASH = (0x00000000, 4096)
MPS2_RAM = (0x20000000, 4096)
MPS2_CORE_HZ = 25_000_000


@dataclass(frozen=True)
class Settings:
    """The `[firmware]` config values as the build uses them (None: the target's default)."""

    flash_origin: int = 0x08000000
    ram_origin: int = 0x20000000
    flash_kb: int | None = None   # None: the target's default part
    ram_kb: int | None = None
    stack_bytes: int = 1024
    core_hz: int = 16_000_000     # STM32F4 reset clock (HSI)
    can_pclk_hz: int = 16_000_000
    can_bitrate: int = 500_000
    opt: str = "-O2"


def settings_from_config(cfg: Config) -> Settings:
    """The firmware settings of a config's validated `[firmware]` section (ehss.config)."""
    fw = cfg.firmware
    kw = {f.name: getattr(fw, f.name) for f in dataclasses.fields(Settings)}
    for k in ("flash_kb", "ram_kb"):  # 0 (TOML has no null): the target's default part
        kw[k] = kw[k] or None
    return Settings(**kw)


def check_config(cfg: Config, t: Target) -> None:
    """Refuse a config the target's CAN controller cannot carry (a CAN FD set on bxCAN)."""
    if cfg.can.fd and not t.can_fd:
        raise EhssError(f"--target {t.name}: its part, {t.part}, has classic CAN only "
                        f"({t.can}); the config has can.fd = true; allowed: can.fd = false on this "
                        "target (docs/can.md, \"CAN FD\", says which periods fit classic CAN)")


def target(name: str) -> Target:
    """The target called ``name``; an error naming the allowed ones otherwise."""
    try:
        return TARGETS[name]
    except KeyError:
        raise EhssError(f"--target: got {name!r}; allowed: {', '.join(TARGETS)}") from None
