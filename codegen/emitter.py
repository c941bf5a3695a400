"""C emitter for the SX instruction list of a CasADi Function, in double or single precision.

CasADi's own C generator writes double literals and double libm calls even when ``casadi_real``
is float, so float code compiled from it promotes to double everywhere. This emitter walks the
instruction list itself (``f.instruction_id/input/output/constant``) and writes one C statement
per instruction (work slot k is the local variable ``a<k>``; long algorithms are split into
chunks that pass their live values through a caller-owned work vector ``w``, see ``Chunk``):

* double: literals with 17 significant digits (``%.17g``: every double round-trips exactly),
  ``sin``, ``sqrt``, ...;
* float: each constant rounded once to the nearest float and written with 9 significant digits
  and an ``f`` suffix (``%.9g``: every float round-trips exactly), ``sinf``, ``sqrtf``, ...;
  nothing in the emitted code is of type double, so it compiles with ``-Wdouble-promotion``.

Only operations with a C99 ``math.h`` counterpart are supported; anything else (an embedded
call, a matrix node) raises CodegenError naming the Function and the operation.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

OP_NAMES: dict[int, str] = {
    getattr(ca, n): n[3:] for n in dir(ca)
    if n.startswith("OP_") and isinstance(getattr(ca, n), int)
}


class CodegenError(RuntimeError):
    """The Function cannot be turned into dependency-free C."""


@dataclass(frozen=True)
class Precision:
    """One C backend: scalar type, identifier prefixes and literal formatting."""

    name: str  # "double" | "float": also the output sub-directory
    ctype: str
    prefix: str  # C identifiers: uvms_closure / uvmsf_closure
    macro: str  # macros: UVMS_CLOSURE_SZ_W / UVMSF_CLOSURE_SZ_W
    libm_suffix: str  # "" (sin) | "f" (sinf)
    # sin and cos of one argument through the generated <prefix>_sincos (float only: the double
    # backend stays bit-identical to CasADi's virtual machine, which calls libm sin and cos).
    sincos: bool = False

    def fn(self, name: str) -> str:
        return name + self.libm_suffix

    def literal(self, x: float) -> str:
        """Exact C literal of ``x`` rounded to this precision."""
        x = float(x)
        if self.name == "float":
            with np.errstate(over="ignore"):
                v = float(np.float32(x))
            if math.isfinite(x) and not math.isfinite(v):
                raise CodegenError(f"constant {x!r} overflows single precision")
            if not math.isfinite(v):
                return _special(v, self.ctype)
            s = f"{v:.9g}"
            assert float(np.float32(float(s))) == v
            return _with_point(s) + "f"
        if not math.isfinite(x):
            return _special(x, self.ctype)
        s = f"{x:.17g}"
        assert float(s) == x
        return _with_point(s)


def _with_point(s: str) -> str:
    return s if any(c in s for c in ".en") else s + ".0"


def _special(v: float, ctype: str) -> str:
    # INFINITY and NAN (math.h, C99) are float constant expressions.
    if math.isnan(v):
        return f"(({ctype})NAN)"
    return f"(({ctype})INFINITY)" if v > 0 else f"(-({ctype})INFINITY)"


DOUBLE = Precision("double", "double", "uvms", "UVMS", "")
FLOAT = Precision("float", "float", "uvmsf", "UVMSF", "f", sincos=True)
PRECISIONS: tuple[Precision, ...] = (DOUBLE, FLOAT)


@dataclass(frozen=True)
class Instruction:
    op: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    constant: float


def instructions(f: ca.Function) -> list[Instruction]:
    """The SX algorithm of ``f`` as plain data (one SWIG round trip per instruction)."""
    if not f.is_a("SXFunction"):
        raise CodegenError(f"{f.name()}: only SX Functions can be emitted, got {f.class_name()}")
    out = []
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        const = float(f.instruction_constant(k)) if op == ca.OP_CONST else 0.0
        out.append(Instruction(op, tuple(f.instruction_input(k)), tuple(f.instruction_output(k)),
                               const))
    return out


def op_histogram(instrs: Sequence[Instruction]) -> dict[str, int]:
    c = Counter(OP_NAMES.get(i.op, str(i.op)) for i in instrs)
    return dict(sorted(c.items()))


# Unary and binary operations: C expression templates over operands a, b.
# CasADi semantics (casadi/core/calculus.hpp): sign(x) = x<0 ? -1 : x>0 ? 1 : x,
# if_else_zero(c, x) = c == 0 ? 0 : x, comparisons and logic give 0 or 1.
_LIBM1 = {
    ca.OP_EXP: "exp", ca.OP_LOG: "log", ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin", ca.OP_COS: "cos",
    ca.OP_TAN: "tan", ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ATAN: "atan",
    ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_FABS: "fabs", ca.OP_ERF: "erf",
    ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh", ca.OP_ASINH: "asinh",
    ca.OP_ACOSH: "acosh", ca.OP_ATANH: "atanh", ca.OP_LOG1P: "log1p", ca.OP_EXPM1: "expm1",
}
_LIBM2 = {
    ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_FMOD: "fmod", ca.OP_FMIN: "fmin",
    ca.OP_FMAX: "fmax", ca.OP_ATAN2: "atan2", ca.OP_COPYSIGN: "copysign",
    ca.OP_HYPOT: "hypot", ca.OP_REMAINDER: "remainder",
}
_INFIX = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!=", ca.OP_AND: "&&",
            ca.OP_OR: "||"}


def _expr(ins: Instruction, p: Precision, name: str, var: Callable[[int], str]) -> str:
    op = ins.op
    a = var(ins.inputs[0]) if ins.inputs else ""
    b = var(ins.inputs[1]) if len(ins.inputs) > 1 else ""
    if op in _INFIX:
        return f"{a} {_INFIX[op]} {b}"
    if op in _LIBM1:
        return f"{p.fn(_LIBM1[op])}({a})"
    if op in _LIBM2:
        return f"{p.fn(_LIBM2[op])}({a}, {b})"
    if op in _COMPARE:
        return f"({p.ctype})({a} {_COMPARE[op]} {b})"
    one, zero = p.literal(1.0), p.literal(0.0)
    simple = {
        ca.OP_ASSIGN: a,
        ca.OP_NEG: f"-{a}",
        ca.OP_SQ: f"{a} * {a}",
        ca.OP_TWICE: f"{a} + {a}",
        ca.OP_INV: f"{one} / {a}",
        ca.OP_NOT: f"({p.ctype})(!{a})",
        ca.OP_SIGN: f"({a} < {zero} ? -{one} : ({a} > {zero} ? {one} : {a}))",
        ca.OP_IF_ELSE_ZERO: f"({a} == {zero} ? {zero} : {b})",
        ca.OP_LIFT: a,  # lift(x, x0): x (x0 is an initial guess for lifted Newton only)
        ca.OP_PRINTME: a,  # printme(x, id): x; printing is dropped in generated code
    }
    if op in simple:
        return simple[op]
    raise CodegenError(f"{name}: operation OP_{OP_NAMES.get(op, op)} has no C99 math.h "
                       "counterpart; it cannot be emitted")


Ref = Callable[[int], str]

# Operations emitted as libm calls. On common ABIs a call clobbers every floating-point
# register, so the emitter hoists calls whose arguments depend on inputs only to the top of the
# algorithm, where few values are live (and sin/cos of one argument sit side by side: the float
# backend evaluates them with one generated sincos, ``sincos_pairs``).
CALLS = frozenset(set(_LIBM1) | set(_LIBM2)) - {ca.OP_FABS, ca.OP_SQRT, ca.OP_FMIN, ca.OP_FMAX,
                                                 ca.OP_COPYSIGN}


@dataclass(frozen=True)
class Value:
    """One SSA value: an instruction with a fresh result (operands are value ids)."""

    op: int
    args: tuple[int, ...]  # operand value ids (OP_INPUT: (input, nz); OP_OUTPUT: (value,))
    out: tuple[int, int] | None  # (output, nz) for OP_OUTPUT
    constant: float


def to_ssa(instrs: Sequence[Instruction], name: str = "") -> list[Value]:
    """Rename CasADi's reused work slots into single-assignment values (list index = id)."""
    cur: dict[int, int] = {}  # work slot -> value id currently held
    vals: list[Value] = []
    for ins in instrs:
        if ins.op == ca.OP_INPUT:
            vals.append(Value(ins.op, ins.inputs[:2], None, 0.0))
        elif ins.op == ca.OP_OUTPUT:
            vals.append(Value(ins.op, (cur[ins.inputs[0]],), (ins.outputs[0], ins.outputs[1]),
                              0.0))
            continue
        elif ins.op == ca.OP_CONST:
            vals.append(Value(ins.op, (), None, ins.constant))
        elif ins.op == ca.OP_PARAMETER:
            raise CodegenError(f"{name}: free parameters are not supported")
        else:
            try:
                vals.append(Value(ins.op, tuple(cur[i] for i in ins.inputs), None, 0.0))
            except KeyError:
                raise CodegenError(f"{name}: work slot read before written") from None
        cur[ins.outputs[0]] = len(vals) - 1
    return vals


