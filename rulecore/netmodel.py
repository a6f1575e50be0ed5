"""The interpreted binary Petri net: the data every stage after the compiler shares.

A `Net` is what one PNML file holds: P/T structure (places, transitions, arcs as the
transitions' input/output place lists) plus the interpretation RoboGraph adds to it
(triggers, guards, actions, timers, globals, parameters, sub-net calls, priorities) and a
source map back to the rule. Guards and field values are expression *trees*, never source
text: the dispatcher interprets them, nothing evaluates them as Python.

This module imports nothing from the rest of the project, so the dispatcher (which must not
import the compiler) and the checker can both build on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

# --------------------------------------------------------------------------- source map


@dataclass(frozen=True, slots=True)
class SourceRef:
    """Where an element of a net came from: `file:line:col` in a rule (1-based)."""

    file: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


# --------------------------------------------------------------------------- expressions

Scalar = bool | int | float | str
ValueType = Literal["bool", "int", "float", "string", "message", "any"]


@dataclass(frozen=True, slots=True)
class Const:
    """A literal value."""

    value: Scalar


@dataclass(frozen=True, slots=True)
class Ref:
    """A name read at run time.

    kind:
      - ``event``: a field of the latest message of an event (for the event that triggers the
        transition, the triggering message itself); ``name`` is the event, ``path`` the field
        path inside the message (empty: the whole message).
      - ``param``: a net parameter (default in the net, overridable by a deployment).
      - ``global``: a global variable of the running instance.
      - ``input``: start data passed by the run request that started this instance.
      - ``state``: whether the running sub-net ``name`` that this instance started has the
        place named ``path[0]`` marked (false when no such sub-net runs); the selector reads it
        to hold a preemption while a behaviour is in a state it may not be interrupted in.
    """

    kind: Literal["event", "param", "global", "input", "state"]
    name: str
    path: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Unary:
    op: Literal["not", "-"]
    operand: Expr


@dataclass(frozen=True, slots=True)
class Binary:
    op: Literal["and", "or", "==", "!=", "<", "<=", ">", ">=", "+", "-", "*", "/", "%"]
    left: Expr
    right: Expr


@dataclass(frozen=True, slots=True)
class Call:
    """A call of one of the named functions in `FUNCTIONS`."""

    fn: str
    args: tuple[Expr, ...]


Expr = Const | Ref | Unary | Binary | Call

# Named functions a guard may call: name -> (argument types, result type). The engine
# implements exactly these; the compiler type-checks calls against this table.
FUNCTIONS: dict[str, tuple[tuple[ValueType, ...], ValueType]] = {
    "distance": (("message", "message"), "float"),  # planar distance of two points/poses
    "abs": (("float",), "float"),
    "min": (("float", "float"), "float"),
    "max": (("float", "float"), "float"),
    "sqrt": (("float",), "float"),
    # A sub-net of this instance is running: any run of the net / the run for one key
    # (`RunNet.key`): the generated selector starts one behaviour instance per element.
    "running": (("string",), "bool"),
    "running_for": (("string", "any"), "bool"),
}

# --------------------------------------------------------------------------- actions


@dataclass(frozen=True, slots=True)
class Publish:
    """Publish a command message; `fields` are (field path, value) pairs."""

    command: str
    topic: str
    type: str
    fields: tuple[tuple[tuple[str, ...], Expr], ...] = ()


@dataclass(frozen=True, slots=True)
class SetGlobal:
    name: str
    value: Expr


@dataclass(frozen=True, slots=True)
class StartTimer:
    """(Re)start a named timer of the instance; its expiry is a `Timeout` trigger."""

    timer: str
    seconds: Expr


@dataclass(frozen=True, slots=True)
class CancelTimer:
    timer: str


@dataclass(frozen=True, slots=True)
class RunNet:
    """Request a run of another net with start data; `Ended(net)` fires when it reaches END.

    mode ``serial`` waits until the requesting instance's previous run of that net ends;
    ``parallel`` starts at once.
    """

    net: str
    args: tuple[tuple[str, Expr], ...] = ()
    mode: Literal["serial", "parallel"] = "parallel"
    # Keyed runs (the selector's: one behaviour instance per regulatory element): at most one
    # live run of `net` per value of `key` for this instance; `running_for(net, key)` asks.
    key: Expr | None = None
    # Seconds the run may take: then the engine kills it (its `finally` runs) and tells this
    # instance through an `EndedTrigger(net, deadline=True)` transition.
    deadline: Expr | None = None


@dataclass(frozen=True, slots=True)
class KillNet:
    """Kill the instances of `net` this instance started (and their sub-nets); with
    `unless`, only those for which it is false (read in the killed instance's marking:
    `Ref("state", net, (place,))` — the states it may not be interrupted in)."""

    net: str
    unless: Expr | None = None


Action = Publish | SetGlobal | StartTimer | CancelTimer | RunNet | KillNet

# --------------------------------------------------------------------------- triggers


@dataclass(frozen=True, slots=True)
class MessageTrigger:
    """Fires on the arrival of a message of `event` (topic+type, optionally filtered by the
    event's own `where` condition) when `guard` holds.

    ``current``: also fires as soon as the transition becomes enabled when the event's latest
    value is there (the monitor's current state), not only on a new message."""

    event: str
    guard: Expr | None = None
    current: bool = False


@dataclass(frozen=True, slots=True)
class TimeoutTrigger:
    timer: str
    guard: Expr | None = None


@dataclass(frozen=True, slots=True)
class EndedTrigger:
    """Fires when the sub-net `net` that this instance started reaches END (or, with
    `deadline`, when the engine killed it at the deadline of its run)."""

    net: str
    guard: Expr | None = None
    deadline: bool = False


@dataclass(frozen=True, slots=True)
class ImmediateTrigger:
    """Fires as soon as the transition is enabled and `guard` (if any) holds on the current
    globals and latest values: no message is needed."""

    guard: Expr | None = None


Trigger = MessageTrigger | TimeoutTrigger | EndedTrigger | ImmediateTrigger

# --------------------------------------------------------------------------- declarations


Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]


@dataclass(frozen=True, slots=True)
class Qos:
    """The QoS of one binding: a named profile and what the interface overrides of it.
    `resolved()` gives the three policies the endpoint is made with."""

    profile: str = "default"
    reliability: Reliability | None = None
    durability: Durability | None = None
    depth: int | None = None

    def resolved(self) -> tuple[Reliability, Durability, int]:
        base = QOS_PROFILES[self.profile]
        return (self.reliability or base[0], self.durability or base[1],
                base[2] if self.depth is None else self.depth)


# The named profiles of the interface language: rclpy's qos_profile_sensor_data and
# qos_profile_system_default (keep-last 10), and the latched profile ROS 2 users know from
# `ros2 topic pub --qos-durability transient_local` (keep-last 1). History is always keep-last.
QOS_PROFILES: dict[str, tuple[Reliability, Durability, int]] = {
    "default": ("reliable", "volatile", 10),
    "sensor_data": ("best_effort", "volatile", 5),
    "latched": ("reliable", "transient_local", 1),
}
QOS_SETTINGS: dict[str, tuple[str, ...]] = {
    "reliability": ("reliable", "best_effort"),
    "durability": ("volatile", "transient_local"),
    "depth": (),  # a positive integer, at most MAX_QOS_DEPTH
}
MAX_QOS_DEPTH = 10_000  # messages kept; deeper is a mistake (or a hostile net file)
RangeOp = Literal[">=", ">", "<=", "<"]
RANGE_OPS: tuple[RangeOp, ...] = (">=", ">", "<=", "<")


@dataclass(frozen=True, slots=True)
class FieldRange:
    """One bound of a field's physically valid values, as the interface declares it
    (`valid distance >= 0`): `path op bound` must hold for every message of the event. The
    dispatcher drops (and reports) a message that breaks it before any guard sees it; the
    checker may assume it of every value it reads."""

    path: tuple[str, ...]
    op: RangeOp
    bound: float

    def holds(self, value: float) -> bool:
        """False also for NaN (every comparison with NaN is false)."""
        if self.op == ">=":
            return value >= self.bound
        if self.op == ">":
            return value > self.bound
        if self.op == "<=":
            return value <= self.bound
        return value < self.bound

    def __str__(self) -> str:
        return f"{'.'.join(self.path)} {self.op} {self.bound:g}"


@dataclass(frozen=True, slots=True)
class EventBinding:
    """A named event: messages of `type` on `topic`, optionally only those where `where` holds
    (evaluated with the message as the event's own latest value). `ranges`: the valid values
    of its fields (every one must hold; a message breaking one is invalid for the event)."""

    name: str
    topic: str
    type: str
    where: Expr | None = None
    module: str = ""
    source: SourceRef | None = None
    qos: Qos | None = None  # None: the interface says nothing, the dispatcher's default
    ranges: tuple[FieldRange, ...] = ()
    # The field naming the regulatory element a message is about (`element_id`); empty: the
    # event is about no element in particular.
    about: tuple[str, ...] = ()


# How a motion command is arbitrated among the behaviours running at once (the most
# restrictive wins, docs/language.md "Concurrent behaviours"): ``halt`` (an emergency stop),
# ``stop`` (at a line: the nearest wins, by `motion_field`, a distance), ``cap`` (a speed
# limit: the lowest wins, by `motion_field`) and ``go`` (follow the path at up to a speed).
MotionRole = Literal["", "halt", "stop", "cap", "go"]
MOTION_ROLES: tuple[MotionRole, ...] = ("halt", "stop", "cap", "go")


@dataclass(frozen=True, slots=True)
class CommandBinding:
    name: str
    topic: str
    type: str
    module: str = ""
    source: SourceRef | None = None
    qos: Qos | None = None
    motion: MotionRole = ""
    motion_field: tuple[str, ...] = ()
    # `selects monitor`: the field path naming one of `choices`, the monitors the interface
    # declares (empty: the command selects nothing). The compiler checks a literal value;
    # `unknown_choice` is for whoever publishes a computed one.
    selects: tuple[str, ...] = ()
    choices: tuple[str, ...] = ()
    # The command envelope (`motion go(data in 0..40)`): the values the car may be told; the
    # arbiter brings every decision into it (Autoware's vehicle_cmd_gate limits).
    motion_range: tuple[float, float] | None = None


def unknown_choice(binding: CommandBinding,
                   fields: dict[tuple[str, ...], Scalar]) -> str | None:
    """Why a command about to be published names no declared monitor (None: it does, or the
    command selects nothing). `fields` are the values by field path, as the engine has them."""
    if not binding.selects or binding.selects not in fields:
        return None
    value = fields[binding.selects]
    if value in binding.choices:
        return None
    return (f"{binding.name}.{'.'.join(binding.selects)} = {value!r} names no declared "
            f"monitor (declared: {', '.join(binding.choices) or 'none'})")


@dataclass(frozen=True, slots=True)
class Monitor:
    """A declared monitor: the events (readings) it answers a `selects` command with."""

    name: str
    answers: tuple[str, ...]
    source: SourceRef | None = None


@dataclass(frozen=True, slots=True)
class Param:
    """A parameter: its default, and the closed range `low..high` a deployment may set it in
    (`param stop_distance = 30.0 in 5..60`; None: any value of its type)."""

    name: str
    type: ValueType
    default: Scalar
    source: SourceRef | None = None
    range: tuple[float, float] | None = None

    def outside(self, value: Scalar) -> str | None:
        """Why `value` is not in the declared range (None: it is, or there is none)."""
        if self.range is None or isinstance(value, (bool, str)):
            return None
        low, high = self.range
        if low <= value <= high:
            return None
        return f"{value!r} is outside its range {range_text(self.range)}"


def range_text(r: tuple[float, float]) -> str:
    """`5..60`: a parameter range as the language writes it."""
    return "..".join(str(int(x)) if float(x).is_integer() else repr(float(x)) for x in r)


@dataclass(frozen=True, slots=True)
class Variable:
    """A global variable (``kind='global'``) or a start-data input (``kind='input'``)."""

    name: str
    type: ValueType
    initial: Scalar | None = None
    message_type: str = ""  # for message-typed inputs, e.g. rulelang_msgs/msg/RegulatoryElement
    kind: Literal["global", "input"] = "global"
    source: SourceRef | None = None
    # An input that follows its element: each later message of this event about the same
    # element (same `about` field) replaces the value (live distance and position).
    follows: str = ""


@dataclass(frozen=True, slots=True)
class Activation:
    """When the selector starts this behaviour: a message trigger plus a priority; `args`
    are the start data the selector passes (values over the activating message)."""

    trigger: MessageTrigger
    priority: int
    timeout: Expr
    args: tuple[tuple[str, Expr], ...] = ()
    source: SourceRef | None = None
    # Who may interrupt the running behaviour: ``never`` (it runs to END or its deadline),
    # ``priority`` (any behaviour of higher priority) or ``listed`` (the behaviours in `by`).
    interruptible: Literal["never", "priority", "listed"] = "never"
    by: tuple[str, ...] = ()
    # States (place names) in which an interruption waits until the behaviour has left them.
    atomic: tuple[str, ...] = ()


# --------------------------------------------------------------------------- properties


@dataclass(frozen=True, slots=True)
class Marked:
    """State formula atom: the place is marked."""

    place: str


@dataclass(frozen=True, slots=True)
class StateNot:
    operand: StateFormula


@dataclass(frozen=True, slots=True)
class StateAnd:
    left: StateFormula
    right: StateFormula


@dataclass(frozen=True, slots=True)
class StateOr:
    left: StateFormula
    right: StateFormula


StateFormula = Marked | StateNot | StateAnd | StateOr


@dataclass(frozen=True, slots=True)
class Never:
    """Invariant: no reachable marking satisfies `formula`."""

    name: str
    formula: StateFormula
    source: SourceRef | None = None


@dataclass(frozen=True, slots=True)
class NeverSendAfter:
    """No firing publishes `command` while the most recent of the events `after` + `until`
    was one of `after` (e.g. never `proceed` while the last monitor report was a pedestrian)."""

    name: str
    command: str
    after: tuple[str, ...]
    until: tuple[str, ...]
    source: SourceRef | None = None


@dataclass(frozen=True, slots=True)
class LeadsTo:
    """After `after` (an event fired, or a place becoming marked), `reach` becomes marked
    before `before` does (and it is always still possible to reach it)."""

    name: str
    after: str
    after_kind: Literal["event", "place"]
    reach: str
    before: str
    source: SourceRef | None = None


Property = Never | NeverSendAfter | LeadsTo

# --------------------------------------------------------------------------- structure


@dataclass(frozen=True, slots=True)
class Place:
    id: str
    name: str
    initial: bool = False
    end: bool = False
    entry: tuple[Action, ...] = ()
    source: SourceRef | None = None


@dataclass(frozen=True, slots=True)
class Transition:
    id: str
    name: str
    inputs: tuple[str, ...]  # place ids
    outputs: tuple[str, ...]  # place ids
    trigger: Trigger
    actions: tuple[Action, ...] = ()
    priority: int = 0
    source: SourceRef | None = None
    # Declared `abort`: it ends the legality of a manoeuvre (every state must handle it).
    abort: bool = False
    # `on X stay { ... }`: an internal transition of its one state (inputs == outputs): the
    # state is not left, so its entry actions do not run again and the timers its entry
    # started keep running.
    internal: bool = False


NetKind = Literal["behaviour", "task", "selector", "plain"]


@dataclass(frozen=True, slots=True)
class Net:
    """One net. `kind`: a selector-activated ``behaviour``, a ``task`` started by hand (the
    start net), the generated ``selector``, or ``plain`` PNML from another tool."""

    name: str
    kind: NetKind
    places: tuple[Place, ...]
    transitions: tuple[Transition, ...]
    forever: bool = False
    doc: str = ""
    events: tuple[EventBinding, ...] = ()
    commands: tuple[CommandBinding, ...] = ()
    params: tuple[Param, ...] = ()
    variables: tuple[Variable, ...] = ()
    activation: Activation | None = None
    properties: tuple[Property, ...] = ()
    source_file: str = ""
    source: SourceRef | None = None
    # Started by the dispatcher on its own when the bundle loads (`autostart`).
    autostart: bool = False
    # Declared bindings that the interface offered but no element of this net uses are not
    # kept here; the compiler reports them instead.
    extra: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    # ---- lookups (small helpers that every consumer would otherwise rewrite)

    def place(self, place_id: str) -> Place:
        for p in self.places:
            if p.id == place_id:
                return p
        raise KeyError(place_id)

    def transition(self, transition_id: str) -> Transition:
        for t in self.transitions:
            if t.id == transition_id:
                return t
        raise KeyError(transition_id)

    def event(self, name: str) -> EventBinding | None:
        return next((e for e in self.events if e.name == name), None)

    def command(self, name: str) -> CommandBinding | None:
        return next((c for c in self.commands if c.name == name), None)

    @property
    def end_places(self) -> tuple[Place, ...]:
        return tuple(p for p in self.places if p.end)

    @property
    def initial_places(self) -> tuple[Place, ...]:
        return tuple(p for p in self.places if p.initial)


def place_id(net: str, name: str) -> str:
    """Ids come from names, never from counters, so output is stable across edits."""
    return f"{net}.p.{name}"


def transition_id(net: str, name: str) -> str:
    return f"{net}.t.{name}"


def arc_id(source: str, target: str) -> str:
    return f"a.{source}.to.{target}"


def refs_in(expr: Expr | None) -> list[Ref]:
    """Every `Ref` in an expression, in reading order."""
    out: list[Ref] = []

    def walk(e: Expr | None) -> None:
        if e is None:
            return
        if isinstance(e, Ref):
            out.append(e)
        elif isinstance(e, Unary):
            walk(e.operand)
        elif isinstance(e, Binary):
            walk(e.left)
            walk(e.right)
        elif isinstance(e, Call):
            for a in e.args:
                walk(a)

    walk(expr)
    return out


def action_exprs(action: Action) -> list[Expr]:
    """The expressions an action evaluates."""
    if isinstance(action, Publish):
        return [v for _, v in action.fields]
    if isinstance(action, SetGlobal):
        return [action.value]
    if isinstance(action, StartTimer):
        return [action.seconds]
    if isinstance(action, RunNet):
        return [v for _, v in action.args] + [e for e in (action.key, action.deadline)
                                               if e is not None]
    if isinstance(action, KillNet):
        return [] if action.unless is None else [action.unless]
    return []


@dataclass(frozen=True, slots=True)
class Duration:
    """A time a net waits: the `after` of a timer it starts, or a behaviour's deadline.
    `element` is the id of the place or transition that starts it (the net's name for the
    deadline), `source` where that is written."""

    what: str
    seconds: Expr
    element: str
    source: SourceRef | None


def durations(net: Net) -> list[Duration]:
    """Every duration of `net`, in declaration order (places, transitions, the deadline)."""
    out: list[Duration] = []
    owners: list[tuple[tuple[Action, ...], str, SourceRef | None]] = [
        (p.entry, p.id, p.source) for p in net.places]
    owners += [(t.actions, t.id, t.source) for t in net.transitions]
    for actions, element, source in owners:
        out += [Duration(f"timer {a.timer!r}", a.seconds, element, source)
                for a in actions if isinstance(a, StartTimer)]
        out += [Duration(f"the deadline of {a.net!r}", a.deadline, element, source)
                for a in actions if isinstance(a, RunNet) and a.deadline is not None]
    if net.activation is not None:
        out.append(Duration("the deadline", net.activation.timeout, net.name,
                            net.activation.source))
    return out


def static_seconds(expr: Expr, params: dict[str, Scalar]) -> tuple[float, str] | None:
    """A duration's value when it is known before the net runs: a literal (what: ``""``) or a
    parameter, by its value in `params` (what: its name). None when it is computed at run
    time (the engine then reports a non-positive one as it happens)."""
    if isinstance(expr, Unary) and expr.op == "-":
        inner = static_seconds(expr.operand, params)
        return None if inner is None else (-inner[0], inner[1])
    if isinstance(expr, Const) and not isinstance(expr.value, (bool, str)):
        return float(expr.value), ""
    if isinstance(expr, Ref) and expr.kind == "param" and not expr.path:
        value = params.get(expr.name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value), expr.name
    return None


def positive_duration(seconds: float) -> bool:
    """A duration must be a positive, finite number of seconds (NaN is not)."""
    return math.isfinite(seconds) and seconds > 0
