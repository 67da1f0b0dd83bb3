"""The closed loop in C end to end (hil/sim/loop_in_c.c, ehss.hil.sim.loop_in_c) equals the
Python-stepped loop of ``ehss sim`` (ehss.hil.sim.loop_stepped.simulate_sine with the fixed
controller) bit for bit: every column, the summary and the controller's flags and faults of
every step, with the compensator off and on, on the example configs, with a plant unlike the
controller's design, a fixed and a scheduled compensator in warming oil, a table plant, a
saturating and a faulting load and another plant step; a non-finite plant state is an error
naming its time; the loop runs clean under UBSan and ASan."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ehss import config
from ehss.codegen.build import sanitizer_env
from ehss.config import Config
from ehss.hil.sim import loop_in_c
from ehss.hil.sim.loop_stepped import simulate_sine
from ehss.hil.sim.loop_in_c import SineRun, loop_module, simulate_sine_c
from ehss.hil.sim.controllers import FixedController
from ehss.hil.sim.plant import Plant, V
from ehss.hil.sim.records import SINE_COLUMNS
from ehss.hil.sim.scenarios import Scenario
from ehss.hil.sim.scenarios import load as load_scenario
from ehss.hil.sim.sensors import Counts

from .conftest import CONFIGS, EXAMPLES, ROOT
from .issue10_configs import write_config

# a fast, wide sine: a pulling load drives the P loop into its limit; a pushing one drives the
# chamber pressure past the supply's plausibility bound (EHSS_FAULT_P1_IMPLAUSIBLE)
FAST = dict(amplitude_m=20e-3, frequency_hz=4.0, periods=2.0, settle_s=0.2)
PULLING = dict(relief_extend_pa=0.2e6, relief_retract_pa=6.0e6, force_n=-30000.0)
PUSHING = dict(relief_extend_pa=6.0e6, relief_retract_pa=0.2e6, force_n=30000.0)


class FlagRecorder:
    """The fixed controller of the Python loop, keeping each step's flags and fault."""

    def __init__(self, ctrl: FixedController) -> None:
        self.ctrl, self.name = ctrl, ctrl.name
        self.flags: list[int] = []
        self.faults: list[int] = []

    def set_compensator(self, on: bool) -> None:
        self.ctrl.set_compensator(on)

    def set_oil_temp(self, temp_c: float) -> None:
        self.ctrl.set_oil_temp(temp_c)

    def compensate(self, u: float, c: Counts) -> float:
        return self.ctrl.compensate(u, c)

    def step(self, ref_counts: int, c: Counts) -> tuple[float, float]:
        out = self.ctrl.step(ref_counts, c)
        self.flags.append(int(self.ctrl.loop.flags))
        self.faults.append(int(self.ctrl.loop.fault))
        return out


def _assert_equal(ctrl_cfg: Config, cfg: Config, sc: Scenario, comp: bool,
                  step_s: float | None = None) -> SineRun:
    ctrl = FlagRecorder(FixedController(ctrl_cfg))
    ref = simulate_sine(cfg, sc, ctrl, comp, step_s=step_s)
    run = simulate_sine_c(ctrl_cfg, cfg, sc, comp, step_s=step_s)
    rows = len(ref.columns["t_s"])
    assert list(run.record.columns) == list(SINE_COLUMNS)
    for name in SINE_COLUMNS:
        np.testing.assert_array_equal(run.record.columns[name], ref.columns[name], err_msg=name)
    assert run.record.summary == ref.summary
    assert (run.record.compensator, run.record.controller) == (comp, "fixed")
    assert run.flags.tolist() == ctrl.flags[-rows:]
    assert run.faults.tolist() == ctrl.faults[-rows:]
    return run


def _heavy(cfg: Config, periods: float = 1.0) -> Scenario:
    return load_scenario("sine-heavy-load", cfg.cylinder.stroke).with_(periods=periods)


@pytest.mark.parametrize("comp", [False, True])
def test_equal_to_the_python_loop_on_the_example_configs(any_cfg: Config, comp: bool) -> None:
    _assert_equal(any_cfg, any_cfg, _heavy(any_cfg), comp)


def test_lib_columns_are_the_records() -> None:
    lib = loop_module(config.load(CONFIGS["bench"])).lib
    assert lib.EHSS_SINE_NCOLS == len(SINE_COLUMNS)


@pytest.mark.parametrize("comp", [False, True])
def test_equal_with_a_plant_unlike_the_design(bench_cfg: Config, comp: bool) -> None:
    # what a sweep case is: the controller of the config, a plant of another law and C_dt
    data = config.to_dict(bench_cfg)
    data["plant"].update(law="pcr", p_cr_pa=0.35e6, c_dt=0.55, underlap=0.02)
    data["oil"]["temperature_c"] = 30.0
    plant_cfg = config.from_dict(data)
    run = _assert_equal(bench_cfg, plant_cfg, _heavy(bench_cfg), comp)
    same = simulate_sine_c(bench_cfg, bench_cfg, _heavy(bench_cfg), comp)
    assert not np.array_equal(run.record.columns["pos_m"], same.record.columns["pos_m"])


