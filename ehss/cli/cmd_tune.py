"""ehss tune CONFIG [--scenario S] [-o TUNED.toml [--force]]: recommend controller.k_p_per_m
from the axis's hydraulics and check it in closed loop (docs/tune.md).

Prints the axis's hydraulic natural frequency (its lowest over the stroke, and where), its
damping there, the valve's natural frequency and the loop's velocity gain K_v, the gain the
rule K_v <= w_0 / 3 recommends, then a table of candidate gains (the recommended one times
0.25 .. 2 and the config's own) with their margins and what they did in closed loop: a step
at the worst position (overshoot, rise, settling, steady-state error) and the scenario S if
given (its max error after the start-up). The chosen gain is the largest within the rule that
passes (the step settles with at most 10 % overshoot, no fault), refined by bisection towards
the next larger gain that fails; it runs once more with the generated fixed-point C. -o
writes CONFIG with the chosen gain (an existing file only with --force).

Exit status: 0; 1 when no candidate within the rule passes (nothing is written); 2 for bad
input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ehss.config.errors import EhssError
from ehss.config.files import check_new_file
from ehss.config.tables import sig, table

from .console import ui_of


def add_parser(sub: Any) -> None:
    p = sub.add_parser("tune", help="recommend the position gain and check it in closed loop",
                       description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("config", metavar="CONFIG", help="bench config (TOML)")
    p.add_argument("--scenario", default=None, metavar="S",
                   help="a position-loop scenario to check the candidates on as well (a "
                        "bundled name, ehss scenarios, or a .toml file)")
    p.add_argument("-o", "--out", default=None, metavar="TUNED.toml",
                   help="write CONFIG with the chosen gain there")
    p.add_argument("--force", action="store_true", help="overwrite TUNED.toml if it exists")
    p.set_defaults(run=run)


def _out_path(args: argparse.Namespace) -> Path | None:
    if args.out is None:
        if args.force:
            raise EhssError("--force: given without -o; allowed: only with -o TUNED.toml")
        return None
    out = Path(args.out)
    if out.suffix != ".toml":
        raise EhssError(f"-o {out}: expected a file name ending in .toml")
    return check_new_file(out, force=args.force)     # nothing is created before the run


def _fmt(v: Any, f: str = "{:.3g}") -> str:
    return "-" if v is None else f.format(v)


def run(args: argparse.Namespace) -> int:
    from ehss.config import load
    from ehss.hil.sim.scenarios import load as load_scenario
    from ehss.tune.check import candidate_gains, chosen, refine, run_candidate, run_candidates
    from ehss.tune.hydraulics import hydraulics
    from ehss.tune.rule import recommended_k_p, rule_k_v, w_0
    from ehss.tune.tuned import write_tuned

    ui = ui_of(args)
    out = _out_path(args)
    cfg = load(args.config)
    sc = load_scenario(args.scenario, cfg.cylinder.stroke) if args.scenario else None
    if sc is not None and not sc.loop:
        raise EhssError(f"--scenario {args.scenario}: kind {sc.kind!r}; allowed: a "
                        "position-loop scenario (sine, step, move, profile)")
    h = hydraulics(cfg)
    rec = recommended_k_p(h)
    gains = candidate_gains(cfg, h)
    with ui.progress(f"running {len(gains)} candidate gains"):
        step, cands = run_candidates(cfg, h, sc, gains)
        cands = refine(cfg, h, cands, step, sc)
    best = chosen(cands)
    fixed = None
    if best is not None:
        with ui.progress(f"checking K_p = {best.k_p:g} with the generated C"):
            fixed = run_candidate(cfg, h, best.k_p, best.note, step, sc, controller="fixed")
    ui.show(table(("quantity", "value", "unit"), [
        ("w_h, lowest over the stroke", sig(h.w_h), f"rad/s (at y = {h.y_worst_m:.4g} m)"),
        ("w_h, highest over the stroke", sig(h.w_h_max), "rad/s"),
        ("zeta_h at the worst position (no Coulomb friction)", f"{h.zeta_h:.3g}", ""),
        ("w_v, the valve", sig(h.w_v), "rad/s"),
        ("K_v per K_p: K_e x_max / A_1", sig(h.k_v(1.0)), "m/s per unit command"),
        (f"K_v of the config's K_p = {cfg.controller.K_p:g}", sig(h.k_v(cfg.controller.K_p)),
         "1/s"),
        ("rule: K_v <= w_0 / 3, w_0 = min(w_h, w_v)", sig(rule_k_v(h)),
         f"1/s (w_0 = {sig(w_0(h))} rad/s)"),
        ("recommended K_p", f"{rec:g}", "1/m"),
    ], title=f"ehss tune {cfg.name}: the axis's hydraulics"))
    rows = []
    for c in cands:
        s, x = c.step, c.scenario
        rows.append((f"{c.k_p:g}", sig(c.k_v), f"{c.rule_margin:.2f}", f"{c.linear_margin:.2f}",
                     _fmt(s["overshoot_pct"], "{:.1f}"), _fmt(s["rise_time_s"]),
                     _fmt(s["settling_time_s"]), _fmt(s["steady_state_error_mm"], "{:.3g}"),
                     *([_fmt(x["max_abs_error_after_startup_mm"])] if x else []),
                     ", ".join(f["name"] for f in c.faults) or "-",
                     ("pass" if c.passes else "FAIL") + (f" ({c.note})" if c.note else "")
                     + (" <- chosen" if best is not None and c.k_p == best.k_p else "")))
    cols = ["K_p 1/m", "K_v 1/s", "rule margin", "linear margin", "overshoot %", "rise s",
            "settling s", "steady err mm"]
    cols += [f"{sc.name} max err mm"] if sc else []
    cols += ["faults", "verdict"]
    ui.show(table(cols, rows, title=f"candidates (double model): {step.description} "
                  f"({step.from_m * 1e3:.4g} -> {step.to_m * 1e3:.4g} mm)"
                  + (f", and {sc.name}" if sc else "")))
    written = []
    if fixed is not None:
        s = fixed.step
        ui.show(f"chosen K_p = {fixed.k_p:g} 1/m (K_v = {fixed.k_v:.4g} 1/s), with the "
                f"generated C: step overshoot {_fmt(s['overshoot_pct'], '{:.1f}')} %, settling "
                f"{_fmt(s['settling_time_s'])} s"
                + (f"; {sc.name} max err after start-up "
                   f"{_fmt(fixed.scenario['max_abs_error_after_startup_mm'])} mm"
                   if sc and fixed.scenario else ""))
        if out is not None and fixed.passes:
            written.append(write_tuned(out, cfg, h, fixed))
            ui.files(written)
    doc = {"command": "tune", "config": args.config, "scenario": sc.name if sc else None,
           "w_h_rad_s": h.w_h, "w_h_max_rad_s": h.w_h_max, "y_worst_m": h.y_worst_m,
           "zeta_h": h.zeta_h, "w_v_rad_s": h.w_v, "k_v_per_k_p": h.k_v(1.0),
           "rule_k_v": rule_k_v(h), "recommended_k_p": rec,
           "chosen_k_p": fixed.k_p if fixed is not None and fixed.passes else None,
           "candidates": [{"k_p": c.k_p, "k_v": c.k_v, "rule_margin": c.rule_margin,
                           "linear_margin": c.linear_margin, "passes": c.passes,
                           "note": c.note, "step": c.step, "scenario": c.scenario}
                          for c in cands],
           "chosen_fixed": None if fixed is None else {"step": fixed.step,
                                                        "scenario": fixed.scenario},
           "files": [str(p) for p in written]}
    ui.emit(doc)
    if fixed is None or not fixed.passes:
        why = ("no candidate within the rule passes the closed-loop check" if fixed is None
               else f"K_p = {fixed.k_p:g} fails the check with the generated C")
        print(f"ehss: tune: {why}; nothing written", file=sys.stderr)
        return 1
    return 0
