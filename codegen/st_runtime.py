"""The runtime of ehss's ST evaluator: compiled POUs run on many lanes with IEC integer semantics.

A :class:`Program` holds the POUs of one ST file as :mod:`ehss.codegen.st_compile` made them
(closures over a :class:`Frame` and a lane mask) and runs them on ``lanes`` independent lanes at
once (numpy arrays, one element per lane); :meth:`Program.instance` makes a FUNCTION_BLOCK
instance, and one :meth:`Instance.call` is one call on every lane. A mask names the lanes a
statement runs on: an IF runs each branch on the lanes whose condition holds
(:func:`run_if`), so every lane follows its own path, as a PLC running that many instances
would.

The integer operations are IEC 61131-3's, exact and checked: a result outside its type's
range, a conversion whose value does not fit its target, a division by zero and an array index
out of bounds stop the run with :class:`StRuntimeError` naming the line, the operation and a
lane (never a wrapped value). Division truncates toward zero and MOD takes the dividend's
sign, as C99 and the common PLC compilers do. Each lane counts the operations it executes
(:attr:`Program.ops`; what one operation is, the compiler says).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .iec import value_range

Array = NDArray[Any]
Mask = NDArray[np.bool_] | None            # the lanes a closure runs on; None: every lane
Fn = Callable[["Frame", Mask], Any]          # an expression: its value on the lanes
Body = Callable[["Frame", Mask], None]       # a statement or a block of them

I64_MIN = -(1 << 63)
_WIDE = frozenset({"LINT", "UDINT"})   # products that int64 may not hold exactly


class StError(Exception):
    """The ST is outside the subset or failed when run."""


class StRuntimeError(StError):
    """A run stopped: overflow, a conversion out of range, a division by zero, an index out
    of bounds. ``lane`` is the first lane where it happened."""

    def __init__(self, message: str, lane: int) -> None:
        super().__init__(f"{message} (lane {lane})")
        self.lane = lane


@dataclass
class Frame:
    """One activation's variables: an FB instance's (kept between calls) or a function
    call's; ``vars`` maps upper-case names to lane arrays or nested instances' frames."""

    pou: "CompiledPou"
    vars: dict[str, Any]
    program: "Program"


@dataclass
class VarDecl:
    name: str          # as declared
    section: str       # VAR_INPUT, VAR_OUTPUT, VAR, VAR CONSTANT
    type: str          # elementary type or an FB's name
    init: int | bool = 0
    table: Array | None = None   # a constant array's elements


@dataclass
class CompiledPou:
    name: str
    kind: str                              # FUNCTION or FUNCTION_BLOCK
    return_type: str
    decls: dict[str, VarDecl]              # upper-case name -> declaration
    body: Body = lambda f, m: None
    inputs: list[str] = field(default_factory=list)   # upper-case, in order

    def new_frame(self, program: "Program") -> Frame:
        n = program.lanes
        out: dict[str, Any] = {}
        for k, d in self.decls.items():
            if d.section == "VAR CONSTANT":
                continue
            if d.type in program.pous:
                out[k] = program.pous[d.type].new_frame(program)
            elif d.type == "BOOL":
                out[k] = np.full(n, bool(d.init))
            else:
                out[k] = np.full(n, int(d.init), dtype=np.int64)
        if self.kind == "FUNCTION":
            out[self.name.upper()] = (np.zeros(n, dtype=bool) if self.return_type == "BOOL"
                                      else np.zeros(n, dtype=np.int64))
        return Frame(self, out, program)


class Program:
    """The compiled POUs of one ST file (upper-case name -> POU, each FB above the POUs that
    use it), evaluated on ``lanes`` lanes."""

    def __init__(self, lanes: int) -> None:
        self.lanes = lanes
        self.ops = np.zeros(lanes, dtype=np.int64)
        self.pous: dict[str, CompiledPou] = {}

    def count(self, ops: int, m: Mask) -> None:
        """Add ``ops`` operations to each active lane."""
        if m is None:
            self.ops += ops
        else:
            self.ops += ops * m

    def instance(self, fb_name: str) -> "Instance":
        pou = self.pous.get(fb_name.upper())
        if pou is None or pou.kind != "FUNCTION_BLOCK":
            raise StError(f"no FUNCTION_BLOCK {fb_name}")
        return Instance(self, pou, pou.new_frame(self))


class Instance:
    """One FB instance on every lane; :meth:`call` is one call on each."""

    def __init__(self, program: Program, pou: CompiledPou, frame: Frame) -> None:
        self.program, self.pou, self.frame = program, pou, frame

    def call(self, **inputs: Any) -> dict[str, Array]:
        """Call with inputs (lane arrays or scalars; BOOL as bool); returns the outputs.
        An input not given keeps its value from the last call (IEC)."""
        for name, x in inputs.items():
            k = name.upper()
            d = self.pou.decls.get(k)
            if d is None or d.section != "VAR_INPUT":
                raise StError(f"{name} is not an input of {self.pou.name}")
            a = np.asarray(x)
            if d.type != "BOOL":
                lo, hi = value_range(d.type)
                if a.size and (a.min() < lo or a.max() > hi):
                    raise StError(f"{name}: values outside {d.type} ({lo}..{hi})")
            store(self.frame, k, a.astype(bool) if d.type == "BOOL" else a.astype(np.int64),
                  None)
        self.pou.body(self.frame, None)
        return {d.name: self.frame.vars[k].copy() for k, d in self.pou.decls.items()
                if d.section == "VAR_OUTPUT"}


# ------------------------------------------------------------------ statements
def store(frame: Frame, key: str, value: Any, m: Mask) -> None:
    """Assign ``value`` to the variable ``key`` of ``frame`` on the active lanes."""
    old = frame.vars[key]
    if m is None:
        frame.vars[key] = np.broadcast_to(np.asarray(value, dtype=old.dtype), old.shape).copy()
    else:
        frame.vars[key] = np.where(m, value, old)


def assign(f: Frame, key: str, fn: Fn, ops: int, m: Mask) -> None:
    """``key := fn`` on the active lanes, counting its ``ops`` operations."""
    store(f, key, fn(f, m), m)
    f.program.count(ops, m)


def run_if(f: Frame, m: Mask, branches: list[tuple[Fn, int, Body]], otherwise: Body) -> None:
    """IF/ELSIF/ELSE on the active lanes: each (condition, its operations, body) in turn on
    the lanes that no earlier condition took, ``otherwise`` on the lanes left."""
    program = f.program
    rest = m
    for cond, ops, body in branches:
        program.count(ops, rest)
        c = np.asarray(cond(f, rest), dtype=bool)
        take = c if rest is None else (rest & c)
        if take.any():
            body(f, take)
        rest = ~c if rest is None else (rest & ~c)
        if not rest.any():
            return
    otherwise(f, rest)


def call_function(callee: CompiledPou, binds: list[tuple[str, Fn]], f: Frame,
                  m: Mask) -> Any:
    """A FUNCTION's result on the active lanes: a fresh frame (a function keeps nothing
    between calls), its inputs bound to the arguments' values in the caller's frame."""
    program = f.program
    fr = callee.new_frame(program)
    for k, fn in binds:
        fr.vars[k] = np.broadcast_to(np.asarray(fn(f, m), dtype=fr.vars[k].dtype),
                                     (program.lanes,)).copy()
    callee.body(fr, m)
    return fr.vars[callee.name.upper()]


def call_block(fb: CompiledPou, key: str, binds: list[tuple[str, Fn]], ops: int, f: Frame,
               m: Mask) -> None:
    """The call of ``f``'s FB instance ``key`` on the active lanes: every argument is
    evaluated in the caller's frame, then stored into its input (an input not given keeps
    its value), then the body runs."""
    inst = f.vars[key]
    values = [(k, fn(f, m)) for k, fn in binds]
    for k, x in values:
        store(inst, k, x, m)
    f.program.count(ops, m)
    fb.body(inst, m)


# ------------------------------------------------------- IEC integer operations
def fail_if(bad: Any, m: Mask, what: str) -> None:
    """Stop the run at the first active lane where ``bad`` holds."""
    b = np.asarray(bad)
    if m is not None:
        b = b & m
    if b.any():
        raise StRuntimeError(what, int(np.argmax(b)))


def range_checked(r: Array, t: str, m: Mask, what: str) -> Array:
    """``r``, stopping the run where an active lane's value is outside the type ``t``."""
    lo, hi = value_range(t)
    if lo > I64_MIN or hi < (1 << 63) - 1:
        fail_if((r < lo) | (r > hi), m, f"{what}: result outside {t} ({lo}..{hi})")
    return r


