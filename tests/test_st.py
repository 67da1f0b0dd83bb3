"""The Structured Text (ehss_ctrl.st) and its PLCopen XML (ehss_ctrl.xml): blark parses the ST,
the ST evaluator runs it bit for bit equal to the golden model and the C on 10^5 random
vectors and the edge table per block, the XML reads back as the same POUs; and the evaluator
itself: IEC's integer semantics, errors instead of wrapped values, the subset refused beyond."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from ehss import config
from ehss.codegen import design, golden, st_verify
from ehss.codegen.generate import generate
from ehss.codegen.st_compile import StSubsetError, compile_source
from ehss.codegen.st_runtime import StRuntimeError
from ehss.codegen.st_parse import StSyntaxError, parse
from ehss.codegen.st_view import check_widths
from ehss.config.errors import DesignError

from .conftest import CONFIGS, EXAMPLES, host_for
from .per_edge_and_schedule_configs import write_config

N_VECTORS = 100_000


def _files(cfg: config.Config) -> dict[str, str]:
    return generate(cfg)


# --------------------------------------------------------------------------------------------
# the generated files


def test_generate_writes_the_st_and_the_xml_every_time(any_cfg: config.Config) -> None:
    files = _files(any_cfg)
    st, xml = files["ehss_ctrl.st"], files["ehss_ctrl.xml"]
    sha = config.config_sha256(any_cfg)
    assert sha in st[:300] and "Do not edit" in st[:300] and sha in xml[:400]
    for name in ("EHSS_COMPENSATE", "EHSS_LOOP"):
        assert f"FUNCTION_BLOCK {name}\n" in st and f'<pou name="{name}"' in xml
    # IEC shifts are for bit strings: none appears; no vendor library call either
    assert not re.search(r"\b(SHL|SHR|ROL|ROR)\b", st)
    # the constants are the design's (one view model for the C and the ST)
    d = design.design(any_cfg)
    assert f"EHSS_K3_Q : LINT := {d.k3_q};" in st and f"#define EHSS_K3_Q {d.k3_q}u" in \
        files["ehss_ctrl.c"]
    for s in d.seeds:
        assert f"16#{s:08X}" in st and f"0x{s:08X}u" in files["ehss_ctrl.c"]


def test_every_declaration_has_its_comment(any_cfg: config.Config) -> None:
    """Format and range: a comment on each declaration's line or on the lines above it."""
    lines = _files(any_cfg)["ehss_ctrl.st"].splitlines()
    for i, line in enumerate(lines):
        if re.match(r"^\s+\w+ : [A-Z_]+", line) and not line.strip().startswith("(*"):
            assert "(*" in line or lines[i - 1].rstrip().endswith("*)"), line


def test_a_width_no_iec_type_has_is_refused_naming_the_quantity(
        bench_cfg: config.Config) -> None:
    d = design.design(bench_cfg)
    rows = tuple(dataclasses.replace(r, hi=1 << 63) if r.name == "pair" else r
                 for r in d.intermediates)
    wide = dataclasses.replace(d, intermediates=rows)
    with pytest.raises(DesignError) as e:
        check_widths(wide)
    assert "pair" in str(e.value) and "LINT" in str(e.value)
    assert e.value.key == "sensors.pressure.lsb_pa"
    with pytest.raises(DesignError):
        generate(bench_cfg, wide)
    assert all(q.hi < (1 << 63) for q in check_widths(d))


# --------------------------------------------------------------------------------------------
# blark: the syntax gate


def test_the_st_parses_with_blark(any_cfg: config.Config) -> None:
    """blark itself, not the cache (the parse is kept for the tests below)."""
    tree = parse(_files(any_cfg)["ehss_ctrl.st"], reuse=False)
    assert design.design(any_cfg).plausibility.can_fire    # so the P_1 bound is a function
    assert [type(i).__name__ for i in tree.items] == ["Function", "Function", "FunctionBlock",
                                                       "Function", "FunctionBlock"]


def test_a_broken_st_file_fails_the_syntax_gate(bench_cfg: config.Config) -> None:
    st = _files(bench_cfg)["ehss_ctrl.st"]
    broken = st.replace("k := 0;\n", "k := 0\n", 1)    # a missing semicolon, early on
    line = broken[:broken.index("k := 0\n")].count("\n") + 2
    with pytest.raises(StSyntaxError) as e:
        parse(broken[:broken.index("END_FUNCTION\n") + 13], cache=False)
    assert f"line {line}" in str(e.value)


