"""The paper's measured numbers (Zeng, Tan, Yang 2021, sec. 6.3), one place for every table, and
where they apply: the paper's bench running the paper's scenario.

``ehss demo`` and ``ehss report`` set a run beside these numbers only when
:func:`is_papers_run` says the run is the paper's experiment; any other bench or scenario is
shown with its own figures alone.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

from ehss.config import Config, load
from ehss.config.resources import example_config

from .scenarios import Scenario, load as load_scenario

# sine-heavy-load: the largest position error, without / with the compensator (mm)
PAPER_MAX_ERROR_MM = {False: 0.8, True: 0.4}
PAPER_P1_MPA = (2.0, 4.2)      # the swing of the chamber pressure P_1 (MPa)
PAPER_DP_MPA = (0.8, 3.0)      # the valve drop P_S - P_1 (MPa)

PAPER_CONFIG = "bench.toml"          # the bundled config of the paper's bench (Table 1)
PAPER_SCENARIO = "sine-heavy-load"   # the bundled scenario of the paper's Figs. 8-13
# what a config may change and still be the paper's bench: its name, the CAN set and the
# firmware target leave the simulated closed loop as it is
NOT_THE_BENCH = ("name", "can", "firmware")


@lru_cache(maxsize=1)
def papers_bench() -> Config:
    """The paper's bench, as the bundled config describes it."""
    return load(example_config(PAPER_CONFIG))


def is_papers_bench(cfg: Config) -> bool:
    """Whether ``cfg`` is the paper's bench: every section but :data:`NOT_THE_BENCH` (oil,
    valve, supply, cylinder, sensors, controller, plant) equal to the bundled config's."""
    ref = papers_bench()
    return replace(cfg, **{k: getattr(ref, k) for k in NOT_THE_BENCH}) == ref


def is_papers_scenario(sc: Scenario | str) -> bool:
    """Whether a scenario is the paper's: the bundled sine-heavy-load (the number of periods
    recorded may differ); given by name (a run's summary), its name is the bundled one's."""
    if isinstance(sc, str):
        return sc == PAPER_SCENARIO
    if sc.name != PAPER_SCENARIO:
        return False
    ref = load_scenario(PAPER_SCENARIO)
    return sc.with_(periods=ref.periods) == ref


def is_papers_run(cfg: Config, sc: Scenario | str) -> bool:
    """Whether a run of ``sc`` on ``cfg`` is the paper's experiment, so that the paper's
    numbers belong beside it."""
    return is_papers_scenario(sc) and is_papers_bench(cfg)