def schedule(vals: Sequence[Value]) -> list[int]:
    """Evaluation order (value ids): first every libm call that depends on inputs and constants
    only, with what it needs, then everything else in CasADi's order."""
    pure: list[bool] = []  # depends on inputs and constants only
    for v in vals:
        if v.op in (ca.OP_INPUT, ca.OP_CONST):
            pure.append(True)
        elif v.op == ca.OP_OUTPUT:
            pure.append(False)
        else:
            pure.append(all(pure[a] for a in v.args))
    early: set[int] = set()

    def need(i: int) -> None:
        stack = [i]
        while stack:
            j = stack.pop()
            if j not in early:
                early.add(j)
                if vals[j].op not in (ca.OP_INPUT, ca.OP_CONST):
                    stack.extend(vals[j].args)

    for i, v in enumerate(vals):
        if v.op in CALLS and pure[i]:
            need(i)
    first = [i for i in range(len(vals)) if i in early]
    return first + [i for i in range(len(vals)) if i not in early]


@dataclass(frozen=True)
class Chunk:
    """A run of consecutive instructions emitted as one C function.

    Values used only inside the chunk are local variables ``a<id>`` (register allocated by the
    compiler); values that cross a chunk boundary live in the caller's work vector ``w`` from
    their definition to their last use (slots are reused once dead). Splitting bounds both the
    stack frame (the live set of one chunk) and the compile time (compilers are superlinear in
    function size).
    """

    lines: tuple[str, ...]
    values: tuple[int, ...]  # local variables a<id>
    uses_w: bool
    uses_in: bool
    uses_out: bool


