"""Shared fixtures: the two example configs, their designs and host builds of their C, the
sweeps' short sine scenario; the helpers several test modules use."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Callable, NoReturn

import pytest

from ehss import config
from ehss.codegen import design
from ehss.codegen.build import Flavor
from ehss.codegen.host import HostController

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
CONFIGS = {"bench": EXAMPLES / "bench.toml", "alt": EXAMPLES / "alt-21mpa.toml"}
# the configs with golden files: the two examples and the CAN FD one
GOLDEN_CONFIGS = {**CONFIGS, "fast": EXAMPLES / "fast-0.5ms.toml"}
# the sweeps' scenario: 1 period of 1 Hz after 0.2 s of settling (the figures leave out 0.5 s)
SHORT_SINE = """kind = "sine"
amplitude_m = 5e-3
frequency_hz = 1.0
center_m = 0.1
periods = 1
settle_s = 0.2
relief_extend_pa = 3.45e6
relief_retract_pa = 0.6e6
"""
# a sweep of it (--vary): a quarter period is no more than the start-up the figures leave out,
# so those cases fail and the others run
SHORT_SINE_VARY = ["scenario.periods=grid(0.25,1.25,3)",
                   "scenario.relief_extend_pa=uniform(2e6,3.5e6)"]

_hosts: dict[tuple[str, Flavor], HostController] = {}


@pytest.fixture(scope="session")
def bench_cfg() -> config.Config:
    return config.load(CONFIGS["bench"])


@pytest.fixture(scope="session")
def alt_cfg() -> config.Config:
    return config.load(CONFIGS["alt"])


@pytest.fixture(scope="session")
def short_sine_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """SHORT_SINE as a scenario file (read only)."""
    p = tmp_path_factory.mktemp("scenario") / "short-sine.toml"
    p.write_text(SHORT_SINE)
    return p


@pytest.fixture(scope="session", params=sorted(CONFIGS))
def any_cfg(request: pytest.FixtureRequest) -> config.Config:
    """Each example config in turn: nothing may be tuned to one of them."""
    return config.load(CONFIGS[request.param])


def host_for(cfg: config.Config, flavor: Flavor = Flavor()) -> HostController:
    """A cached host build of cfg's generated C."""
    key = (config.config_sha256(cfg), flavor)
    if key not in _hosts:
        _hosts[key] = HostController(cfg, flavor)
    return _hosts[key]


@pytest.fixture(scope="session")
def any_design(any_cfg: config.Config) -> design.Design:
    return design.design(any_cfg)


def missing_tool(reason: str) -> NoReturn:
    """Fail a test whose tool is missing: `make test` installs every tool first
    (tests/install_system_packages.sh), so a missing one is a broken setup, never a skip."""
    pytest.fail(f"{reason} (`make test` installs it: tests/install_system_packages.sh)")


def run_until_a_peer_dies(cfg: config.Config, sc: Any, out: Path, kill: Callable[[Any, Any], None],
                          *, after_s: float, **run_kw: Any) -> BaseException | None:
    """A long HIL run (ehss.hil.rig.hil_run.run_hil with ``run_kw``) in which ``kill(plant, node)``
    stops a peer ``after_s`` seconds in; returns what the run raised. Fails if it hangs."""
    from ehss.hil.rig import hil_run as hil

    result: dict[str, BaseException | None] = {"e": None}

    def hook(host: Any, plant: Any, node: Any) -> None:
        threading.Timer(after_s, kill, args=(plant, node)).start()

    def target() -> None:
        try:
            hil.run_hil(cfg, sc.with_(periods=50.0), compensator=True, out_dir=out,
                        peer_timeout_s=1.0, fault_hook=hook, **run_kw)
        except BaseException as e:   # noqa: BLE001 - handed to the test
            result["e"] = e

    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(timeout=120.0)
    assert not th.is_alive(), "a lost peer must end the run, not hang it"
    return result["e"]


@pytest.fixture(scope="session")
def rt_cfg(bench_cfg: config.Config) -> config.Config:
    """The bench with 100-period CAN timeouts (the controller's and the plant's command
    timeout), for real-time HIL runs on a shared, loaded machine: a Python peer starved for
    20 ms (the bench's controller timeout; 10 ms for the plant's) would time out before the
    fault a test injects."""
    import dataclasses
    return bench_cfg.replace(can=dataclasses.replace(bench_cfg.can, timeout_periods=100),
                             plant=dataclasses.replace(bench_cfg.plant,
                                                       command_timeout_periods=100))
