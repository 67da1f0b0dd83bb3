"""Rendering of the controller: a :class:`~ehss.codegen.design.Design` in, ``{file name: text}``
out. Pure.

A view model (:func:`view`) works out every C fact as a string or an integer; the Jinja
templates in ``templates/`` only substitute.
"""

from __future__ import annotations

import json
from typing import Any

from .design import Design, EdgeConstants, seed_rel_error
from .golden import small_drop_facts
from .model import COMPENSATED_EDGES
from .narrow import (RECIP_BITS, RECIP_EXTRA, RECIP_MAX_DEFICIENCY, RECIP_T_BITS, NarrowPlan,
                     recip_table)
from .qformat import Q15_ONE
from .st_view import SECTIONS, pou_list, st_view
from .templating import banner_lines, environment

CONTROLLER_FILES = ("ehss_ctrl.h", "ehss_ctrl.c")
PLC_FILES = ("ehss_ctrl.st", "ehss_ctrl.xml")
CTRL_API_VERSION = 3    # bump when ehss_ctrl.h's API changes; firmware/core/ehss_task.c checks it


def _g(x: float, digits: int = 6) -> str:
    return f"{x:.{digits}g}"


def view(d: Design) -> dict[str, Any]:
    """Every value the templates print, formatted here."""
    seeds = list(d.seeds)
    rows = [", ".join(f"0x{s:08X}u" for s in seeds[i:i + 6]) + ","
            for i in range(0, len(seeds), 6)]
    proof = []
    for r in d.intermediates:
        proof.append(f"{r.name:<7} {r.ctype:<8} {r.fmt:<8} {r.lo}..{r.hi} "
                     f"(limit {r.limit}, {r.headroom_bits:.2f} bits spare)")
    x_bits = d.x_bits
    y_min = next(r.lo for r in d.intermediates if r.name == "Y")
    pa, at = d.design.edges
    return dict(
        api_version=CTRL_API_VERSION, name=d.name,
        config_id=f"0x{d.config_sha256[:8]}",
        dp_nominal=_g(d.dp_nominal_pa), lam=_g(pa.lam), lam_at=_g(at.lam), mu=_g(d.mu),
        delta_min=_g(d.delta_min),
        L=_g(d.valve_L_m), p_lsb=_g(d.pressure_lsb_pa), p_max=d.p_max_counts,
        p_full=_g(d.pressure_lsb_pa * d.p_max_counts), x_lsb=_g(d.position_lsb_m),
        x_max=d.x_max_counts, period=_g(d.sample_period_s),
        period_us=d.sample_period_us,
        p_lsb_mpa=max(1, round(d.pressure_lsb_pa * 1000.0)),
        x_lsb_nm=max(1, round(d.position_lsb_m * 1e9)),
        **_loop_view(d),
        u_limit=d.u_limit_q15, u_limit_frac=_g(d.u_limit_q15 / Q15_ONE, 4),
        d_min=d.d_min, d_cap=d.d_cap, dn=_g(d.dn_counts), kp=_g(pa.kp_counts),
        frac=d.frac, kp_shift=d.kp_shift,
        kp_q_real=_g(pa.kp_counts * 2.0 ** (d.frac + d.kp_shift), 12),
        k2_shift=d.k2_shift, w_pair=d.w_pair,
        k2_shift_name={"ad": "K3_SHIFT", "d": "K0_SHIFT", "": "K2_SHIFT"}[d.w_pair],
        k2_q_real=_g(pa.kp_counts ** 2 * 2.0 ** (2 * d.frac + d.k2_shift), 12),
        k0_shift=d.k0_shift,
        k0_q_real=_g(pa.kp_counts * 2.0 * d.mu * Q15_ONE * 2.0 ** (2 * d.frac + d.k0_shift),
                     12),
        k3_q=d.k3_q, k3_shift=d.k3_shift,
        k3_q_real=_g(d.dn_counts / 2.0 * 2.0 ** (2 * d.frac + d.k3_shift), 12),
        kq=_g(d.kq), K_p=_g(d.K_p), kq_q=d.kq_q, kq_shift=d.kq_shift,
        kq_prod_bits=x_bits + 32, x_bits=x_bits,
        seeds=seeds, seed_rows=rows,
        seed_err=_g(_seed_err(d), 3), isqrt_err=_g(d.isqrt_rel_error, 3),
        proof=proof, den_min=d.d_min << d.frac,
        error_bound=_g(d.error_bound_lsb, 4),
        comp_default=1 if d.compensator_default else 0,
        check_p_range=d.p_max_counts < 65535,
        y_hi_nonzero=y_min >= (1 << 32), y_min=y_min,
        y_domain="2^32 <= y < 2^62" if y_min >= (1 << 32) else "0 < y < 2^62",
        **_schedule_view(d),
        **_narrow_view(d),
    )