# --------------------------------------------------------------------------------------------
# the ST is the C


def _check(d: design.Design, cfg: config.Config, n: int) -> st_verify.StReport:
    files = _files(cfg)
    return st_verify.run(d, files["ehss_ctrl.st"], files["ehss_ctrl.xml"], host_for(cfg), n=n)


def test_st_equals_golden_and_c_bit_for_bit(any_cfg: config.Config) -> None:
    d = design.design(any_cfg)
    r = _check(d, any_cfg, N_VECTORS)
    assert r.ok, r.table()
    done = {(c.block, c.against): c.n for c in r.checks}
    for block in ("EHSS_COMPENSATE", "EHSS_LOOP"):
        for against in ("golden", "C"):
            assert done[(block, against)] >= N_VECTORS, (block, against)
    assert done[("EHSS_COMPENSATE", "golden")] == N_VECTORS + len(st_verify.edge_table(d))
    _assert_loop_vectors_cover(d, N_VECTORS)
    # the operations per call, counted from the ST (the cost docs/plc.md gives)
    ops = {o.block: o for o in r.ops}
    assert 0 < ops["EHSS_COMPENSATE"].min < ops["EHSS_COMPENSATE"].max
    assert ops["EHSS_LOOP"].max > ops["EHSS_COMPENSATE"].max   # the loop calls it


