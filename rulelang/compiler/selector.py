"""The generated selector net (paper, Figs. 4-5), built from the behaviours' activations.

    select --(activation of B, priority of B)--> run_B      [run B, start B's deadline]
    run_B  --(end of B)------------------------> select     [back to the default behaviour]
    run_B  --(timeout of B's deadline)---------> select     [kill B, tell the user]
    run_B  --(activation of A, priority of A)--> run_A      [kill B (its finally runs), run A]
             only when B is interruptible by A: by priority (A's is higher) or by name, and
             B is in none of its uninterruptible states (a `state` reference to B's marking)

`select` restores the default behaviour (follow the path) each time it is marked: at the road's
speed limit once the map manager has reported one (the interface's `speed_limit` event, if it
declares one), else at `default_speed`. While the default behaviour drives, a new limit is
followed at once (`select --speed_limit, another limit--> select`). Adding a rule file with an
`activate` adds it here with no other change.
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
CURRENT = "current"  # the paper's mainBhvr
DEFAULT_BEHAVIOUR = "follow_path"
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


def _preemptions(b: nm.Net, behaviours: list[nm.Net]) -> list[nm.Transition]:
    """run_B -> run_A for every A that may interrupt B: one firing kills B (its `finally`
    runs, its deadline timer is cancelled with run_B's token) and starts A."""
    act = b.activation
    assert act is not None
    held: nm.Expr | None = None  # B is in a state it may not be interrupted in
    for state in act.atomic:
        marked = nm.Ref("state", b.name, (state,))
        held = marked if held is None else nm.Binary("or", held, marked)
    out = []
    for a in interrupters(b, behaviours):
        other = a.activation
        assert other is not None
        guard = None if other.trigger.guard is None else _prefixed(other.trigger.guard, a.name)
        if held is not None:
            free = nm.Unary("not", held)
            guard = free if guard is None else nm.Binary("and", free, guard)
        name = f"{a.name}_interrupts_{b.name}"
        out.append(nm.Transition(
            nm.transition_id(NAME, name), name, (nm.place_id(NAME, f"run_{b.name}"),),
            (nm.place_id(NAME, f"run_{a.name}"),), nm.MessageTrigger(other.trigger.event, guard),
            (nm.KillNet(b.name),), other.priority, other.source))
    return out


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
    pid = {n: nm.place_id(NAME, n) for n in ("select",)}
    limit = iface.events.get(LIMIT_EVENT)
    speed: nm.Expr = nm.Ref("param", "default_speed")
    variables = [nm.Variable(CURRENT, "string", DEFAULT_BEHAVIOUR)]
    if limit is not None:
        # The road's limit once known, else default_speed: limit_known is 0.0 or 1.0 (the
        # expression language has no conditional, and a limit not yet reported must not
        # leave the command without a speed).
        known = nm.Ref("global", LIMIT_KNOWN)
        speed = nm.Binary("+", nm.Binary("*", known, nm.Ref("global", ROAD_LIMIT)),
                          nm.Binary("*", nm.Binary("-", nm.Const(1.0), known), speed))
        variables += [nm.Variable(ROAD_LIMIT, "float", 0.0),
                      nm.Variable(LIMIT_KNOWN, "float", 0.0)]
    places = [
        # Initially marked: the default behaviour is commanded in the step that starts it.
        nm.Place(pid["select"], "select", initial=True, entry=(
            nm.SetGlobal(CURRENT, nm.Const(DEFAULT_BEHAVIOUR)),
            nm.Publish(follow.name, follow.topic, follow.type, ((("data",), speed),)),
        )),
    ]
    transitions: list[nm.Transition] = []
    params = [nm.Param("default_speed", "float", DEFAULT_SPEED)]
    events: dict[str, nm.EventBinding] = {}
    if limit is not None:
        reported = nm.Ref("event", LIMIT_EVENT, ("data",))
        transitions.append(nm.Transition(
            nm.transition_id(NAME, "new_speed_limit"), "new_speed_limit", (pid["select"],),
            (pid["select"],), nm.MessageTrigger(LIMIT_EVENT, nm.Binary(
                "or", nm.Binary("!=", reported, nm.Ref("global", ROAD_LIMIT)),
                nm.Binary("==", nm.Ref("global", LIMIT_KNOWN), nm.Const(0.0)))),
            (nm.SetGlobal(ROAD_LIMIT, reported), nm.SetGlobal(LIMIT_KNOWN, nm.Const(1.0)))))
        events[LIMIT_EVENT] = limit
    # Highest priority first, so the selector reads in the order it decides.
    ordered = sorted(behaviours, key=lambda n: (-n.activation.priority, n.name))  # type: ignore[union-attr]
    for b in ordered:
        act = b.activation
        assert act is not None
        run_place = nm.place_id(NAME, f"run_{b.name}")
        deadline_timer = f"{b.name}_deadline"
        guard = None if act.trigger.guard is None else _prefixed(act.trigger.guard, b.name)
        places.append(nm.Place(run_place, f"run_{b.name}", entry=(
            nm.SetGlobal(CURRENT, nm.Const(b.name)),
            nm.RunNet(b.name, tuple((n, _prefixed(v, b.name)) for n, v in act.args)),
            nm.StartTimer(deadline_timer, _prefixed(act.timeout, b.name)),
        ), source=act.source))
        transitions += [
            nm.Transition(nm.transition_id(NAME, f"activate_{b.name}"), f"activate_{b.name}",
                          (pid["select"],), (run_place,),
                          nm.MessageTrigger(act.trigger.event, guard), (), act.priority,
                          act.source),
            nm.Transition(nm.transition_id(NAME, f"{b.name}_ended"), f"{b.name}_ended",
                          (run_place,), (pid["select"],), nm.EndedTrigger(b.name),
                          source=act.source),
            nm.Transition(nm.transition_id(NAME, f"{b.name}_timeout"), f"{b.name}_timeout",
                          (run_place,), (pid["select"],), nm.TimeoutTrigger(deadline_timer),
                          (nm.KillNet(b.name),
                           nm.Publish(error.name, error.topic, error.type, (
                               (("data",), nm.Const(
                                   f"behaviour {b.name} did not reach END before its "
                                   "deadline; it was killed and the car follows the path")),
                           ))), source=act.source),
        ]
        transitions += _preemptions(b, ordered)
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
        doc="Generated: starts the behaviour the traffic situation calls for, waits for its "
            "END, kills it on its deadline and falls back to following the path.",
        events=tuple(events[e] for e in sorted(events)),
        commands=tuple(sorted((follow, error), key=lambda c: c.name)),
        params=tuple(params),
        variables=tuple(variables),
        source_file="",
    )
