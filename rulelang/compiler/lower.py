"""Name resolution and type checking of expressions and actions, lowered to the net model.

A `Scope` says what a name can mean where it is written (an event's latest message, a
parameter, a global, a start-data input, or — inside an event's `where` — a field of the
event's own message). Every problem becomes a diagnostic; lowering carries on with `any`
so that one mistake does not hide the next.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from rulecore import netmodel as nm
from rulecore.diagnostics import Sink, Span
from rulecore.messages import hint_for, make
from rulecore.schemas import POINT_TYPES, FieldType, Schemas
from rulelang.language import ast
from rulelang.language.parser import MAX_EXPR_DEPTH

ANY = FieldType("any")
BOOL = FieldType("bool")
FLOAT = FieldType("float")
INT = FieldType("int")
STRING = FieldType("string")

_NUMERIC = ("int", "float")


def _numeric(t: FieldType) -> bool:
    return t.kind in _NUMERIC or t.kind == "any"


def literal_type(value: nm.Scalar) -> FieldType:
    if isinstance(value, bool):
        return BOOL
    if isinstance(value, int):
        return INT
    if isinstance(value, float):
        return FLOAT
    return STRING


def compatible(target: FieldType, got: FieldType) -> bool:
    """May a value of type `got` be used where `target` is expected?"""
    if "any" in (target.kind, got.kind):
        return True
    if target.kind == "float" and got.kind == "int":
        return True
    if target.kind == "message":
        return got.kind == "message" and got.message == target.message
    return target.kind == got.kind


@dataclass
class Interface:
    """The declarations every rule sees (from the imported interfaces)."""

    events: dict[str, nm.EventBinding] = field(default_factory=dict)
    commands: dict[str, nm.CommandBinding] = field(default_factory=dict)
    schemas: Schemas = field(default_factory=Schemas)
    # Properties of the whole executive, declared in the interface (checked on the composed
    # system by rulelang.analysis.system).
    properties: list[nm.Property] = field(default_factory=list)
    # The declared kinds of regulatory element (where each is declared) and the monitors.
    element_kinds: dict[str, Span] = field(default_factory=dict)
    monitors: dict[str, nm.Monitor] = field(default_factory=dict)

    def is_element_reading(self, event: str) -> bool:
        """A reading about one element: a declared monitor answers with it, or its message
        type is that of an event declared `about` an element."""
        binding = self.events.get(event)
        if binding is None:
            return False
        if any(event in m.answers for m in self.monitors.values()):
            return True
        return any(b.about and b.type == binding.type for b in self.events.values())

    def element_types(self) -> set[str]:
        """Message types whose `kind` field is an element kind: those of the events declared
        `about` an element that have a `kind` field."""
        return {b.type for b in self.events.values() if b.about
                and self.schemas.knows(b.type) and "kind" in self.schemas.fields(b.type)}


@dataclass
class Scope:
    iface: Interface
    params: dict[str, FieldType] = field(default_factory=dict)
    globals: dict[str, FieldType] = field(default_factory=dict)
    inputs: dict[str, FieldType] = field(default_factory=dict)
    # Inside an event's `where`: the event whose message bare field names refer to.
    own_event: str | None = None
    # Renames parameters (the selector reads `crosswalk.activation_distance`).
    param_prefix: str = ""
    used_events: set[str] = field(default_factory=set)

    def names(self) -> list[str]:
        return [*self.iface.events, *self.params, *self.globals, *self.inputs]


class Lowerer:
    """Lowers expressions and actions in one scope, reporting into one sink."""

    def __init__(self, scope: Scope, sink: Sink) -> None:
        self.scope = scope
        self.sink = sink
        self.schemas = scope.iface.schemas
        self.depth = 0
        self.too_deep = False

    # ------------------------------------------------------------------ expressions

    def guard(self, expr: ast.Expr) -> nm.Expr:
        lowered, t = self.expr(expr)
        if t.kind not in ("bool", "any"):
            self.sink.add(make("guard-not-bool", expr.span, got=t.describe()))
        return lowered

    def expr(self, e: ast.Expr) -> tuple[nm.Expr, FieldType]:
        if self.depth == 0:
            self.too_deep = False
        if self.depth >= MAX_EXPR_DEPTH:
            if not self.too_deep:  # once per expression, not once per branch
                self.too_deep = True
                self.sink.add(make("expression-too-deep", e.span, limit=MAX_EXPR_DEPTH))
            return nm.Const(False), ANY
        self.depth += 1
        try:
            return self._expr(e)
        finally:
            self.depth -= 1

    def _expr(self, e: ast.Expr) -> tuple[nm.Expr, FieldType]:
        if isinstance(e, ast.Number):
            return nm.Const(e.value), literal_type(e.value)
        if isinstance(e, ast.String):
            return nm.Const(e.value), STRING
        if isinstance(e, ast.Bool):
            return nm.Const(e.value), BOOL
        if isinstance(e, ast.Name):
            return self.name(e)
        if isinstance(e, ast.CallExpr):
            return self.call(e)
        if isinstance(e, ast.UnaryOp):
            return self.unary(e)
        return self.binary(e)

    def name(self, e: ast.Name) -> tuple[nm.Expr, FieldType]:
        head, rest = e.parts[0], tuple(p.name for p in e.parts[1:])
        s = self.scope
        if s.own_event is not None:
            binding = s.iface.events[s.own_event]
            return nm.Ref("event", s.own_event, tuple(p.name for p in e.parts)), \
                self._field(binding.type, tuple(p.name for p in e.parts), e)
        if head.name in s.params:
            self._no_fields(head, rest, s.params[head.name], e)
            return nm.Ref("param", s.param_prefix + head.name), s.params[head.name]
        if head.name in s.globals:
            self._no_fields(head, rest, s.globals[head.name], e)
            return nm.Ref("global", head.name), s.globals[head.name]
        if head.name in s.inputs:
            t = s.inputs[head.name]
            if rest and t.kind == "message":
                return nm.Ref("input", head.name, rest), self._field(t.message, rest, e)
            self._no_fields(head, rest, t, e)
            return nm.Ref("input", head.name, rest), t
        if head.name in s.iface.events:
            s.used_events.add(head.name)
            return nm.Ref("event", head.name, rest), \
                self._field(s.iface.events[head.name].type, rest, e)
        self.sink.add(make("unknown-name", head.span, name=head.name,
                           hint=hint_for(head.name, s.names(), "names")))
        return nm.Ref("global", head.name), ANY

    def _no_fields(self, head: ast.Ident, rest: tuple[str, ...], t: FieldType,
                   e: ast.Name) -> None:
        if rest and t.kind not in ("message", "any"):
            self.sink.add(make("field-on-scalar", e.span, name=head.name, type=t.describe()))

    def _field(self, type_name: str, path: tuple[str, ...], e: ast.Name) -> FieldType:
        if not self.schemas.knows(type_name):
            return ANY
        result = self.schemas.resolve(type_name, path)
        if isinstance(result, str):
            bad = next((p for p in e.parts if p.name == result), e.parts[-1])
            owner = type_name
            prefix = path[: path.index(result)] if result in path else ()
            resolved = self.schemas.resolve(type_name, prefix)
            if isinstance(resolved, FieldType) and resolved.kind == "message":
                owner = resolved.message
            fields = list(self.schemas.fields(owner)) if self.schemas.knows(owner) else []
            self.sink.add(make("unknown-field", bad.span, type=owner, field=result,
                               hint=hint_for(result, fields, "fields")))
            return ANY
        return result

    def call(self, e: ast.CallExpr) -> tuple[nm.Expr, FieldType]:
        args = [self.expr(a) for a in e.args]
        sig = nm.FUNCTIONS.get(e.fn.name)
        if sig is None:
            self.sink.add(make("unknown-function", e.fn.span, name=e.fn.name,
                               hint=hint_for(e.fn.name, list(nm.FUNCTIONS), "functions")))
            return nm.Call(e.fn.name, tuple(a for a, _ in args)), ANY
        params, result = sig
        if len(params) != len(args):
            self.sink.add(make("bad-arity", e.span, name=e.fn.name, expected=len(params),
                               got=len(args)))
        for want, (_, got), node in zip(params, args, e.args):
            ok = (got.kind in ("message", "any") and
                  (got.kind == "any" or got.message in POINT_TYPES)) if want == "message" \
                else _numeric(got)
            if not ok:
                expected = "a point, pose or stamped pose" if want == "message" else "a number"
                self.sink.add(make("type-mismatch", node.span, op=f"{e.fn.name}()",
                                   expected=expected, got=got.describe(),
                                   hint="pass e.g. pose or element.position"
                                   if want == "message" else None))
        return nm.Call(e.fn.name, tuple(a for a, _ in args)), FieldType(result)

    def unary(self, e: ast.UnaryOp) -> tuple[nm.Expr, FieldType]:
        operand, t = self.expr(e.operand)
        if e.op == "not":
            if t.kind not in ("bool", "any"):
                self.sink.add(make("type-mismatch", e.operand.span, op="not",
                                   expected="a bool", got=t.describe(), hint=None))
            return nm.Unary("not", operand), BOOL
        if not _numeric(t):
            self.sink.add(make("type-mismatch", e.operand.span, op="unary -",
                               expected="a number", got=t.describe(), hint=None))
        return nm.Unary("-", operand), t if _numeric(t) else ANY

    def binary(self, e: ast.BinaryOp) -> tuple[nm.Expr, FieldType]:
        left, lt = self.expr(e.left)
        right, rt = self.expr(e.right)
        node = nm.Binary(e.op, left, right)  # type: ignore[arg-type]
        if e.op in ("and", "or"):
            for side, t in ((e.left, lt), (e.right, rt)):
                if t.kind not in ("bool", "any"):
                    self.sink.add(make("type-mismatch", side.span, op=f"'{e.op}'",
                                       expected="bools", got=t.describe(),
                                       hint="compare it, e.g. `x > 0`"))
            return node, BOOL
        if e.op in ("==", "!="):
            self._check_kind(e, left, right)
            if not (compatible(lt, rt) or compatible(rt, lt)):
                self.sink.add(make("type-mismatch", e.span, op=f"'{e.op}'",
                                   expected="two values of one type",
                                   got=f"{lt.describe()} and {rt.describe()}",
                                   hint=_compare_hint(lt, rt)))
            return node, BOOL
        for side, t in ((e.left, lt), (e.right, rt)):
            if not _numeric(t):
                self.sink.add(make("type-mismatch", side.span, op=f"'{e.op}'",
                                   expected="numbers", got=t.describe(),
                                   hint=_compare_hint(t, FLOAT)))
        if e.op in ("<", "<=", ">", ">="):
            return node, BOOL
        if e.op == "/" or "float" in (lt.kind, rt.kind):
            return node, FLOAT
        return node, INT if lt.kind == rt.kind == "int" else ANY

    def _check_kind(self, e: ast.BinaryOp, left: nm.Expr, right: nm.Expr) -> None:
        """`next_element.kind == "..."` must name a declared element kind."""
        for ref, lit in ((left, e.right), (right, e.left)):
            if not (isinstance(ref, nm.Ref) and ref.path == ("kind",)
                    and isinstance(lit, ast.String)):
                continue
            iface = self.scope.iface
            if ref.kind == "event" and ref.name in iface.events:
                type_ = iface.events[ref.name].type
            elif ref.kind == "input" and ref.name in self.scope.inputs:
                type_ = self.scope.inputs[ref.name].message
            else:
                continue
            if type_ in iface.element_types() and lit.value not in iface.element_kinds:
                self.sink.add(make("unknown-element-kind", lit.span, name=lit.value,
                                   hint=hint_for(lit.value, list(iface.element_kinds),
                                                 "element kinds")))

    # ------------------------------------------------------------------ actions

    def send(self, a: ast.Send) -> nm.Publish | None:
        binding = self.scope.iface.commands.get(a.command.name)
        if binding is None:
            self.sink.add(make("unknown-command", a.command.span, name=a.command.name,
                               hint=hint_for(a.command.name, list(self.scope.iface.commands),
                                             "commands")))
            for f in a.fields:
                self.expr(f.value)
            return None
        fields = []
        for f in a.fields:
            value, got = self.expr(f.value)
            path = tuple(p.name for p in f.path)
            target = self._field(binding.type, path, ast.Name(f.path, f.span))
            if not compatible(target, got):
                self.sink.add(make("assign-type", f.value.span,
                                   target=f"{binding.name}.{'.'.join(path)}",
                                   expected=target.describe(), got=got.describe()))
            fields.append((path, value))
            if path == binding.selects and isinstance(f.value, ast.String) \
                    and f.value.value not in binding.choices:
                self.sink.add(make("unknown-monitor", f.value.span, name=f.value.value,
                                   command=binding.name,
                                   hint=hint_for(f.value.value, binding.choices, "monitors")))
        return nm.Publish(binding.name, binding.topic, binding.type, tuple(fields))

    def set_var(self, a: ast.SetVar) -> nm.SetGlobal:
        value, got = self.expr(a.value)
        target = self.scope.globals.get(a.name.name)
        if target is None:
            self.sink.add(make("unknown-name", a.name.span, name=a.name.name,
                               hint=hint_for(a.name.name, list(self.scope.globals),
                                             "variables (declare with `var`)")))
        elif not compatible(target, got):
            self.sink.add(make("assign-type", a.value.span, target=a.name.name,
                               expected=target.describe(), got=got.describe()))
        return nm.SetGlobal(a.name.name, value)

    def seconds(self, e: ast.Expr, what: str) -> nm.Expr:
        value, t = self.expr(e)
        if not _numeric(t):
            self.sink.add(make("type-mismatch", e.span, op=what, expected="seconds (a number)",
                               got=t.describe(), hint=None))
        return value

    def args(self, args: tuple[ast.Arg, ...]) -> tuple[tuple[str, nm.Expr], ...]:
        return tuple((a.name.name, self.expr(a.value)[0]) for a in args)


def _compare_hint(a: FieldType, b: FieldType) -> str | None:
    if "message" in (a.kind, b.kind):
        return "compare a field of the message, e.g. `velocity.data`"
    if "string" in (a.kind, b.kind):
        return "strings are written in double quotes"
    return None


def span_of(node: ast.Expr | ast.Ident) -> Span:
    return node.span
