"""Executable nets: a netmodel `Net` prepared once for the engine (indexes, compiled closures).

`prepare(net)` turns places and transitions into index-based records, compiles every guard,
filter and action value with `dispatcher.engine.expr`, and precomputes the lookups the engine needs
per event (place -> consuming transitions, timer -> timeout transitions, child net -> END
transitions). A net that can never run (an undeclared name, an unknown function, an arc to
nowhere) raises `ProgramError` here, so the loader rejects it before anything runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from dispatcher.engine.expr import ExprError, Fn, Value, compile_expr, event_refs
from rulecore.errors import InputError
from rulecore.messages import make
from rulecore.netmodel import (
    Action,
    Binary,
    CancelTimer,
    EndedTrigger,
    EventBinding,
    Expr,
    FieldRange,
    ImmediateTrigger,
    KillNet,
    MessageTrigger,
    Net,
    Publish,
    Ref,
    RunNet,
    Scalar,
    SetGlobal,
    SourceRef,
    StartTimer,
    TimeoutTrigger,
    Transition,
    durations,
    positive_duration,
    refs_in,
    static_seconds,
)

# An event binding as the engine shares it between nets: two nets that bind the same name to
# the same topic, type, filter and valid ranges share one latest value and one subscription.
BindingKey = tuple[str, str, str, Expr | None, tuple[FieldRange, ...]]


class ProgramError(InputError):
    """A net the engine cannot run; the message names the element."""


@dataclass(frozen=True, slots=True)
class Binding:
    key: BindingKey
    name: str
    topic: str
    type: str
    where: Fn | None
    # Field paths of the message that this net reads somewhere: a message lacking one is
    # malformed for this event (it must not become its latest value).
    reads: frozenset[tuple[str, ...]] = frozenset()
    # The interface's valid ranges of the event's fields: a message outside one is refused.
    ranges: tuple[FieldRange, ...] = ()
    # The field naming the regulatory element a message is about (`about`), or ().
    about: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class XPublish:
    command: str
    topic: str
    type: str
    fields: tuple[tuple[tuple[str, ...], Fn], ...]


@dataclass(frozen=True, slots=True)
class XSet:
    name: str
    value: Fn


@dataclass(frozen=True, slots=True)
class XStartTimer:
    timer: str
    seconds: Fn


@dataclass(frozen=True, slots=True)
class XCancelTimer:
    timer: str


@dataclass(frozen=True, slots=True)
class XRun:
    net: str
    args: tuple[tuple[str, Fn], ...]
    mode: Literal["serial", "parallel"]
    key: Fn | None = None  # one live run per key value (the selector's per element)
    deadline: Fn | None = None  # seconds: then the engine kills the run


@dataclass(frozen=True, slots=True)
class XKill:
    net: str
    unless: Fn | None = None  # read per instance of `net`: true spares it


XAction = XPublish | XSet | XStartTimer | XCancelTimer | XRun | XKill
TriggerKind = Literal["message", "timeout", "ended", "immediate"]


@dataclass(frozen=True, slots=True)
class XPlace:
    index: int
    id: str
    name: str
    end: bool
    entry: tuple[XAction, ...]


@dataclass(frozen=True, slots=True)
class XTransition:
    index: int
    id: str
    name: str
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    kind: TriggerKind
    event: str  # message trigger: the event name
    key: BindingKey | None  # message trigger: its binding
    timer: str  # timeout trigger
    child: str  # ended trigger: the sub-net
    deadline: bool  # ended trigger: the sub-net was killed at its run's deadline
    guard: Fn | None
    actions: tuple[XAction, ...]
    order: tuple[int, int]  # sort key: priority descending, then declaration order
    reads: tuple[BindingKey, ...]  # event bindings the guard reads (immediate index)
    source: SourceRef | None
    current: bool = False  # message trigger that also takes the event's latest value
    # The guard's first conjunct is the compiler's `EVENT.about == INPUT.key` (a reading about
    # this behaviour's own element): (input, key path), so the engine offers the transition
    # only the messages about that element (an index, not a second semantics).
    own_element: tuple[str, tuple[str, ...]] | None = None
    internal: bool = False  # `stay`: the state is not left (no exit, no re-entry)


@dataclass(slots=True)
class Program:
    """One executable net. Immutable after `prepare`; instances share it."""

    net: Net
    name: str
    places: tuple[XPlace, ...]
    transitions: tuple[XTransition, ...]
    initial: tuple[int, ...]
    end_places: frozenset[int]
    consumers: tuple[tuple[int, ...], ...]  # place index -> transitions consuming it
    sources: tuple[int, ...]  # transitions without input places (always enabled)
    bindings: dict[str, Binding]
    timeouts: dict[str, tuple[int, ...]]
    # (sub-net, killed at its deadline) -> the transitions that take that END
    ended: dict[tuple[str, bool], tuple[int, ...]]
    defaults: dict[str, Scalar]
    param_types: dict[str, str]
    globals: dict[str, Scalar]
    children: frozenset[str] = field(default_factory=frozenset)
    # Inputs that follow their element: (input name, binding of the followed event, the
    # field path naming the element in both the input and the event's messages).
    follows: tuple[tuple[str, BindingKey, tuple[str, ...]], ...] = ()
    # Motion commands (car.rl `motion ROLE(field)`): command -> (role, field path). The
    # engine arbitrates them among the instances under one selector (arbiter.py).
    motion: dict[str, tuple[str, tuple[str, ...], tuple[float, float] | None]] = field(
        default_factory=dict)

    def marking_names(self, marking: set[int]) -> tuple[str, ...]:
        return tuple(p.name for p in self.places if p.index in marking)

    def place_index(self, name: str) -> int | None:
        return next((p.index for p in self.places if p.name == name or p.id == name), None)


def binding_key(e: EventBinding) -> BindingKey:
    return (e.name, e.topic, e.type, e.where, e.ranges)


class _Compiler:
    """Compiles the expressions of one net against its declarations."""

    def __init__(self, net: Net) -> None:
        self.net = net
        self.events = {e.name: e for e in net.events}
        self.params = {p.name for p in net.params}
        self.names = {v.name for v in net.variables}
        self.globals = {v.name for v in net.variables if v.kind == "global"}

    def resolve(self, name: str) -> BindingKey | None:
        e = self.events.get(name)
        return None if e is None else binding_key(e)

    def expr(self, e: Expr, where: str) -> Fn:
        try:
            return compile_expr(e, self.resolve, self.params, self.names)
        except ExprError as exc:
            raise ProgramError(f"{where}: {exc}") from None

    def where(self, e: EventBinding) -> Fn | None:
        if e.where is None:
            return None
        # A filter reads only its own message (and constants).
        for name in event_refs(e.where):
            if name != e.name:
                raise ProgramError(f"event {e.name!r}: its filter reads another event {name!r}")
        try:
            return compile_expr(e.where, self.resolve, set(), set())
        except ExprError as exc:
            raise ProgramError(f"event {e.name!r} filter: {exc}") from None

    def action(self, a: Action, where: str) -> XAction:
        if isinstance(a, Publish):
            cmd = self.net.command(a.command)
            if cmd is None or (cmd.topic, cmd.type) != (a.topic, a.type):
                raise ProgramError(f"{where}: command {a.command!r} on {a.topic} ({a.type}) "
                                   "does not match the net's command bindings")
            return XPublish(a.command, a.topic, a.type,
                            tuple((p, self.expr(v, where)) for p, v in a.fields))
        if isinstance(a, SetGlobal):
            if a.name not in self.globals:
                raise ProgramError(f"{where}: sets undeclared global {a.name!r}")
            return XSet(a.name, self.expr(a.value, where))
        if isinstance(a, StartTimer):
            return XStartTimer(a.timer, self.expr(a.seconds, where))
        if isinstance(a, CancelTimer):
            return XCancelTimer(a.timer)
        if isinstance(a, RunNet):
            if a.net == self.net.name:
                raise ProgramError(f"{where}: the net runs itself")
            return XRun(a.net, tuple((n, self.expr(v, where)) for n, v in a.args), a.mode,
                        None if a.key is None else self.expr(a.key, where),
                        None if a.deadline is None else self.expr(a.deadline, where))
        if isinstance(a, KillNet):
            return XKill(a.net, None if a.unless is None else self.expr(a.unless, where))
        raise ProgramError(f"{where}: unknown action {type(a).__name__}")


def _event_reads(net: Net) -> dict[str, set[tuple[str, ...]]]:
    """Event name -> the field paths the decisions of `net` (filters and guards) read from it.

    Commands' field values are left out on purpose: a value that cannot be computed leaves
    its field out and is reported, while a message missing what a *decision* reads must not
    become the event's latest value (it would make later guards read junk)."""
    exprs: list[Expr | None] = [e.where for e in net.events]
    exprs += [t.trigger.guard for t in net.transitions]
    out: dict[str, set[tuple[str, ...]]] = {}
    for ref in (r for e in exprs for r in refs_in(e)):
        if ref.kind == "event" and ref.path:
            out.setdefault(ref.name, set()).add(ref.path)
    return out