def _loop_view(d: Design) -> dict[str, Any]:
    """The P_1 check's and the feedforward's constants and comments, as text."""
    pl, ff = d.plausibility, d.feedforward
    held = [g for g in (ff.gain_ext, ff.gain_ret) if g > d.u_limit_q15]
    return dict(
        p_hold=2 * d.u_limit_q15, margin_pa=_g(pl.margin_pa), p1_force=_g(pl.force_n),
        p1_force_from="" if pl.force_declared else " (P_S times the bore area)",
        p1_r=_g(pl.area_b_m2 / pl.area_a_m2), p1_r_q=pl.r_q, p1_f=pl.f_counts,
        p1_tol=pl.tol_counts, p1_at_nominal=_g(pl.fires_above_pa / 1e6, 4),
        p1_check=pl.can_fire, p1_periods=pl.periods, p1_reaction=_g(pl.reaction_time_s),
        p1_bound_max=pl.bound(65535), area_a=_g(pl.area_a_m2),
        ff=ff.on, ff_q_ext=ff.q_ext, ff_q_ret=ff.q_ret, ff_shift=ff.shift,
        ff_one_q=ff.q_ext == ff.q_ret,
        ff_q_expr=("EHSS_FF_Q" if ff.q_ext == ff.q_ret
                   else "((dr < 0) ? EHSS_FF_Q_RET : EHSS_FF_Q_EXT)"),
        ff_gain_ext=_g(ff.gain_ext), ff_gain_ret=_g(ff.gain_ret),
        ff_held=f", each held at U_LIMIT = {d.u_limit_q15}" if held else "",
    )


def _dc(t: int) -> str:
    """A temperature in 0.1 degC as a C int literal (a negative one parenthesised)."""
    return f"({t})" if t < 0 else str(t)


def _schedule_view(d: Design) -> dict[str, Any]:
    """The constant sets' table and the temperature index, as text."""
    sch = d.schedule
    rows = []
    for i, k in enumerate(d.sets):
        cells = ", ".join("{" + ", ".join(f"EHSS_K(0x{getattr(e, q) >> 16:04X}u, "
                                          f"0x{getattr(e, q) & 0xFFFF:04X}u)"
                                          for q in ("kp_q", "k2_q", "k0_q")) + "}"
                          for e in k.edges)
        what = "" if i < sch.count else ", the design's, off the table"
        rows.append(f"{{{{{cells}}}}},  /* {k.temp_c:g} degC{what}: nu {_g(k.nu, 4)} m^2/s, "
                    f"lambda {_g(k.edges[0].lam, 5)} / {_g(k.edges[1].lam, 5)} */")
    ranges = [f"{q} {min(getattr(e, q) for k in d.sets for e in k.edges)}.."
              f"{max(getattr(e, q) for k in d.sets for e in k.edges)}"
              for q in ("kp_q", "k2_q", "k0_q")]
    span, half = sch.max_dc - sch.min_dc, sch.step_dc // 2
    lams = [e.lam for k in d.sets for e in k.edges]
    return dict(
        table_rows=rows, set_ranges=ranges, design_set=d.design_set,
        design_temp=_g(d.design.temp_c), design_dc=_dc(d.design_temp_dc),
        design_on_table=d.design_set < sch.count,
        sched_on=sch.on, sched_count=sch.count, sched_min=_g(sch.min_dc / 10.0),
        sched_max=_g(sch.max_dc / 10.0), sched_step=_g(sch.step_dc / 10.0),
        sched_min_dc=_dc(sch.min_dc), sched_max_dc=_dc(sch.max_dc), sched_step_dc=sch.step_dc,
        sched_span=span, sched_half=half, sched_recip=sch.recip, sched_shift=sch.shift,
        sched_prod_max=(span + half) * sch.recip,
        lam_range=f"{_g(min(lams), 4)} to {_g(max(lams), 4)}",
    )


def _rows(values: list[int], per_row: int, fmt: str) -> list[str]:
    return [", ".join(fmt.format(x) for x in values[i:i + per_row]) + ","
            for i in range(0, len(values), per_row)]


def _narrow_view(d: Design) -> dict[str, Any]:
    """The narrow path's C (ARMv6-M): its statements, tables and division, as text."""
    n = d.narrow
    assert isinstance(n, NarrowPlan)
    recip = recip_table()
    clz8 = [8] + [8 - b.bit_length() for b in range(1, 256)]
    clz = {"hi": "(uint32_t)ehss_clz8[d >> 8]", "lo": "8u + (uint32_t)ehss_clz8[d]",
           "both": "((d >> 8) != 0u) ? (uint32_t)ehss_clz8[d >> 8]"
                   " : (8u + (uint32_t)ehss_clz8[d])"}[n.clz_branch]
    steps = []
    for j, s in enumerate(n.div_steps):
        k = s.bit_length() - 1
        dd = f"(d << {k})" if k else "d"
        last = j == len(n.div_steps) - 1
        steps.append(f"if (rem >= {dd}) {{ {'' if last else f'rem -= {dd}; '}q += {s}u; }}")
    return dict(
        narrow_recip_len=len(recip), narrow_recip_shift=15 - RECIP_BITS,
        narrow_recip_width=1 << (15 - RECIP_BITS), narrow_recip_extra=RECIP_EXTRA,
        narrow_recip_t_bits=RECIP_T_BITS, narrow_recip_sd_bits=32 - RECIP_T_BITS + 16,
        narrow_recip_mask=f"0x{(1 << RECIP_T_BITS) - 1:X}u",
        narrow_recip_max_deficiency=RECIP_MAX_DEFICIENCY,
        narrow_clz8=_rows(clz8, 16, "{}u"),
        narrow_recip=_rows(list(recip), 6, "0x{:08X}u"),
        narrow_root_lines=[f"uint32_t {name} = {e.c()};" for name, e in n.root_stmts],
        narrow_hi=n.y_hi.c(), narrow_lo=n.y_lo.c(),
        narrow_p_lines=[f"uint32_t {name} = {e.c()};" for name, e in n.p_stmts],
        narrow_p=n.p.c(),
        narrow_proof=n.proof_lines(),
        narrow_p_hi=next(r.hi for r in d.intermediates if r.name == "P"),
        narrow_s_hi=next(r.hi for r in d.intermediates if r.name == "S"),
        narrow_clz=clz, narrow_div_steps=steps, narrow_deficiency=n.div_deficiency,
        # rem < (deficiency + 1) dn < 2^(16 + bit_length(deficiency))
        narrow_rem_factor=n.div_deficiency + 1,
        narrow_rem_bits=16 + n.div_deficiency.bit_length(),
        narrow_sat=("(den << 15) - (den >> 1)" if n.sat_form == "even"
                    else "(den << 15) - den + (den >> 1)"),
    )


def _seed_err(d: Design) -> float:
    return seed_rel_error(d.seeds)


def manifest(d: Design, can: dict[str, Any] | None = None) -> dict[str, Any]:
    """The machine-readable facts beside the C (keys fixed in docs/architecture.md, plus more)."""
    return {
        "generator_version": d.generator_version,
        "config_sha256": d.config_sha256,
        "name": d.name,
        "pressure_lsb_pa": d.pressure_lsb_pa,
        "pressure_max_counts": d.p_max_counts,
        "position_lsb_m": d.position_lsb_m,
        "position_max_counts": d.x_max_counts,
        "nominal_supply_drop_pa": d.dp_nominal_pa,
        "delta_min": d.delta_min,
        "lambda": d.lam,
        "mu": d.mu,
        "error_bound_lsb": d.error_bound_lsb,
        "sample_period_s": d.sample_period_s,
        "q15_one": Q15_ONE,
        "compensator": {
            "d_min_counts": d.d_min, "d_cap_counts": d.d_cap, "frac_bits": d.frac,
            "kp_counts": d.design.edges[0].kp_counts, "dn_counts": d.dn_counts,
            "isqrt_rel_error_bound": d.isqrt_rel_error,
            # the design set's P->A edge (ehss_compensate for u >= 0) with the common shifts
            "constants": d.constants(d.design.edges[0]),
            "edges": {name: _edge_entry(e) for name, e in zip(COMPENSATED_EDGES,
                                                                d.design.edges)},
            "oil_temp_schedule": _schedule_entry(d),
        },
        "loop": {"kq_q15_per_count": d.kq, "kq_q": d.kq_q, "kq_shift": d.kq_shift,
                 "u_limit_q15": d.u_limit_q15, "compensator_default": d.compensator_default,
                 "plausibility": _plausibility_entry(d), "feedforward": _feedforward_entry(d),
                 "small_drop": _small_drop_entry(d), "proof": d.loop_proof()},
        "proof": d.proof(),
        "can": can if can is not None else {},
    }


