"""The generated selector net (paper, Figs. 4-5), built from the behaviours' activations, with
behaviours running concurrently: one instance per regulatory element in range.

    select --(activation of B, no run of B for this element)--> select
             [kill what B may interrupt (unless in its uninterruptible states),
              run B for the element (keyed by the report's `about` field), under B's deadline]
    select --(end of B)----------------------------------------> select
    select --(B killed at its deadline)------------------------> select   [tell the user]

Three transitions per behaviour (plus the road's speed limit): the selector grows linearly.
`select` stays marked: every behaviour whose activation holds runs, one instance per element
(a signal, its crosswalks and a give-way at one stop line each get theirs), and the motion
commands of everything running are arbitrated by the engine — the nearest stop, else the
lowest speed cap, else the lowest speed to follow the path at (docs/language.md, "Concurrent
behaviours"). The selector's own request is the default behaviour: follow the path at the
road's speed limit once the map manager has reported one (the interface's `speed_limit`
event, if it declares one), else at `default_speed`; a new limit is followed at once.

A behaviour `interruptible by priority` (or by name) does not start while a behaviour that
may interrupt it runs, and is killed (its `finally` runs) when such a behaviour starts, unless
it is in one of its `uninterruptible` states (then it finishes its manoeuvre beside it).
Adding a rule file with an `activate` adds it here with no other change.
"""

from __future__ import annotations

from rulecore import netmodel as nm
from rulecore.diagnostics import Sink
from rulecore.messages import make
from rulelang.compiler.lower import Interface

NAME = "selector"
DEFAULT_COMMAND = "follow_path"
ERROR_COMMAND = "user_error"
DEFAULT_SPEED = 9.0  # m/s, overridable: {selector: {default_speed: ...}}
DEFAULT_SPEED_RANGE = (0.5, 40.0)  # m/s a deployment may set it to (a car's sensible speeds)
LIMIT_EVENT = "speed_limit"  # the map's speed limit where the car is (m/s in `data`), optional
ROAD_LIMIT, LIMIT_KNOWN = "road_limit", "limit_known"  # the limit in force; 1.0 once reported


def _prefixed(expr: nm.Expr, net: str) -> nm.Expr:
    """A behaviour's activation expression, with its parameters renamed `net.param`."""
    if isinstance(expr, nm.Ref):
        if expr.kind == "param":
            return nm.Ref("param", f"{net}.{expr.name}", expr.path)
        return expr
    if isinstance(expr, nm.Unary):
        return nm.Unary(expr.op, _prefixed(expr.operand, net))
    if isinstance(expr, nm.Binary):
        return nm.Binary(expr.op, _prefixed(expr.left, net), _prefixed(expr.right, net))
    if isinstance(expr, nm.Call):
        return nm.Call(expr.fn, tuple(_prefixed(a, net) for a in expr.args))
    return expr


def _params_read(exprs: list[nm.Expr | None]) -> set[str]:
    return {r.name for e in exprs for r in nm.refs_in(e) if r.kind == "param"}


def interrupters(b: nm.Net, behaviours: list[nm.Net]) -> list[nm.Net]:
    """The behaviours that may interrupt `b` while it runs, most urgent first."""
    act = b.activation
    assert act is not None
    out = []
    for a in behaviours:
        other = a.activation
        if a.name == b.name or other is None:
            continue
        if (act.interruptible == "priority" and other.priority > act.priority) or \
                (act.interruptible == "listed" and a.name in act.by):
            out.append(a)
    return out


def _held(b: nm.Net) -> nm.Expr | None:
    """`b` is in a state it may not be interrupted in (a `state` reference to its marking)."""
    act = b.activation
    assert act is not None
    held: nm.Expr | None = None
    for state in act.atomic:
        marked = nm.Ref("state", b.name, (state,))
        held = marked if held is None else nm.Binary("or", held, marked)
    return held


def _and(left: nm.Expr | None, right: nm.Expr) -> nm.Expr:
    return right if left is None else nm.Binary("and", left, right)


def run_key(b: nm.Net, iface: Interface) -> nm.Expr | None:
    """What one instance of `b` is for: the activating report's element (its `about` field),
    or None for a behaviour activated for no element (one instance at most)."""
    act = b.activation
    assert act is not None
    event = iface.events.get(act.trigger.event)
    if event is None or not event.about:
        return None
    return nm.Ref("event", act.trigger.event, event.about)


def _activation(b: nm.Net, behaviours: list[nm.Net], iface: Interface,
                select: str) -> nm.Transition:
    """select -> select on B's activation: B is not running for this element and nothing
    that may interrupt B runs; kills what B interrupts, then runs B."""
    act = b.activation
    assert act is not None
    guard = None if act.trigger.guard is None else _prefixed(act.trigger.guard, b.name)
    key = run_key(b, iface)
    running = nm.Call("running", (nm.Const(b.name),)) if key is None else \
        nm.Call("running_for", (nm.Const(b.name), key))
    guard = _and(guard, nm.Unary("not", running))
    for other in interrupters(b, behaviours):
        guard = _and(guard, nm.Unary("not", nm.Call("running", (nm.Const(other.name),))))
    kills: list[nm.Action] = [nm.KillNet(a.name, _held(a)) for a in behaviours
                              if b in interrupters(a, behaviours)]
    run = nm.RunNet(b.name, tuple((n, _prefixed(v, b.name)) for n, v in act.args),
                    key=key, deadline=_prefixed(act.timeout, b.name))
    return nm.Transition(nm.transition_id(NAME, f"activate_{b.name}"), f"activate_{b.name}",
                         (select,), (select,), nm.MessageTrigger(act.trigger.event, guard),
                         (*kills, run), act.priority, act.source, internal=True)


