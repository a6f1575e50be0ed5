"""Guards and field values: netmodel expression trees turned into closures, never eval/exec.

The loader compiles every expression of a net once (`compile_expr`) into a Python closure
tree: each node of the netmodel tree becomes a small function of a `Scope`. Running a guard is
then a few calls, with no tree walking and no text evaluation. The closures are built from
data only; nothing a rule or a net file contains is ever executed as code.

Run-time problems (no value yet, a missing field, a type error, division by zero) raise
`EvalError`; the engine catches it, counts it, and treats the guard as false. Problems found
while compiling (an unknown function, a wrong number of arguments, a name the net does not
declare) raise `ExprError`, which the loader reports as a rejected net.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from rulecore.errors import InputError
from rulecore.netmodel import FUNCTIONS, Binary, Call, Const, Expr, Ref, Unary, refs_in

Value = Any  # bool | int | float | str | dict (a message) | list; messages are plain dicts
Fn = Callable[["Scope"], Value]
# What a `Ref(kind="event")` reads: the engine's key of one event binding.
BindingKey = Hashable


class EvalError(InputError):
    """A guard or value that cannot be computed now; `reason` is a stats bucket."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class ExprError(InputError):
    """An expression that can never be computed (found at load time)."""


_MISSING: Any = object()


@dataclass(slots=True)
class Scope:
    """What an expression reads. `latest` is shared by the engine (event binding -> latest
    message); `override_key`/`override_value` let a `where` filter see a candidate message
    before it becomes the latest value."""

    latest: dict[Any, Value] | ElementLatest  # BindingKey -> message
    params: dict[str, Value] = field(default_factory=dict)
    globals: dict[str, Value] = field(default_factory=dict)
    inputs: dict[str, Value] = field(default_factory=dict)
    override_key: BindingKey | None = None
    override_value: Value = None
    # (sub-net, place name) -> is that place marked in the running sub-net this instance
    # started? The engine sets it per instance (a `state` reference reads it).
    child_marked: Callable[[str, str], bool] = field(default=lambda net, place: False)
    # (sub-net, key or ANY_KEY) -> is a run of it that this instance started alive? What
    # `running(net)` and `running_for(net, key)` read (the selector's one run per element).
    child_running: Callable[[str, Any], bool] = field(default=lambda net, key: False)


ANY_KEY: Any = object()  # `running(net)`: a run for any key, or one without a key


class ElementLatest:
    """The latest values as an instance activated for one regulatory element reads them: for
    an event that names an element (`about`), the latest report about *its* element — a
    "not safe" for the next junction neither clears nor replaces this junction's current
    state; for every other event, the engine's shared latest value. Only `.get` is used."""

    __slots__ = ("about_keys", "by_element", "element", "shared")

    def __init__(self, shared: dict[Any, Value], by_element: dict[Any, dict[Any, Value]],
                 about_keys: frozenset[Any], element: Hashable) -> None:
        self.shared, self.by_element = shared, by_element
        self.about_keys, self.element = about_keys, element

    def get(self, key: Any, default: Value = None) -> Value:
        if key in self.about_keys:
            return self.by_element.get(key, {}).get(self.element, default)
        return self.shared.get(key, default)


# A resolver maps an event name of the net to its binding key, or None when undeclared.
Resolver = Callable[[str], BindingKey | None]


def _walk(value: Value, path: tuple[str, ...], what: str) -> Value:
    for part in path:
        if isinstance(value, dict):
            value = value.get(part, _MISSING)
        elif isinstance(value, list) and part.isdigit() and int(part) < len(value):
            value = value[int(part)]
        else:
            value = _MISSING
        if value is _MISSING:
            raise EvalError("missing_field", f"{what} has no field {'.'.join(path)!r}")
    return value