def _assert_loop_vectors_cover(d: design.Design, n: int) -> dict[str, np.ndarray]:
    """The loop's vectors (those of st_verify.run) reach every fault and every flag the
    design has, so the comparison covered them; returns the golden model's outputs."""
    g = st_verify.golden_loop(d, st_verify.loop_vectors(d, 1000, n // 1000, 20261225))
    faults = {golden.FAULT_NONE, golden.FAULT_POSITION_RANGE}
    flags = [golden.FLAG_P_SAT, golden.FLAG_COMP_SAT, golden.FLAG_DP_CLAMPED,
             golden.FLAG_FAULT]
    if d.p_max_counts < 65535:
        faults.add(golden.FAULT_PRESSURE_RANGE)
    if d.plausibility.can_fire:
        faults.add(golden.FAULT_P1_IMPLAUSIBLE)
        flags.append(golden.FLAG_P1_HIGH)
    assert set(np.unique(g["fault"])) == faults
    for f in flags:
        assert np.any(g["flags"] & f), f
    return g


def _variant(cfg: config.Config, **keys: object) -> config.Config:
    """cfg with some keys changed ("section.key" written as section__key)."""
    doc = config.to_dict(cfg)
    for k, v in keys.items():
        sec, name = k.split("__")
        doc[sec][name] = v
    return config.from_dict(doc)


@pytest.fixture(scope="module", params=["bench", "axis-edges"])
def ff_cfg(request: pytest.FixtureRequest, bench_cfg: config.Config) -> config.Config:
    """The velocity feedforward on: the bench (both edges one K_e, one constant) and the
    16 MPa axis with an A->T edge of its own C_dt (a constant per direction)."""
    base = bench_cfg
    if request.param == "axis-edges":
        base = _variant(config.load(EXAMPLES / "axis-16mpa.toml"), valve__at={"c_dt": 0.55})
    return _variant(base, controller__feedforward=True)


def test_the_feedforward_st_equals_golden_and_c(ff_cfg: config.Config) -> None:
    """u = sat(P term + u_ff) with the reference of the last good call remembered: every
    output, u_ff_q15 included, equals the golden model's and the C's."""
    d = design.design(ff_cfg)
    st = _files(ff_cfg)["ehss_ctrl.st"]
    assert d.feedforward.on and "u_ff_q15 : INT" in st
    one = d.feedforward.q_ext == d.feedforward.q_ret
    assert ("EHSS_FF_Q : LINT" in st) == one and ("EHSS_FF_Q_RET : LINT" in st) == (not one)
    r = _check(d, ff_cfg, 20_000)
    assert r.ok, r.table()
    assert any(c.block == "EHSS_LOOP" and c.against == "C" for c in r.checks)
    g = _assert_loop_vectors_cover(d, 20_000)
    # the feedforward in both directions, held at u_limit and not
    lim = d.u_limit_q15
    assert np.any(g["u_ff"] > 0) and np.any(g["u_ff"] < 0)
    assert np.any(np.abs(g["u_ff"]) == lim) and np.any((g["u_ff"] != 0) & (np.abs(g["u_ff"]) < lim))


def test_a_loop_whose_p1_check_cannot_fire_has_none(bench_cfg: config.Config) -> None:
    """At most 20 kN on the rod: the bound is above full scale even at ps = 0, so the ST, as
    the C, has no P_1 check (no EHSS_P1_BOUND) and never reports P1_IMPLAUSIBLE."""
    cfg = _variant(bench_cfg, cylinder__max_external_force_n=20e3)
    d = design.design(cfg)
    assert not d.plausibility.can_fire
    st = _files(cfg)["ehss_ctrl.st"]
    assert "EHSS_P1_BOUND" not in st and "EHSS_FAULT_P1_IMPLAUSIBLE" not in st
    r = _check(d, cfg, 20_000)
    assert r.ok, r.table()
    _assert_loop_vectors_cover(d, 20_000)


def test_a_wrong_persistence_count_in_the_st_is_found(bench_cfg: config.Config) -> None:
    """The loop's comparison can fail: the ST faulting one call early differs from the
    golden model."""
    d = design.design(bench_cfg)
    st = _files(bench_cfg)["ehss_ctrl.st"]
    n = d.plausibility.periods
    line = f"EHSS_P1_PERIODS : UINT := {n};"
    assert line in st
    tree = parse(st.replace(line, f"EHSS_P1_PERIODS : UINT := {n - 1};"), cache=False)
    checks, _ops = st_verify.check_loop(d, tree, None, 200, 50, 7)
    assert checks[0].mismatches > 0 and "fault=" in checks[0].first


@pytest.fixture(scope="module")
def small_schedule_cfg(tmp_path_factory: pytest.TempPathFactory) -> config.Config:
    """Both edges different, a Walther oil and the schedule over 20..60 degC every 5 degC (9
    sets), the design's temperature (42.5 degC) between two entries: its own, tenth set."""
    tmp = tmp_path_factory.mktemp("cfg")
    write_config(tmp, "sched", scheduled=True, per_edge=True)
    text = (tmp / "sched.toml").read_text()
    text = text.replace("oil_temp_max_c = 60.0", "oil_temp_max_c = 60.0\noil_temp_step_c = 5.0")
    text = re.sub(r"(?m)^\[oil\]$", "[oil]\ntemperature_c = 42.5", text, count=1)
    path = tmp / "sched5.toml"
    path.write_text(text)
    return config.load(path)


def test_scheduled_st_equals_golden_and_c(small_schedule_cfg: config.Config) -> None:
    """The table of sets in ST, chosen by the oil temperature: the compensator at
    temperatures across and beyond the table, the loop with the temperature set mid-run."""
    d = design.design(small_schedule_cfg)
    assert d.schedule.count == 9 and d.design_set == 9 and len(d.sets) == 10
    r = _check(d, small_schedule_cfg, 40_000)
    assert r.ok, r.table()
    temps = [c.vectors for c in r.checks if c.block == "EHSS_COMPENSATE" and c.against == "C"]
    assert len(temps) == 1 + len(st_verify.schedule_temperatures(d)) >= 8


@pytest.fixture(scope="module")
def coarse_cfg(tmp_path_factory: pytest.TempPathFactory) -> config.Config:
    """The bench with 1 kPa pressure counts, a 0.5 % delta_min and a 2 mm port: the design
    pairs kP^2 A with the D term (w_pair "d") and the radicand can be below 2^32 (the root's
    general normalisation): the forms the example configs do not take."""
    text = re.sub(r"(?m)^lsb_pa = 200\.0", "lsb_pa = 1000.0",
                  Path(CONFIGS["bench"]).read_text(), count=1)
    text = re.sub(r"(?m)^delta_min = 0\.02", "delta_min = 0.005", text, count=1)
    text = re.sub(r"(?m)^w_m = 9\.23e-3", "w_m = 2e-3", text, count=1)
    path = tmp_path_factory.mktemp("cfg") / "coarse.toml"
    path.write_text(text)
    return config.load(path)


def test_the_other_forms_of_the_arithmetic_equal_golden_and_c(coarse_cfg: config.Config) -> None:
    d = design.design(coarse_cfg)
    y = next(r for r in d.intermediates if r.name == "Y")
    assert d.w_pair == "d" and y.lo < (1 << 32)
    r = _check(d, coarse_cfg, 20_000)
    assert r.ok, r.table()


def test_the_unpaired_w_form_equals_golden(bench_cfg: config.Config) -> None:
    """W's three terms each floored on their own (w_pair ""), as the C's template also has it:
    the bench's constants with kP^2 A given K3_SHIFT as its own shift."""
    from ehss.codegen.render import render_plc

    d = design.design(bench_cfg)
    d3 = dataclasses.replace(d, w_pair="", k2_shift=d.k3_shift)
    st = render_plc(d3)["ehss_ctrl.st"]
    assert "(EHSS_K2_Q[j] * a64) / EHSS_K2_DIV" in st
    checks, _ops = st_verify.check_compensator(d3, parse(st), None, 20_000, 5)
    assert checks and all(c.ok for c in checks), checks


def test_a_wrong_constant_in_the_st_is_found(bench_cfg: config.Config) -> None:
    """The comparison can fail: the ST with K3_Q 0.1 % too large differs from the golden."""
    from blark import transform as tf

    d = design.design(bench_cfg)
    tree = parse(_files(bench_cfg)["ehss_ctrl.st"])
    comp = next(i for i in tree.items if str(i.name) == "EHSS_COMPENSATE")
    for block in comp.declarations:
        for item in block.items:
            if isinstance(item, tf.VariableOneInitDeclaration) and \
                    str(item.variables[0].variable.name) == "EHSS_K3_Q":
                value = item.init.value
                k3 = int(value.value)
                item.init.value = dataclasses.replace(value, value=str(k3 + k3 // 1000))
    checks, _ops = st_verify.check_compensator(d, tree, None, 20_000, 3)
    assert checks[0].mismatches > 0 and checks[0].first.startswith("at u_q15=")


def test_the_xml_is_read_back_and_compared(bench_cfg: config.Config) -> None:
    files = _files(bench_cfg)
    st, xml = files["ehss_ctrl.st"], files["ehss_ctrl.xml"]
    prog = compile_source(parse(st), 1)
    assert st_verify.check_xml(xml, st, prog) == ""
    seed = re.search(r'<simpleValue value="(16#7FFA03D2)"/>', xml)
    assert seed is not None
    bad = {
        "initial value": xml.replace(seed.group(0), '<simpleValue value="16#7FFA03D3"/>'),
        "statements": xml.replace("k := k + 16;", "k := k + 15;", 1),
        "not the ST's": xml.replace('<variable name="slope">', '<variable name="slopes">', 1),
        "not PLCopen": xml.replace("<contentHeader", "<contentHeadr", 1).replace(
            "</contentHeader>", "</contentHeadr>", 1),
    }
    for what, text in bad.items():
        assert what in st_verify.check_xml(text, st, prog), what


# --------------------------------------------------------------------------------------------
# the evaluator: IEC integer semantics, errors, the subset


def _fb(body: str, decls: str = "", lanes: int = 4) -> object:
    src = f"""FUNCTION_BLOCK T
VAR_INPUT
    x : LINT;
    i : INT;
END_VAR
VAR_OUTPUT
    y : LINT;
    n : INT;
END_VAR
{decls}
{body}
END_FUNCTION_BLOCK
"""
    return compile_source(parse(src, "t.st"), lanes).instance("T")


def test_division_truncates_toward_zero_and_mod_takes_the_dividends_sign() -> None:
    inst = _fb("y := x / 4;\nn := i MOD 3;")
    out = inst.call(x=np.array([-7, 7, -8, 0]), i=np.array([-7, 7, -6, 2]))  # type: ignore
    assert out["y"].tolist() == [-1, 1, -2, 0]
    assert out["n"].tolist() == [-1, 1, 0, 2]


@pytest.mark.parametrize("body,x,i,what", [
    ("y := x * 16#100000000;", 1 << 31, 0, "LINT * LINT: overflow"),
    ("y := x + 1;", (1 << 63) - 1, 0, "LINT + LINT: overflow"),
    ("n := i + 1;", 0, 32767, "result outside INT"),
    ("n := LINT_TO_INT(x);", 40000, 0, "LINT_TO_INT of a value outside INT"),
    ("y := 1 / x;", 0, 0, "division by zero"),
    ("n := -i;", 0, -32768, "overflow"),
])
def test_overflow_is_an_error_never_a_wrapped_value(body: str, x: int, i: int,
                                                    what: str) -> None:
    inst = _fb(body)
    with pytest.raises(StRuntimeError) as e:
        inst.call(x=np.array([1, x, 1, 1]), i=np.array([1, i, 1, 1]))  # type: ignore
    assert what in str(e.value) and e.value.lane == 1 and "line " in str(e.value)


def test_an_index_out_of_bounds_is_an_error() -> None:
    inst = _fb("y := TBL[i];", "VAR CONSTANT\n    TBL : ARRAY[0..2] OF LINT := [5, 6, 7];\n"
               "END_VAR")
    assert inst.call(x=0, i=np.array([0, 1, 2, 1]))["y"].tolist() == [5, 6, 7, 6]  # type: ignore
    with pytest.raises(StRuntimeError, match="out of bounds"):
        inst.call(x=0, i=np.array([0, 3, 0, 0]))  # type: ignore


def test_each_lane_takes_its_own_branch_and_counts_its_operations() -> None:
    """A division by zero on a lane that does not take the branch is not an error; a lane
    that takes it executes (and counts) more."""
    inst = _fb("IF x <> 0 THEN\n    y := 100 / x;\nELSE\n    y := -1;\nEND_IF;")
    out = inst.call(x=np.array([0, 5, -3, 0]), i=0)  # type: ignore
    assert out["y"].tolist() == [-1, 20, -33, -1]
    # the condition (1 comparison + the test); then 1 division + 1 store, or 1 store
    assert inst.program.ops.tolist() == [3, 4, 4, 3]  # type: ignore


@pytest.mark.parametrize("body,decls,what", [
    ("y := SHR(x, 2);", "", "SHR"),
    ("y := i;", "", "INT where LINT is expected"),
    ("y := x + i;", "", "operands of types LINT and INT"),
    ("x := 1;", "", "assignment to VAR_INPUT"),
    ("FOR n := 1 TO 3 DO\n    y := y + 1;\nEND_FOR;", "", "ForStatement"),
    ("y := 1.5;", "", "Real"),
    ("y := 0;", "VAR\n    Y2 : LINT;\n    y2 : LINT;\nEND_VAR", "declared twice"),
    ("y := q;", "", "q is not declared"),
    ("n := 70000;", "", "does not fit INT"),
])
def test_constructs_outside_the_subset_are_refused(body: str, decls: str, what: str) -> None:
    with pytest.raises(StSubsetError) as e:
        _fb(body, decls)
    assert what in str(e.value)


def test_an_fb_keeps_its_state_between_calls_and_inputs_not_given_keep_their_value() -> None:
    inst = _fb("y := y + x;\nn := i;")
    inst.call(x=np.array([1, 2, 3, 4]), i=7)  # type: ignore
    out = inst.call(x=np.array([10, 10, 10, 10]))  # type: ignore
    assert out["y"].tolist() == [11, 12, 13, 14] and out["n"].tolist() == [7, 7, 7, 7]


def test_the_syntax_gate_message_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(StSyntaxError) as e:
        parse("FUNCTION F : INT\nF := ;\nEND_FUNCTION\n", "f.st", cache=False)
    assert "\n" not in str(e.value) and "f.st" in str(e.value) and "line 2" in str(e.value)


def test_verify_st_without_the_plc_tools_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """blark and plcopen are the optional `plc` extra: without them the check says what to
    install instead of failing on an import."""
    import importlib.util

    from ehss.codegen import st_parse
    from ehss.config.errors import EhssError

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "blark" else real(name, *a))
    with pytest.raises(EhssError, match=r"needs blark.*ehss\[plc\]"):
        st_parse.require_tools()