def add_checked(x: Any, y: Any, t: str, m: Mask, what: str) -> Array:
    """x + y of the integer type ``t``."""
    return _sum(x, y, t, m, what, subtract=False)


def sub_checked(x: Any, y: Any, t: str, m: Mask, what: str) -> Array:
    """x - y of the integer type ``t``."""
    return _sum(x, y, t, m, what, subtract=True)


def _sum(x: Any, y: Any, t: str, m: Mask, what: str, subtract: bool) -> Array:
    x = np.asarray(x, dtype=np.int64)
    y = np.asarray(y, dtype=np.int64)
    with np.errstate(over="ignore"):
        r = x - y if subtract else x + y
    if t == "LINT":
        over = ((x ^ y) & (x ^ r)) < 0 if subtract else ((x ^ r) & (y ^ r)) < 0
        fail_if(over, m, f"{what}: overflow")
        return r
    return range_checked(r, t, m, what)


def mul_checked(x: Any, y: Any, t: str, m: Mask, what: str) -> Array:
    """x * y of the integer type ``t``."""
    x = np.asarray(x, dtype=np.int64)
    y = np.asarray(y, dtype=np.int64)
    with np.errstate(over="ignore"):
        r = x * y
    if t in _WIDE:
        # r is the exact product iff r / x gives y back (and not -1 * MIN)
        xs = np.where(x == 0, 1, x)
        with np.errstate(over="ignore"):
            back = r // xs
        exact = (x == 0) | ((back == y) & ~((x == -1) & (y == I64_MIN))
                            & ~((y == -1) & (x == I64_MIN)))
        fail_if(~exact, m, f"{what}: overflow")
    return range_checked(r, t, m, what)