def _compile_ref(ref: Ref, resolve: Resolver, params: set[str], names: set[str]) -> Fn:
    path, what = ref.path, f"{ref.kind} {ref.name!r}"
    if ref.kind == "event":
        key = resolve(ref.name)
        if key is None:
            raise ExprError(f"event {ref.name!r} is used but not bound by the net")

        def event(s: Scope) -> Value:
            v = s.override_value if s.override_key == key else s.latest.get(key, _MISSING)
            if v is _MISSING:
                raise EvalError("no_value", f"no message of event {ref.name!r} yet")
            return _walk(v, path, what) if path else v
        return event
    if ref.kind == "state":
        if len(path) != 1:
            raise ExprError(f"state reference to {ref.name!r} needs exactly one place name")
        place = path[0]

        def state(s: Scope) -> Value:
            return s.child_marked(ref.name, place)
        return state
    if ref.kind == "param":
        if ref.name not in params:
            raise ExprError(f"parameter {ref.name!r} is used but not declared")

        def param(s: Scope) -> Value:
            return _walk(s.params[ref.name], path, what) if path else s.params[ref.name]
        return param
    if ref.name not in names:
        raise ExprError(f"{ref.kind} {ref.name!r} is used but not declared")
    if ref.kind == "global":
        def glob(s: Scope) -> Value:
            v = s.globals.get(ref.name, _MISSING)
            if v is _MISSING:
                raise EvalError("no_value", f"global {ref.name!r} has no value yet")
            return _walk(v, path, what) if path else v
        return glob

    def inp(s: Scope) -> Value:
        v = s.inputs.get(ref.name, _MISSING)
        if v is _MISSING:
            raise EvalError("no_value", f"input {ref.name!r} was not given")
        return _walk(v, path, what) if path else v
    return inp


# --------------------------------------------------------------------------- operators


def _is_num(v: Value) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _num(v: Value, op: str) -> float:
    if not _is_num(v):
        raise EvalError("type_error", f"{op} needs a number, got {type(v).__name__}")
    return v  # type: ignore[no-any-return]


def _bool(v: Value, op: str) -> bool:
    if not isinstance(v, bool):
        raise EvalError("type_error", f"{op} needs true/false, got {type(v).__name__}")
    return v


def _same_kind(a: Value, b: Value, op: str) -> None:
    # Equality across kinds (a string compared with a number) is a type error rather than
    # plain `False`, so a malformed message is counted instead of silently deciding.
    if (_is_num(a) and _is_num(b)) or type(a) is type(b):
        return
    raise EvalError("type_error", f"{op} compares {type(a).__name__} with {type(b).__name__}")


def _order(a: Value, b: Value, op: str) -> None:
    if (_is_num(a) and _is_num(b)) or (isinstance(a, str) and isinstance(b, str)):
        return
    raise EvalError("type_error", f"{op} cannot order {type(a).__name__} and "
                    f"{type(b).__name__}")


def _div(a: Value, b: Value) -> Value:
    if _num(b, "/") == 0:
        raise EvalError("type_error", "division by zero")
    return _num(a, "/") / b


def _mod(a: Value, b: Value) -> Value:
    if _num(b, "%") == 0:
        raise EvalError("type_error", "modulo by zero")
    return _num(a, "%") % b


_ARITH: dict[str, Callable[[Value, Value], Value]] = {
    "+": lambda a, b: (a + b) if isinstance(a, str) and isinstance(b, str)
    else _num(a, "+") + _num(b, "+"),
    "-": lambda a, b: _num(a, "-") - _num(b, "-"),
    "*": lambda a, b: _num(a, "*") * _num(b, "*"),
    "/": _div,
    "%": _mod,
}
_COMPARE: dict[str, Callable[[Value, Value], bool]] = {
    "<": lambda a, b: bool(a < b), "<=": lambda a, b: bool(a <= b),
    ">": lambda a, b: bool(a > b), ">=": lambda a, b: bool(a >= b),
}