def prepare(net: Net) -> Program:
    """The executable form of `net`; raises `ProgramError` when it cannot run."""
    c = _Compiler(net)
    index = {p.id: i for i, p in enumerate(net.places)}
    if len(index) != len(net.places):
        raise ProgramError("two places share an id")
    places = tuple(XPlace(i, p.id, p.name, p.end,
                          tuple(c.action(a, f"place {p.name!r}") for a in p.entry))
                   for i, p in enumerate(net.places))
    if not any(p.initial for p in net.places):
        raise ProgramError("no place is initially marked")
    for d in durations(net):
        known = static_seconds(d.seconds, {})
        if known is not None and not positive_duration(known[0]):
            raise ProgramError(make("duration-not-positive", what=d.what, value=known[0],
                                    origin=f"the number in {d.element}", also="").message)
    reads = _event_reads(net)
    bindings = {e.name: Binding(binding_key(e), e.name, e.topic, e.type, c.where(e),
                                frozenset(reads.get(e.name, ())), e.ranges, e.about)
                for e in net.events}
    transitions = tuple(_transition(c, i, t, index) for i, t in enumerate(net.transitions))
    consumers: list[list[int]] = [[] for _ in places]
    for t in transitions:
        for p in t.inputs:
            consumers[p].append(t.index)
    timeouts: dict[str, list[int]] = {}
    ended: dict[tuple[str, bool], list[int]] = {}
    for t in sorted(transitions, key=lambda t: t.order):
        if t.kind == "timeout":
            timeouts.setdefault(t.timer, []).append(t.index)
        elif t.kind == "ended":
            ended.setdefault((t.child, t.deadline), []).append(t.index)
    follows = []
    for v in net.variables:
        if v.kind == "input" and v.follows:
            followed = c.events.get(v.follows)
            if followed is None or not followed.about:
                raise ProgramError(f"input {v.name!r} follows event {v.follows!r}, which the "
                                   "net does not bind with an `about` field")
            follows.append((v.name, binding_key(followed), followed.about))
    runs = {a.net for p in places for a in p.entry if isinstance(a, XRun)}
    runs |= {a.net for t in transitions for a in t.actions if isinstance(a, XRun)}
    return Program(
        net=net, name=net.name, places=places, transitions=transitions,
        initial=tuple(index[p.id] for p in net.places if p.initial),
        end_places=frozenset(index[p.id] for p in net.places if p.end),
        consumers=tuple(tuple(c_) for c_ in consumers),
        sources=tuple(t.index for t in transitions if not t.inputs),
        bindings=bindings,
        timeouts={k: tuple(v) for k, v in timeouts.items()},
        ended={k: tuple(v) for k, v in ended.items()},
        defaults={p.name: p.default for p in net.params},
        param_types={p.name: p.type for p in net.params},
        globals={v.name: v.initial for v in net.variables
                 if v.kind == "global" and v.initial is not None},
        children=frozenset(runs),
        follows=tuple(follows),
        motion={c.name: (c.motion, c.motion_field, c.motion_range)
                for c in net.commands if c.motion},
    )