def div_checked(x: Any, y: Any, t: str, m: Mask, what: str) -> Array:
    """x / y of the integer type ``t``, truncated toward zero."""
    return _division(x, y, t, m, what, remainder=False)


def mod_checked(x: Any, y: Any, t: str, m: Mask, what: str) -> Array:
    """x MOD y of the integer type ``t``: the remainder of the truncated division (the
    dividend's sign)."""
    return _division(x, y, t, m, what, remainder=True)


def _division(x: Any, y: Any, t: str, m: Mask, what: str, remainder: bool) -> Array:
    x = np.asarray(x, dtype=np.int64)
    y = np.asarray(y, dtype=np.int64)
    fail_if(y == 0, m, f"{what}: division by zero")
    fail_if((x == I64_MIN) & (y == -1), m, f"{what}: overflow")
    ys = np.where(y == 0, 1, y)
    with np.errstate(over="ignore"):
        q = x // ys
        rem = x - q * ys
        # floor -> truncation toward zero where the signs differ and it is inexact
        fix = (rem != 0) & ((x < 0) != (ys < 0))
        q = np.where(fix, q + 1, q)
        r = x - q * ys if remainder else q
    return range_checked(r, t, m, what)


def neg_checked(x: Any, t: str, m: Mask, what: str) -> Array:
    """-x of the signed integer type ``t`` (-MIN overflows)."""
    lo, _hi = value_range(t)
    x = np.asarray(x)
    fail_if(x == lo, m, f"{what}: overflow (-({lo}))")
    return -x


def convert_checked(x: Any, t: str, m: Mask, what: str) -> Array:
    """A value as the integer or bit-string type ``t`` (<A>_TO_<B>): it must fit."""
    return range_checked(np.asarray(x, dtype=np.int64), t, m, f"{what} of a value outside {t}")


def read_element(table: Array, i: Any, m: Mask, what: str) -> Array:
    """``table[i]`` of a constant array, stopping the run where an active lane's index is
    outside 0..len-1."""
    i = np.asarray(i)
    bad = (i < 0) | (i > len(table) - 1)
    fail_if(bad, m, what)
    return table[np.where(bad, 0, i)]