def _compile_binary(e: Binary, sub: Callable[[Expr], Fn]) -> Fn:
    left, right, op = sub(e.left), sub(e.right), e.op
    if op == "and":
        return lambda s: _bool(left(s), "and") and _bool(right(s), "and")
    if op == "or":
        return lambda s: _bool(left(s), "or") or _bool(right(s), "or")
    if op in ("==", "!="):
        negate = op == "!="

        def eq(s: Scope) -> Value:
            a, b = left(s), right(s)
            _same_kind(a, b, op)
            return (a != b) if negate else (a == b)
        return eq
    if op in _COMPARE:
        cmp = _COMPARE[op]

        def compare(s: Scope) -> Value:
            a, b = left(s), right(s)
            _order(a, b, op)
            return cmp(a, b)
        return compare
    arith = _ARITH[op]
    return lambda s: arith(left(s), right(s))


# --------------------------------------------------------------------------- functions


def _point(v: Value) -> tuple[float, float]:
    """A Point, a Pose or a PoseStamped (contracts, semantics 11)."""
    if isinstance(v, dict) and "pose" in v:
        v = v["pose"]
    if isinstance(v, dict) and "position" in v:
        v = v["position"]
    if isinstance(v, dict) and "x" in v and "y" in v:
        return _num(v["x"], "distance"), _num(v["y"], "distance")
    raise EvalError("type_error", "distance() needs points, poses or stamped poses")


def _distance(a: Value, b: Value) -> Value:
    (ax, ay), (bx, by) = _point(a), _point(b)
    return math.hypot(ax - bx, ay - by)


def _sqrt(a: Value) -> Value:
    if _num(a, "sqrt") < 0:
        raise EvalError("type_error", "sqrt of a negative number")
    return math.sqrt(a)


_FUNCS: dict[str, Callable[..., Value]] = {
    "distance": _distance,
    "abs": lambda a: abs(_num(a, "abs")),
    "min": lambda a, b: min(_num(a, "min"), _num(b, "min")),
    "max": lambda a, b: max(_num(a, "max"), _num(b, "max")),
    "sqrt": _sqrt,
}


def _compile_running(e: Call, sub: Callable[[Expr], Fn]) -> Fn:
    """`running(net)` / `running_for(net, key)`: the net is named by a constant."""
    want = len(FUNCTIONS[e.fn][0])
    if len(e.args) != want or not isinstance(e.args[0], Const) \
            or not isinstance(e.args[0].value, str):
        raise ExprError(f"{e.fn}() takes a net name (a string constant)"
                        + (" and a key" if want == 2 else ""))
    net = e.args[0].value
    if want == 1:
        return lambda s: s.child_running(net, ANY_KEY)
    key = sub(e.args[1])
    return lambda s: s.child_running(net, key(s))


def _compile_call(e: Call, sub: Callable[[Expr], Fn]) -> Fn:
    if e.fn in ("running", "running_for"):
        return _compile_running(e, sub)
    if e.fn not in FUNCTIONS or e.fn not in _FUNCS:
        raise ExprError(f"unknown function {e.fn!r}")
    want = len(FUNCTIONS[e.fn][0])
    if len(e.args) != want:
        raise ExprError(f"{e.fn}() takes {want} arguments, got {len(e.args)}")
    impl, args = _FUNCS[e.fn], [sub(a) for a in e.args]
    if want == 1:
        (only,) = args
        return lambda s: impl(only(s))
    first, second = args
    return lambda s: impl(first(s), second(s))


def compile_expr(expr: Expr, resolve: Resolver, params: set[str], names: set[str]) -> Fn:
    """A closure computing `expr`. `names` are the declared globals and inputs."""

    def sub(e: Expr) -> Fn:
        if isinstance(e, Const):
            value = e.value
            return lambda s: value
        if isinstance(e, Ref):
            return _compile_ref(e, resolve, params, names)
        if isinstance(e, Unary):
            operand = sub(e.operand)
            if e.op == "not":
                return lambda s: not _bool(operand(s), "not")
            return lambda s: -_num(operand(s), "-")
        if isinstance(e, Binary):
            return _compile_binary(e, sub)
        if isinstance(e, Call):
            return _compile_call(e, sub)
        raise ExprError(f"not an expression: {type(e).__name__}")

    return sub(expr)


def event_refs(expr: Expr | None) -> list[str]:
    """The event names an expression reads (for the engine's immediate-transition index)."""
    return [r.name for r in refs_in(expr) if r.kind == "event"]