@pytest.mark.parametrize("comp", [False, True])
@pytest.mark.parametrize("scheduled", [False, True])
def test_equal_in_warming_oil(scheduled: bool, comp: bool, tmp_path: Path) -> None:
    # a Walther oil either way: the design at 40 degC, or the compensator following the oil
    cfg = (write_config(tmp_path, "warm", scheduled=True, per_edge=True) if scheduled
           else config.load(EXAMPLES / "warm-oil.toml"))
    assert cfg.oil.viscosity.law == "walther"
    assert cfg.controller.oil_temp_schedule == scheduled
    sc = load_scenario("warm-up", cfg.cylinder.stroke)
    sc = sc.with_(periods=1.0, oil_temp_start_c=20.0, oil_temp_end_c=60.0)
    run = _assert_equal(cfg, cfg, sc, comp)
    temps = run.record.columns["oil_temp_c"]
    assert np.all(np.diff(temps) > 0) and temps[-1] - temps[0] > 20.0


def test_equal_on_a_table_plant() -> None:
    cfg = config.load(EXAMPLES / "flowtest-table.toml")
    assert "table" in {cfg.plant.law, *(getattr(cfg.plant, e).law for e in ("pa", "at"))}
    _assert_equal(cfg, cfg, _heavy(cfg), True)


@pytest.mark.parametrize("comp", [False, True])
def test_equal_when_saturating(bench_cfg: Config, comp: bool) -> None:
    run = _assert_equal(bench_cfg, bench_cfg, _heavy(bench_cfg).with_(**FAST, **PULLING), comp)
    assert np.count_nonzero(run.flags & int(loop_module(bench_cfg).lib.EHSS_FLAG_P_SAT)) > 0


@pytest.mark.parametrize("comp", [False, True])
def test_equal_when_faulting(bench_cfg: Config, comp: bool) -> None:
    run = _assert_equal(bench_cfg, bench_cfg, _heavy(bench_cfg).with_(**FAST, **PUSHING), comp)
    lib = loop_module(bench_cfg).lib
    assert np.count_nonzero(run.faults == int(lib.EHSS_FAULT_P1_IMPLAUSIBLE)) > 0


def test_equal_with_another_plant_step(alt_cfg: Config) -> None:
    # 3 RK4 steps of 1/3 ms per period instead of the config's
    _assert_equal(alt_cfg, alt_cfg, _heavy(alt_cfg, 0.5), True, step_s=alt_cfg.controller
                  .sample_period_s / 3.0)


def test_a_non_finite_plant_state_is_an_error_naming_its_time(
        bench_cfg: Config, monkeypatch: pytest.MonkeyPatch) -> None:
    real = Plant.c_arrays

    def c_arrays(self: Plant) -> tuple[Any, Any, Any]:
        params, table, state = real(self)
        state[V] = float("inf")
        return params, table, state

    monkeypatch.setattr(loop_in_c.Plant, "c_arrays", c_arrays)
    sc = _heavy(bench_cfg)
    with pytest.raises(FloatingPointError,
                       match=f"non-finite plant state at t = {-sc.settle_s:.4g} s"):
        simulate_sine_c(bench_cfg, bench_cfg, sc, True)


SAN_CHILD = """
import sys
import numpy as np
from ehss import config
from ehss.codegen.build import Flavor
from ehss.hil.sim.loop_in_c import simulate_sine_c
from ehss.hil.sim.scenarios import load
cfg = config.load(sys.argv[1])
sc = load("sine-heavy-load", cfg.cylinder.stroke).with_(periods=0.5)
fast = sc.with_(amplitude_m=20e-3, frequency_hz=4.0, relief_extend_pa=0.2e6,
                relief_retract_pa=6.0e6, force_n=-30000.0)
for s in (sc, fast):
    for comp in (False, True):
        a = simulate_sine_c(cfg, cfg, s, comp, flavor=Flavor(cc=sys.argv[2], sanitize=True))
        b = simulate_sine_c(cfg, cfg, s, comp)
        same = all(np.array_equal(a.record.columns[k], b.record.columns[k])
                   for k in a.record.columns)
        print("equal" if same and np.array_equal(a.faults, b.faults) else "DIFFERENT")
"""


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_clean_under_sanitizers(cc: str, tmp_path: Path) -> None:
    script = tmp_path / "san_loop.py"
    script.write_text(SAN_CHILD)
    r = subprocess.run([sys.executable, str(script), str(CONFIGS["alt"]), cc], cwd=ROOT,
                       env=sanitizer_env(cc), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.split() == ["equal"] * 4
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr
