"""The Structured Text view model: the program organisation units (POUs) of ehss_ctrl.st and
ehss_ctrl.xml (IEC 61131-3), worked out from the same :class:`~ehss.codegen.design.Design` as
the C, so that a constant cannot differ between the two.

The ST does the C's integer arithmetic in the IEC types: the interface in INT (Q15), UINT
(pressure counts), DINT (position counts), the compensator's and the loop's products and sums
in LINT. IEC defines shifts on bit strings only, so each right shift of the C is written as a
division by the power of two (on a value that is not negative, so the truncating division is
the floor the shift means) and each left shift as the product; masks are MOD. Every quantity
is declared with its format and proven range (the same proof as the C's, manifest.json
``proof``), and :func:`pou_list` refuses a design in which one of them would not fit its
declared type, naming it.

Each POU is data: its name, kind, doc lines, variable sections (each variable with its type,
initial value and comment) and the template of its statements; ehss_ctrl.st.j2 prints them as
text, ehss_ctrl.xml.j2 as PLCopen TC6 XML. A new input, constant or term of a block is a new
:class:`StVar` in its section and a few lines in its body template.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from typing import Any

from ehss.config import key
from ehss.config.errors import DesignError
from .design import K_KEYS, SEED_FIRST, Design, seed_rel_error
from .golden import (FAULT_NONE, FAULT_P1_IMPLAUSIBLE, FAULT_POSITION_RANGE,
                     FAULT_PRESSURE_RANGE, FLAG_COMP_SAT, FLAG_DP_CLAMPED, FLAG_FAULT,
                     FLAG_P1_HIGH, FLAG_P_SAT)
from .iec import ELEMENTARY, fits, literal, value_range
from .loop_design import R_BITS
from .qformat import Q15_ONE

# The ST file's POUs, in the order they are printed (each used only after it is declared).
ISQRT = "EHSS_ISQRT"
COMP_INDEX = "EHSS_COMP_INDEX"
COMPENSATE = "EHSS_COMPENSATE"
P1_BOUND = "EHSS_P1_BOUND"     # only where the P_1 check can fire
LOOP = "EHSS_LOOP"

# The POUs' variable sections: the ST keyword and the PLCopen XML element (and whether the
# variables are constants there).
SECTIONS = {"VAR_INPUT": ("inputVars", False), "VAR_OUTPUT": ("outputVars", False),
            "VAR": ("localVars", False), "VAR CONSTANT": ("localVars", True)}

POW2_LAST = 32      # EHSS_POW2[0..32]: the square root's variable shifts are 0..32
WIDTH = 100         # the ST file's lines, comments wrapped to it


def _comment(text: str, indent: str) -> list[str]:
    """``text`` as (* ... *) lines of at most WIDTH characters."""
    lines = textwrap.wrap(text, WIDTH - len(indent) - 6)
    if len(lines) == 1:
        return [f"{indent}(* {lines[0]} *)"]
    return ([f"{indent}(* {lines[0]}"] + [f"{indent}   {x}" for x in lines[1:-1]]
            + [f"{indent}   {lines[-1]} *)"])


@dataclass(frozen=True)
class StVar:
    """One declared variable: elementary (or an FB instance when ``type`` is a POU), or an
    ARRAY[lo..hi] OF ``type`` when ``values`` are given."""

    name: str
    type: str
    doc: str
    init: str = ""                # initial value, an ST literal ("": the type's default)
    values: tuple[str, ...] = ()  # an array's elements, from index 0
    per_row: int = 6
    row_notes: tuple[str, ...] = ()   # a comment after each row of the array

    def __post_init__(self) -> None:
        if any("(*" in t or "*)" in t for t in (self.doc, *self.row_notes)):
            raise ValueError(f"{self.name}: a comment may not open or close a comment")

    @property
    def is_array(self) -> bool:
        return bool(self.values)

    @property
    def is_instance(self) -> bool:
        return self.type not in ELEMENTARY

    @property
    def upper(self) -> int:
        return len(self.values) - 1

    @property
    def decl_type(self) -> str:
        return f"ARRAY[0..{self.upper}] OF {self.type}" if self.values else self.type

    def decl_lines(self, indent: str = "    ") -> list[str]:
        """The declaration as ST lines: its comment after it when the line fits, else above."""
        init = f" := {self.init}" if self.init else ""
        if self.is_array:
            return (_comment(self.doc, indent)
                    + [f"{indent}{self.name} : {self.decl_type} := ["]
                    + [f"{indent}    {r}" for r in self.rows] + [f"{indent}];"])
        one = f"{indent}{self.name} : {self.decl_type}{init};  (* {self.doc} *)"
        if len(one) <= WIDTH:
            return [one]
        return _comment(self.doc, indent) + [f"{indent}{self.name} : {self.decl_type}{init};"]

    @property
    def rows(self) -> list[str]:
        """The array's initialiser rows (every row but the last ends in a comma)."""
        n = self.per_row
        chunks = [", ".join(self.values[i:i + n]) for i in range(0, len(self.values), n)]
        rows = [c + ("," if i < len(chunks) - 1 else "") for i, c in enumerate(chunks)]
        if self.row_notes:
            rows = [f"{r:<{max(len(x) for x in rows)}}  (* {note} *)"
                    for r, note in zip(rows, self.row_notes)]
        return rows


@dataclass(frozen=True)
class StPou:
    """A FUNCTION or FUNCTION_BLOCK of the ST file."""

    name: str
    kind: str                          # "FUNCTION" or "FUNCTION_BLOCK"
    doc: tuple[str, ...]               # its comment's paragraphs (those starting with a space
    #                                    are kept as they are, the others wrapped)
    sections: tuple[tuple[str, tuple[StVar, ...]], ...]
    body: str                          # the template of its statements
    return_type: str = ""              # a FUNCTION's

    def __post_init__(self) -> None:
        if any("(*" in t or "*)" in t for t in self.doc):
            raise ValueError(f"{self.name}: a comment may not open or close a comment")

    @property
    def xml_type(self) -> str:
        return {"FUNCTION": "function", "FUNCTION_BLOCK": "functionBlock"}[self.kind]

    @property
    def doc_lines(self) -> list[str]:
        out: list[str] = []
        for para in self.doc:
            out += [para] if para.startswith(" ") else textwrap.wrap(para, WIDTH - 3)
        return out

    def variables(self) -> list[tuple[str, StVar]]:
        return [(s, v) for s, vs in self.sections for v in vs]


@dataclass(frozen=True)
class Quantity:
    """A quantity of the ST's arithmetic, its declared type and its proven range."""

    name: str
    type: str
    lo: int
    hi: int
    key: str          # the config key that sets its size (the one to change if it does not fit)


def _hex(v: int) -> str:
    return literal(v, hex_digits=8 if v >= (1 << 16) else 4)


def _range(lo: int, hi: int) -> str:
    return f"{lo}..{hi}"


# The config attribute that sets each of the loop step's quantities (its rows in Design's
# loop_intermediates, the C's proof): the one to change if it does not fit.
LOOP_KEYS = {"|e|": "sensors.position.max_counts", "|e|*KQ_Q+h": "sensors.position.max_counts",
             "v_p": "controller.u_limit", "|dr|": "sensors.position.max_counts",
             "|dr|*FF_Q+h": "controller.feedforward", "v_f": "controller.u_limit",
             "sum": "controller.u_limit", "R_Q*ps+h": "cylinder.rod",
             "bound": "cylinder.max_external_force_n"}


def quantities(d: Design) -> list[Quantity]:
    """Every quantity of the compensator and the loop that the ST forms in LINT, with its
    range over the inputs and every constant set (the C's proof: the compensator's and the
    loop step's; the ST forms each product of a rounding without the half added, so within
    that range)."""
    comp_key = {"kp_q*A": K_KEYS["kp"], "P": K_KEYS["kp"], "k2_q*A": K_KEYS["k2"],
                "k0_q*D": K_KEYS["k0"]}
    out = [Quantity(r.name, "LINT", r.lo, r.hi,
                    key(comp_key.get(r.name, K_KEYS["k3"]))) for r in d.intermediates]
    out += [Quantity(r.name, "LINT", r.lo, r.hi, key(LOOP_KEYS[r.name]))
            for r in d.loop_intermediates]
    return out


def check_widths(d: Design) -> list[Quantity]:
    """:func:`quantities`, each checked against its declared IEC type: a design with one
    that does not fit is refused naming the quantity and the config key that sets it."""
    qs = quantities(d)
    for q in qs:
        if not fits(q.type, q.lo, q.hi):
            lo, hi = value_range(q.type)
            raise DesignError(q.key, f"the Structured Text's {q.name} would reach "
                              f"{q.lo}..{q.hi}, outside {q.type} ({lo}..{hi}), the widest "
                              "signed IEC 61131-3 integer; allowed: configs whose products "
                              "fit 63 bits")
    return qs


def _fmt(d: Design, name: str) -> str:
    """A proof row's format, LSB and range, as a comment."""
    r = next(r for r in d.intermediates if r.name == name)
    fmt = r.fmt or "integer"
    lsb = f", LSB {r.lsb}" if r.lsb else ""
    return f"{fmt}{lsb}, {_range(r.lo, r.hi)}: {r.doc}"


def _isqrt(d: Design) -> StPou:
    y = next(r for r in d.intermediates if r.name == "Y")
    hi_nonzero = y.lo >= (1 << 32)
    seeds = tuple(_hex(s) for s in d.seeds)
    local = [
        StVar("hi", "LINT", f"y / 2^32 (y >> 32), 0..{(y.hi >> 32)}"
              + (f", >= 1: y >= {y.lo} (the proof)" if hi_nonzero else "")),
        StVar("lo", "LINT", "y MOD 2^32 (the low word), 0..2^32 - 1"),
        StVar("h", "LINT", "the word whose leading zeros are counted, below 2^32"),
        StVar("k", "LINT", "the even normalising shift: (y 2^k) in [2^62, 2^64), 2..62"),
        StVar("x", "LINT", "UQ0.32 of X = the top 32 bits of y 2^k, in [2^30, 2^32)"),
        StVar("seed", "LINT", "the seed line of X's interval, (T 2^16) + S"),
        StVar("slope", "LINT", "S, the line's fall per step of f, 0..65535"),
        StVar("rinv", "LINT", "r = 1/sqrt(X), UQ2.30, at most 2^31"),
        StVar("rinv2", "LINT", "r^2 / 2^32, UQ4.28, below 2^30 (1 + 2^-25)"),
        StVar("newton", "LINT", "3 - X r^2, UQ4.28, in (2^29, 3 2^28]"),
        StVar("root", "LINT", f"sqrt(X), UQ2.30, at most 2^30 (1 + {d.isqrt_rel_error:.3g})"),
    ]
    consts = [
        StVar("EHSS_RSQRT_SEED", "LINT",
              f"1/sqrt seeds, one line per interval X in [(16 + i)/64, (17 + i)/64): "
              f"(T << 16) | S, T the start in UQ2.14, S the fall per step of f in UQ2.30; "
              f"r0 = (T 2^16) - S f is UQ2.30 with f = (x / 2^10) MOD 2^16; relative error "
              f"of the seeds <= {seed_rel_error(d.seeds):.3g} (checked by the generator)",
              values=seeds),
        StVar("EHSS_POW2", "LINT", f"2^i for i = 0..{POW2_LAST}: the variable shifts",
              values=tuple(str(1 << i) for i in range(POW2_LAST + 1)), per_row=4),
    ]
    doc = (
        f"sqrt(y) for {'2^32 <= y < 2^62' if hi_nonzero else '0 < y < 2^62'}: the C's "
        "ehss_isqrt_u64, step by step. Normalise by an even shift k (the leading zeros, "
        "counted by comparisons), seed 1/sqrt from a table of lines, one Newton step "
        "r' = r (3 - X r^2) / 2, multiply back. Fixed cost: no loop, and no division but by "
        "powers of two.",
        "Scaling and overflow: every product is of two values below 2^32 (rinv^2 < 2^62, "
        "x rinv2 < 2^62, rinv newton < 2^61, x rinv < 2^63), so LINT holds it; every "
        "division is of a value that is not negative by a power of two, the floor that the "
        f"C's right shift is. The result is sqrt(y) within a relative {d.isqrt_rel_error:.3g} "
        "(and the final floor).",
    )
    return StPou(ISQRT, "FUNCTION", doc, (
        ("VAR_INPUT", (StVar("y", "LINT", _fmt(d, "Y")),)),
        ("VAR", tuple(local)),
        ("VAR CONSTANT", tuple(consts)),
    ), "_st_isqrt.j2", return_type="LINT")


def _comp_index(d: Design) -> StPou:
    sch = d.schedule
    consts: tuple[StVar, ...] = ()
    local: tuple[StVar, ...] = ()
    doc: tuple[str, ...]
    if sch.on:
        consts = (
            StVar("EHSS_OIL_TEMP_MIN_DC", "DINT", "the table's first temperature, 0.1 degC",
                  init=str(sch.min_dc)),
            StVar("EHSS_OIL_TEMP_MAX_DC", "DINT", "the table's last temperature, 0.1 degC",
                  init=str(sch.max_dc)),
            StVar("EHSS_OIL_TEMP_HALF_STEP", "DINT", "half the table's step, 0.1 degC",
                  init=str(sch.step_dc // 2)),
            StVar("EHSS_OIL_TEMP_RECIP", "DINT",
                  f"2^{sch.shift} / step, rounded up: (off + half) RECIP / 2^{sch.shift} = "
                  f"(off + half) / {sch.step_dc} for every off of the range (checked by the "
                  "generator)", init=str(sch.recip)),
            StVar("EHSS_OIL_TEMP_DIV", "DINT", f"2^{sch.shift}", init=str(1 << sch.shift)),
        )
        local = (StVar("t", "DINT", "the temperature clamped to "
                                          f"{sch.min_dc}..{sch.max_dc}, 0.1 degC"),)
        doc = (
            f"The entry of the constant sets nearest to the oil temperature oil_temp_dc "
            f"(0.1 degC), clamped to {sch.min_dc / 10:g}..{sch.max_dc / 10:g} degC: the C's "
            f"ehss_comp_index, 0..{sch.count - 1} (a tie takes the warmer entry).",
            "Scaling and overflow: (t - MIN + half) RECIP <= "
            f"{(sch.max_dc - sch.min_dc + sch.step_dc // 2) * sch.recip} < 2^31.",
        )
    else:
        doc = ("No oil-temperature schedule in this config: one constant set, the design's, "
               "whatever the temperature (the C's ehss_comp_index).",)
    consts = (StVar("EHSS_COMP_DESIGN", "INT", f"the fixed design's set "
                    f"({d.design.temp_c:g} degC)", init=str(d.design_set)),) + consts
    return StPou(COMP_INDEX, "FUNCTION", doc, (
        ("VAR_INPUT", (StVar("oil_temp_dc", "INT", "oil temperature, LSB 0.1 degC, "
                             "-32768..32767"),)),
        ("VAR", local),
        ("VAR CONSTANT", consts),
    ), "_st_comp_index.j2", return_type="INT")


def _set_table(d: Design, q: str, what: str) -> StVar:
    values = tuple(_hex(getattr(e, q)) for k in d.sets for e in k.edges)
    notes = tuple(f"set {i}: {k.temp_c:g} degC"
                  + (", the design's, off the table" if i >= d.schedule.count else "")
                  for i, k in enumerate(d.sets))
    lo = min(getattr(e, q) for k in d.sets for e in k.edges)
    hi = max(getattr(e, q) for k in d.sets for e in k.edges)
    return StVar(f"EHSS_{q.upper()}", "LINT",
                 f"{what}; entry 2 i + j: set i, edge j (0 P->A, 1 A->T); {lo}..{hi}",
                 values=values, per_row=2, row_notes=notes)


def _compensate(d: Design) -> StPou:
    F = d.frac
    k2_shift_name = {"ad": "K3_SHIFT", "d": "K0_SHIFT", "": "K2_SHIFT"}[d.w_pair]
    consts = [
        StVar("EHSS_COMP_DESIGN", "INT", f"the fixed design's set ({d.design.temp_c:g} degC)",
              init=str(d.design_set)),
        StVar("EHSS_D_MIN", "DINT", f"the drop's lower clamp, counts: ceil(delta_min Dn), "
              f"Dn = {d.dn_counts:.6g}", init=str(d.d_min)),
        StVar("EHSS_D_CAP", "DINT", "the drop's upper clamp, counts (the sensor's full scale)",
              init=str(d.d_cap)),
        StVar("EHSS_F_SCALE", "LINT", f"2^F, F = {F}: fraction bits of P and S",
              init=str(1 << F)),
        StVar("EHSS_KP_DIV", "LINT", f"2^KP_SHIFT, KP_SHIFT = {d.kp_shift}",
              init=str(1 << d.kp_shift)),
    ]
    if not d.w_pair:
        consts.append(StVar("EHSS_K2_DIV", "LINT", f"2^K2_SHIFT, K2_SHIFT = {d.k2_shift}",
                            init=str(1 << d.k2_shift)))
    consts += [
        StVar("EHSS_K0_DIV", "LINT", f"2^K0_SHIFT, K0_SHIFT = {d.k0_shift}",
              init=str(1 << d.k0_shift)),
        StVar("EHSS_K3_Q", "LINT", f"Dn/2 2^(2F + K3_SHIFT) = "
              f"{d.dn_counts / 2.0 * 2.0 ** (2 * F + d.k3_shift):.12g}", init=str(d.k3_q)),
        StVar("EHSS_K3_DIV", "LINT", f"2^K3_SHIFT, K3_SHIFT = {d.k3_shift}",
              init=str(1 << d.k3_shift)),
        _set_table(d, "kp_q", "kP 2^(F + KP_SHIFT)"),
        _set_table(d, "k2_q", f"kP^2 2^(2F + {k2_shift_name})"),
        _set_table(d, "k0_q", "kP 2 mu N 2^(2F + K0_SHIFT)"),
        StVar("EHSS_FLAG_COMP_SAT", "BYTE", "flags: the output is at its limit, +-32767",
              init=literal(FLAG_COMP_SAT, 2)),
        StVar("EHSS_FLAG_DP_CLAMPED", "BYTE", "flags: the drop was below D_MIN (or "
              "inverted) and was clamped", init=literal(FLAG_DP_CLAMPED, 2)),
    ]
    inputs = (
        StVar("u_q15", "INT", "demanded opening, Q15, LSB 1/32767 of full opening, "
              "-32768..32767 (-32768 reads as -32767)"),
        StVar("p1", "UINT", f"rodless-chamber pressure, counts, LSB {d.pressure_lsb_pa:g} Pa, "
              f"0..{d.p_max_counts}"),
        StVar("ps", "UINT", f"supply pressure, counts, 0..{d.p_max_counts}"),
        StVar("pr", "UINT", f"tank pressure, counts, 0..{d.p_max_counts}"),
        StVar("use_oil_temp", "BOOL", "FALSE: the design's constant set (the C's "
              "ehss_compensate); TRUE: the set for oil_temp_dc (ehss_compensate_with("
              "ehss_comp_for_temp(oil_temp_dc)))", init="FALSE"),
        StVar("oil_temp_dc", "INT", "oil temperature, LSB 0.1 degC (used with use_oil_temp)",
              init=str(d.design_temp_dc)),
    )
    outputs = (
        StVar("u_cmd_q15", "INT", "commanded opening, Q15, -32767..32767"),
        StVar("flags", "BYTE", "EHSS_FLAG_COMP_SAT, EHSS_FLAG_DP_CLAMPED"),
        StVar("dp_counts", "UINT", f"drop across the active edge, counts, clamped to "
              f"{d.d_min}..{d.d_cap}"),
        StVar("comp_set", "INT", f"the constant set used, 0..{len(d.sets) - 1}"),
    )
    local = (
        StVar("u", "DINT", "u_q15, -32768..32767"),
        StVar("j", "INT", f"the active edge's entry in the tables, 0..{2 * len(d.sets) - 1}"),
        StVar("raw", "DINT", "the drop across the active edge, not yet clamped, "
              "-65535..65535"),
        StVar("u_abs", "DINT", "|u| in Q15, 0..32767"),
        StVar("dp", "DINT", f"D, the drop clamped to {d.d_min}..{d.d_cap}"),
        StVar("a64", "LINT", "A, " + _fmt(d, "A")),
        StVar("d64", "LINT", "D, " + _fmt(d, "D")),
        StVar("p64", "LINT", "P, " + _fmt(d, "P")),
        StVar("ad64", "LINT", "A D, " + _fmt(d, "A*D")),
        StVar("w64", "LINT", "W, " + _fmt(d, "W")),
        StVar("y64", "LINT", "Y, " + _fmt(d, "Y")),
        StVar("s64", "LINT", "S, " + _fmt(d, "S")),
        StVar("den64", "LINT", "den, " + _fmt(d, "den")),
        StVar("m64", "LINT", "M, " + _fmt(d, "M")),
        StVar("mag", "LINT", "|u'| in Q15, 0..32767: (P + S + den/2) / den, or 32767 "
              "(saturated: P + S >= M)"),
    )
    w_term = {"ad": "((k2_q A + K3_Q (A D)) >> K3_SHIFT) + ((k0_q D) >> K0_SHIFT)",
              "d": "((k2_q A + k0_q D) >> K0_SHIFT) + ((K3_Q (A D)) >> K3_SHIFT)",
              "": "((k2_q A) >> K2_SHIFT) + ((k0_q D) >> K0_SHIFT) + ((K3_Q (A D)) >> "
                  "K3_SHIFT)"}[d.w_pair]
    doc = (
        "Laminar-flow compensator: the C's ehss_compensate (use_oil_temp FALSE) and "
        "ehss_compensate_with the set of ehss_comp_for_temp(oil_temp_dc) (TRUE), bit for "
        "bit. In integers, division last (docs/math.md):",
        "    U = (P + sqrt(Y)) / D,  P = kP A,  Y = A W,",
        "    W = kP^2 A + (kP 2 mu N) D + (Dn/2) (A D),",
        f"A = |u| in Q15 (a64), D the active drop in counts (d64), Dn = {d.dn_counts:.6g} "
        "counts, kP = Dn / lambda of the active edge (P->A for u >= 0, A->T for u < 0) at the "
        f"set's temperature. P and S carry F = {F} fraction bits, W and Y 2F:",
        f"    W = {w_term}",
        "with each >> k written / 2^k.",
        "Scaling and overflow: each quantity's range is proven over the inputs and every "
        "set (manifest.json, \"proof\"; the comments below): all fit LINT, and none that is "
        "divided is negative, so each division by 2^k is the C's floor. The last division "
        f"rounds to nearest (+ den/2) and is by den >= {d.d_min << F}; P + S >= M = "
        f"32767 den saturates. The result is within {d.error_bound_lsb:.4g} LSB of the exact "
        "u'' (0.5 is correct rounding).",
    )
    return StPou(COMPENSATE, "FUNCTION_BLOCK", doc, (
        ("VAR_INPUT", inputs), ("VAR_OUTPUT", outputs), ("VAR", local),
        ("VAR CONSTANT", tuple(consts)),
    ), "_st_compensate.j2")


def _p1_bound(d: Design) -> StPou:
    pl = d.plausibility
    bound = next(r for r in d.loop_intermediates if r.name == "bound")
    rps = next(r for r in d.loop_intermediates if r.name == "R_Q*ps+h")
    consts = (
        StVar("EHSS_P1_F_COUNTS", "LINT", f"F1 = ceil(F / (A_a lsb)) counts (held at "
              f"p_max + 1), F = {pl.force_n:.6g} N on the rod"
              + ("" if pl.force_declared else " (P_S times the bore area)"),
              init=str(pl.f_counts)),
        StVar("EHSS_P1_R_Q", "LINT", f"R_Q = ceil(A_b / A_a 2^{R_BITS}), A_b / A_a = "
              f"{pl.area_b_m2 / pl.area_a_m2:.6g}", init=str(pl.r_q)),
        StVar("EHSS_P1_R_DIV", "LINT", f"2^{R_BITS}", init=str(1 << R_BITS)),
        StVar("EHSS_P1_TOL_COUNTS", "LINT", f"TOL = 1 + ceil(margin / lsb), margin = "
              f"{pl.margin_pa:g} Pa (controller.p1_margin_pa), counts",
              init=str(pl.tol_counts)),
    )
    local = (
        StVar("r", "LINT", f"ceil(r ps) <= (R_Q ps + 16#FFFF) / 2^{R_BITS}, the sum "
              f"{_range(rps.lo, rps.hi)}"),
        StVar("b", "LINT", "max(ps, F1 + ceil(r ps)), counts"),
    )
    doc = (
        "The highest p1 the cylinder's force balance allows at the measured supply ps, with "
        "the readings' rounding and the margin: max(ps, F1 + ceil(r ps)) + TOL counts, the "
        "C's ehss_p1_bound (docs/math.md, \"Plausibility of P_1 from the force balance\"; "
        f"r = A_b / A_a <= R_Q / 2^{R_BITS}).",
        f"Scaling and overflow: R_Q <= 2^{R_BITS}, so R_Q ps + 16#FFFF <= 2^32 - 1 for every "
        f"UINT ps, not negative, so the division is the C's shift; the result is "
        f"{_range(bound.lo, bound.hi)}, in LINT.",
    )
    return StPou(P1_BOUND, "FUNCTION", doc, (
        ("VAR_INPUT", (StVar("ps", "UINT", "supply pressure, counts, 0..65535"),)),
        ("VAR", local),
        ("VAR CONSTANT", consts),
    ), "_st_p1_bound.j2", return_type="LINT")


def _loop(d: Design) -> StPou:
    x_bits = d.x_bits
    pl, ff = d.plausibility, d.feedforward
    lim = d.u_limit_q15
    inputs = [
        StVar("ref_counts", "DINT", f"position reference, counts, LSB {d.position_lsb_m:g} m, "
              f"0..{d.x_max_counts}"),
        StVar("pos_counts", "DINT", f"measured position, counts, 0..{d.x_max_counts}"),
        StVar("p1", "UINT", f"rodless-chamber pressure, counts, LSB {d.pressure_lsb_pa:g} Pa, "
              f"0..{d.p_max_counts}"),
        StVar("ps", "UINT", f"supply pressure, counts, 0..{d.p_max_counts}"),
        StVar("pr", "UINT", f"tank pressure, counts, 0..{d.p_max_counts}"),
        StVar("compensator_on", "BOOL", "TRUE: the compensator after the P loop; FALSE: "
              "the P loop only (may change between calls)",
              init="TRUE" if d.compensator_default else "FALSE"),
        StVar("set_oil_temp", "BOOL", "TRUE: from this call on, the constant set for "
              "oil_temp_dc (the C's ehss_loop_set_oil_temp)", init="FALSE"),
        StVar("oil_temp_dc", "INT", "oil temperature, LSB 0.1 degC (read when set_oil_temp)",
              init=str(d.design_temp_dc)),
    ]
    outputs = [
        StVar("u_cmd_q15", "INT", "commanded opening, Q15, -32767..32767 (0 on a fault)"),
        StVar("u_demand_q15", "INT", f"P-loop output{' with the feedforward' if ff.on else ''}"
              f", Q15, -{lim}..{lim}"),
    ]
    if ff.on:
        outputs.append(StVar("u_ff_q15", "INT", f"the feedforward's part of u_demand_q15, "
                             f"Q15, -{lim}..{lim} (0 in the first call and after a fault)"))
    outputs += [
        StVar("flags", "BYTE", "EHSS_FLAG_* of this call"),
        StVar("fault", "USINT", "EHSS_FAULT_* of this call (0: none)"),
        StVar("dp_counts", "UINT", f"drop across the active edge, counts, clamped to "
              f"{d.d_min}..{d.d_cap} (0 with the compensator off or a fault)"),
        StVar("comp_set", "INT", f"the constant set in use, 0..{len(d.sets) - 1}: the "
              "design's until set_oil_temp", init=str(d.design_set)),
        StVar("steps", "UDINT", "calls since the start (wraps at 2^32, as the C's)"),
    ]
    local = [
        StVar("comp", COMPENSATE, "the compensator"),
        StVar("oil_temp_held", "INT", "the last oil_temp_dc given with set_oil_temp"),
        StVar("oil_temp_valid", "BOOL", "set_oil_temp was given at least once",
              init="FALSE"),
    ]
    if pl.can_fire:
        local += [
            StVar("p1_high_steps", "UINT", f"calls in a row with p1 above its bound, "
                  f"0..{pl.periods}"),
            StVar("high", "BOOL", "p1 is above its bound in this call (no range fault)",
                  init="FALSE"),
        ]
    if ff.on:
        local += [
            StVar("ref_valid", "BOOL", "ref_prev is the reference of the last call, which "
                  "had no fault", init="FALSE"),
            StVar("ref_prev", "DINT", f"that reference, counts, 0..{d.x_max_counts}"),
        ]
    local += [
        StVar("e", "LINT", f"ref - pos, counts, -{d.x_max_counts}..{d.x_max_counts} "
              f"(< 2^{x_bits})"),
        StVar("mag", "LINT", f"|e|, 0..{d.x_max_counts}"),
        StVar("v", "LINT", f"|P term| = round(|e| KQ_Q / 2^KQ_SHIFT), Q15, held at "
              f"0..{2 * lim}"),
        StVar("sum", "LINT", f"P term{' + u_ff' if ff.on else ''}, Q15, "
              f"-{(3 if ff.on else 2) * lim}..{(3 if ff.on else 2) * lim}, then saturated to "
              f"-{lim}..{lim}"),
    ]
    if ff.on:
        local += [
            StVar("dr", "LINT", f"ref - ref_prev, counts, -{d.x_max_counts}..{d.x_max_counts}"),
            StVar("dmag", "LINT", f"|dr|, 0..{d.x_max_counts}"),
        ]
        if ff.q_ext != ff.q_ret:
            local.append(StVar("ffq", "LINT", "the direction's FF_Q: EHSS_FF_Q_RET for "
                               "dr < 0, else EHSS_FF_Q_EXT"))
        local.append(StVar("f", "LINT", f"|u_ff| = round(|dr| FF_Q / 2^FF_SHIFT), Q15, held "
                           f"at 0..{lim}"))
    consts = [
        StVar("EHSS_KQ_Q", "LINT", f"K_p x_lsb 32767 2^KQ_SHIFT: {d.kq:.6g} Q15 LSB per "
              f"position count (K_p = {d.K_p:g} 1/m)", init=str(d.kq_q)),
        StVar("EHSS_KQ_HALF", "LINT", f"2^(KQ_SHIFT - 1), KQ_SHIFT = {d.kq_shift}",
              init=str(1 << (d.kq_shift - 1))),
        StVar("EHSS_U_LIMIT", "LINT", f"the P loop's output limit, Q15 "
              f"({100.0 * lim / Q15_ONE:.4g} % of full opening)", init=str(lim)),
        StVar("EHSS_P_HOLD", "LINT", "|P term| is held at 2 U_LIMIT before the sum"
              + (": |u_ff| <= U_LIMIT, so the sum saturates alike" if ff.on else ""),
              init=str(2 * lim)),
    ]
    if ff.on:
        held = ", each held at U_LIMIT" if max(ff.gain_ext, ff.gain_ret) > lim else ""
        gains = (f"G = A_a x_lsb N / (K_e x_vmax T) Q15 LSB per count of reference change in "
                 f"one period: {ff.gain_ext:.6g} extending (dr > 0, P->A's K_e), "
                 f"{ff.gain_ret:.6g} retracting (dr < 0, A->T's){held}")
        if ff.q_ext == ff.q_ret:
            consts.append(StVar("EHSS_FF_Q", "LINT", f"G 2^FF_SHIFT, {gains} (the two edges' "
                                "K_e are equal: one constant)", init=str(ff.q_ext)))
        else:
            consts += [StVar("EHSS_FF_Q_EXT", "LINT", f"G 2^FF_SHIFT extending; {gains}",
                             init=str(ff.q_ext)),
                       StVar("EHSS_FF_Q_RET", "LINT", "G 2^FF_SHIFT retracting",
                             init=str(ff.q_ret))]
        consts.append(StVar("EHSS_FF_HALF", "LINT", f"2^(FF_SHIFT - 1), FF_SHIFT = {ff.shift}",
                            init=str(1 << (ff.shift - 1))))
    consts.append(StVar("EHSS_POSITION_MAX_COUNTS", "DINT", "position sensor's full scale, "
                        "counts", init=str(d.x_max_counts)))
    if d.p_max_counts < 65535:
        consts.append(StVar("EHSS_PRESSURE_MAX_COUNTS", "UINT", "pressure sensor's full "
                            "scale, counts", init=str(d.p_max_counts)))
    if pl.can_fire:
        consts.append(StVar("EHSS_P1_PERIODS", "UINT", f"calls in a row above the bound "
                            f"before the fault (controller.p1_implausible_periods): "
                            f"{pl.reaction_time_s:g} s", init=str(pl.periods)))
    consts += [
        StVar("EHSS_FLAG_P_SAT", "BYTE", "flags: the P loop's output hit u_limit",
              init=literal(FLAG_P_SAT, 2)),
        StVar("EHSS_FLAG_FAULT", "BYTE", "flags: a sensor fault, the command is 0",
              init=literal(FLAG_FAULT, 2)),
    ]
    if pl.can_fire:
        consts.append(StVar("EHSS_FLAG_P1_HIGH", "BYTE", "flags: p1 above its bound, fewer "
                            "than EHSS_P1_PERIODS calls so far", init=literal(FLAG_P1_HIGH, 2)))
    consts += [
        StVar("EHSS_FAULT_NONE", "USINT", "fault: none", init=str(FAULT_NONE)),
        StVar("EHSS_FAULT_PRESSURE_RANGE", "USINT", "fault: p1, ps or pr above full scale",
              init=str(FAULT_PRESSURE_RANGE)),
        StVar("EHSS_FAULT_POSITION_RANGE", "USINT", "fault: ref or pos outside "
              "0..EHSS_POSITION_MAX_COUNTS", init=str(FAULT_POSITION_RANGE)),
    ]
    if pl.can_fire:
        consts.append(StVar("EHSS_FAULT_P1_IMPLAUSIBLE", "USINT", "fault: p1 above "
                            "EHSS_P1_BOUND(ps) EHSS_P1_PERIODS calls in a row",
                            init=str(FAULT_P1_IMPLAUSIBLE)))
    if pl.can_fire:
        check = (f"p1 above EHSS_P1_BOUND(ps), the force balance's bound, in "
                 f"{pl.periods} calls in a row is the fault P1_IMPLAUSIBLE; the calls before "
                 "run normally, flagged EHSS_FLAG_P1_HIGH.")
    else:
        check = (f"The force balance's bound on p1 is at or above the sensor's full scale "
                 f"({d.p_max_counts} counts) even at ps = 0: p1 can never exceed it, so this "
                 "block has no such check, as the C has none.")
    ff_doc = (" + u_ff), u_ff = G (ref - the previous call's ref) per direction (0 in the "
              "first call and after a fault)" if ff.on else ")")
    doc = (
        "Position loop: the C's ehss_loop_t with ehss_loop_init (the instance's initial "
        "values), ehss_loop_set_oil_temp (set_oil_temp) and ehss_loop_step (one call), bit "
        f"for bit: u = sat(K_p (ref - pos){ff_doc} in Q15, then the compensator. A sensor "
        f"out of range is a fault: the command is 0, fault says which. {check}",
        f"Scaling and overflow: ref and pos are checked to 0..{d.x_max_counts} first, so "
        f"|e| < 2^{x_bits} and |e| KQ_Q <= {d.x_max_counts * d.kq_q} fits LINT; the "
        "rounding (+ 2^(KQ_SHIFT - 1), then >> KQ_SHIFT in the C) is written "
        "(|e| KQ_Q / 2^(KQ_SHIFT - 1) + 1) / 2, the same floor without forming the sum; "
        f"the P term is held at 2 U_LIMIT = {2 * lim}."
        + (f" The feedforward likewise: |dr| <= {d.x_max_counts}, |dr| FF_Q <= "
           f"{d.x_max_counts * max(ff.q_ext, ff.q_ret)}, held at U_LIMIT; the sum is within "
           f"+-{3 * lim}, so saturating it gives sat(P + u_ff) exactly." if ff.on else "")
        + f" The demand saturates to +-{lim} before it is narrowed to INT. The ranges: "
        "manifest.json, loop.proof.",
    )
    return StPou(LOOP, "FUNCTION_BLOCK", doc, (
        ("VAR_INPUT", tuple(inputs)), ("VAR_OUTPUT", tuple(outputs)), ("VAR", tuple(local)),
        ("VAR CONSTANT", tuple(consts)),
    ), "_st_loop.j2")


def pou_list(d: Design) -> tuple[StPou, ...]:
    """The POUs of the ST file, in order, for a design whose quantities fit their types."""
    check_widths(d)
    bound = (_p1_bound(d),) if d.plausibility.can_fire else ()
    return (_isqrt(d), _comp_index(d), _compensate(d), *bound, _loop(d))


def st_view(d: Design) -> dict[str, Any]:
    """What the ST bodies print beyond the POUs' declarations."""
    y = next(r for r in d.intermediates if r.name == "Y")
    return dict(
        y_hi_nonzero=y.lo >= (1 << 32), w_pair=d.w_pair, sched_on=d.schedule.on,
        check_p_range=d.p_max_counts < 65535, seed_first=SEED_FIRST,
        seed_div=literal(1 << 26, 8), name=d.name,
        p_max=d.p_max_counts, x_max=d.x_max_counts, p1_check=d.plausibility.can_fire,
        ff=d.feedforward.on, ff_one_q=d.feedforward.q_ext == d.feedforward.q_ret,
    )
