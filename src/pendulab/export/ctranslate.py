"""Translate pendulab's compiled kernels to C99, specialized to the values known at export time.

The loop's hooks, the integrator step and the plant module's functions are written in a
small subset of Python that Numba compiles (:mod:`pendulab.sim.kernels`). This module reads
the same source and writes C from it, so the exported controller and the simulated one are
one description and cannot drift apart. What it accepts:

- scalars (``pl_real``, ``int``), arrays of fixed shape (views and slices with constant
  bounds, element ``i, j`` at ``base[offset + i s0 + j s1]``), NamedTuples of parameters
  (compile-time constants) and of state arrays (fields of the controller's struct);
- ``for ... in range(...)``, ``if``/``elif``/``else``, ``return``, ``break``, ``continue``,
  assignments and augmented assignments, conditional expressions, ``and``/``or``/``not``;
- ``min``, ``max``, ``abs``, ``int``, ``float``, ``math.*``, ``np.empty``/``np.zeros`` of
  constant shape, ``np.nan``, ``np.inf`` and the vector sines ``sincos``/``sincos4``.

Every value known at export time (sizes, parameters, gains, flags) is folded: branches on
constants keep only the branch taken, parameters appear as literals, and each function is
emitted once per combination of constant arguments and array shapes (as Numba compiles one
specialization per signature). A function that reads something the controller cannot know
(the plant's true state, a noise seed) is refused with the name it read.
"""

from __future__ import annotations

import ast
import hashlib
import inspect
import math
import textwrap
from dataclasses import dataclass, field

import numpy as np

from pendulab.errors import PendulabError

REAL, INT = "real", "int"
MATH = {"sin", "cos", "tan", "sqrt", "atan2", "atan", "asin", "acos", "exp", "log", "floor", "ceil", "fabs", "sinh",
        "cosh", "tanh", "copysign"}  # the <math.h> functions math.* maps to


class ExportError(PendulabError, ValueError):
    """The experiment's controller cannot be exported as C (names what and why)."""


@dataclass(frozen=True)
class Scalar:
    """A runtime scalar: its C expression and type."""

    code: str
    ctype: str


@dataclass(frozen=True)
class Arr:
    """A runtime or constant array: element ``idx`` is ``base[offset + Σ idx_i strides_i]``."""

    base: str
    shape: tuple
    strides: tuple
    ctype: str = REAL
    const: bool = False
    offset: int = 0

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def key(self) -> tuple:
        return ("arr", self.shape, self.strides, self.ctype, self.const)


@dataclass(frozen=True)
class Struct:
    """A NamedTuple whose fields are known at run time: a block's discrete state (arrays), or its parameters
    when some are the board's tunable ones (arrays and scalars in its RAM beside constants)."""

    fields: tuple  # ((name, Arr | Scalar | Const), ...)

    def get(self, name: str):
        for f, v in self.fields:
            if f == name:
                return v
        raise KeyError(name)


@dataclass(frozen=True)
class Const:
    """A value known at export time (number, bool, tuple, array, NamedTuple of them)."""

    value: object


@dataclass(frozen=True)
class Missing:
    """A loop signal the board does not have (the plant's true state, ...): it may be passed
    along, but reading it is an error that names it."""

    name: str
    why: str


@dataclass(frozen=True)
class Func:
    name: str


@dataclass(frozen=True)
class Pair:
    """The values of a tuple expression (``a, b = f(...), g(...)``, ``sincos``)."""

    items: tuple


def contiguous(shape) -> tuple:
    strides, s = [], 1
    for n in reversed(shape):
        strides.append(s)
        s *= int(n)
    return tuple(reversed(strides))


def real_literal(v: float) -> str:
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    text = repr(float(v))
    if "e" not in text and "." not in text:
        text += ".0"
    if v != 0.0 and not 1.2e-38 < abs(v) < 3.4e38:  # outside float's range: the cast rounds it (to 0 or inf)
        return f"((pl_real){text})"
    return f"PL_K({text})" if v >= 0 else f"(-PL_K({text[1:]}))"


def literal(v) -> Scalar:
    """A compile-time number as a C expression."""
    if isinstance(v, (bool, np.bool_)):
        return Scalar("1" if v else "0", INT)
    if isinstance(v, (int, np.integer)):
        return Scalar(str(int(v)) if v >= 0 else f"({int(v)})", INT)
    if isinstance(v, (float, np.floating)):
        return Scalar(real_literal(float(v)), REAL)
    raise ExportError(f"{v!r}: not a number")


def _const_key(v):
    if isinstance(v, np.ndarray):
        return ("nd", v.dtype.str, v.shape, hashlib.sha1(np.ascontiguousarray(v).tobytes()).hexdigest())
    if isinstance(v, tuple):
        return (type(v).__name__,) + tuple(_const_key(x) for x in v)
    if isinstance(v, float) and math.isnan(v):
        return ("nan",)
    return (type(v).__name__, v)


