"""The typed syntax tree of a rule file: frozen, slotted dataclasses, each with its `span`.

Nothing from Lark appears here; `rulelang.language.parser` is the only module that sees Lark trees.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal as TLiteral

from rulecore.diagnostics import Span


@dataclass(frozen=True, slots=True)
class Ident:
    """A name as written, with where it was written (for precise carets)."""

    name: str
    span: Span


# --------------------------------------------------------------------------- expressions


@dataclass(frozen=True, slots=True)
class Number:
    value: int | float
    span: Span


@dataclass(frozen=True, slots=True)
class String:
    value: str
    span: Span


@dataclass(frozen=True, slots=True)
class Bool:
    value: bool
    span: Span


Literal = Number | String | Bool


@dataclass(frozen=True, slots=True)
class Name:
    """A dotted name: `pose.pose.position`, `slow_speed`, `element.id`."""

    parts: tuple[Ident, ...]
    span: Span

    @property
    def dotted(self) -> str:
        return ".".join(p.name for p in self.parts)


@dataclass(frozen=True, slots=True)
class CallExpr:
    fn: Ident
    args: tuple[Expr, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class UnaryOp:
    op: str
    operand: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class BinaryOp:
    op: str
    left: Expr
    right: Expr
    span: Span


Expr = Number | String | Bool | Name | CallExpr | UnaryOp | BinaryOp

# --------------------------------------------------------------------------- actions


@dataclass(frozen=True, slots=True)
class FieldValue:
    path: tuple[Ident, ...]
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Arg:
    name: Ident
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class Send:
    command: Ident
    fields: tuple[FieldValue, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class SetVar:
    name: Ident
    value: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class StartTimer:
    timer: Ident
    seconds: Expr
    span: Span


@dataclass(frozen=True, slots=True)
class CancelTimer:
    timer: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class Run:
    net: Ident
    args: tuple[Arg, ...]
    mode: TLiteral["serial", "parallel"]
    span: Span


@dataclass(frozen=True, slots=True)
class Kill:
    net: Ident
    span: Span


Action = Send | SetVar | StartTimer | CancelTimer | Run | Kill

# --------------------------------------------------------------------------- transitions


@dataclass(frozen=True, slots=True)
class MessageTrig:
    event: Ident
    span: Span
    # `on current EVENT`: also the latest report, not only a new one.
    current: bool = False


@dataclass(frozen=True, slots=True)
class TimeoutTrig:
    timer: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class EndedTrig:
    net: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class ImmediateTrig:
    span: Span


Trigger = MessageTrig | TimeoutTrig | EndedTrig | ImmediateTrig


@dataclass(frozen=True, slots=True)
class OnClause:
    """`on TRIGGER [when GUARD] -> TARGETS [priority N] [as NAME] [{ actions }]`."""

    trigger: Trigger
    guard: Expr | None
    targets: tuple[Ident, ...]
    priority: int | None
    name: Ident | None
    actions: tuple[Action, ...]
    span: Span
    # `abort on ...`: it ends the manoeuvre's legality.
    abort: bool = False
    # `on X stay`: an internal transition (no targets; the state is not left).
    stay: bool = False


@dataclass(frozen=True, slots=True)
class Join:
    """`from A, B on ...`: one transition out of several states (a join)."""

    sources: tuple[Ident, ...]
    clause: OnClause
    span: Span


@dataclass(frozen=True, slots=True)
class State:
    name: Ident
    initial: bool
    entry: tuple[Action, ...]
    clauses: tuple[OnClause, ...]
    span: Span


# --------------------------------------------------------------------------- declarations


@dataclass(frozen=True, slots=True)
class Activate:
    event: Ident
    guard: Expr | None
    args: tuple[Arg, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class Interruptible:
    """`interruptible by priority` (by_priority) or `interruptible by A, B` (names)."""

    by_priority: bool
    names: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class ParamRange:
    """`in LOW..HIGH` after a parameter's default: the values a deployment may give it."""

    low: Literal
    high: Literal
    span: Span


@dataclass(frozen=True, slots=True)
class ParamDecl:
    name: Ident
    value: Literal
    span: Span
    range: ParamRange | None = None


@dataclass(frozen=True, slots=True)
class VarDecl:
    name: Ident
    value: Literal
    span: Span


@dataclass(frozen=True, slots=True)
class InputDecl:
    name: Ident
    type: Ident  # a scalar type name or a pkg/msg/Type
    span: Span


@dataclass(frozen=True, slots=True)
class SfMarked:
    state: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class SfNot:
    operand: StateFormula
    span: Span