@dataclass(frozen=True)
class Plan:
    """Precision-independent part of the emission: SSA values, chunks, work slots."""

    name: str
    vals: tuple[Value, ...]
    groups: tuple[tuple[int, ...], ...]  # value ids per chunk, in evaluation order
    w_index: dict[int, int]  # value id -> slot in w, for values crossing a chunk boundary
    n_w: int


def plan_chunks(f: ca.Function, instrs: Sequence[Instruction] | None = None,
                chunk_size: int = 400) -> Plan:
    """SSA form, evaluation order (``schedule``), balanced chunks of at most ``chunk_size``
    instructions and the work-vector slots of the values that cross a chunk boundary."""
    name = f.name()
    return plan_values(name, to_ssa(instrs if instrs is not None else instructions(f), name),
                       chunk_size)


def plan_values(name: str, vals: Sequence[Value], chunk_size: int = 400) -> Plan:
    """``plan_chunks`` for SSA values (e.g. rewritten ones: scripts/bench_codegen.py)."""
    order = schedule(vals)
    n_chunks = max(1, -(-len(order) // chunk_size))
    size = max(1, -(-len(order) // n_chunks))  # balanced: equal chunks of at most chunk_size
    groups = [order[i:i + size] for i in range(0, len(order), size)] or [[]]
    last_use: dict[int, int] = {}  # value id -> last chunk reading it
    for c, g in enumerate(groups):
        for v in g:
            if vals[v].op != ca.OP_INPUT:
                for a in vals[v].args:
                    last_use[a] = c
    # Work vector slots for values that cross a chunk boundary, reused once dead: a value
    # defined in chunk c and last read in chunk d holds its slot during chunks c..d.
    w_index: dict[int, int] = {}
    free: list[int] = []
    n_w = 0
    releases: dict[int, list[int]] = {}
    for c, g in enumerate(groups):
        for slot in releases.pop(c, []):
            free.append(slot)
        for v in g:
            if last_use.get(v, c) > c:
                if free:
                    w_index[v] = free.pop()
                else:
                    w_index[v] = n_w
                    n_w += 1
                releases.setdefault(last_use[v] + 1, []).append(w_index[v])
        free.sort(reverse=True)
    return Plan(name, tuple(vals), tuple(tuple(g) for g in groups), w_index, n_w)


def emit_chunks(plan: Plan, p: Precision, in_refs: Sequence[Ref], out_refs: Sequence[Ref]
                ) -> tuple[list[Chunk], int]:
    """C statements of ``plan`` in precision ``p``, one ``Chunk`` per chunk; returns the chunks
    and the size of the work vector ``w``.

    ``in_refs[i](nz)`` is the C expression of non-zero ``nz`` of input ``i`` and
    ``out_refs[i](nz)`` the lvalue receiving non-zero ``nz`` of output ``i``. Structural zeros
    of the outputs are the caller's business. The operations and their operands are exactly
    CasADi's; only the order changes (``schedule``), so results are bit-identical to CasADi's
    virtual machine wherever libm agrees.
    """
    name, vals, groups, w_index, n_w = plan.name, plan.vals, plan.groups, plan.w_index, plan.n_w

    def ref(v: int) -> str:
        return f"w[{w_index[v]}]" if v in w_index else f"a{v}"

    chunks = []
    for g in groups:
        lines = []
        uses_in = uses_out = uses_w = False
        local: set[int] = set()
        pairs = sincos_pairs(vals, g) if p.sincos else {}
        paired = {x for first, sc in pairs.items() for x in sc if x != first}
        for v in g:
            val = vals[v]
            if v in paired or v in pairs:
                if v in w_index:
                    uses_w = True
                else:
                    local.add(v)
            if v in paired:
                continue  # written by the sincos call of its partner
            if v in pairs:
                s, c = pairs[v]
                uses_w |= val.args[0] in w_index
                lines.append(f"{p.prefix}_sincos({ref(val.args[0])}, &{ref(s)}, &{ref(c)});")
                continue
            if val.op == ca.OP_OUTPUT:
                uses_out = True
                assert val.out is not None
                lines.append(f"{out_refs[val.out[0]](val.out[1])} = {ref(val.args[0])};")
                uses_w |= val.args[0] in w_index
                continue
            if v in w_index:
                uses_w = True
            else:
                local.add(v)
            if val.op == ca.OP_INPUT:
                uses_in = True
                rhs = in_refs[val.args[0]](val.args[1])
            elif val.op == ca.OP_CONST:
                rhs = p.literal(val.constant)
            else:
                uses_w |= any(a in w_index for a in val.args)
                rhs = _expr(Instruction(val.op, val.args, (v,), 0.0), p, name, ref)
            lines.append(f"{ref(v)} = {rhs};")
        chunks.append(Chunk(tuple(lines), tuple(sorted(local)), uses_w, uses_in, uses_out))
    return chunks, n_w


def sincos_pairs(vals: Sequence[Value], group: Sequence[int]) -> dict[int, tuple[int, int]]:
    """sin and cos of one argument within one chunk: {first of the two in ``group``: (sin value,
    cos value)}. The float backend evaluates each pair with one call of the generated
    ``<prefix>_sincos`` (one range reduction, no libm call) at the position of the first; the
    second needs nothing the first does not, since both read the same operand."""
    sin_of: dict[int, int] = {}
    cos_of: dict[int, int] = {}
    for v in group:
        op = vals[v].op
        if op == ca.OP_SIN:
            sin_of.setdefault(vals[v].args[0], v)
        elif op == ca.OP_COS:
            cos_of.setdefault(vals[v].args[0], v)
    pos = {v: i for i, v in enumerate(group)}
    out: dict[int, tuple[int, int]] = {}
    for arg, s in sin_of.items():
        c = cos_of.get(arg)
        if c is not None:
            out[min(s, c, key=pos.__getitem__)] = (s, c)
    return out


def _local(value: int) -> str:
    return f"a{value}"