def _transition(c: _Compiler, i: int, t: Transition, index: dict[str, int]) -> XTransition:
    where = f"transition {t.name!r}"
    for p in t.inputs + t.outputs:
        if p not in index:
            raise ProgramError(f"{where}: arc to unknown place {p!r}")
    trig = t.trigger
    kind: TriggerKind
    event, timer, child, key, deadline = "", "", "", None, False
    if isinstance(trig, MessageTrigger):
        kind, event = "message", trig.event
        key = c.resolve(trig.event)
        if key is None:
            raise ProgramError(f"{where}: waits for event {trig.event!r}, which the net "
                               "does not bind")
    elif isinstance(trig, TimeoutTrigger):
        kind, timer = "timeout", trig.timer
    elif isinstance(trig, EndedTrigger):
        kind, child, deadline = "ended", trig.net, trig.deadline
    elif isinstance(trig, ImmediateTrigger):
        kind = "immediate"
    else:
        raise ProgramError(f"{where}: unknown trigger {type(trig).__name__}")
    guard = None if trig.guard is None else c.expr(trig.guard, where)
    reads = tuple(k for k in (c.resolve(n) for n in event_refs(trig.guard)) if k is not None)
    own = _own_element(trig.guard, event, c.events.get(event))
    return XTransition(
        index=i, id=t.id, name=t.name,
        inputs=tuple(index[p] for p in t.inputs), outputs=tuple(index[p] for p in t.outputs),
        kind=kind, event=event, key=key, timer=timer, child=child, deadline=deadline,
        guard=guard,
        actions=tuple(c.action(a, where) for a in t.actions),
        order=(-t.priority, i), reads=tuple(dict.fromkeys(reads)), source=t.source,
        current=isinstance(trig, MessageTrigger) and trig.current, internal=t.internal,
        own_element=own)