@dataclass(frozen=True, slots=True)
class SfAnd:
    left: StateFormula
    right: StateFormula
    span: Span


@dataclass(frozen=True, slots=True)
class SfOr:
    left: StateFormula
    right: StateFormula
    span: Span


StateFormula = SfMarked | SfNot | SfAnd | SfOr


@dataclass(frozen=True, slots=True)
class NeverProp:
    name: Ident
    formula: StateFormula
    span: Span


@dataclass(frozen=True, slots=True)
class NeverSendProp:
    name: Ident
    command: Ident
    after: tuple[Ident, ...]
    until: tuple[Ident, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class LeadsToProp:
    name: Ident
    after: Ident
    reach: Ident
    before: Ident
    span: Span


PropertyDecl = NeverProp | NeverSendProp | LeadsToProp


@dataclass(frozen=True, slots=True)
class Behaviour:
    kind: TLiteral["behaviour", "task"]
    name: Ident
    doc: str
    activate: Activate | None
    priority: int | None
    deadline: Expr | None
    forever: bool
    params: tuple[ParamDecl, ...]
    variables: tuple[VarDecl, ...]
    inputs: tuple[InputDecl, ...]
    states: tuple[State, ...]
    joins: tuple[Join, ...]
    properties: tuple[PropertyDecl, ...]
    span: Span
    # `finally { ... }`: the END place's entry actions (run however END is reached).
    finally_actions: tuple[Action, ...] = ()
    # Members that may appear once but were written twice, for a diagnostic.
    repeated: tuple[tuple[str, Span], ...] = ()
    autostart: Span | None = None
    interruptible: Interruptible | None = None
    uninterruptible: tuple[Ident, ...] = ()


@dataclass(frozen=True, slots=True)
class QosSetting:
    """`reliability = best_effort` in a binding's `qos(...)`: the value as written."""

    name: Ident
    value: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class QosDecl:
    """`qos sensor_data(depth = 10)`: a profile (None: `default`) and overrides."""

    profile: Ident | None
    settings: tuple[QosSetting, ...]
    span: Span


@dataclass(frozen=True, slots=True)
class ValidDecl:
    """`distance >= 0` in an event's `valid`: a field path, a comparison, a literal."""

    path: tuple[Ident, ...]
    op: str
    bound: Number | String | Bool
    span: Span


@dataclass(frozen=True, slots=True)
class EventDecl:
    name: Ident
    type: Ident
    topic: Ident
    where: Expr | None
    module: str
    span: Span
    qos: QosDecl | None = None
    valid: tuple[ValidDecl, ...] = ()
    about: tuple[Ident, ...] = ()


@dataclass(frozen=True, slots=True)
class MotionDecl:
    """`motion ROLE(field)`: how a motion command is arbitrated among running behaviours."""

    role: Ident
    field: tuple[Ident, ...]
    span: Span
    range: ParamRange | None = None  # the envelope: `in LOW..HIGH`


@dataclass(frozen=True, slots=True)
class CommandDecl:
    name: Ident
    type: Ident
    topic: Ident
    module: str
    span: Span
    qos: QosDecl | None = None
    motion: MotionDecl | None = None
    # `selects monitor`: the field of the message naming one of the declared monitors.
    selects: Ident | None = None


@dataclass(frozen=True, slots=True)
class MonitorDecl:
    """`monitor pedestrians answers pedestrian, no_pedestrian`: a monitor a `selects` command
    switches on, and the events it answers with."""

    name: Ident
    answers: tuple[Ident, ...]
    module: str
    span: Span


@dataclass(frozen=True, slots=True)
class ElementKindDecl:
    """`element kind traffic_light, stop`: kinds of regulatory element the map reports."""

    names: tuple[Ident, ...]
    module: str
    span: Span


@dataclass(frozen=True, slots=True)
class Interface:
    name: Ident
    messages_from: tuple[String, ...]
    events: tuple[EventDecl, ...]
    commands: tuple[CommandDecl, ...]
    span: Span
    # Properties of the whole executive (start task, selector and behaviours together).
    properties: tuple[PropertyDecl, ...] = ()
    monitors: tuple[MonitorDecl, ...] = ()
    element_kinds: tuple[ElementKindDecl, ...] = ()


@dataclass(frozen=True, slots=True)
class Import:
    name: Ident
    span: Span


@dataclass(frozen=True, slots=True)
class RuleFile:
    path: str
    imports: tuple[Import, ...]
    units: tuple[Interface | Behaviour, ...]
    span: Span
