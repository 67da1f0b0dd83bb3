"""The compiler of ehss's ST evaluator: blark's parse tree of the ST subset that ehss generates,
checked against that subset and turned into closures once.

:func:`compile_source` turns the POUs of a parsed file (:func:`ehss.codegen.st_parse.parse`)
into a :class:`ehss.codegen.st_runtime.Program`, whose closures run on many lanes at once with
IEC integer semantics (:mod:`ehss.codegen.st_runtime`).

The subset, and IEC 61131-3's rules for it (everything else is refused when compiling, with
:class:`StSubsetError` naming the construct and its line, so that the generator cannot drift out
of the subset):

* POUs: FUNCTION (the result assigned to its name) and FUNCTION_BLOCK; sections VAR_INPUT,
  VAR_OUTPUT, VAR and VAR CONSTANT, variables of the types BOOL, BYTE, USINT, UINT, UDINT,
  INT, DINT, LINT, instances of the file's FUNCTION_BLOCKs, and constant one-dimensional
  ARRAY[0..n] of an integer type; initial values are literals (a minus sign allowed).
  Names are case-insensitive, as in IEC; a name declared twice in a POU is refused.
* Statements: assignment to a variable (not to an input or a constant), IF/ELSIF/ELSE, and
  the call of an FB instance with named inputs. No loops, CASE, RETURN, pointers.
* Expressions: integer literals (decimal, 16#, typed T#), TRUE/FALSE, variables, constant
  array elements, an instance's output (inst.out), calls of the file's FUNCTIONs and of the
  conversions <A>_TO_<B> between the integer types; + - * / MOD, comparisons, unary -, and
  AND OR XOR NOT on BOOL or BYTE.
* Types are strict: both operands of an operator, an assigned value and its variable, an
  argument and its parameter have one type (an untyped literal takes the other side's type
  and must fit it); no implicit conversion.

The operations a lane counts (:attr:`ehss.codegen.st_runtime.Program.ops`): one per operator,
conversion, array read, assignment, input passed, call and condition tested.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .iec import ELEMENTARY, INTEGER_RANGES, value_range
from .st_runtime import (Body, CompiledPou, Fn, Frame, Mask, Program, StError, VarDecl,
                         add_checked, assign, call_block, call_function, convert_checked,
                         div_checked, mod_checked, mul_checked, neg_checked, read_element,
                         run_if, sub_checked)

ANY_INT = "ANY_INT"          # an untyped integer literal, typed by what it meets


class StSubsetError(StError):
    """A construct the evaluator does not accept (the generator must not emit it)."""


@dataclass
class Val:
    """A compiled expression: its closure, its IEC type, its value when known when compiling
    (literals and constants) and the operations it executes."""

    fn: Fn
    type: str
    ops: int
    const: int | None = None
    line: int = 0


def _line(node: Any) -> int:
    meta = getattr(node, "meta", None)
    return int(getattr(meta, "line", 0) or 0)


def _where(pou: str, node: Any) -> str:
    return f"{pou}, line {_line(node)}"


class _Compiler:
    """Compiles one POU's body against the program's POUs."""

    def __init__(self, program: Program, pou: CompiledPou) -> None:
        self.program = program
        self.pou = pou

    # ---------------------------------------------------------------- helpers
    def refuse(self, what: str, node: Any) -> StSubsetError:
        return StSubsetError(f"{_where(self.pou.name, node)}: {what} is outside the subset "
                             "of ehss's ST evaluator")

    def coerce(self, v: Val, t: str, node: Any) -> Val:
        """``v`` as type ``t``: an untyped literal is typed (it must fit), else equal types."""
        if v.type == t:
            return v
        if v.type == ANY_INT and t in INTEGER_RANGES or v.type == ANY_INT and t == "BYTE":
            lo, hi = value_range(t)
            assert v.const is not None
            if not lo <= v.const <= hi:
                raise StSubsetError(f"{_where(self.pou.name, node)}: the literal {v.const} "
                                    f"does not fit {t} ({lo}..{hi})")
            return Val(v.fn, t, v.ops, v.const, v.line)
        raise StSubsetError(f"{_where(self.pou.name, node)}: {v.type} where {t} is "
                            "expected (IEC has no implicit conversion: use <A>_TO_<B>)")

    def unify(self, a: Val, b: Val, node: Any) -> tuple[Val, Val, str]:
        if a.type == ANY_INT and b.type == ANY_INT:
            raise self.refuse("an operation on two untyped literals", node)
        if a.type == ANY_INT:
            a = self.coerce(a, b.type, node)
        if b.type == ANY_INT:
            b = self.coerce(b, a.type, node)
        if a.type != b.type:
            raise StSubsetError(f"{_where(self.pou.name, node)}: operands of types {a.type} "
                                f"and {b.type} (IEC has no implicit conversion)")
        return a, b, a.type

    def decl(self, name: str, node: Any) -> VarDecl:
        d = self.pou.decls.get(name.upper())
        if d is None:
            raise StSubsetError(f"{_where(self.pou.name, node)}: {name} is not declared")
        return d

    # ------------------------------------------------------------ expressions
    def expr(self, node: Any) -> Val:
        from blark import transform as tf

        line = _line(node)
        if isinstance(node, tf.ParenthesizedExpression):
            return self.expr(node.expr)
        if isinstance(node, tf.Boolean):
            b = str(node.value).upper() == "TRUE"
            return Val(lambda f, m: b, "BOOL", 0, int(b), line)
        if isinstance(node, tf.BitString) and not isinstance(node, tf.Integer):
            return self.literal(int(str(node.value).replace("_", ""), node.base),
                                node.type_name, node)
        if isinstance(node, tf.Integer):
            return self.literal(int(str(node.value).replace("_", ""), node.base),
                                node.type_name, node)
        if isinstance(node, tf.SimpleVariable):
            return self.variable(str(node.name), node)
        if isinstance(node, tf.MultiElementVariable):
            return self.element(node)
        if isinstance(node, tf.UnaryOperation):
            return self.unary(str(node.op).upper(), self.expr(node.expr), node)
        if isinstance(node, tf.BinaryOperation):
            return self.binary(str(node.op).upper(), node)
        if isinstance(node, tf.FunctionCall):
            return self.call(node)
        raise self.refuse(f"the expression {type(node).__name__} ({node})", node)

    def literal(self, value: int, type_name: Any, node: Any) -> Val:
        line = _line(node)
        v = Val(lambda f, m: value, ANY_INT, 0, value, line)
        if type_name is None:
            return v
        t = str(type_name).upper()
        if t not in INTEGER_RANGES and t != "BYTE":
            raise self.refuse(f"a literal of type {t}", node)
        return self.coerce(v, t, node)

    def variable(self, name: str, node: Any) -> Val:
        key = name.upper()
        line = _line(node)
        if self.pou.kind == "FUNCTION" and key == self.pou.name.upper():
            raise self.refuse("reading a function's result", node)
        d = self.decl(name, node)
        if d.type in self.program.pous:
            raise self.refuse(f"the instance {name} as a value", node)
        if d.table is not None:
            raise self.refuse(f"the array {name} as a value", node)
        if d.section == "VAR CONSTANT":
            c = d.init
            return Val(lambda f, m: c, d.type, 0, int(c), line)
        return Val(lambda f, m: f.vars[key], d.type, 0, None, line)

    def element(self, node: Any) -> Val:
        from blark import transform as tf

        name = str(node.name.name)
        key = name.upper()
        line = _line(node)
        if len(node.elements) != 1:
            raise self.refuse(f"the access {node}", node)
        el = node.elements[0]
        d = self.decl(name, node)
        if isinstance(el, tf.SubscriptList):
            if d.table is None or len(el.subscripts) != 1:
                raise self.refuse(f"the subscript {node} (only constant one-dimensional "
                                  "arrays)", node)
            idx = self.expr(el.subscripts[0])
            if idx.type not in INTEGER_RANGES and idx.type != ANY_INT:
                raise StSubsetError(f"{_where(self.pou.name, node)}: an index of type "
                                    f"{idx.type}")
            table = d.table
            what = (f"{_where(self.pou.name, node)}: {name}[...] out of bounds "
                    f"0..{len(table) - 1}")
            ifn = idx.fn
            return Val(lambda f, m: read_element(table, ifn(f, m), m, what), d.type,
                       idx.ops + 1, None, line)
        if isinstance(el, tf.FieldSelector):
            if d.type not in self.program.pous:
                raise self.refuse(f"the field {node} of a non-instance", node)
            fb = self.program.pous[d.type]
            fkey = str(el.field.name).upper()
            fd = fb.decls.get(fkey)
            if fd is None or fd.section != "VAR_OUTPUT":
                raise self.refuse(f"{node}: only an instance's outputs are read", node)
            return Val(lambda f, m: f.vars[key].vars[fkey], fd.type, 0, None, line)
        raise self.refuse(f"the access {node}", node)

    def unary(self, op: str, v: Val, node: Any) -> Val:
        line = _line(node)
        if op == "-":
            if v.type == ANY_INT:
                assert v.const is not None
                c = -v.const
                return Val(lambda f, m: c, ANY_INT, 0, c, line)
            if v.type not in ("INT", "DINT", "LINT"):
                raise StSubsetError(f"{_where(self.pou.name, node)}: unary minus on "
                                    f"{v.type} (signed integers only)")
            fn, t = v.fn, v.type
            what = f"{_where(self.pou.name, node)}: -{t}"
            return Val(lambda f, m: neg_checked(fn(f, m), t, m, what), t, v.ops + 1, None,
                       line)
        if op == "NOT":
            fn = v.fn
            if v.type == "BOOL":
                return Val(lambda f, m: np.logical_not(fn(f, m)), "BOOL", v.ops + 1, None,
                           line)
            if v.type == "BYTE":
                return Val(lambda f, m: 255 - np.asarray(fn(f, m)), "BYTE", v.ops + 1, None,
                           line)
            raise StSubsetError(f"{_where(self.pou.name, node)}: NOT on {v.type}")
        raise self.refuse(f"the unary operator {op}", node)

    def binary(self, op: str, node: Any) -> Val:
        a, b = self.expr(node.left), self.expr(node.right)
        line = _line(node)
        a, b, t = self.unify(a, b, node)
        fa, fb = a.fn, b.fn
        ops = a.ops + b.ops + 1
        what = f"{_where(self.pou.name, node)}: {t} {op} {t}"
        if op in ("AND", "OR", "XOR"):
            f2: Callable[[Any, Any], Any]
            if t == "BOOL":
                f2 = {"AND": np.logical_and, "OR": np.logical_or, "XOR": np.logical_xor}[op]
            elif t == "BYTE":
                f2 = {"AND": np.bitwise_and, "OR": np.bitwise_or, "XOR": np.bitwise_xor}[op]
            else:
                raise StSubsetError(f"{what}: {op} is for BOOL and bit strings")
            return Val(lambda f, m: f2(fa(f, m), fb(f, m)), t, ops, None, line)
        if op in ("=", "<>", "<", ">", "<=", ">="):
            if t not in INTEGER_RANGES and op not in ("=", "<>"):
                raise StSubsetError(f"{what}: ordering on {t}")
            cmp = {"=": np.equal, "<>": np.not_equal, "<": np.less, ">": np.greater,
                   "<=": np.less_equal, ">=": np.greater_equal}[op]
            return Val(lambda f, m: cmp(fa(f, m), fb(f, m)), "BOOL", ops, None, line)
        if t not in INTEGER_RANGES:
            raise StSubsetError(f"{what}: arithmetic on {t}")
        arith = {"+": add_checked, "-": sub_checked, "*": mul_checked, "/": div_checked,
                 "MOD": mod_checked}.get(op)
        if arith is None:
            raise self.refuse(f"the operator {op}", node)
        return Val(lambda f, m: arith(fa(f, m), fb(f, m), t, m, what), t, ops, None, line)

    def args(self, params: list[Any], node: Any) -> list[tuple[str | None, Val]]:
        from blark import transform as tf

        out: list[tuple[str | None, Val]] = []
        for p in params:
            if not isinstance(p, tf.InputParameterAssignment) or p.value is None:
                raise self.refuse(f"the parameter {p}", node)
            out.append((None if p.name is None else str(p.name.name).upper(),
                        self.expr(p.value)))
        named = {k is None for k, _ in out}
        if len(named) > 1:
            raise self.refuse("a call mixing positional and named arguments", node)
        return out

    def call(self, node: Any) -> Val:
        from blark import transform as tf

        if not isinstance(node.name, tf.SimpleVariable) or node.dereferenced:
            raise self.refuse(f"the call {node}", node)
        fname = str(node.name.name).upper()
        line = _line(node)
        args = self.args(node.parameters, node)
        if "_TO_" in fname:
            src, dst = fname.split("_TO_", 1)
            ok = {*INTEGER_RANGES, "BYTE"}
            if src not in ok or dst not in ok or len(args) != 1 or args[0][0] is not None:
                raise self.refuse(f"the conversion {fname}", node)
            v = self.coerce(args[0][1], src, node)
            fn = v.fn
            what = f"{_where(self.pou.name, node)}: {fname}"
            return Val(lambda f, m: convert_checked(fn(f, m), dst, m, what), dst, v.ops + 1,
                       None, line)
        callee = self.program.pous.get(fname)
        if callee is None or callee.kind != "FUNCTION":
            raise self.refuse(f"the call of {fname} (not a FUNCTION of this file)", node)
        if args and args[0][0] is None:
            if len(args) != len(callee.inputs):
                raise StSubsetError(f"{_where(self.pou.name, node)}: {fname} takes "
                                    f"{len(callee.inputs)} inputs")
            named = list(zip(callee.inputs, (v for _, v in args)))
        else:
            named = [(k, v) for k, v in args if k is not None]
        binds = self.bind(callee, named, node)
        ops = 1 + sum(v.ops + 1 for _k, v in binds)
        fns = [(k, v.fn) for k, v in binds]
        return Val(lambda f, m: call_function(callee, fns, f, m), callee.return_type, ops,
                   None, line)

    def bind(self, callee: CompiledPou, named: list[tuple[str, Val]],
             node: Any) -> list[tuple[str, Val]]:
        out = []
        seen = set()
        for k, v in named:
            d = callee.decls.get(k)
            if d is None or d.section != "VAR_INPUT" or k in seen:
                raise StSubsetError(f"{_where(self.pou.name, node)}: {k} is not an input of "
                                    f"{callee.name} (or is given twice)")
            seen.add(k)
            out.append((k, self.coerce(v, d.type, node)))
        return out

    # ------------------------------------------------------------- statements
    def block(self, stmts: Any) -> Body:
        if stmts is None:
            return lambda f, m: None
        fns = [self.statement(s) for s in stmts.statements]

        def run(f: Frame, m: Mask) -> None:
            for fn in fns:
                fn(f, m)
        return run

    def statement(self, node: Any) -> Body:
        from blark import transform as tf

        if isinstance(node, tf.AssignmentStatement):
            return self.assignment(node)
        if isinstance(node, tf.IfStatement):
            return self.if_statement(node)
        if isinstance(node, tf.FunctionCallStatement):
            return self.fb_call(node)
        raise self.refuse(f"the statement {type(node).__name__}", node)

    def assignment(self, node: Any) -> Body:
        from blark import transform as tf

        if len(node.variables) != 1 or not isinstance(node.variables[0], tf.SimpleVariable):
            raise self.refuse(f"the assignment {node}", node)
        key = str(node.variables[0].name).upper()
        if self.pou.kind == "FUNCTION" and key == self.pou.name.upper():
            t = self.pou.return_type
        else:
            d = self.decl(key, node)
            if d.section in ("VAR CONSTANT", "VAR_INPUT") or d.type in self.program.pous \
                    or d.table is not None:
                raise self.refuse(f"an assignment to {d.section} {d.name}", node)
            t = d.type
        v = self.coerce(self.expr(node.expression), t, node)
        fn, ops = v.fn, v.ops + 1
        return lambda f, m: assign(f, key, fn, ops, m)

    def if_statement(self, node: Any) -> Body:
        branches = [(node.if_expression, node.statements)]
        branches += [(e.if_expression, e.statements) for e in node.else_ifs]
        conds = []
        for c, s in branches:
            v = self.expr(c)
            if v.type != "BOOL":
                raise StSubsetError(f"{_where(self.pou.name, c)}: a condition of type "
                                    f"{v.type}")
            conds.append((v.fn, v.ops + 1, self.block(s)))
        other = self.block(node.else_clause.statements if node.else_clause else None)
        return lambda f, m: run_if(f, m, conds, other)

    def fb_call(self, node: Any) -> Body:
        from blark import transform as tf

        if not isinstance(node.name, tf.SimpleVariable):
            raise self.refuse(f"the call {node}", node)
        key = str(node.name.name).upper()
        d = self.decl(key, node)
        fb = self.program.pous.get(d.type)
        if fb is None or fb.kind != "FUNCTION_BLOCK":
            raise self.refuse(f"the call statement {node} (an FB instance's call only)", node)
        args = self.args(node.parameters, node)
        if any(k is None for k, _ in args):
            raise self.refuse("an FB call with positional inputs", node)
        binds = self.bind(fb, [(k, v) for k, v in args if k is not None], node)
        ops = 1 + sum(v.ops + 1 for _k, v in binds)
        fns = [(k, v.fn) for k, v in binds]
        return lambda f, m: call_block(fb, key, fns, ops, f, m)


def _type_name(spec: Any, pou: str, node: Any) -> str:
    from blark import transform as tf

    if isinstance(spec, tf.IndirectSimpleSpecification) and spec.indirection is None \
            and spec.init_parameters is None:
        spec = spec.type
    if isinstance(spec, tf.SimpleSpecification) and isinstance(spec.type, str):
        return str(spec.type).upper()
    if isinstance(spec, tf.DataType) and spec.indirection is None:
        return str(spec.type_name).upper()
    raise StSubsetError(f"{_where(pou, node)}: the type {spec} is outside the subset")


def _const_int(node: Any, pou: str) -> int | bool:
    """An initial value: a literal, TRUE/FALSE, or a literal with a minus sign."""
    from blark import transform as tf

    if isinstance(node, tf.Boolean):
        return str(node.value).upper() == "TRUE"
    if isinstance(node, tf.Integer) or isinstance(node, tf.BitString):
        if node.type_name is not None:
            raise StSubsetError(f"{_where(pou, node)}: a typed literal as an initial value")
        return int(str(node.value).replace("_", ""), node.base)
    if isinstance(node, tf.UnaryOperation) and str(node.op) == "-":
        v = _const_int(node.expr, pou)
        if isinstance(v, bool):
            raise StSubsetError(f"{_where(pou, node)}: -{node.expr}")
        return -v
    raise StSubsetError(f"{_where(pou, node)}: the initial value {node} (a literal only)")


_SECTIONS = {"InputDeclarations": "VAR_INPUT", "OutputDeclarations": "VAR_OUTPUT",
             "VariableDeclarations": "VAR", "FunctionVariableDeclarations": "VAR"}


def _declarations(pou_node: Any, name: str, kind: str, fb_names: set[str]
                  ) -> dict[str, VarDecl]:
    from blark import transform as tf

    decls: dict[str, VarDecl] = {}
    for block in pou_node.declarations:
        section = _SECTIONS.get(type(block).__name__)
        if section is None:
            raise StSubsetError(f"{_where(name, block)}: the section {block.block_header} is "
                                "outside the subset")
        attrs = block.attrs
        if attrs is not None:
            if section != "VAR" or str(attrs).strip().upper() != "CONSTANT":
                raise StSubsetError(f"{_where(name, block)}: {block.block_header} {attrs} is "
                                    "outside the subset")
            section = "VAR CONSTANT"
        for item in block.items:
            if isinstance(item, tf.FunctionBlockNameDeclaration):
                names = [str(v) for v in item.variables]
                t, init, table = str(item.spec).upper(), 0, None
                if item.init is not None or t not in fb_names or section != "VAR":
                    raise StSubsetError(f"{_where(name, item)}: the instance declaration "
                                        f"{item}")
            elif isinstance(item, tf.ArrayVariableInitDeclaration):
                names = [str(v.variable.name) for v in item.variables]
                spec = item.init.spec
                t = _type_name(spec.type, name, item)
                if (section != "VAR CONSTANT" or len(spec.subranges) != 1
                        or item.init.value is None or t not in INTEGER_RANGES):
                    raise StSubsetError(f"{_where(name, item)}: the array {item} (constant, "
                                        "one-dimensional, of an integer type, initialised)")
                lo = _const_int(spec.subranges[0].start, name)
                hi = _const_int(spec.subranges[0].stop, name)
                elems = item.init.value.elements
                if lo != 0 or any(e.count is not None for e in elems):
                    raise StSubsetError(f"{_where(name, item)}: the array {item} (from 0, "
                                        "no repeat counts)")
                vals = [_const_int(e.element, name) for e in elems]
                if len(vals) != int(hi) + 1:
                    raise StSubsetError(f"{_where(name, item)}: {len(vals)} initial values "
                                        f"for ARRAY[0..{hi}]")
                tlo, thi = value_range(t)
                if any(isinstance(x, bool) or not tlo <= x <= thi for x in vals):
                    raise StSubsetError(f"{_where(name, item)}: an element outside {t}")
                init, table = 0, np.asarray(vals, dtype=np.int64)
            elif isinstance(item, tf.VariableOneInitDeclaration):
                names = [str(v.variable.name) for v in item.variables]
                if any(v.location is not None for v in item.variables):
                    raise StSubsetError(f"{_where(name, item)}: a located variable")
                init_node = item.init
                if not isinstance(init_node, tf.TypeInitialization):
                    raise StSubsetError(f"{_where(name, item)}: the declaration {item}")
                t = _type_name(init_node.spec, name, item)
                table = None
                if t in fb_names:
                    if init_node.value is not None or section != "VAR":
                        raise StSubsetError(f"{_where(name, item)}: the instance {item}")
                    init = 0
                elif t not in ELEMENTARY:
                    raise StSubsetError(f"{_where(name, item)}: the type {t} is outside the "
                                        "subset")
                else:
                    init = (0 if init_node.value is None
                            else _const_int(init_node.value, name))
                    if t == "BOOL":
                        if not isinstance(init, bool) and init_node.value is not None:
                            raise StSubsetError(f"{_where(name, item)}: a BOOL initialised "
                                                "with an integer")
                    else:
                        tlo, thi = value_range(t)
                        if isinstance(init, bool) or not tlo <= init <= thi:
                            raise StSubsetError(f"{_where(name, item)}: the initial value "
                                                f"{init} of a {t}")
                if section == "VAR CONSTANT" and init_node.value is None:
                    raise StSubsetError(f"{_where(name, item)}: a constant without a value")
            else:
                raise StSubsetError(f"{_where(name, item)}: the declaration "
                                    f"{type(item).__name__} ({item})")
            for n in names:
                k = n.upper()
                if k in decls or k == name.upper():
                    raise StSubsetError(f"{_where(name, item)}: {n} is declared twice (IEC "
                                        "names are case-insensitive)")
                decls[k] = VarDecl(n, section, t, init, table)
    if kind == "FUNCTION" and any(d.section == "VAR_OUTPUT" for d in decls.values()):
        raise StSubsetError(f"{name}: a FUNCTION with VAR_OUTPUT is outside the subset")
    return decls


def compile_source(source: Any, lanes: int) -> Program:
    """Compile a parsed ST file (blark's ``SourceCode``) for ``lanes`` lanes."""
    from blark import transform as tf

    program = Program(lanes)
    for item in source.items:
        if isinstance(item, tf.Function):
            kind, rtype = "FUNCTION", _type_name(item.return_type, str(item.name), item)
            if rtype not in ELEMENTARY:
                raise StSubsetError(f"{_where(str(item.name), item)}: the result type "
                                    f"{rtype}")
        elif isinstance(item, tf.FunctionBlock):
            if item.extends or item.implements or item.access:
                raise StSubsetError(f"{_where(str(item.name), item)}: EXTENDS, IMPLEMENTS"
                                    " and access specifiers are outside the subset")
            kind, rtype = "FUNCTION_BLOCK", ""
        else:
            raise StSubsetError(f"line {_line(item)}: {type(item).__name__} is outside "
                                "the subset (FUNCTION and FUNCTION_BLOCK only)")
        name = str(item.name)
        if name.upper() in program.pous:
            raise StSubsetError(f"{name} is declared twice")
        # declared before use: a POU sees the FBs above it
        fb_names = {k for k, p in program.pous.items() if p.kind == "FUNCTION_BLOCK"}
        decls = _declarations(item, name, kind, fb_names)
        pou = CompiledPou(name, kind, rtype, decls,
                          inputs=[k for k, d in decls.items() if d.section == "VAR_INPUT"])
        program.pous[name.upper()] = pou
        pou.body = _Compiler(program, pou).block(item.body)
    return program
