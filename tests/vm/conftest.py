"""Shared by the VM tier's modules: the bench's short scenario and the ehss profile's lockstep
run over vcan0 with the native node and the native plant, run once a session.
tests/vm/test_vcan.py checks that run against the simulation, tests/vm/test_canopen_hil_vcan.py
the CiA 408 profile's run of the same bench against it."""

from __future__ import annotations

import os

import pytest

from ehss.config import load
from ehss.config.resources import example_config
from ehss.hil.rig import hil_run as hil
from ehss.hil.rig.can_bus import socketcan_available
from ehss.hil.rig.hil_result import HilResult
from ehss.hil.sim import scenarios
from ehss.hil.sim.scenarios import Scenario

IFACE = os.environ.get("EHSS_VCAN", "vcan0")
BUS = f"socketcan:{IFACE}"


def need_vcan() -> None:
    """These tests run in the VM tier, which creates the interface: without it they fail."""
    if not socketcan_available(IFACE):
        pytest.fail(f"no SocketCAN interface {IFACE}: tests/vm runs inside the VM "
                    "(tests/vm/run_vm_tier.sh, part of make test), which creates it")


@pytest.fixture(scope="session")
def short() -> Scenario:
    """A few seconds of sine in the VM: a quarter period after a short settle."""
    stroke = load(example_config()).cylinder.stroke
    return scenarios.load("sine-heavy-load", stroke).with_(periods=0.25, settle_s=0.2)


@pytest.fixture(scope="session")
def ehss_native_lockstep(short: Scenario, tmp_path_factory: pytest.TempPathFactory
                         ) -> HilResult:
    """The bundled bench (ehss profile) over vcan0 in lockstep: native node, native plant."""
    need_vcan()
    return hil.run_hil(load(example_config()), short, bus=BUS, node="native", plant="native",
                       compensator=True, out_dir=tmp_path_factory.mktemp("ehss-native"))