def _own_element(guard: Expr | None, event: str, binding: EventBinding | None
                 ) -> tuple[str, tuple[str, ...]] | None:
    """(input, key) when `guard` is `EVENT.about == INPUT.key and ...` for the triggering
    event: every message it can fire on is about the element that input names."""
    if binding is None or not binding.about or guard is None:
        return None
    first = guard
    while isinstance(first, Binary) and first.op == "and":
        first = first.left
    if isinstance(first, Binary) and first.op == "==" and isinstance(first.left, Ref) \
            and isinstance(first.right, Ref) and first.left.kind == "event" \
            and first.left.name == event and first.left.path == binding.about \
            and first.right.kind == "input" and first.right.path:
        return first.right.name, first.right.path
    return None


# =========================================================================== params


class ParamError(InputError, ValueError):
    """Deployment parameters that do not fit the nets (unknown name, wrong type, outside the
    parameter's declared range)."""


def resolve_params(progs: Mapping[str, Program],
                   overrides: Mapping[str, Mapping[str, Any]] | None) -> dict[str, dict[str, Value]]:
    """Each net's parameter values: defaults, then `{net: {param: value}}`. A selector's
    `<behaviour>.<param>` also takes `{behaviour: {param: value}}`. Every value must be of
    the parameter's type and inside its declared range (`in LOW..HIGH`), which the checker
    assumes when it proves guards disjoint. Raises `ParamError`. The one validator of
    parameter values: deploy, bundle loading, the dispatcher's start-up and reloads."""
    overrides = overrides or {}
    errors: list[str] = []
    known = {(n, p) for n, prog in progs.items() for p in prog.defaults}
    for prog in progs.values():
        if prog.net.kind == "selector":
            known |= {(b, q) for b, _, q in (p.partition(".") for p in prog.defaults) if q}
    if not isinstance(overrides, Mapping):
        raise ParamError("parameters must be a mapping {net: {param: value}}")
    for net, values in overrides.items():
        if not isinstance(values, Mapping):
            errors.append(f"parameters of {net!r} must be a mapping {{param: value}}")
            continue
        for name in values:
            if (net, name) not in known:
                errors.append(f"net {net!r} has no parameter {name!r}")
    out: dict[str, dict[str, Value]] = {}
    for net, prog in progs.items():
        vals: dict[str, Value] = dict(prog.defaults)
        set_by: dict[str, str] = {}
        for name, type_ in prog.param_types.items():
            behaviour, dot, short = name.partition(".")
            sources = [(behaviour, short)] if dot and prog.net.kind == "selector" else []
            sources.append((net, name))  # applied last: an explicit selector value wins
            for src, key in sources:
                given = overrides.get(src)
                if isinstance(given, Mapping) and key in given:
                    vals[name] = _typed(given[key], type_, f"{src}.{key}", errors)
                    set_by[name] = f"{src}.{key}"
        for p in prog.net.params:
            why = p.outside(vals.get(p.name, p.default))
            if why is not None:
                where = (f"{set_by[p.name]} (set by the deployment)" if p.name in set_by
                         else f"{net}.{p.name} (the net's default)")
                errors.append(f"parameter {where}: {why}")
        errors += _bad_durations(prog.net, vals, set_by)
        out[net] = vals
    if errors:
        raise ParamError("; ".join(dict.fromkeys(errors)))
    return out


def _bad_durations(net: Net, values: dict[str, Value], set_by: dict[str, str]) -> list[str]:
    """Durations that a parameter makes zero or less (or not finite), with where the value
    came from: the deployment's parameters, or the net's default."""
    out: list[str] = []
    for d in durations(net):
        known = static_seconds(d.seconds, values)
        if known is None or not known[1] or positive_duration(known[0]):
            continue
        param = known[1]
        origin = (f"parameter {param} = {values[param]!r}, set by the deployment as "
                  f"{set_by[param]}") if param in set_by else \
            f"parameter {param} = {values[param]!r}, the net's default"
        out.append(f"net {net.name!r}: " + make(
            "duration-not-positive", what=d.what, value=known[0], origin=origin,
            also="").message)
    return out


def _typed(value: Any, type_: str, where: str, errors: list[str]) -> Value:
    ok = {"bool": isinstance(value, bool),
          "int": isinstance(value, int) and not isinstance(value, bool),
          "float": isinstance(value, (int, float)) and not isinstance(value, bool),
          "string": isinstance(value, str)}.get(type_, True)
    if not ok:
        errors.append(f"parameter {where} is a {type_}, got {value!r}")
        return value
    return float(value) if type_ == "float" else value