def build_selector(behaviours: list[nm.Net], iface: Interface, sink: Sink) -> nm.Net | None:
    """The selector for `behaviours` (nets with an activation), or None if none has one."""
    if not behaviours:
        return None
    missing = [c for c in (DEFAULT_COMMAND, ERROR_COMMAND) if c not in iface.commands]
    for c in missing:
        sink.add(make("unknown-command", None, name=c,
                      hint="the generated selector needs it in the interface"))
    if missing:
        return None
    follow = iface.commands[DEFAULT_COMMAND]
    error = iface.commands[ERROR_COMMAND]
    select = nm.place_id(NAME, "select")
    limit = iface.events.get(LIMIT_EVENT)
    speed: nm.Expr = nm.Ref("param", "default_speed")
    variables: list[nm.Variable] = []
    if limit is not None:
        # The road's limit once known, else default_speed: limit_known is 0.0 or 1.0 (the
        # expression language has no conditional, and a limit not yet reported must not
        # leave the command without a speed).
        known = nm.Ref("global", LIMIT_KNOWN)
        speed = nm.Binary("+", nm.Binary("*", known, nm.Ref("global", ROAD_LIMIT)),
                          nm.Binary("*", nm.Binary("-", nm.Const(1.0), known), speed))
        variables += [nm.Variable(ROAD_LIMIT, "float", 0.0),
                      nm.Variable(LIMIT_KNOWN, "float", 0.0)]
    default = nm.Publish(follow.name, follow.topic, follow.type, ((("data",), speed),))
    # Always marked: its entry is the default behaviour's request, made in the step that
    # starts the selector. Its transitions do not leave it (internal): a behaviour starting or
    # ending does not renew the default's request (the arbiter would see nothing new); a new
    # speed limit does, with the limit as its speed.
    places = [nm.Place(select, "select", initial=True, entry=(default,))]
    transitions: list[nm.Transition] = []
    params = [nm.Param("default_speed", "float", DEFAULT_SPEED, None, DEFAULT_SPEED_RANGE)]
    events: dict[str, nm.EventBinding] = {}
    if limit is not None:
        reported = nm.Ref("event", LIMIT_EVENT, ("data",))
        transitions.append(nm.Transition(
            nm.transition_id(NAME, "new_speed_limit"), "new_speed_limit", (select,),
            (select,), nm.MessageTrigger(LIMIT_EVENT, nm.Binary(
                "or", nm.Binary("!=", reported, nm.Ref("global", ROAD_LIMIT)),
                nm.Binary("==", nm.Ref("global", LIMIT_KNOWN), nm.Const(0.0)))),
            (nm.SetGlobal(ROAD_LIMIT, reported), nm.SetGlobal(LIMIT_KNOWN, nm.Const(1.0)),
             default), internal=True))
        events[LIMIT_EVENT] = limit
    # Highest priority first, so the selector reads in the order it decides.
    ordered = sorted(behaviours, key=lambda n: (-n.activation.priority, n.name))  # type: ignore[union-attr]
    for b in ordered:
        act = b.activation
        assert act is not None
        transitions += [
            _activation(b, ordered, iface, select),
            nm.Transition(nm.transition_id(NAME, f"{b.name}_ended"), f"{b.name}_ended",
                          (select,), (select,), nm.EndedTrigger(b.name), source=act.source,
                          internal=True),
            nm.Transition(nm.transition_id(NAME, f"{b.name}_timeout"), f"{b.name}_timeout",
                          (select,), (select,), nm.EndedTrigger(b.name, deadline=True),
                          (nm.Publish(error.name, error.topic, error.type, (
                              (("data",), nm.Const(
                                  f"behaviour {b.name} did not reach END before its "
                                  "deadline; it was killed and the others go on")),
                          )),), source=act.source, internal=True),
        ]
        read = _params_read([act.trigger.guard, act.timeout, *(v for _, v in act.args)])
        params += [nm.Param(f"{b.name}.{p.name}", p.type, p.default, p.source, p.range)
                   for p in b.params if p.name in read]
        for r in nm.refs_in(act.trigger.guard) + [r for _, v in act.args for r in nm.refs_in(v)]:
            if r.kind == "event":
                events[r.name] = iface.events[r.name]
        events[act.trigger.event] = iface.events[act.trigger.event]
    return nm.Net(
        name=NAME,
        kind="selector",
        places=tuple(places),
        transitions=tuple(transitions),
        forever=True,
        doc="Generated: runs every behaviour the traffic situation calls for, one instance per "
            "element, kills each at its deadline; the engine arbitrates their motion commands "
            "with the default behaviour's (follow the path).",
        events=tuple(events[e] for e in sorted(events)),
        commands=tuple(sorted((follow, error), key=lambda c: c.name)),
        params=tuple(params),
        variables=tuple(variables),
        source_file="",
    )