def value_key(v) -> tuple:
    if isinstance(v, Const):
        return ("const", _const_key(v.value))
    if isinstance(v, Scalar):
        return ("scalar", v.ctype)
    if isinstance(v, Arr):
        return v.key()
    if isinstance(v, Struct):
        return ("struct",) + tuple((f, value_key(a)) for f, a in v.fields)
    if isinstance(v, Missing):
        return ("missing", v.name)
    raise ExportError(f"cannot pass {v!r}")


@dataclass
class Emitted:
    """One C function: its source, its flops per call (at most) and the math functions it calls."""

    name: str
    source: str
    returns: str | None
    flops: int


@dataclass
class Program:
    """What a translation accumulates: functions (callees first), constant arrays, math used."""

    prefix: str
    functions: dict  # name -> FunctionDef
    globals: dict  # name -> Python constant
    emitted: list = field(default_factory=list)
    specializations: dict = field(default_factory=dict)  # key -> Emitted
    constants: dict = field(default_factory=dict)  # key -> (name, declaration, bytes (double), bytes (float))
    math_used: set = field(default_factory=set)
    active: list = field(default_factory=list)  # the functions being translated, outermost first
    _count: int = 0

    def fresh(self, stem: str) -> str:
        self._count += 1
        return f"{self.prefix}_{stem}_{self._count}"

    def constant_array(self, value: np.ndarray, stem: str) -> Arr:
        """A constant array as a ``static const`` table (axes of zero stride are stored once)."""
        arr = np.asarray(value)
        index = tuple(0 if (s == 0 and n > 1) else slice(None) for s, n in zip(arr.strides, arr.shape))
        data = np.ascontiguousarray(arr[index])
        inner = iter(contiguous(data.shape))
        strides = tuple(0 if isinstance(i, int) else next(inner) for i in index)
        integer = np.issubdtype(data.dtype, np.integer) or data.dtype == bool
        ctype = INT if integer else REAL
        key = (_const_key(data), ctype)
        if key not in self.constants:
            name = self.fresh(stem)
            flat = data.ravel()
            values = [str(int(v)) for v in flat] if integer else [real_literal(float(v)) for v in flat]
            ct = "int" if integer else "pl_real"
            body = ", ".join(values) if values else "0"
            decl = f"static const {ct} {name}[{max(flat.size, 1)}] = {{{body}}};"
            self.constants[key] = (name, decl, flat.size * (4 if integer else 8), flat.size * 4)
        return Arr(self.constants[key][0], tuple(arr.shape), strides, ctype, True)


def parse_functions(sources) -> dict:
    """Every top-level ``def`` of the given sources (module text or functions), by name."""
    out = {}
    for src in sources:
        text = src if isinstance(src, str) else textwrap.dedent(inspect.getsource(src))
        for node in ast.parse(text).body:
            if isinstance(node, ast.FunctionDef):
                out[node.name] = node
    return out


def specialize(prog: Program, name: str, args: list) -> Emitted:
    """The C function for ``name`` called with ``args`` (emitted once per constant/shape combination)."""
    key = (name, tuple(value_key(a) for a in args))
    if key in prog.specializations:
        return prog.specializations[key]
    if name in prog.active:
        raise ExportError(f"{name} calls itself (through {' → '.join(prog.active)}): recursion is not exported")
    fn = prog.functions[name]
    params = [a.arg for a in fn.args.args]
    if len(params) != len(args):
        raise ExportError(f"{name}: called with {len(args)} arguments, takes {len(params)}")
    t = Translator(prog, name)
    c_params = []
    reassigned = {n for node in ast.walk(fn) for n in _assigned_names(node)}
    for p, a in zip(params, args):
        if isinstance(a, Const) and p in reassigned and not isinstance(a.value, (np.ndarray, tuple)):
            a = literal(a.value)  # an argument the function assigns to is a variable, not a constant
        if isinstance(a, (Const, Missing)):
            t.bind(p, a)
        elif isinstance(a, Scalar):
            c_params.append(f"{'pl_real' if a.ctype == REAL else 'int'} {p}")
            t.bind(p, Scalar(p, a.ctype))
            t.types[p] = a.ctype
            t.params.add(p)
        elif isinstance(a, Arr):
            ct = "pl_real" if a.ctype == REAL else "int"
            c_params.append(f"{'const ' if a.const else ''}{ct} *{p}")
            t.bind(p, Arr(p, a.shape, a.strides, a.ctype, a.const))
            t.params.add(p)
        elif isinstance(a, Struct):
            fields = []
            for f, v in a.fields:
                if isinstance(v, Const):
                    fields.append((f, v))
                    continue
                ct = "pl_real" if v.ctype == REAL else "int"
                if isinstance(v, Scalar):
                    c_params.append(f"{ct} {p}_{f}")
                    fields.append((f, Scalar(f"{p}_{f}", v.ctype)))
                else:
                    c_params.append(f"{'const ' if v.const else ''}{ct} *{p}_{f}")
                    fields.append((f, Arr(f"{p}_{f}", v.shape, v.strides, v.ctype, v.const)))
                t.params.add(f"{p}_{f}")
            t.bind(p, Struct(tuple(fields)))
        else:
            raise ExportError(f"{name}: cannot pass {a!r} as {p}")
    prog.active.append(name)
    try:
        body, flops = t.function_body(fn)
    finally:
        prog.active.pop()
    ret = t.return_type
    cname = prog.fresh(name.strip("_"))
    rt = "void" if ret is None else ("pl_real" if ret == REAL else "int")
    source = f"static {rt} {cname}({', '.join(c_params) or 'void'})\n{{\n{body}}}\n"
    em = Emitted(cname, source, ret, flops)
    prog.specializations[key] = em
    prog.emitted.append(em)
    return em


