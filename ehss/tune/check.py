"""The candidate gains in closed loop (docs/tune.md).

Each candidate K_p runs two scenarios in ``ehss sim``'s loop (:func:`ehss.hil.sim.loop_stepped
.simulate`), with the compensator as the config starts it:

* a step at the worst position (:func:`step_scenario`): from there by a fifth of the error that
  saturates the P loop (never less than :data:`STEP_MIN_LSB` position counts), towards the
  middle of the stroke, long enough for 15 time constants 1/K_v of the smallest candidate;
* the given scenario, if any (its max error after the start-up, its faults).

A candidate passes when its step settles into the 2 % band within the run with an overshoot
of at most :data:`MAX_OVERSHOOT_PCT` and neither run faults. Between the largest passing gain
within the rule and the next larger one that fails, :data:`REFINE_STEPS` bisections (each gain
rounded to two significant digits) look for a larger passing one (:func:`refine`). The
candidates run with the double-precision model of the controller (no C build per gain);
the chosen gain runs again with the generated fixed-point C, the controller that ships.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence

from ehss.config import Config, from_dict, source_dir, to_dict, with_source_dir
from ehss.config.errors import EhssError
from ehss.hil.sim.loop_stepped import simulate
from ehss.hil.sim.scenarios import Scenario

from .hydraulics import Hydraulics
from .rule import linear_margin, recommended_k_p, round_down, rule_margin

FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)   # candidates: the recommended gain times these
MAX_OVERSHOOT_PCT = 10.0
STEP_FRACTION = 0.2          # the step: this share of the error that saturates the P loop
STEP_MIN_LSB = 50
SETTLE_S = 0.3               # held at the start before the step run is recorded
TIME_CONSTANTS = 15.0
REFINE_STEPS = 3


@dataclass(frozen=True)
class Candidate:
    """One gain and what it did."""

    k_p: float
    k_v: float
    rule_margin: float
    linear_margin: float
    step: dict[str, Any]                 # the step run's summary
    scenario: dict[str, Any] | None      # the given scenario's (None: none given)
    note: str                            # "recommended", "config", ""

    @property
    def faults(self) -> list[dict[str, Any]]:
        return [*self.step["faults"], *(self.scenario["faults"] if self.scenario else [])]

    @property
    def passes(self) -> bool:
        s = self.step
        return (s["settling_time_s"] is not None and s["overshoot_pct"] is not None
                and s["overshoot_pct"] <= MAX_OVERSHOOT_PCT and not self.faults)


def with_gain(cfg: Config, k_p: float) -> Config:
    """cfg with controller.k_p_per_m = k_p, validated as a config file would be."""
    data = to_dict(cfg.replace(controller=dataclasses.replace(cfg.controller, K_p=k_p)))
    return with_source_dir(from_dict(data), source_dir(cfg))


def step_scenario(cfg: Config, h: Hydraulics, k_p_ref: float, k_v_min: float) -> Scenario:
    """The step of the check (see the module docstring)."""
    stroke = cfg.cylinder.stroke
    size = max(STEP_FRACTION * cfg.controller.u_limit / k_p_ref,
               STEP_MIN_LSB * cfg.sensors.position.lsb_m)
    start = min(max(h.y_worst_m, size), stroke - size)
    to = start + size if start <= stroke / 2 else start - size
    duration = 0.02 + TIME_CONSTANTS / k_v_min
    return Scenario(name="tune-step", kind="step",
                    description=f"step of {size * 1e3:.3g} mm at the worst position",
                    from_m=start, to_m=to, step_at_s=0.02, length_s=duration,
                    settle_s=SETTLE_S)


def candidate_gains(cfg: Config, h: Hydraulics) -> list[tuple[float, str]]:
    """(K_p, note) of every candidate, by gain: the recommended one times :data:`FACTORS`
    and the config's own."""
    rec = recommended_k_p(h)
    out = {float(f"{rec * f:.6g}"): ("recommended" if f == 1.0 else "") for f in FACTORS}
    out.setdefault(cfg.controller.K_p, "config")
    if out[cfg.controller.K_p] == "recommended":
        out[cfg.controller.K_p] = "recommended, config"
    elif out[cfg.controller.K_p] == "":
        out[cfg.controller.K_p] = "config"
    return sorted(out.items())


def run_candidate(cfg: Config, h: Hydraulics, k_p: float, note: str, step: Scenario,
                  scenario: Scenario | None, controller: str = "double") -> Candidate:
    """One candidate's runs."""
    c = with_gain(cfg, k_p)
    comp = cfg.controller.compensator
    st = simulate(c, step, controller=controller, compensator=comp).summary
    sc = (simulate(c, scenario, controller=controller, compensator=comp).summary
          if scenario is not None else None)
    return Candidate(k_p=k_p, k_v=h.k_v(k_p), rule_margin=rule_margin(h, k_p),
                     linear_margin=linear_margin(h, k_p), step=st, scenario=sc, note=note)


def run_candidates(cfg: Config, h: Hydraulics, scenario: Scenario | None,
                   gains: Sequence[tuple[float, str]]) -> tuple[Scenario, list[Candidate]]:
    """The step of the check and every candidate's runs; a gain the config cannot take (its
    limits, its fixed-point design) is an EhssError naming it."""
    rec = recommended_k_p(h)
    step = step_scenario(cfg, h, rec, h.k_v(min(k for k, _ in gains)))
    out = []
    for k, note in gains:
        try:
            out.append(run_candidate(cfg, h, k, note, step, scenario))
        except EhssError as e:
            raise EhssError(f"tune: K_p = {k:g} 1/m: {e}") from None
    return step, out


def chosen(cands: Sequence[Candidate]) -> Candidate | None:
    """The largest gain within the rule (rule margin >= 1) that passes; None if none does."""
    ok = [c for c in cands if c.passes and c.rule_margin >= 1.0 - 1e-9]
    return max(ok, key=lambda c: c.k_p) if ok else None


def refine(cfg: Config, h: Hydraulics, cands: list[Candidate], step: Scenario,
           scenario: Scenario | None) -> list[Candidate]:
    """The candidates with up to :data:`REFINE_STEPS` bisected gains between the chosen one and
    the next larger candidate that fails (notes "refined"), by gain."""
    out = list(cands)
    for _ in range(REFINE_STEPS):
        best = chosen(out)
        above = [c for c in out if best is not None and c.k_p > best.k_p and not c.passes]
        if best is None or not above:
            break
        lo, hi = best.k_p, min(c.k_p for c in above)
        k = round_down(0.5 * (lo + hi))
        if not lo < k < hi:
            break
        out.append(run_candidate(cfg, h, k, "refined", step, scenario))
    return sorted(out, key=lambda c: c.k_p)
