"""The composed executive: the start task, the generated selector and the behaviours as one model,
with the engine's run / END / kill / priority semantics, and the system properties checked on it.

The analysis never imports the executive, so this module models its semantics from the nets
(docs/contracts.md, "Execution semantics"; `dispatcher/engine/executive.py` is the reference,
and tests/test_system.py checks that every step the real engine takes on the shipped
scenarios is a step of this model). One *step* is what the engine does for one host call:

- a message of a topic, matching a set of its events (their `where` filters decide which):
  every transition enabled on one of those events fires in the engine's order (instances by
  priority, then start order; transitions by priority, then declaration order), if its guard
  holds and it is still enabled when its turn comes;
- the expiry of a running timer of an instance: its enabled timeout transitions fire;
- a guarded immediate transition whose guard became true (a value it reads changed);

and after each, the engine's settling at that instant: requested runs start (initial
marking, entry actions; an END in the initial marking ends it), END notifications reach the
parent (its `Ended` transition fires when enabled, else the notification waits), enabled
immediate transitions fire, zero-length timers expire. Firing removes the input tokens
(cancelling the timers their places started), adds the output tokens, runs the transition's
actions, then the entry actions of the places it marked; a net that marks END ends, its
children are killed first; a kill (`kill B`, or the death of the parent) ends an instance
after its children, running the publishes and assignments of its END place (its `finally`),
as the engine does. A `current` message transition (`on current EVENT`) may also fire as soon
as it becomes enabled (the event's latest value may or may not be there: both are followed).

Abstractions (each only adds behaviour, so a property proven here holds for the engine):
time is not modelled (any running timer may expire at any step), and guards over latest
values and globals are free; guards over the triggering message are decided jointly by the
solver (`rulelang.analysis.guards`), with parameters at their deployed defaults (the system
checked is the one shipped). Run requests are parallel (a `serial` run is modelled as one).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

from rulecore.bindings import rooted
from rulecore.netmodel import (
    Action,
    Binary,
    Call,
    CancelTimer,
    Const,
    EndedTrigger,
    EventBinding,
    Expr,
    KillNet,
    MessageTrigger,
    Net,
    NeverSendAfter,
    Property,
    Publish,
    Ref,
    RunNet,
    SetGlobal,
    StartTimer,
    TimeoutTrigger,
    Unary,
)
from rulelang.analysis.guards import Answer, Cond, Context, solve

MAX_FOLLOWUPS = 1000  # the engine's bound on immediate firings of one instance in one step
MAX_DEPTH = 16  # the engine's nesting bound of sub-net runs
# Two instances of one net started by one parent at once is already a flaw the properties
# show; more than this many instances alive at once are not explored further (incomplete).
MAX_INSTANCES = 8
# Behaviours run at once under the selector (one per element ahead), their motion commands
# arbitrated by the engine. The model follows each behaviour running alone under the start
# task and the selector, and each pair where one may interrupt the other (the preempted one
# in a state it may not be interrupted in, or dying): what the properties speak of — a motion
# command from outside the arbitration against a held stop, a deadline, a kill's `finally`
# before the preempting behaviour commands — is decided within those; the arbiter's fold of
# requests is the engine's (dispatcher/engine/arbiter.py, tests/test_arbiter.py). It keeps
# the model linear in the behaviours, so a rulebook of hundreds checks on every `rulelang
# check` (docs/checker.md, "Concurrent behaviours").
DEFAULT_MAX_STATES = 1_000_000

# --------------------------------------------------------------------------- prepared nets


@dataclass(frozen=True)
class _T:
    index: int
    name: str
    pre: int
    post: int
    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    kind: str  # message | timeout | ended | immediate
    event: str
    timer: str
    child: str
    deadline: bool  # ended: the child was killed at its run's deadline
    guard: Expr | None
    actions: tuple[Action, ...]
    order: tuple[int, int]
    current: bool = False
    internal: bool = False  # `stay`: no exit (timers run on), no re-entry


@dataclass
class _Net:
    net: Net
    trans: list[_T]
    entry: list[tuple[Action, ...]]
    initial: int
    end: int
    by_event: dict[str, list[int]] = field(default_factory=dict)
    by_timer: dict[str, list[int]] = field(default_factory=dict)
    by_child: dict[tuple[str, bool], list[int]] = field(default_factory=dict)
    immediate: list[int] = field(default_factory=list)
    motion: dict[str, str] = field(default_factory=dict)  # command -> its motion role


def _qualify(expr: Expr | None, net: str) -> Expr | None:
    """Parameters, globals and inputs are per net: name them `net.name` in a joint query."""
    if expr is None:
        return None
    if isinstance(expr, Ref):
        if expr.kind == "event":
            return expr
        return Ref(expr.kind, f"{net}.{expr.name}", expr.path)
    if isinstance(expr, Unary):
        return Unary(expr.op, _qualify(expr.operand, net))  # type: ignore[arg-type]
    if isinstance(expr, Binary):
        return Binary(expr.op, _qualify(expr.left, net),  # type: ignore[arg-type]
                      _qualify(expr.right, net))  # type: ignore[arg-type]
    return expr


def _prepare(net: Net) -> _Net:
    bit = {p.id: 1 << i for i, p in enumerate(net.places)}
    pos = {p.id: i for i, p in enumerate(net.places)}
    trans = []
    for i, t in enumerate(net.transitions):
        trig = t.trigger
        kind = ("message" if isinstance(trig, MessageTrigger) else "timeout"
                if isinstance(trig, TimeoutTrigger) else "ended"
                if isinstance(trig, EndedTrigger) else "immediate")
        trans.append(_T(
            i, t.name, sum(bit[p] for p in set(t.inputs)), sum(bit[p] for p in set(t.outputs)),
            tuple(pos[p] for p in t.inputs), tuple(pos[p] for p in t.outputs), kind,
            trig.event if isinstance(trig, MessageTrigger) else "",
            trig.timer if isinstance(trig, TimeoutTrigger) else "",
            trig.net if isinstance(trig, EndedTrigger) else "",
            isinstance(trig, EndedTrigger) and trig.deadline,
            _qualify(trig.guard, net.name), t.actions, (-t.priority, i),
            isinstance(trig, MessageTrigger) and trig.current, t.internal))
    sn = _Net(net, trans, [p.entry for p in net.places],
              sum(bit[p.id] for p in net.initial_places), sum(bit[p.id] for p in net.end_places))
    for xt in sorted(trans, key=lambda x: x.order):
        if xt.kind == "message":
            sn.by_event.setdefault(xt.event, []).append(xt.index)
        elif xt.kind == "timeout":
            sn.by_timer.setdefault(xt.timer, []).append(xt.index)
        elif xt.kind == "ended":
            sn.by_child.setdefault((xt.child, xt.deadline), []).append(xt.index)
        else:
            sn.immediate.append(xt.index)
    sn.motion = {c.name: c.motion for c in net.commands if c.motion}
    return sn


# --------------------------------------------------------------------------- states

# One instance: (net, parent position or -1, marking, running timers (timer, place or -1,
# due now), END notifications waiting (net, killed at its deadline), its motion request's
# role ("" none; under a selector, arbitrated)). A state: the instances in start order.
Inst = tuple[str, int, int, tuple[tuple[str, int, bool], ...], tuple[tuple[str, bool], ...],
             str]
State = tuple[Inst, ...]
# The engine's timer of a run with a deadline (dispatcher/engine/executive.py DEADLINE_TIMER).
DEADLINE_TIMER = "<deadline>"
# The arbiter's order of motion roles, most restrictive first (dispatcher/engine/arbiter.py).
ROLE_ORDER = ("halt", "stop", "cap", "go")


class _I:
    """A mutable instance while a step is computed."""

    __slots__ = ("alive", "children", "fresh", "marking", "net", "parent", "pending", "role",
                 "timers")

    def __init__(self, net: str, parent: _I | None, marking: int = 0) -> None:
        self.net, self.parent, self.marking = net, parent, marking
        self.timers: dict[str, tuple[int, bool]] = {}
        self.pending: list[tuple[str, bool]] = []
        self.children: list[_I] = []
        self.alive = True
        self.role = ""
        # `current` transitions enabled in this step: they may fire on the latest value
        self.fresh: list[int] = []

    def group(self, sysm: System) -> _I | None:
        """The selector instance whose arbiter hears its motion commands, if any."""
        inst: _I | None = self
        while inst is not None:
            if sysm.nets[inst.net].net.kind == "selector":
                return inst
            inst = inst.parent
        return None


Label = tuple[str, ...]  # ("fire", net, transition) | ("publish", net, command) | ...


class _Choices:
    """The guard outcomes of one step: replayed from a prefix, then False, recording where a
    choice was made so that every combination is enumerated."""

    def __init__(self, prefix: list[bool]) -> None:
        self.prefix, self.taken = prefix, list[bool]()
        self.message: list[tuple[Cond, bool]] = []

    def choose(self) -> bool:
        value = self.prefix[len(self.taken)] if len(self.taken) < len(self.prefix) else False
        self.taken.append(value)
        return value


@dataclass
class Outcome:
    state: State
    labels: tuple[Label, ...]
    answer: Answer | None  # the message's values (a witness), for a message step


class System:
    """The composed model of `nets` run from the `roots` (the manifest's start nets)."""

    def __init__(self, nets: list[Net], roots: list[str]) -> None:
        # Topics as the executive spells them (relative ones resolved in the root namespace),
        # so the model's messages are the engine's and a counterexample is a valid scenario.
        nets = [rooted(n)[0] for n in nets]
        self.nets = {n.name: _prepare(n) for n in nets}
        self.roots = [r for r in roots if r in self.nets]
        topics: dict[str, list[str]] = {}
        self.events: dict[str, EventBinding] = {}
        for n in nets:
            for e in n.events:
                if e.name not in self.events:
                    self.events[e.name] = e
                    topics.setdefault(e.topic, []).append(e.name)
        self.topics = topics
        params = tuple(Binary("==", Ref("param", f"{n.name}.{p.name}"), Const(p.default))
                       for n in nets for p in n.params)
        self.ctx = Context(
            topics={e.name: e.topic for e in self.events.values()},
            wheres={e.name: e.where for e in self.events.values() if e.where is not None},
            types={f"param:{n.name}.{p.name}": p.type for n in nets for p in n.params},
            field_ranges={e.name: tuple(Binary(r.op, Ref("event", e.name, r.path),
                                               Const(r.bound)) for r in e.ranges)
                          for e in self.events.values() if e.ranges},
            param_ranges=params)
        self._cache: dict[tuple[Any, ...], Answer] = {}
        self._run_calls: dict[int, bool] = {}
        self._by_id: dict[int, int] = {}
        self._by_tree: dict[Expr | None, int] = {}
        self._run_subst: dict[tuple[int, frozenset[str]], Expr] = {}
        self._free: dict[tuple[str, int, bool], bool] = {}
        self.durations = {(n.name, a.timer): _duration(a.seconds, n) for n in nets
                          for a in all_actions(n) if isinstance(a, StartTimer)}
        # Behaviour -> the behaviours its activation may kill (it may run beside them while
        # they are in a state that may not be interrupted).
        # (As the behaviours declare it, whatever the selector does with it: a selector that
        # kills late is what the model must show.)
        self.preempts: dict[str, set[str]] = {}
        acts = {n.name: n.activation for n in nets if n.activation is not None}
        for victim, va in acts.items():
            for name, a in acts.items():
                if name != victim and ((va.interruptible == "priority" and a.priority >
                                        va.priority) or (va.interruptible == "listed"
                                                         and name in va.by)):
                    self.preempts.setdefault(name, set()).add(victim)
        # The command each motion role is told to the car with (car.rl `motion ...`).
        self.role_commands: dict[str, str] = {}
        for n in nets:
            for c in n.commands:
                if c.motion:
                    self.role_commands.setdefault(c.motion, c.name)

    # ---- the initial state and the steps

    def initial(self) -> Outcome:
        w = _Work(self, [], _Choices([]))
        for r in self.roots:
            w.runs.append((r, None, False))
        w.settle()
        return Outcome(w.freeze(), tuple(w.labels), None)

    def external(self, state: State, observed: frozenset[str] = frozenset()
                 ) -> Iterator[tuple[Any, ...]]:
        """Every external step possible in `state`: (kind, ...). Messages of events nobody
        waits for change nothing, and are stepped only for `observed` events (a property's)."""
        listening: set[str] = set()
        for net, _, m, timers, _, _ in state:
            sn = self.nets[net]
            for ev, ts in sn.by_event.items():
                if any(m & sn.trans[t].pre == sn.trans[t].pre for t in ts):
                    listening.add(ev)
        for topic, events in self.topics.items():
            for k in range(1, len(events) + 1):
                for subset in combinations(events, k):
                    if set(subset) & (listening | observed):
                        yield ("message", topic, subset)
        for pos, (net, _, m, timers, _, _) in enumerate(state):
            for timer, _, _ in timers:
                yield ("timeout", pos, timer)
            sn = self.nets[net]
            for ti in sn.immediate:
                t = sn.trans[ti]
                if t.guard is not None and m & t.pre == t.pre:
                    yield ("immediate", pos, ti)

    def step(self, state: State, ext: tuple[Any, ...]) -> list[Outcome]:
        """Every outcome of the external step `ext` in `state` (one per feasible choice of
        guard outcomes)."""
        out: list[Outcome] = []
        todo: list[list[bool]] = [[]]
        while todo:
            prefix = todo.pop()
            choices = _Choices(prefix)
            w = _Work(self, _thaw(state), choices)
            try:
                w.external(ext)
                w.settle()
            except _Unsat:
                continue  # every way on from this choice is infeasible too
            for i in range(len(prefix), len(choices.taken)):
                todo.append(choices.taken[:i] + [True])
            answer = None
            if not w.feasible:
                continue
            if ext[0] == "message":
                answer = self._message_answer(ext, choices.message)
                if not answer.sat:
                    continue
            out.append(Outcome(w.freeze(), tuple(w.labels), answer))
        return out

    def _message_answer(self, ext: tuple[Any, ...], chosen: list[tuple[Cond, bool]]) -> Answer:
        _, topic, subset = ext
        conds = []
        for ev in self.topics[topic]:
            where = self.ctx.wheres.get(ev)
            if where is not None:
                conds.append((Cond(where, ev), ev in subset))
            elif ev not in subset:
                return Answer(False, True)  # an event without a filter hears every message
        conds += chosen
        # Conditions by a canonical number: equal trees share one (computed once per object;
        # every condition is an expression the model holds for its lifetime — a guard, a
        # filter, a cached substitution), as repr() of the trees cost more than the solver.
        key = (topic, tuple(sorted(subset)), tuple((self._canon(c.expr), c.trigger, v)
                                                   for c, v in conds))
        if key not in self._cache:
            self._cache[key] = solve([c if v else Cond(Unary("not", c.expr), c.trigger)
                                      for c, v in conds if c.expr is not None], self.ctx)
        return self._cache[key]

    def _canon(self, expr: Expr | None) -> int:
        known = self._by_id.get(id(expr))
        if known is None:
            known = self._by_id[id(expr)] = self._by_tree.setdefault(expr, len(self._by_tree))
        return known

    def runs_known(self, expr: Expr, inst: _I) -> Expr:
        """`_runs_known`, cached per guard and set of running children (guards without a
        `running` call are returned as they are)."""
        calls = self._run_calls.get(id(expr))
        if calls is None:
            calls = self._run_calls[id(expr)] = _has_running(expr)
        if not calls:
            return expr
        key = (id(expr), frozenset(c.net for c in inst.children if c.alive))
        out = self._run_subst.get(key)
        if out is None:
            out = self._run_subst[key] = _runs_known(expr, inst)
        return out

    def guard_can(self, net: str, ti: int, value: bool) -> bool:
        """Can the guard of a non-message transition be `value` (free values)?"""
        key = (net, ti, value)
        if key not in self._free:
            g = self.nets[net].trans[ti].guard
            conds = [Cond(g if value else Unary("not", g))] if g is not None else []
            self._free[key] = solve(conds, self.ctx).sat if conds else value
        return self._free[key]


def all_actions(net: Net) -> Iterator[Action]:
    for p in net.places:
        yield from p.entry
    for t in net.transitions:
        yield from t.actions


def _duration(expr: Expr, net: Net) -> float | None:
    """A timer's length when it is a constant or a parameter (at its default)."""
    if isinstance(expr, Const) and isinstance(expr.value, (int, float)) \
            and not isinstance(expr.value, bool):
        return float(expr.value)
    if isinstance(expr, Ref) and expr.kind == "param" and not expr.path:
        p = next((p for p in net.params if p.name == expr.name), None)
        if p is not None and isinstance(p.default, (int, float)) \
                and not isinstance(p.default, bool):
            return float(p.default)
    return None


def _thaw(state: State) -> list[_I]:
    out: list[_I] = []
    for net, parent, m, timers, pending, role in state:
        inst = _I(net, out[parent] if parent >= 0 else None, m)
        inst.timers = {t: (p, due) for t, p, due in timers}
        inst.pending = list(pending)
        inst.role = role
        if inst.parent is not None:
            inst.parent.children.append(inst)
        out.append(inst)
    return out


def _runs_known(expr: Expr, inst: _I) -> Expr:
    """`expr` with `running(B)` / `running_for(B, key)` decided on `inst`'s children: the model
    keeps one instance per behaviour (a second element's run of the same behaviour is the
    first's twin), so a run for any key is the run."""
    if isinstance(expr, Call) and expr.fn in ("running", "running_for") and expr.args \
            and isinstance(expr.args[0], Const):
        name = expr.args[0].value
        return Const(any(c.alive and c.net == name for c in inst.children))
    if isinstance(expr, Unary):
        return Unary(expr.op, _runs_known(expr.operand, inst))
    if isinstance(expr, Binary):
        return Binary(expr.op, _runs_known(expr.left, inst), _runs_known(expr.right, inst))
    return expr


def _has_running(expr: Expr) -> bool:
    if isinstance(expr, Call):
        return expr.fn in ("running", "running_for") or any(_has_running(a) for a in expr.args)
    if isinstance(expr, Unary):
        return _has_running(expr.operand)
    if isinstance(expr, Binary):
        return _has_running(expr.left) or _has_running(expr.right)
    return False


def _held(expr: Expr, child: _I, sysm: System) -> bool:
    """A kill's `unless` (state references to the child's places, and/or/not) on `child`."""
    if isinstance(expr, Ref) and expr.kind == "state":
        place = expr.path[0] if expr.path else ""
        names = [p.name for p in sysm.nets[child.net].net.places]
        return place in names and bool(child.marking >> names.index(place) & 1)
    if isinstance(expr, Unary) and expr.op == "not":
        return not _held(expr.operand, child, sysm)
    if isinstance(expr, Binary) and expr.op in ("and", "or"):
        left, right = _held(expr.left, child, sysm), _held(expr.right, child, sysm)
        return (left and right) if expr.op == "and" else (left or right)
    return isinstance(expr, Const) and expr.value is True


class _Unsat(Exception):
    """The guard outcomes chosen so far cannot hold together on one message."""


class _Work:
    """One step of the engine on mutable instances (the engine's `_fire`, `_retire`,
    `_settle`, `_follow_up`, read from the nets)."""

    def __init__(self, sysm: System, insts: list[_I], choices: _Choices) -> None:
        self.s, self.insts, self.ch = sysm, insts, choices
        self.labels: list[Label] = []
        self.runs: deque[tuple[str, _I | None, bool]] = deque()
        self.dirty: set[int] = set()
        self.feasible = True
        self.fired: dict[int, int] = {}
        # selector instance -> the role the arbiter told the car last: what the requests of
        # the state the step starts from decide (a function of the state, so not stored)
        self.composite: dict[int, str] = {id(sel): self._top(sel) for sel in insts
                                          if sysm.nets[sel.net].net.kind == "selector"}
        self.ext: tuple[Any, ...] | None = None

    def freeze(self) -> State:
        alive = [i for i in self.insts if i.alive]
        pos = {id(i): k for k, i in enumerate(alive)}
        return tuple((i.net, pos[id(i.parent)] if i.parent is not None else -1, i.marking,
                      tuple(sorted((t, p, d) for t, (p, d) in i.timers.items())),
                      tuple(i.pending), i.role) for i in alive)

    # ---- guards

    def guard(self, inst: _I, t: _T, message: bool) -> bool:
        if t.guard is None:
            return True
        if message:  # decided jointly over the message after the step
            value = self.ch.choose()
            self.ch.message.append((Cond(self.s.runs_known(t.guard, inst), t.event), value))
            if value and self.ext is not None and not self.s._message_answer(
                    self.ext, self.ch.message).sat:
                # Guards only add conditions: no outcome of this step extends these choices.
                raise _Unsat
            return value
        can_true = self.s.guard_can(inst.net, t.index, True)
        can_false = self.s.guard_can(inst.net, t.index, False)
        if can_true and can_false:
            return self.ch.choose()
        return can_true

    # ---- external steps

    def external(self, ext: tuple[Any, ...]) -> None:
        kind = ext[0]
        self.ext = ext if kind == "message" else None
        if kind == "message":
            _, topic, subset = ext
            self.labels.append(("message", topic, ",".join(subset)))
            cands = []
            for k, inst in enumerate(self.insts):
                sn = self.s.nets[inst.net]
                for ev in subset:
                    for ti in sn.by_event.get(ev, ()):
                        t = sn.trans[ti]
                        if inst.marking & t.pre == t.pre:
                            cands.append((k, t.order, inst, t))
            for _, _, inst, t in sorted(cands, key=lambda c: (c[0], c[1])):
                if inst.alive and inst.marking & t.pre == t.pre and self.guard(inst, t, True):
                    self.fire(inst, t)
            # The engine re-checks the immediate transitions that read the message; here
            # every instance is re-checked (their guards are free: a superset).
            self.dirty.update(id(i) for i in self.insts if i.alive)
        elif kind == "timeout":
            _, pos, timer = ext
            inst = self.insts[pos]
            self.labels.append(("timeout", inst.net, timer))
            self.expire(inst, timer)
        else:
            _, pos, ti = ext
            inst = self.insts[pos]
            t = self.s.nets[inst.net].trans[ti]
            if not self.s.guard_can(inst.net, ti, True):
                self.feasible = False
                return
            self.fire(inst, t)

    def expire(self, inst: _I, timer: str) -> None:
        inst.timers.pop(timer, None)
        if timer == DEADLINE_TIMER:
            self.labels.append(("deadline", inst.net))
            self.retire(inst, "killed", deadline=True)
            return
        sn = self.s.nets[inst.net]
        ready = [sn.trans[ti] for ti in sn.by_timer.get(timer, ())
                 if inst.marking & sn.trans[ti].pre == sn.trans[ti].pre]
        for t in ready:  # enabled at the expiry, as the engine takes them
            if inst.alive and inst.marking & t.pre == t.pre and self.guard(inst, t, False):
                self.fire(inst, t)

    # ---- the engine's semantics

    def fire(self, inst: _I, t: _T) -> None:
        before = inst.marking
        for p in t.inputs:
            inst.marking &= ~(1 << p)
            for timer in [k for k, (pl, _) in inst.timers.items() if pl == p and not t.internal]:
                del inst.timers[timer]
        for p in t.outputs:
            if inst.marking >> p & 1:
                self.labels.append(("unsafe", inst.net, t.name))
            inst.marking |= 1 << p
        self.labels.append(("fire", inst.net, t.name))
        self._freshly_enabled(inst, before)
        for a in t.actions:
            self.act(inst, a, -1)
        for p in t.outputs:
            if inst.alive and not t.internal and (not before >> p & 1 or p in t.inputs):
                self.entry(inst, p)
        sn = self.s.nets[inst.net]
        if inst.alive and inst.marking & sn.end:
            self.retire(inst, "ended")
        elif inst.alive:
            self.dirty.add(id(inst))

    def _freshly_enabled(self, inst: _I, before: int) -> None:
        for t in self.s.nets[inst.net].trans:
            if t.current and before & t.pre != t.pre and inst.marking & t.pre == t.pre:
                inst.fresh.append(t.index)

    def entry(self, inst: _I, p: int) -> None:
        for a in self.s.nets[inst.net].entry[p]:
            if inst.alive:
                self.act(inst, a, p)

    def act(self, inst: _I, a: Action, place: int, dying: bool = False) -> None:
        if isinstance(a, Publish):
            role = self.s.nets[inst.net].motion.get(a.command, "")
            if role and inst.group(self.s) is not None:
                # Arbitrated: a request (the arbiter decides what the car is told after the
                # step); one from a finally ends with its instance.
                if not dying:
                    inst.role = role
                    self.labels.append(("request", inst.net, a.command))
                return
            self.labels.append(("publish", inst.net, a.command))
        elif isinstance(a, StartTimer):
            d = self.s.durations.get((inst.net, a.timer))
            inst.timers[a.timer] = (place, d is not None and d <= 0.0)
            self.labels.append(("timer", inst.net, a.timer))
        elif isinstance(a, CancelTimer):
            inst.timers.pop(a.timer, None)
        elif isinstance(a, RunNet):
            self.runs.append((a.net, inst, a.deadline is not None))
        elif isinstance(a, KillNet):
            targets = [c for c in inst.children if c.net == a.net]
            if a.unless is not None:
                targets = [c for c in targets if not _held(a.unless, c, self.s)]
            else:
                inst.pending = [n for n in inst.pending if n[0] != a.net]
                self.runs = deque(r for r in self.runs
                                  if not (r[1] is inst and r[0] == a.net))
            for child in targets:
                self.retire(child, "killed")
        else:  # SetGlobal: the guards that read it are free
            self.dirty.add(id(inst))

    def retire(self, inst: _I, kind: str, deadline: bool = False) -> None:
        if not inst.alive:
            return
        if kind == "killed":
            for child in list(inst.children):
                self.retire(child, "killed")
            sn = self.s.nets[inst.net]
            for p_i, actions in enumerate(sn.entry):
                if sn.end >> p_i & 1 and not inst.marking >> p_i & 1:
                    for a in actions:  # its `finally`: publishes and assignments only
                        if isinstance(a, (Publish, SetGlobal)):
                            self.act(inst, a, -1, dying=True)
        inst.alive = False
        inst.role = ""
        for child in list(inst.children):
            self.retire(child, "killed")
        inst.timers.clear()
        self.labels.append((kind, inst.net))
        parent = inst.parent
        if parent is not None:
            if inst in parent.children:
                parent.children.remove(inst)
            if (kind == "ended" or deadline) and parent.alive:
                parent.pending.append((inst.net, deadline))
                self.dirty.add(id(parent))

    def start(self, net: str, parent: _I | None, deadline: bool = False) -> None:
        if parent is not None:
            parent.pending = [p for p in parent.pending if p[0] != net]  # an old END is stale
        sn = self.s.nets.get(net)
        depth = 0
        p = parent
        while p is not None:
            depth, p = depth + 1, p.parent
        if sn is None or depth > MAX_DEPTH or (parent is not None and not parent.alive):
            self.labels.append(("run-error", net))
            if parent is not None and parent.alive:
                parent.pending.append((net, False))  # counts as over at once, as in the engine
                self.dirty.add(id(parent))
            return
        if any(c.alive and c.net == net for c in (parent.children if parent else ())):
            # The engine would run a second one beside the first; the model reports it and
            # does not follow it (a run per parent and net is what every property assumes).
            self.labels.append(("double-run", parent.net if parent else "", net))
        if sn.net.kind == "behaviour":
            others = {i.net for i in self.insts if i.alive
                      and self.s.nets[i.net].net.kind == "behaviour"}
            if others and not others <= self.s.preempts.get(net, set()):
                self.feasible = False  # beyond what the model follows (above)
                return
        inst = _I(net, parent, sn.initial)
        if deadline:  # the engine kills the run at its deadline: any step may be that one
            inst.timers[DEADLINE_TIMER] = (-1, False)
        self.insts.append(inst)
        if parent is not None:
            parent.children.append(inst)
        self.labels.append(("started", net))
        self._freshly_enabled(inst, 0)
        # As in the engine, a latest value lives only while a running net binds its event:
        # at its start a net's `current` transition can find one only if another running
        # instance binds that event already (nets start in their first state, no delay).
        held = {e.name for i in self.insts if i.alive and i is not inst
                for e in self.s.nets[i.net].net.events}
        inst.fresh = [ti for ti in inst.fresh if sn.trans[ti].event in held]
        for p_i in range(len(sn.entry)):
            if sn.initial >> p_i & 1:
                self.entry(inst, p_i)
        if inst.alive and inst.marking & sn.end:
            self.retire(inst, "ended")
        self.dirty.add(id(inst))

    def settle(self) -> None:
        while True:
            if self.runs:
                net, parent, deadline = self.runs.popleft()
                self.start(net, parent, deadline)
                continue
            ready = [i for i in self.insts if id(i) in self.dirty]
            if ready:
                inst = ready[0]  # the engine's heap of instance ids: start order
                self.dirty.discard(id(inst))
                if inst.alive and self.follow_up(inst):
                    self.dirty.add(id(inst))
                continue
            due = [(i, t) for i in self.insts if i.alive
                   for t, (_, now) in i.timers.items() if now]
            if due:
                self.expire(*due[0])
                continue
            self.arbitrate()
            return

    def _top(self, sel: _I) -> str:
        roles = {i.role for i in self.insts if i.alive and i.role and i.group(self.s) is sel}
        return next((r for r in ROLE_ORDER if r in roles), "")

    def arbitrate(self) -> None:
        """What the arbiter tells the car after the step: the most restrictive role any
        instance under a selector requests, when it changed or was requested again; told on
        behalf of a net requesting it (the label's fourth part says it is the arbiter's)."""
        for sel in [i for i in self.insts if i.alive and self.s.nets[i.net].net.kind == "selector"]:
            top = self._top(sel)
            before = self.composite.get(id(sel), "")
            asked = [lab[1] for lab in self.labels if lab[0] == "request"
                     and self.s.nets[lab[1]].motion.get(lab[2]) == top]
            if top and (top != before or asked):
                holder = asked[-1] if asked else next(
                    i.net for i in self.insts if i.alive and i.role == top
                    and i.group(self.s) is sel)
                self.labels.append(("publish", holder, self.s.role_commands.get(top, top),
                                    "arbiter"))
            self.composite[id(sel)] = top

    def follow_up(self, inst: _I) -> bool:
        if self.fired.get(id(inst), 0) >= MAX_FOLLOWUPS:
            return False
        sn = self.s.nets[inst.net]
        for child in list(inst.pending):
            taking = sn.by_child.get(child) or sn.by_child.get((child[0], False)) or []
            for ti in taking:
                t = sn.trans[ti]
                if inst.marking & t.pre == t.pre and self.guard(inst, t, False):
                    inst.pending.remove(child)
                    self.fire(inst, t)
                    return True
        while inst.fresh:
            t = sn.trans[inst.fresh.pop(0)]
            # the latest value is there and the guard holds on it — or not: both followed
            if inst.marking & t.pre == t.pre and self.ch.choose() and \
                    self.guard(inst, t, False):
                self.fire(inst, t)
                return True
        for ti in sn.immediate:
            t = sn.trans[ti]
            if inst.marking & t.pre == t.pre and self.guard(inst, t, False):
                self.fired[id(inst)] = self.fired.get(id(inst), 0) + 1
                if self.fired[id(inst)] >= MAX_FOLLOWUPS:
                    self.labels.append(("livelock", inst.net))
                    return False
                self.fire(inst, t)
                return True
        return False


# --------------------------------------------------------------------------- exploration


@dataclass(frozen=True)
class Violation:
    """A system property that fails, with the steps that lead there."""

    prop: str  # the property's name
    why: str
    steps: tuple[tuple[tuple[Any, ...], Outcome], ...]  # (external step, its outcome)
    source: Property | None = None  # a declared property
    behaviour: str = ""  # the behaviour a built-in property speaks of
    other: str = ""  # the preempting behaviour (preempted_finally_first)

    def witness(self) -> tuple[str, ...]:
        return tuple(f"{lab[1]}/{lab[2]}" for _, o in self.steps for lab in o.labels
                     if lab[0] == "fire")

    def story(self) -> tuple[str, ...]:
        """One line per step: what happened from outside, then what fired."""
        lines = []
        for ext, o in self.steps:
            fired = ", ".join(f"{lab[1]}/{lab[2]}" for lab in o.labels if lab[0] == "fire")
            what = (f"message {'/'.join(ext[2])} on {ext[1]}" if ext[0] == "message" else
                    f"timeout {o.labels[0][1]}.{ext[2]}" if ext[0] == "timeout" else
                    "an immediate guard becomes true" if ext[0] == "immediate" else
                    "the start nets run")
            lines.append(f"{what}: {fired or 'nothing fires'}")
        return tuple(lines)


@dataclass
class SystemResult:
    states: int = 0
    edges: int = 0
    complete: bool = True
    seconds: float = 0.0
    violations: list[Violation] = field(default_factory=list)
    unsafe: set[tuple[str, str]] = field(default_factory=set)
    livelocks: set[str] = field(default_factory=set)
    system: System | None = None
    pruned: bool = False  # not explored past a violation (the other findings still hold)

    def to_json(self) -> dict[str, Any]:
        return {"net": "system", "reachable_states": self.states, "edges": self.edges,
                "complete": self.complete, "pruned_at_violations": self.pruned,
                "seconds": round(self.seconds, 6)}


def _deadline_kill(sysm: System, parent: tuple[Any, ...], child: tuple[Any, ...]) -> bool:
    """Does `child` run under a deadline whose kill `parent` takes and tells the user about
    (a transition on the deadline END that publishes), or does `parent` have a running timer
    whose enabled timeout kills it and tells the user?"""
    net, _, m, timers, _, _ = parent
    sn = sysm.nets[net]
    if any(t == DEADLINE_TIMER for t, _, _ in child[3]):
        taking = sn.by_child.get((child[0], True), ())
        if any(m & sn.trans[ti].pre == sn.trans[ti].pre and any(
                isinstance(a, Publish) for a in sn.trans[ti].actions) for ti in taking):
            return True
    child_name = child[0]
    running = {t for t, _, _ in timers}
    for timer in running:
        for ti in sn.by_timer.get(timer, ()):
            t = sn.trans[ti]
            if m & t.pre == t.pre and any(isinstance(a, KillNet) and a.net == child_name
                                          for a in t.actions) \
                    and any(isinstance(a, Publish) for a in t.actions):
                return True
    return False


def stop_overridden(o: Outcome, sysm: System) -> tuple[str, str, str] | None:
    """(net, command, holder) when, in a step, a net outside every selector's arbitration
    sends a motion command while an arbitrated instance holds a stop (or a halt) after it:
    the car would get that command beside the stop, which the arbiter cannot see."""
    holders = [i[0] for i in o.state if i[5] in ("halt", "stop")]
    if not holders:
        return None
    motion = {c for sn in sysm.nets.values() for c in sn.motion}
    for lab in o.labels:
        if lab[0] == "publish" and len(lab) < 4 and lab[2] in motion:
            return lab[1], lab[2], holders[0]
    return None


def preemption_out_of_order(labels: tuple[Label, ...], behaviours: set[str]
                            ) -> tuple[str, str] | None:
    """(preempted, preempting) when, in one step, a behaviour that started in it commands
    before another behaviour killed in it has finished dying (its `finally` runs before the
    `killed` label): the car would get the new behaviour's command and then the old one's
    clean-up, which may undo it."""
    started: set[str] = set()
    commanded: list[str] = []
    for lab in labels:
        if lab[0] == "started" and lab[1] in behaviours:
            started.add(lab[1])
        elif lab[0] == "publish" and lab[1] in started and lab[1] not in commanded:
            commanded.append(lab[1])
        elif lab[0] == "killed" and lab[1] in behaviours:
            early = [a for a in commanded if a != lab[1]]
            if early:
                return lab[1], early[0]
    return None


def check_system(nets: list[Net], roots: list[str], properties: list[Property],
                 max_states: int = DEFAULT_MAX_STATES) -> SystemResult:
    """Explore the composed system breadth-first (shortest counterexamples) and check the
    built-in properties (one behaviour at a time; every running behaviour has a deadline that
    kills it and tells the user; a preempted behaviour's `finally` runs before the preempting
    one commands) and the declared `never send ... after ... until ...`."""
    started = time.perf_counter()
    sysm = System(nets, roots)
    behaviours = {n.name for n in nets if n.kind == "behaviour"}
    sends = [p for p in properties if isinstance(p, NeverSendAfter)]
    observed = frozenset(e for p in sends for e in (*p.after, *p.until))
    res = SystemResult(system=sysm)
    first = sysm.initial()
    # A node: (state, one bit per `never send` property: the last of its events was `after`).
    node0 = (first.state, (False,) * len(sends))
    parent: dict[Any, tuple[Any, tuple[Any, ...], Outcome] | None] = {node0: None}
    queue = deque([node0])
    seen_props: set[str] = set()

    def path(node: Any, last: tuple[tuple[Any, ...], Outcome] | None) -> tuple[Any, ...]:
        steps = [] if last is None else [last]
        while parent[node] is not None:
            prev, ext, o = parent[node]  # type: ignore[misc]
            steps.append((ext, o))
            node = prev
        steps.append((("start",), first))
        return tuple(reversed(steps))

    def invariants(node: Any, last: Any) -> bool:
        """Report the built-in invariants `node` breaks; True if it breaks one (the model
        does not explore past a broken invariant: one counterexample per property)."""
        state = node[0]
        broken = False
        alive = [i for i in state if i[0] in behaviours]
        for inst in alive:
            par = state[inst[1]] if inst[1] >= 0 else None
            if par is None or not _deadline_kill(sysm, par, inst):
                broken = True
                key = f"deadline:{inst[0]}"
                if key not in seen_props:
                    seen_props.add(key)
                    res.violations.append(Violation(
                        "every_activation_ends_or_is_killed",
                        f"{inst[0]!r} runs without a running deadline of its parent that "
                        "kills it and tells the user", path(node, last), behaviour=inst[0]))
        return broken

    invariants(node0, None)
    while queue:
        node = queue.popleft()
        state, bits = node
        for ext in list(sysm.external(state, observed)):
            for o in sysm.step(state, ext):
                res.edges += 1
                new_bits = list(bits)
                if ext[0] == "message":
                    for k, p in enumerate(sends):
                        hit = set(ext[2])
                        new_bits[k] = True if hit & set(p.after) else \
                            False if hit & set(p.until) else bits[k]
                double = [lab for lab in o.labels if lab[0] == "double-run"]
                if double and "one_run_at_a_time" not in seen_props:
                    seen_props.add("one_run_at_a_time")
                    res.violations.append(Violation(
                        "one_run_at_a_time", f"{double[0][1]!r} runs {double[0][2]!r} again "
                        "while its previous run is still alive", path(node, (ext, o)),
                        behaviour=double[0][2]))
                if double:
                    res.pruned = True  # not followed further
                    continue
                over = stop_overridden(o, sysm)
                if over and "no_stop_overridden" not in seen_props:
                    seen_props.add("no_stop_overridden")
                    res.violations.append(Violation(
                        "no_stop_overridden", f"{over[0]!r} sends {over[1]!r} to the car "
                        f"outside the arbitration while {over[2]!r} holds a stop",
                        path(node, (ext, o)), behaviour=over[2], other=over[0]))
                late = preemption_out_of_order(o.labels, behaviours)
                if late and "preempted_finally_first" not in seen_props:
                    seen_props.add("preempted_finally_first")
                    res.violations.append(Violation(
                        "preempted_finally_first", f"{late[1]!r} commands before the "
                        f"preempted {late[0]!r} has run its finally", path(node, (ext, o)),
                        behaviour=late[0], other=late[1]))
                for lab in o.labels:
                    if lab[0] == "unsafe":
                        res.unsafe.add((lab[1], lab[2]))
                    elif lab[0] == "livelock":
                        res.livelocks.add(lab[1])
                    elif lab[0] == "publish":
                        for k, p in enumerate(sends):
                            if new_bits[k] and lab[2] == p.command and p.name not in seen_props:
                                seen_props.add(p.name)
                                res.violations.append(Violation(
                                    p.name, f"{lab[1]!r} sends {p.command!r} after "
                                    f"{' or '.join(p.after)} and before "
                                    f"{' or '.join(p.until)}", path(node, (ext, o)), p))
                nxt = (o.state, tuple(new_bits))
                if nxt in parent:
                    continue
                if len(parent) >= max_states or len(o.state) > MAX_INSTANCES:
                    res.complete = False
                    continue
                parent[nxt] = (node, ext, o)
                if invariants(nxt, None):
                    res.pruned = True
                else:
                    queue.append(nxt)
    res.states = len(parent)
    res.seconds = time.perf_counter() - started
    return res