class Translator:
    """Translates one function body (one specialization)."""

    def __init__(self, prog: Program, name: str):
        self.prog, self.name = prog, name
        self.env: dict = {}
        self.types: dict = {}  # runtime scalar locals -> ctype
        self.arrays: list = []  # local array declarations
        self.params: set = set()
        self.assigned: dict = {}  # name -> number of assignments in the body
        self.return_type = None
        self.loop_max: dict = {}  # loop variable -> its largest value (for the flop bound)
        self.runtime_depth = 0  # inside loops and branches decided at run time
        self.lines: list = []

    # --- helpers ---------------------------------------------------------------------------

    def fail(self, node, what: str):
        line = getattr(node, "lineno", "?")
        raise ExportError(f"{self.name} (line {line}): {what}")

    def bind(self, name, value):
        self.env[name] = value

    def emit(self, line: str, depth: int):
        self.lines.append("    " * depth + line)

    def function_body(self, fn: ast.FunctionDef) -> tuple[str, int]:
        for node in ast.walk(fn):
            for n in _assigned_names(node):
                self.assigned[n] = self.assigned.get(n, 0) + (2 if not isinstance(node, ast.Assign) else 1)
        # two passes: the first learns each local's type (a name assigned a real anywhere is real)
        env0, types0 = dict(self.env), dict(self.types)
        for _ in range(3):
            seen = dict(self.types)
            self.env, self.lines, self.arrays, self.return_type = dict(env0), [], [], None
            self.types = {**types0, **{k: v for k, v in seen.items() if k not in types0}}
            flops = self.block(fn.body, 1)
            if self.types == seen:
                break
        decls = list(self.arrays)
        for n, ct in self.types.items():
            if n not in self.params:
                decls.append(f"{'pl_real' if ct == REAL else 'int'} {n} = 0;")
        names = [d.split("[")[0].split()[-1] for d in self.arrays]
        voids = [f"(void){n};" for n in sorted(self.params | set(self.types) | set(names))]
        return "".join(f"    {d}\n" for d in decls + voids) + "".join(ln + "\n" for ln in self.lines), flops

    # --- statements ------------------------------------------------------------------------

    def block(self, stmts, depth: int) -> int:
        flops = 0
        for s in stmts:
            flops += self.statement(s, depth)
        return flops

    def statement(self, s, depth: int) -> int:
        if isinstance(s, ast.Expr):
            if isinstance(s.value, ast.Constant):
                return 0  # docstring
            v, f = self.expr(s.value, depth)
            if isinstance(v, Scalar) and v.code:
                self.emit(f"(void){v.code};" if not v.code.endswith(")") else f"{v.code};", depth)
            return f
        if isinstance(s, ast.Pass):
            return 0
        if isinstance(s, ast.Break):
            self.emit("break;", depth)
            return 0
        if isinstance(s, ast.Continue):
            self.emit("continue;", depth)
            return 0
        if isinstance(s, ast.Return):
            if s.value is None:
                self.emit("return;", depth)
                return 0
            v, f = self.expr(s.value, depth)
            v = self.scalar(v, s)
            self.return_type = REAL if REAL in (v.ctype, self.return_type) else INT
            self.emit(f"return {v.code};", depth)
            return f
        if isinstance(s, ast.Assign):
            if len(s.targets) != 1:
                self.fail(s, "chained assignment")
            return self.assign(s.targets[0], s.value, depth, s)
        if isinstance(s, ast.AugAssign):
            return self.augassign(s, depth)
        if isinstance(s, ast.If):
            test, f = self.expr(s.test, depth)
            if isinstance(test, Const):
                return f + self.block(s.body if test.value else s.orelse, depth)
            test = self.scalar(test, s)
            self.emit(f"if ({_unwrapped(test.code)}) {{", depth)  # clang: no extraneous parentheses
            self.runtime_depth += 1
            fa = self.block(s.body, depth + 1)
            fb = 0
            if s.orelse:
                self.emit("} else {", depth)
                fb = self.block(s.orelse, depth + 1)
            self.runtime_depth -= 1
            self.emit("}", depth)
            return f + max(fa, fb)
        if isinstance(s, ast.For):
            return self.loop(s, depth)
        self.fail(s, f"statement {type(s).__name__} is not translated to C")

    def loop(self, s: ast.For, depth: int) -> int:
        if not (isinstance(s.iter, ast.Call) and isinstance(s.iter.func, ast.Name) and s.iter.func.id == "range"
                and isinstance(s.target, ast.Name) and not s.orelse):
            self.fail(s, "only `for name in range(...)` loops are translated")
        args = [self.scalar(self.expr(a, depth)[0], s) for a in s.iter.args]
        consts = [self.constant_int(a) for a in s.iter.args]
        start, stop, step = (("0", args[0].code, 1) if len(args) == 1 else
                             (args[0].code, args[1].code, 1) if len(args) == 2 else (args[0].code, args[1].code, None))
        if step is None:
            if consts[2] is None or consts[2] == 0:
                self.fail(s, "range step must be a nonzero constant")
            step = consts[2]
        var = s.target.id
        self.types[var] = INT
        self.env.pop(var, None)
        cmp = "<" if step > 0 else ">"
        inc = f"{var}++" if step == 1 else (f"{var}--" if step == -1 else f"{var} += {step}")
        lo = consts[0] if len(args) > 1 else 0
        hi = consts[-1] if len(args) == 1 else consts[1]
        trips = self._trips(s.iter.args, step)
        self.loop_max[var] = (hi - 1 if step > 0 else lo) if hi is not None and lo is not None else self._bound(s.iter.args, step)
        self.emit(f"for ({var} = {start}; {var} {cmp} {stop}; {inc}) {{", depth)
        self.runtime_depth += 1
        f = self.block(s.body, depth + 1)
        self.runtime_depth -= 1
        self.emit("}", depth)
        return trips * f

    def _bound(self, args, step):
        vals = [self.upper(a) for a in args]
        if step > 0:
            return (vals[-1] if len(vals) == 1 else vals[1]) - 1
        return vals[0]

    def _trips(self, args, step) -> int:
        vals = [self.upper(a) for a in args]
        if len(vals) == 1:
            return max(vals[0], 0)
        lo, hi = (0, vals[0]) if len(vals) == 1 else (self.lower(args[0]), vals[1])
        if step < 0:
            lo, hi = self.lower(args[1]), vals[0]
            return max((hi - lo) // (-step), 0)
        return max(-(-(hi - lo) // step), 0)

    def upper(self, node) -> int:
        """A constant upper bound of an integer expression (loop variables at their largest)."""
        if isinstance(node, ast.Name) and node.id in self.loop_max and node.id not in self.env:
            return self.loop_max[node.id]
        c = self.constant_int(node)
        if c is not None:
            return c
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Mult)):
            a, b = self.upper(node.left), self.upper(node.right)
            return a + b if isinstance(node.op, ast.Add) else a * b
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Sub):
            return self.upper(node.left) - self.lower(node.right)
        self.fail(node, "loop bound with no constant upper bound")

    def lower(self, node) -> int:
        c = self.constant_int(node)
        if c is not None:
            return c
        if isinstance(node, ast.Name) and node.id in self.loop_max:
            return 0
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
            return self.lower(node.left) + self.lower(node.right)
        return 0

    def folded(self, node) -> Const | None:
        """The value of expression ``node`` when it is known at export time (else None)."""
        try:
            v, _ = self.expr(node, 0, quiet=True)
        except ExportError:
            return None
        return v if isinstance(v, Const) else None

    def constant_int(self, node):
        v = self.folded(node)
        return int(v.value) if v is not None and isinstance(v.value, (int, np.integer)) else None

    def assign(self, target, value, depth: int, node) -> int:
        if isinstance(target, ast.Tuple):
            v, f = self.expr(value, depth)
            if not isinstance(v, Pair) or len(v.items) != len(target.elts):
                self.fail(node, "tuple assignment needs as many values as names")
            for t, item in zip(target.elts, v.items):
                if isinstance(t, ast.Name) and t.id == "_":
                    continue
                f += self.store(t, item, depth, node)
            return f
        v, f = self.expr(value, depth)
        return f + self.store(target, v, depth, node)

    def store(self, target, v, depth: int, node) -> int:
        if isinstance(target, ast.Name):
            name = target.id
            once = self.assigned.get(name, 0) == 1 and name not in self.params
            if isinstance(v, (Arr, Struct)) or (isinstance(v, Const) and once):
                if not once and self.runtime_depth:
                    self.fail(node, f"{name} names another array inside a loop or a branch taken at run time")
                self.bind(name, v)
                return 0
            v = self.scalar(v, node)
            old = self.types.get(name)
            if name in self.params and old == INT and v.ctype == REAL:
                self.fail(node, f"integer argument {name} assigned a real")
            self.types[name] = REAL if REAL in (old, v.ctype) else INT
            self.env.pop(name, None)
            self.emit(f"{name} = {v.code};", depth)
            return 0
        lhs = self.lvalue(target, depth)
        if isinstance(lhs, Arr):  # slice assignment: copy or fill
            return self.copy(lhs, v, depth, node)
        v = self.scalar(v, node)
        self.emit(f"{lhs.code} = {v.code};", depth)
        return 0

    def copy(self, dst: Arr, src, depth: int, node) -> int:
        if isinstance(src, Const) and not isinstance(src.value, np.ndarray):
            src = literal(src.value)
        if isinstance(src, Const):
            src = self.prog.constant_array(src.value, "table")
        if isinstance(src, Arr) and src.shape != dst.shape:
            self.fail(node, f"copying shape {src.shape} into {dst.shape}")
        idx = [f"_i{d}" for d in range(len(dst.shape))]
        for d, n in enumerate(dst.shape):
            self.types[idx[d]] = INT
            self.emit(f"for ({idx[d]} = 0; {idx[d]} < {n}; {idx[d]}++) {{", depth + d)
        rhs = element(src, idx) if isinstance(src, Arr) else src.code
        self.emit(f"{element(dst, idx)} = {rhs};", depth + len(idx))
        for d in reversed(range(len(idx))):
            self.emit("}", depth + d)
        return 0

    def augassign(self, s: ast.AugAssign, depth: int) -> int:
        v, f = self.expr(s.value, depth)
        v = self.scalar(v, s)
        op = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}.get(type(s.op))
        if op is None:
            self.fail(s, f"augmented {type(s.op).__name__} is not translated")
        if isinstance(s.target, ast.Name):
            name = s.target.id
            cur = self.env.get(name)
            if isinstance(cur, Const):
                self.fail(s, f"{name} is a constant")
            old = self.types.get(name, INT)
            self.types[name] = REAL if REAL in (old, v.ctype) or op == "/" else INT
            self.emit(f"{name} {op}= {v.code};", depth)
        else:
            lhs = self.lvalue(s.target, depth)
            if isinstance(lhs, Arr):
                self.fail(s, "augmented assignment to a slice")
            self.emit(f"{lhs.code} {op}= {v.code};", depth)
        return f + (1 if v.ctype == REAL or op == "/" else 0)

    def lvalue(self, target, depth):
        if not isinstance(target, ast.Subscript):
            self.fail(target, "assignment target must be a name or an array element")
        base, _ = self.expr(target.value, depth)
        self.unavailable(base, target)
        if isinstance(base, Const):
            self.fail(target, "writes to a constant array")
        if not isinstance(base, Arr):
            self.fail(target, "subscript of a non-array")
        if base.const:
            self.fail(target, "writes to a read-only array")
        return self.index(base, target.slice, depth, target)

    # --- expressions -----------------------------------------------------------------------

    def unavailable(self, v, node):
        if isinstance(v, Missing):
            self.fail(node, f"reads {v.name!r} ({v.why}), which a board controller does not have")

    def scalar(self, v, node) -> Scalar:
        self.unavailable(v, node)
        if isinstance(v, Const):
            if isinstance(v.value, np.ndarray) and v.value.ndim == 0:
                return literal(v.value[()])
            return literal(v.value)
        if isinstance(v, Scalar):
            return v
        self.fail(node, f"needs a number here, got {type(v).__name__}")

    def expr(self, e, depth: int, quiet: bool = False):
        """(value, flops) of expression ``e``; may emit statements (calls of void functions)."""
        if isinstance(e, ast.Constant):
            if isinstance(e.value, (int, float, bool)):
                return Const(e.value), 0
            self.fail(e, f"constant {e.value!r}")
        if isinstance(e, ast.Name):
            return self.name_value(e), 0
        if isinstance(e, ast.Attribute):
            return self.attribute(e, depth), 0
        if isinstance(e, ast.Subscript):
            base, f = self.expr(e.value, depth, quiet)
            if isinstance(base, Const):
                idx = self.const_index(e.slice)
                if idx is not None:
                    try:
                        val = base.value[idx]
                    except (IndexError, TypeError) as err:
                        self.fail(e, f"index {idx}: {err}")
                    return Const(val.item() if isinstance(val, np.generic) else val), f
                if quiet:
                    raise ExportError("runtime index")
                base = self.as_array(base, e)
            self.unavailable(base, e)
            if not isinstance(base, Arr):
                self.fail(e, "subscript of a non-array")
            return self.index(base, e.slice, depth, e), f
        if isinstance(e, ast.Tuple):
            items, f = [], 0
            for x in e.elts:
                v, g = self.expr(x, depth, quiet)
                items.append(v)
                f += g
            if all(isinstance(i, Const) for i in items):
                return Const(tuple(i.value for i in items)), f
            return Pair(tuple(items)), f
        if isinstance(e, ast.BinOp):
            return self.binop(e, depth, quiet)
        if isinstance(e, ast.UnaryOp):
            v, f = self.expr(e.operand, depth, quiet)
            if isinstance(v, Const):
                return Const(_UNARY_PY[type(e.op)](v.value)), f
            v = self.scalar(v, e)
            if isinstance(e.op, ast.Not):
                return Scalar(f"(!{v.code})", INT), f
            return Scalar(f"({_UNARY[type(e.op)]}{v.code})", v.ctype), f
        if isinstance(e, ast.Compare):
            if len(e.ops) != 1:
                self.fail(e, "chained comparison")
            a, f1 = self.expr(e.left, depth, quiet)
            b, f2 = self.expr(e.comparators[0], depth, quiet)
            op = type(e.ops[0])
            if isinstance(a, Const) and isinstance(b, Const):
                return Const(bool(_CMP_PY[op](a.value, b.value))), f1 + f2
            a, b = self.scalar(a, e), self.scalar(b, e)
            return Scalar(f"({a.code} {_CMP[op]} {b.code})", INT), f1 + f2 + (REAL in (a.ctype, b.ctype))
        if isinstance(e, ast.BoolOp):
            vals, f = [], 0
            for x in e.values:
                v, g = self.expr(x, depth, quiet)
                f += g
                if isinstance(v, Const):
                    if isinstance(e.op, ast.And) and not v.value:
                        return Const(False), f
                    if isinstance(e.op, ast.Or) and v.value:
                        return Const(True), f
                    continue
                vals.append(self.scalar(v, e).code)
            if not vals:
                return Const(isinstance(e.op, ast.And)), f
            return Scalar("(" + (" && " if isinstance(e.op, ast.And) else " || ").join(vals) + ")", INT), f
        if isinstance(e, ast.IfExp):
            c, f = self.expr(e.test, depth, quiet)
            if isinstance(c, Const):
                v, g = self.expr(e.body if c.value else e.orelse, depth, quiet)
                return v, f + g
            a, fa = self.expr(e.body, depth, quiet)
            b, fb = self.expr(e.orelse, depth, quiet)
            c, a, b = self.scalar(c, e), self.scalar(a, e), self.scalar(b, e)
            ct = REAL if REAL in (a.ctype, b.ctype) else INT
            return Scalar(f"({c.code} ? {a.code} : {b.code})", ct), f + max(fa, fb)
        if isinstance(e, ast.Call):
            if quiet:
                raise ExportError("call")
            return self.call(e, depth)
        self.fail(e, f"expression {type(e).__name__} is not translated")

    def name_value(self, e: ast.Name):
        n = e.id
        if n in self.env:
            return self.env[n]
        if n in self.types:
            return Scalar(n, self.types[n])
        if n in self.prog.functions:
            return Func(n)
        if n in self.prog.globals:
            return Const(self.prog.globals[n])
        if n in ("math", "np", "min", "max", "abs", "int", "float", "range", "sincos", "sincos4"):
            return Func(n)
        self.fail(e, f"reads {n!r}, which the exported controller does not have")

    def attribute(self, e: ast.Attribute, depth: int):
        if isinstance(e.value, ast.Name) and e.value.id in ("math", "np") and e.value.id not in self.env:
            if e.value.id == "np" and e.attr in ("nan", "inf", "pi"):
                return Const({"nan": math.nan, "inf": math.inf, "pi": math.pi}[e.attr])
            if e.value.id == "math" and e.attr in ("pi", "inf", "nan"):
                return Const(getattr(math, e.attr))
            return Func(f"{e.value.id}.{e.attr}")
        base, _ = self.expr(e.value, depth)
        self.unavailable(base, e)
        if e.attr == "size":
            if isinstance(base, Arr):
                return Const(base.size)
            if isinstance(base, Const) and isinstance(base.value, np.ndarray):
                return Const(int(base.value.size))
        if e.attr == "shape":
            if isinstance(base, Arr):
                return Const(tuple(base.shape))
            if isinstance(base, Const) and isinstance(base.value, np.ndarray):
                return Const(tuple(base.value.shape))
        if isinstance(base, Const) and hasattr(base.value, "_fields"):
            v = getattr(base.value, e.attr)
            return Const(v.item() if isinstance(v, np.generic) else v)
        if isinstance(base, Struct):
            try:
                return base.get(e.attr)
            except KeyError:
                self.fail(e, f"state has no field {e.attr!r}")
        self.fail(e, f"attribute {e.attr!r} of {type(base).__name__}")

    def as_array(self, v, node) -> Arr:
        if isinstance(v, Arr):
            return v
        if isinstance(v, Const) and isinstance(v.value, np.ndarray):
            return self.prog.constant_array(v.value, "table")
        if isinstance(v, Const) and isinstance(v.value, tuple) and all(isinstance(x, (int, float)) for x in v.value):
            return self.prog.constant_array(np.array(v.value), "table")
        self.fail(node, f"needs an array, got {type(v).__name__}")

    def const_index(self, sl):
        v = None if isinstance(sl, ast.Slice) else self.folded(sl)
        return None if v is None else v.value

    def index(self, base: Arr, sl, depth: int, node):
        items = sl.elts if isinstance(sl, ast.Tuple) else [sl]
        if len(items) > len(base.shape):
            self.fail(node, f"{len(items)} indices into an array of {len(base.shape)} axes")
        offset, terms, shape, strides = base.offset, [], [], []
        for d, it in enumerate(items):
            n, s = base.shape[d], base.strides[d]
            if isinstance(it, ast.Slice):
                if it.step is not None:
                    self.fail(node, "slices with a step")
                lo = 0 if it.lower is None else self.constant_int(it.lower)
                hi = n if it.upper is None else self.constant_int(it.upper)
                if lo is None or hi is None:
                    self.fail(node, "slice bounds must be constants")
                lo, hi = (lo + n if lo < 0 else lo), (hi + n if hi < 0 else hi)
                hi = min(hi, n)
                offset += lo * s
                shape.append(max(hi - lo, 0))
                strides.append(s)
                continue
            v, _ = self.expr(it, depth)
            if isinstance(v, Const):
                i = int(v.value)
                if not -n <= i < n:
                    self.fail(node, f"index {i} out of range {n}")
                offset += (i + n if i < 0 else i) * s
            else:
                v = self.scalar(v, node)
                if s:
                    terms.append(v.code if s == 1 else f"{v.code} * {s}")
        for d in range(len(items), len(base.shape)):
            shape.append(base.shape[d])
            strides.append(base.strides[d])
        if shape:
            if terms:
                self.fail(node, "a view at a runtime index")
            return Arr(base.base, tuple(shape), tuple(strides), base.ctype, base.const, offset)
        idx = " + ".join(([str(offset)] if offset or not terms else []) + terms)
        return Scalar(f"{base.base}[{idx}]", base.ctype)

    def binop(self, e: ast.BinOp, depth: int, quiet: bool):
        a, f1 = self.expr(e.left, depth, quiet)
        b, f2 = self.expr(e.right, depth, quiet)
        op = type(e.op)
        if isinstance(a, Const) and isinstance(b, Const):
            return Const(_BIN_PY[op](a.value, b.value)), f1 + f2
        a, b = self.scalar(a, e), self.scalar(b, e)
        real = REAL in (a.ctype, b.ctype)
        f = f1 + f2
        if op is ast.Pow:
            k = self.const_of(e.right)
            if isinstance(k, int) and 2 <= k <= 4:
                return Scalar("(" + " * ".join([a.code] * k) + ")", a.ctype), f + k - 1
            self.prog.math_used.add("pow")
            return Scalar(f"PL_POW({a.code}, {b.code})", REAL), f + 1
        if op is ast.Div:
            left = a.code if real else f"(pl_real){a.code}"
            return Scalar(f"({left} / {b.code})", REAL), f + 1
        if op is ast.FloorDiv:
            if real:
                self.prog.math_used.add("floor")
                return Scalar(f"PL_FLOOR({a.code} / {b.code})", REAL), f + 2
            return Scalar(f"({a.code} / {b.code})", INT), f  # non-negative operands (sizes, sample counts)
        if op is ast.Mod:
            if real:
                self.fail(e, "real modulo")
            return Scalar(f"({a.code} % {b.code})", INT), f
        if op in _OPS:
            return Scalar(f"({a.code} {_OPS[op]} {b.code})", REAL if real else INT), f + (1 if real else 0)
        self.fail(e, f"operator {op.__name__}")

    def const_of(self, node):
        v = self.folded(node)
        return None if v is None else v.value

    def call(self, e: ast.Call, depth: int):
        fn, _ = self.expr(e.func, depth)
        if e.keywords and not (isinstance(fn, Func) and fn.name in ("np.empty", "np.zeros")):
            self.fail(e, "keyword arguments")
        if not isinstance(fn, Func):
            self.fail(e, "call of a non-function")
        name = fn.name
        if name in ("np.empty", "np.zeros"):
            return self.local_array(e, name == "np.zeros", depth), 0
        args, f = [], 0
        for a in e.args:
            v, g = self.expr(a, depth)
            args.append(v)
            f += g
        if name in ("min", "max", "abs", "int", "float") or name.startswith("math."):
            if all(isinstance(a, Const) for a in args):
                py = {"min": min, "max": max, "abs": abs, "int": int, "float": float}.get(name) or getattr(math, name[5:])
                return Const(py(*[a.value for a in args])), f
            s = [self.scalar(a, e) for a in args]
            if name in ("min", "max"):
                if len(s) != 2:
                    self.fail(e, f"{name} of {len(s)} values")
                a, b = s
                ct = REAL if REAL in (a.ctype, b.ctype) else INT
                cmp = "<" if name == "min" else ">"  # Python: the first argument unless the second is strictly beyond it
                return Scalar(f"({b.code} {cmp} {a.code} ? {b.code} : {a.code})", ct), f + (ct == REAL)
            if name == "abs":
                x = s[0]
                if x.ctype == REAL:
                    self.prog.math_used.add("fabs")
                    return Scalar(f"PL_FABS({x.code})", REAL), f + 1
                return Scalar(f"({x.code} < 0 ? -{x.code} : {x.code})", INT), f
            if name == "int":
                return Scalar(f"((int){s[0].code})", INT), f
            if name == "float":
                return Scalar(f"((pl_real){s[0].code})", REAL), f
            m = name[5:]
            if m not in MATH:
                self.fail(e, f"math.{m} is not translated")
            self.prog.math_used.add(m)
            return Scalar(f"PL_{m.upper()}({', '.join(x.code for x in s)})", REAL), f + 1
        if name in ("sincos", "sincos4"):
            out = []
            vals = [self.scalar(a, e) for a in args]
            for which in ("sin", "cos"):
                for v in vals:
                    self.prog.math_used.add(which)
                    out.append(Scalar(f"PL_V{which.upper()}({v.code})", REAL))
            return Pair(tuple(out)), f + 2 * len(vals)
        if name not in self.prog.functions:
            self.fail(e, f"call of {name}, which is not translated")
        em = specialize(self.prog, name, args)
        passed = []
        for a in args:
            if isinstance(a, Scalar):
                passed.append(a.code)
            elif isinstance(a, Arr):
                passed.append(pointer(a))
            elif isinstance(a, Struct):
                passed += [v.code if isinstance(v, Scalar) else pointer(v) for _, v in a.fields
                           if not isinstance(v, Const)]
        code = f"{em.name}({', '.join(passed)})"
        if em.returns is None:
            self.emit(code + ";", depth)
            return Scalar("", INT), f + em.flops
        return Scalar(code, em.returns), f + em.flops

    def local_array(self, e: ast.Call, zeros: bool, depth: int) -> Arr:
        shape = self.const_of(e.args[0]) if e.args else None
        shape = (shape,) if isinstance(shape, (int, np.integer)) else shape
        if not (isinstance(shape, tuple) and all(isinstance(n, (int, np.integer)) and n >= 0 for n in shape)):
            self.fail(e, "array shapes must be constants")
        ctype = REAL
        for kw in e.keywords:
            if kw.arg == "dtype" and ast.unparse(kw.value) in ("np.int64", "np.intp", "np.int32"):
                ctype = INT
            elif kw.arg == "dtype" and ast.unparse(kw.value) not in ("np.float64", "float"):
                self.fail(e, f"dtype {ast.unparse(kw.value)}")
        shape = tuple(int(n) for n in shape)
        name = f"_a{len(self.arrays)}"
        size = max(int(np.prod(shape, dtype=np.int64)), 1)
        self.arrays.append(f"{'pl_real' if ctype == REAL else 'int'} {name}[{size}];")
        arr = Arr(name, shape, contiguous(shape), ctype, False)
        if zeros and arr.size:
            self.copy(arr, Const(0.0 if ctype == REAL else 0), depth, e)
        return arr