def _plausibility_entry(d: Design) -> dict[str, Any]:
    """The P_1 check: the force balance's bounds and the integers of the C's."""
    pl = d.plausibility
    return {"max_external_force_n": pl.force_n, "force_declared": pl.force_declared,
            "area_a_m2": pl.area_a_m2, "area_b_m2": pl.area_b_m2,
            "p1_max_pa": pl.p1_max_pa, "p2_max_pa": pl.p2_max_pa,
            "bound": "max(ps, f_counts + ceil(r_q ps / 2^16)) + tol_counts",
            "f_counts": pl.f_counts, "r_q": pl.r_q, "tol_counts": pl.tol_counts,
            "margin_pa": pl.margin_pa, "slack_max_counts": pl.slack_max_counts,
            "checked_ps_counts": min(pl.p_max_counts, 65535) + 1,
            "fires_above_pa_at_nominal_supply": pl.fires_above_pa,
            "can_fire": pl.can_fire, "periods": pl.periods,
            "reaction_time_s": pl.reaction_time_s}


def _feedforward_entry(d: Design) -> dict[str, Any]:
    """The velocity feedforward: its gain per direction, and its integers when it is on."""
    ff = d.feedforward
    out: dict[str, Any] = {"on": ff.on, "gain_ext_q15_per_count": ff.gain_ext,
                           "gain_ret_q15_per_count": ff.gain_ret}
    if ff.on:
        out.update(q_ext=ff.q_ext, q_ret=ff.q_ret, shift=ff.shift)
    return out


def _small_drop_entry(d: Design) -> dict[str, Any]:
    """What the compensator commands where the active drop is below D_min, zero or reversed
    (every demand evaluated with the golden model, which the C equals bit for bit)."""
    return {"rule": "a drop below d_min_counts (zero or reversed included) is taken as "
                    "d_min_counts: the command is the one for delta_min, with the sign of "
                    "the demand", "d_min_counts": d.d_min, "delta_min": d.delta_min,
            **small_drop_facts(d)}


def _edge_entry(e: EdgeConstants) -> dict[str, Any]:
    o = e.params.orifice
    return {"kp_q": e.kp_q, "k2_q": e.k2_q, "k0_q": e.k0_q, "kp_counts": e.kp_counts,
            "lambda": e.lam, "C_dt": o.C_dt, "R_c": o.R_c, "nu_m2_s": o.nu, "K_e": e.params.K_e,
            "error_bound_lsb": e.error_bound_lsb}


def _schedule_entry(d: Design) -> dict[str, Any]:
    """The temperature table as the C has it (every set, both edges) and its index."""
    sch = d.schedule
    return {"on": sch.on, "min_c": sch.min_dc / 10.0, "max_c": sch.max_dc / 10.0,
            "step_c": sch.step_dc / 10.0, "entries": sch.count,
            "design_temp_c": d.design.temp_c, "design_set": d.design_set,
            "index": {"unit": "0.1 degC", "recip": sch.recip, "shift": sch.shift},
            "sets": [{"temp_c": k.temp_c, "nu_m2_s": k.nu,
                      **{name: _edge_entry(e) for name, e in zip(COMPENSATED_EDGES, k.edges)}}
                     for k in d.sets]}


def render_plc(d: Design) -> dict[str, str]:
    """The controller for a PLC: ehss_ctrl.st (Structured Text) and ehss_ctrl.xml (the same
    POUs as PLCopen XML), from the same design as the C; each POU's statements are rendered
    once and printed into both."""
    env = environment()
    pous = pou_list(d)
    v = st_view(d)
    bodies = {p.name: env.get_template(p.body).render(v=v).rstrip("\n") for p in pous}
    banner = banner_lines(d.generator_version, d.config_sha256)
    return {name: env.get_template(f"{name}.j2").render(
                v=v, banner=banner, pous=pous, bodies=bodies, xml_sections=SECTIONS,
                version=d.generator_version, config_id=f"0x{d.config_sha256[:8]}")
            for name in PLC_FILES}


def render(d: Design, can: dict[str, Any] | None = None) -> dict[str, str]:
    """The controller's files: ehss_ctrl.h, ehss_ctrl.c, manifest.json, and for a PLC
    ehss_ctrl.st and ehss_ctrl.xml."""
    env = environment()
    v = view(d)
    banner = banner_lines(d.generator_version, d.config_sha256)
    files = {name: env.get_template(f"{name}.j2").render(v=v, banner=banner)
             for name in CONTROLLER_FILES}
    files.update(render_plc(d))
    files["manifest.json"] = json.dumps(manifest(d, can), indent=2, sort_keys=True) + "\n"
    return files
