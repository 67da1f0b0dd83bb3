"""Cortex-M images of the CANopen device (can.profile = "cia408", examples/bench-cia408.toml):
every target builds the device on its bxCAN port under the strict flags, its size report counts
the CANopen objects, and the device run in Unicorn answers, frame for frame, what the host build
of the same C answers for the same input frames (an SDO read of every entry, a segmented write,
three aborts, the boot and SYNC periods into ACTIVE); one SYNC period is priced like the loop
step.
One build per target."""

from __future__ import annotations

import struct

import pytest

from ehss import config
from ehss.firmware.armrun import ArmRunner
from ehss.firmware.canopen_cycles import ArmNode, sync_period_cost
from ehss.firmware.elf import code_symbols
from ehss.firmware.image import BuildResult, build
from ehss.firmware.qemu import parse_qemu_output, run_qemu
from ehss.firmware.sources import CANOPEN_SERVICES
from ehss.firmware.targets import TARGETS

from .co_drive import HostNode, drive, sdo_session
from .conftest import ROOT

CIA408 = ROOT / "examples" / "bench-cia408.toml"
PERIODS = 12


@pytest.fixture(scope="module")
def co_cfg() -> config.Config:
    return config.load(CIA408)


_builds: dict[str, BuildResult] = {}


def _build(cfg: config.Config, target: str, tmp: pytest.TempPathFactory) -> BuildResult:
    if target not in _builds:
        _builds[target] = build(cfg, target, tmp.mktemp(f"co-{target}"))
    return _builds[target]


@pytest.fixture(scope="module", params=list(TARGETS))
def co_built(request: pytest.FixtureRequest, co_cfg: config.Config,
             tmp_path_factory: pytest.TempPathFactory) -> BuildResult:
    return _build(co_cfg, request.param, tmp_path_factory)


def test_the_image_is_the_canopen_device_on_bxcan(co_built: BuildResult) -> None:
    syms = {name for _addr, name in code_symbols(co_built.flash.elf)}
    for name in ("co_node_receive", "co_node_process", "co_sdo_server_receive",
                 "ehss_cia408_step", "ehss_loop_step", "ehss_bxcan_init", "SysTick_Handler"):
        assert name in syms, name
    assert "ehss_task_poll" not in syms
    assert (co_built.mps2 is not None) == (co_built.target.qemu_machine is not None)
    objects = set(co_built.sizes["objects"])
    assert {f"{n}.o" for n in CANOPEN_SERVICES} | {"ehss_od.o", "main_stm32_canopen.o"} \
        <= objects
    total = co_built.sizes["total"]
    tgt = co_built.target
    assert total["text"] + total["data"] <= tgt.flash_kb * 1024
    assert total["data"] + total["bss"] + co_built.settings.stack_bytes <= tgt.ram_kb * 1024
    for root in ("co_node_receive", "co_node_process", "main"):
        assert co_built.stack[root]["bytes"] > 0, root
    text = (co_built.out_dir / "stack.txt").read_text()
    assert "co_node_receive" in text and "worst case with the tick interrupt" in text


def test_the_arm_device_sends_what_the_host_build_sends(co_built: BuildResult,
                                                        co_cfg: config.Config) -> None:
    gen = co_built.gen_dir
    arm_dev = ArmNode(ArmRunner(co_built.test.elf, co_built.target))
    host_dev = HostNode(gen)
    boot = arm_dev.sent()
    assert boot == host_dev.sent() == [(0x700 + co_cfg.can.node_id, b"\x00")]   # boot-up
    sdo = sdo_session(arm_dev, co_cfg, gen)
    assert sdo == sdo_session(host_dev, co_cfg, gen)
    assert sum(r[0] == 0x80 for r in sdo) == 3          # the three aborts asked for, no other
    arm = drive(arm_dev, co_cfg, gen, PERIODS)
    assert arm == drive(host_dev, co_cfg, gen, PERIODS)
    node = co_cfg.can.node_id
    tpdo1 = [d for k, c, d in arm if c == 0x180 + node and k == PERIODS - 1]
    status, valve = struct.unpack_from("<Hh", tpdo1[0])
    assert status & 0xF == 0xF and valve > 0   # ACTIVE, opening toward the set-point above


def test_one_sync_period_is_priced(co_cfg: config.Config,
                                   tmp_path_factory: pytest.TempPathFactory) -> None:
    built = _build(co_cfg, "cortex-m4f", tmp_path_factory)
    c = sync_period_cost(co_cfg, built.test.elf, built.gen_dir, built.target, periods=5)
    lo_min, hi_min = c["sync_period_cycles"]["min"]
    n_min, _mean, n_max = c["sync_period_instructions"]
    assert 0 < n_min <= n_max and 0 < lo_min <= hi_min
    assert lo_min >= n_min / 2          # no core retires more than two instructions a cycle


def test_the_bench_reaches_the_active_device_over_the_bus(co_cfg: config.Config) -> None:
    """ehss bench --only canopen's bus part, a few requests each: every SDO answered, every
    SYNC period answered by a TPDO1 of the ACTIVE device (it raises otherwise)."""
    from ehss.bench.canopen import bus_round_trips

    rows = bus_round_trips(co_cfg, 3)
    assert len(rows) == 5 and all(r["n"] == 3 and 0 < r["p50"] <= r["max"]
                                  for r in rows.values())


def test_clang_builds_the_device_silently_and_it_sends_the_same(co_cfg: config.Config) -> None:
    """The strict flags with -Werror under clang too (gcc: the host build above; the ARM
    builds: arm-none-eabi-gcc), and the same frames out."""
    from ehss.codegen.build import Flavor
    from ehss.codegen.cache import generated_dir

    gen = generated_dir(co_cfg)
    clang, gcc = HostNode(gen, Flavor(cc="clang")), HostNode(gen)
    assert sdo_session(clang, co_cfg, gen) == sdo_session(gcc, co_cfg, gen)
    assert drive(clang, co_cfg, gen, PERIODS) == drive(gcc, co_cfg, gen, PERIODS)


@pytest.mark.parametrize("target", [n for n, t in TARGETS.items() if t.qemu_machine])
def test_qemu_image_boots_and_sends_what_the_host_sends(target: str, co_cfg: config.Config,
                                                        tmp_path_factory: pytest.TempPathFactory
                                                        ) -> None:
    """The whole mps2 image (vector table, SysTick, the device over its canned script) in QEMU
    prints the frames the host build sends for the same script."""
    built = _build(co_cfg, target, tmp_path_factory)
    assert built.mps2 is not None and built.script is not None
    machine = TARGETS[target].qemu_machine
    assert machine is not None
    rc, out = run_qemu(built.mps2.elf, machine)
    assert rc == 0, out[-2000:]
    got = parse_qemu_output(out)
    host = HostNode(built.gen_dir)
    want = [(0, c, d) for c, d in host.sent()]
    j = 0
    for k in range(built.script_periods):
        now = k * co_cfg.controller.sample_period_us
        while j < len(built.script) and built.script[j][0] == k:
            host.receive(built.script[j][1], built.script[j][2], now)
            j += 1
        host.process(now)
        want += [(k, c, d) for c, d in host.sent()]
    assert got["frames"] == want
    assert got["end"] is not None and got["end"][0] == built.script_periods
    node = co_cfg.can.node_id
    assert (0, 0x580 + node, bytes((0x43, 0x00, 0x10, 0x00)) +
            (0x198).to_bytes(4, "little")) in got["frames"]       # SDO upload of 0x1000
    assert got["end"][1] > 0                                       # the loop stepped