def element(a: Arr, idx: list) -> str:
    terms = [str(a.offset)] if a.offset else []
    terms += [i if s == 1 else f"{i} * {s}" for i, s in zip(idx, a.strides) if s]
    return f"{a.base}[{' + '.join(terms) or '0'}]"


def pointer(a: Arr) -> str:
    return a.base if not a.offset else f"({a.base} + {a.offset})"


def _assigned_names(node) -> list[str]:
    """The names a statement binds (not the arrays it writes into)."""
    targets = node.targets if isinstance(node, ast.Assign) else (
        [node.target] if isinstance(node, (ast.AugAssign, ast.For)) else [])
    out = []
    for t in targets:
        for n in (t.elts if isinstance(t, ast.Tuple) else [t]):
            if isinstance(n, ast.Name):
                out.append(n.id)
    return out


_OPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.FloorDiv: "//", ast.Mod: "%", ast.Pow: "**"}
_BIN_PY = {ast.Add: lambda a, b: a + b, ast.Sub: lambda a, b: a - b, ast.Mult: lambda a, b: a * b,
           ast.Div: lambda a, b: a / b, ast.FloorDiv: lambda a, b: a // b, ast.Mod: lambda a, b: a % b,
           ast.Pow: lambda a, b: a ** b}
_UNARY = {ast.USub: "-", ast.UAdd: "+"}
_UNARY_PY = {ast.USub: lambda a: -a, ast.UAdd: lambda a: +a, ast.Not: lambda a: not a}
_CMP = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">=", ast.Eq: "==", ast.NotEq: "!="}
_CMP_PY = {ast.Lt: lambda a, b: a < b, ast.LtE: lambda a, b: a <= b, ast.Gt: lambda a, b: a > b,
           ast.GtE: lambda a, b: a >= b, ast.Eq: lambda a, b: a == b, ast.NotEq: lambda a, b: a != b}


def _unwrapped(code: str) -> str:
    """``code`` without the parentheses that enclose all of it, if a pair does."""
    if not (code.startswith("(") and code.endswith(")")):
        return code
    depth = 0
    for i, c in enumerate(code):
        depth += (c == "(") - (c == ")")
        if depth == 0 and i < len(code) - 1:
            return code  # the first parenthesis closes before the end: "(a) && (b)"
    return code[1:-1]
