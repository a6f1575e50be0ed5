"""Lowering one behaviour or task to a `Net`: states, clauses, actions, activation, properties.

`NetSignature` is what other nets need to know of a behaviour before it is lowered; the
interface it lowers against comes from `rulelang.compiler.declarations`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

from rulecore import netmodel as nm
from rulecore.diagnostics import Sink, Span
from rulecore.messages import hint_for, make
from rulecore.schemas import FieldType
from rulelang.compiler.declarations import input_type, param_of, report_duplicate, source_ref
from rulelang.compiler.lower import (
    Interface,
    Lowerer,
    Scope,
    literal_type,
)
from rulelang.language import ast

DEFAULT_DEADLINE = 120.0  # s the selector waits for a behaviour's END when it gives none
END = "END"


@dataclass
class NetSignature:
    """What other nets need to know of a behaviour before it is lowered."""

    name: str
    kind: str
    inputs: dict[str, FieldType]
    forever: bool


class NetBuilder:
    """Lowers one behaviour or task to a net."""

    def __init__(self, b: ast.Behaviour, iface: Interface, nets: dict[str, NetSignature],
                 sink: Sink, source_file: str) -> None:
        self.b = b
        self.iface = iface
        self.nets = nets
        self.sink = sink
        self.source_file = source_file
        self.name = b.name.name
        self.scope = Scope(iface)
        self.lowerer = Lowerer(self.scope, sink)
        self.used_commands: set[str] = set()
        self.started_timers: set[str] = set()
        self.awaited_timers: list[ast.Ident] = []
        # Where each timer is started: in the entry of which states, or by a transition.
        self.entry_timers: dict[str, set[str]] = {}
        self.action_timers: set[str] = set()
        self._entry_of: str | None = None  # the state whose entry is being lowered
        self.timeouts: list[tuple[ast.Ident, tuple[str, ...]]] = []  # timer, source states
        self.transitions: list[nm.Transition] = []
        self.transition_names: set[str] = set()
        # The input that holds the element the behaviour was activated for, and the field
        # naming it: (input, field path), or None (no activation about an element).
        self.element: tuple[str, tuple[str, ...]] | None = None
        self.about_reported: set[str] = set()  # element readings without `about`, once each

    # ------------------------------------------------------------------ declarations

    def declare(self) -> None:
        first: dict[tuple[str, str], Span] = {}
        for p in self.b.params:
            if not report_duplicate(("parameter", p.name.name), p.name.span, first, self.sink):
                self.scope.params[p.name.name] = literal_type(p.value.value)
        for v in self.b.variables:
            if not report_duplicate(("variable", v.name.name), v.name.span, first, self.sink):
                self.scope.globals[v.name.name] = literal_type(v.value.value)
        for i in self.b.inputs:
            if not report_duplicate(("input", i.name.name), i.name.span, first, self.sink):
                self.scope.inputs[i.name.name] = input_type(i, self.iface, self.sink)
        for what, names in (("parameter", self.scope.params), ("variable", self.scope.globals),
                            ("input", self.scope.inputs)):
            for n in names:
                if n in self.iface.events:
                    decls: list[ast.ParamDecl | ast.VarDecl | ast.InputDecl] = [
                        *self.b.params, *self.b.variables, *self.b.inputs]
                    span = next(d.name.span for d in decls if d.name.name == n)
                    self.sink.add(make("duplicate-name", span, what=what, name=n,
                                       first=str(self.iface.events[n].source or "the interface")))
        for key, span in self.b.repeated:
            self.sink.add(make("duplicate-name", span, what="declaration", name=key,
                               first=str(self.b.span)))
        self.element = self._own_element()

    def _own_element(self) -> tuple[str, tuple[str, ...]] | None:
        """The input that receives the activating message, when that event names an element
        (`about`): every reading about an element is matched against it, and it follows the
        activating event's reports about that element."""
        act = self.b.activate
        if self.b.kind != "behaviour" or act is None:
            return None
        binding = self.iface.events.get(act.event.name)
        if binding is None or not binding.about:
            return None
        given = {a.name.name for a in act.args}
        for name, t in self.scope.inputs.items():
            if name not in given and t.kind == "message" and t.message == binding.type:
                return name, binding.about
        for a in act.args:  # `with element = next_element`
            if isinstance(a.value, ast.Name) and a.value.dotted == act.event.name \
                    and a.name.name in self.scope.inputs:
                return a.name.name, binding.about
        return None

    # ------------------------------------------------------------------ lowering

    def build(self) -> nm.Net:
        self.declare()
        b = self.b
        states = {s.name.name: s for s in b.states}
        self._check_states(states)
        place_of = {n: nm.place_id(self.name, n) for n in states}
        place_of[END] = nm.place_id(self.name, END)
        # The initial states are marked when the net starts and their entry actions run in
        # that step: no start delay. (The paper opens every net with a 0.3 s `ini` wait for
        # ROS discovery; the dispatcher subscribes at load instead, see docs/dispatcher.md.)
        initial = {s.name.name for s in ([s for s in b.states if s.initial] or b.states[:1])}
        places: list[nm.Place] = []
        for s in b.states:
            self._entry_of = s.name.name
            places.append(nm.Place(place_of[s.name.name], s.name.name,
                                   initial=s.name.name in initial,
                                   entry=self.actions(s.entry), source=source_ref(s.name.span)))
        self._entry_of = None
        for s in b.states:
            for clause in s.clauses:
                self.clause((s.name,), clause, place_of)
        for j in b.joins:
            for src in j.sources:
                if src.name not in states:
                    self._unknown_state(src, states)
            self.clause(j.sources, j.clause, place_of)
        uses_end = any(place_of[END] in t.outputs for t in self.transitions)
        if b.forever and uses_end:
            self.sink.add(make("forever-with-end", b.name.span, name=self.name))
        if not b.forever and not uses_end and b.states:
            self.sink.add(make("missing-end", b.name.span, name=self.name))
        if b.forever and b.finally_actions:
            self.sink.add(make("finally-on-forever", b.name.span, name=self.name))
        if uses_end or not b.forever:
            places.append(nm.Place(place_of[END], END, end=True,
                                   entry=self.actions(b.finally_actions),
                                   source=source_ref(b.name.span)))
        for timer in self.awaited_timers:
            if timer.name not in self.started_timers:
                self.sink.add(make("unknown-timer", timer.span, name=timer.name,
                                   hint=hint_for(timer.name, self.started_timers,
                                                 "timers")))
        self._check_timers_running(place_of, places)
        activation = self.activation()
        if self.element is not None and b.activate is not None:
            self.scope.used_events.add(b.activate.event.name)  # the element input follows it
        if b.autostart is not None and b.kind == "behaviour":
            self.sink.add(make("autostart-on-behaviour", b.autostart))
        properties = tuple(p for p in (self.prop(p, states, place_of) for p in b.properties)
                           if p is not None)
        events = tuple(self.iface.events[e] for e in sorted(self.scope.used_events))
        commands = tuple(self.iface.commands[c] for c in sorted(self.used_commands))
        return nm.Net(
            name=self.name,
            kind="task" if b.kind == "task" else "behaviour",
            places=tuple(places),
            transitions=tuple(self.transitions),
            forever=b.forever,
            doc=b.doc,
            events=events,
            commands=commands,
            params=tuple(param_of(p, self.sink) for p in b.params),
            variables=tuple(
                [nm.Variable(v.name.name, literal_type(v.value.value).kind, v.value.value,
                             source=source_ref(v.span)) for v in b.variables]
                + [nm.Variable(i.name.name, self.scope.inputs[i.name.name].kind, None,
                               self.scope.inputs[i.name.name].message, "input", source_ref(i.span),
                               self._follows(i.name.name))
                   for i in b.inputs if i.name.name in self.scope.inputs]),
            activation=activation,
            properties=properties,
            source_file=self.source_file,
            source=source_ref(b.span),
            autostart=b.autostart is not None,
        )

    def _follows(self, name: str) -> str:
        if self.element is None or self.element[0] != name or self.b.activate is None:
            return ""
        return self.b.activate.event.name

    def _check_states(self, states: dict[str, ast.State]) -> None:
        b = self.b
        first: dict[tuple[str, str], Span] = {}
        for s in b.states:
            if s.name.name == END:
                self.sink.add(make("end-is-reserved", s.name.span))
            else:
                report_duplicate(("state", s.name.name), s.name.span, first, self.sink)
        if not b.states:
            self.sink.add(make("no-states", b.name.span, name=self.name))

    def _unknown_state(self, ident: ast.Ident, states: Iterable[str]) -> None:
        self.sink.add(make("unknown-state", ident.span, name=ident.name,
                           hint=hint_for(ident.name, [*states, END], "states")))

    def clause(self, sources: tuple[ast.Ident, ...], c: ast.OnClause,
               place_of: dict[str, str]) -> None:
        trigger, word = self.trigger(c)
        if isinstance(c.trigger, ast.TimeoutTrig):
            self.timeouts.append((c.trigger.timer, tuple(s.name for s in sources)))
        if c.stay:  # an internal transition: back to its one state, which it never leaves
            if len(sources) != 1:
                self.sink.add(make("stay-in-join", c.span))
            c = dataclasses.replace(c, targets=sources[:1])
        targets = []
        for t in c.targets:
            if t.name not in place_of:
                self._unknown_state(t, [k for k in place_of if k != END])
            else:
                targets.append(place_of[t.name])
        src_places = tuple(place_of[s.name] for s in sources if s.name in place_of)
        base = c.name.name if c.name else f"{'_'.join(s.name for s in sources)}_{word}"
        name = base
        if c.name is None and name in self.transition_names:
            name = f"{base}_to_{'_'.join(t.name for t in c.targets)}"
        n = 2
        while name in self.transition_names:
            if c.name is not None:
                self.sink.add(make("duplicate-name", c.name.span, what="transition",
                                   name=c.name.name, first="an earlier clause"))
            name, n = f"{base}_{n}", n + 1
        self._add_transition(name, src_places, tuple(targets), trigger, self.actions(c.actions),
                             c.priority or 0, source_ref(c.span), c.abort, c.stay)

    def _add_transition(self, name: str, inputs: tuple[str, ...], outputs: tuple[str, ...],
                        trigger: nm.Trigger, actions: tuple[nm.Action, ...], priority: int,
                        source: nm.SourceRef | None, abort: bool = False,
                        internal: bool = False) -> None:
        self.transition_names.add(name)
        self.transitions.append(nm.Transition(nm.transition_id(self.name, name), name, inputs,
                                              outputs, trigger, actions, priority, source,
                                              abort, internal))

    def trigger(self, c: ast.OnClause) -> tuple[nm.Trigger, str]:
        guard = self.lowerer.guard(c.guard) if c.guard is not None else None
        t = c.trigger
        if isinstance(t, ast.MessageTrig):
            self._check_about(t.event.name, t.event.span)
        if c.guard is not None:
            for ref in nm.refs_in(guard):
                if ref.kind == "event":
                    self._check_about(ref.name, c.guard.span)
        if isinstance(t, ast.MessageTrig):
            if t.event.name not in self.iface.events:
                self.sink.add(make("unknown-event", t.event.span, name=t.event.name,
                                   hint=hint_for(t.event.name, list(self.iface.events),
                                                 "events")))
            else:
                self.scope.used_events.add(t.event.name)
            guard = self._own_element_only(guard, t.event.name)
            return nm.MessageTrigger(t.event.name, guard, t.current), t.event.name
        guard = self._own_element_only(guard, None)
        if isinstance(t, ast.TimeoutTrig):
            self.awaited_timers.append(t.timer)
            return nm.TimeoutTrigger(t.timer.name, guard), f"timeout_{t.timer.name}"
        if isinstance(t, ast.EndedTrig):
            self._check_net(t.net)
            return nm.EndedTrigger(t.net.name, guard), f"end_of_{t.net.name}"
        return nm.ImmediateTrigger(guard), "immediately"

    def _check_about(self, event: str, span: Span) -> None:
        """A behaviour activated for an element may hear an element reading (one a monitor
        answers with, or of a message type another event declares `about`) only when the
        reading says which element it is about: else a report about any element (another
        crossing's "clear") decides for this one, and no guard can tell them apart."""
        binding = self.iface.events.get(event)
        if self.element is None or binding is None or binding.about \
                or event in self.about_reported or not self.iface.is_element_reading(event):
            return
        self.about_reported.add(event)
        self.sink.add(make("reading-without-about", span, name=self.name, event=event,
                           decl=str(binding.source or "the interface")))

    def _own_element_only(self, guard: nm.Expr | None, event: str | None) -> nm.Expr | None:
        """The guard, and-ed first with `E.about == element.id` for the triggering event and
        every event the guard reads that names an element: a reading about another element
        (a green for another light) never decides for this behaviour."""
        if self.element is None:
            return guard
        name, key = self.element
        read = [event] if event is not None else []
        read += [r.name for r in nm.refs_in(guard) if r.kind == "event"]
        matches: list[nm.Expr] = []
        for ev in dict.fromkeys(read):
            binding = self.iface.events.get(ev)
            if binding is not None and binding.about:
                matches.append(nm.Binary("==", nm.Ref("event", ev, binding.about),
                                         nm.Ref("input", name, key)))
        for m in reversed(matches):
            guard = m if guard is None else nm.Binary("and", m, guard)
        return guard

    def _check_net(self, ident: ast.Ident) -> bool:
        if ident.name == self.name:
            self.sink.add(make("self-run", ident.span, name=self.name))
            return False
        if ident.name not in self.nets:
            self.sink.add(make("unknown-net", ident.span, name=ident.name,
                               hint=hint_for(ident.name, list(self.nets), "nets")))
            return False
        return True

    def actions(self, actions: tuple[ast.Action, ...]) -> tuple[nm.Action, ...]:
        out: list[nm.Action] = []
        for a in actions:
            lowered = self.action(a)
            if lowered is not None:
                out.append(lowered)
        return tuple(out)

    def action(self, a: ast.Action) -> nm.Action | None:
        if isinstance(a, ast.Send):
            publish = self.lowerer.send(a)
            if publish is not None:
                self.used_commands.add(publish.command)
            return publish
        if isinstance(a, ast.SetVar):
            return self.lowerer.set_var(a)
        if isinstance(a, ast.StartTimer):
            self.started_timers.add(a.timer.name)
            if self._entry_of is not None:
                self.entry_timers.setdefault(a.timer.name, set()).add(self._entry_of)
            else:
                self.action_timers.add(a.timer.name)
            seconds = self.lowerer.seconds(a.seconds, "a timer")
            self.check_duration(f"timer {a.timer.name!r}", seconds, a.seconds.span)
            return nm.StartTimer(a.timer.name, seconds)
        if isinstance(a, ast.CancelTimer):
            self.awaited_timers.append(a.timer)
            return nm.CancelTimer(a.timer.name)
        if isinstance(a, ast.Run):
            args = self.lowerer.args(a.args)
            if self._check_net(a.net):
                wanted = self.nets[a.net.name].inputs
                for arg in a.args:
                    if arg.name.name not in wanted:
                        self.sink.add(make("unknown-name", arg.name.span, name=arg.name.name,
                                           hint=hint_for(arg.name.name, list(wanted),
                                                         f"inputs of {a.net.name}")))
            return nm.RunNet(a.net.name, args, a.mode)
        self._check_net(a.net)
        return nm.KillNet(a.net.name)

    def check_duration(self, what: str, seconds: nm.Expr, span: Span) -> None:
        """A literal or parameter default that is not a positive number of seconds."""
        decls = {p.name.name: p for p in self.b.params}
        known = nm.static_seconds(seconds, {n: p.value.value for n, p in decls.items()})
        if known is None or nm.positive_duration(known[0]):
            return
        value, param = known
        origin = "the number written here" if not param else \
            f"the default of parameter {param!r}, at {decls[param].span}"
        also = "" if not param else " (a deployment may override the default, never to 0 or less)"
        self.sink.add(make("duration-not-positive", span, what=what, value=value, origin=origin,
                           also=also))

    def _check_timers_running(self, place_of: dict[str, str], places: list[nm.Place]) -> None:
        """`on timeout T` in a state where T cannot be running: T is started only in the
        entry of other states (a timer started in a state's entry is cancelled when that state
        loses its token), none of which can be marked at the same time as this one."""
        together = _marked_together(places, self.transitions)
        for timer, sources in self.timeouts:
            starts = self.entry_timers.get(timer.name, set())
            if timer.name in self.action_timers or not starts or starts & set(sources):
                continue  # started by a transition (it runs on), never started (reported), here
            if together is None or any(
                    frozenset((place_of[p], place_of[src])) in together
                    for p in starts for src in sources if src in place_of):
                continue  # a parallel branch may hold it (or the net is too big to tell)
            where = ", ".join(repr(p) for p in sorted(starts))
            self.sink.add(make(
                "timer-not-running", timer.span, state=", ".join(sources), timer=timer.name,
                why=f"it is started only in the entry of {where}, and cancelled when that "
                    "state loses its token"))

    # ------------------------------------------------------------------ metadata

    def activation(self) -> nm.Activation | None:
        b = self.b
        if b.kind == "task":
            if b.activate is not None:
                self.sink.add(make("activation-on-task", b.activate.span))
            if b.interruptible is not None:
                self.sink.add(make("interrupt-on-task", b.interruptible.span))
            return None
        if b.activate is None:
            self.sink.add(make("no-activation", b.name.span, name=self.name))
            return None
        act = b.activate
        # The activation is evaluated by the selector: it sees events and parameters only.
        scope = Scope(self.iface, params=dict(self.scope.params))
        lowerer = Lowerer(scope, self.sink)
        if act.event.name not in self.iface.events:
            self.sink.add(make("unknown-event", act.event.span, name=act.event.name,
                               hint=hint_for(act.event.name, list(self.iface.events), "events")))
            return None
        guard = lowerer.guard(act.guard) if act.guard is not None else None
        deadline = lowerer.seconds(b.deadline, "a deadline") if b.deadline is not None \
            else nm.Const(DEFAULT_DEADLINE)
        if b.deadline is not None:
            self.check_duration("the deadline", deadline, b.deadline.span)
        args = list(lowerer.args(act.args))
        given = {a.name.name for a in act.args}
        event_type = self.iface.events[act.event.name].type
        for name, t in self.scope.inputs.items():
            if name not in given and t.kind == "message" and t.message == event_type:
                args.append((name, nm.Ref("event", act.event.name)))
        for a in act.args:
            if a.name.name not in self.scope.inputs:
                self.sink.add(make("unknown-name", a.name.span, name=a.name.name,
                                   hint=hint_for(a.name.name, list(self.scope.inputs), "inputs")))
        interruptible: Literal["never", "priority", "listed"] = "never"
        by: tuple[str, ...] = ()
        if b.interruptible is not None:
            interruptible = "priority" if b.interruptible.by_priority else "listed"
            by = tuple(n.name for n in b.interruptible.names)
            for n in b.interruptible.names:
                sig = self.nets.get(n.name)
                if sig is None or sig.kind != "behaviour" or n.name == self.name:
                    self.sink.add(make("interrupt-by-unknown", n.span, name=n.name, hint=hint_for(
                        n.name, [k for k, v in self.nets.items()
                                 if v.kind == "behaviour" and k != self.name], "behaviours")))
        states = {s.name.name for s in b.states}
        for s in b.uninterruptible:
            if s.name not in states:
                self._unknown_state(s, states)
        if b.uninterruptible and b.interruptible is None:
            self.sink.add(make("uninterruptible-without-interrupt", b.uninterruptible[0].span,
                               name=self.name))
        return nm.Activation(nm.MessageTrigger(act.event.name, guard), b.priority or 0,
                             deadline, tuple(args), source_ref(act.span), interruptible, by,
                             tuple(s.name for s in b.uninterruptible))

    def prop(self, p: ast.PropertyDecl, states: dict[str, ast.State],
             place_of: dict[str, str]) -> nm.Property | None:
        before = len(self.sink.errors)
        name = p.name.name
        if isinstance(p, ast.NeverProp):
            formula = self.formula(p.formula, states, place_of)
            return nm.Never(name, formula, source_ref(p.span)) if len(self.sink.errors) == before \
                else None
        if isinstance(p, ast.NeverSendProp):
            if p.command.name not in self.iface.commands:
                self.sink.add(make("unknown-command", p.command.span, name=p.command.name,
                                   hint=hint_for(p.command.name, list(self.iface.commands),
                                                 "commands")))
            for ev in (*p.after, *p.until):
                if ev.name not in self.iface.events:
                    self.sink.add(make("unknown-event", ev.span, name=ev.name,
                                       hint=hint_for(ev.name, list(self.iface.events),
                                                     "events")))
            if len(self.sink.errors) != before:
                return None
            return nm.NeverSendAfter(name, p.command.name, tuple(e.name for e in p.after),
                                     tuple(e.name for e in p.until), source_ref(p.span))
        after_kind = "place" if p.after.name in place_of else "event"
        if after_kind == "event" and p.after.name not in self.iface.events:
            self.sink.add(make("unknown-name", p.after.span, name=p.after.name,
                               hint=hint_for(p.after.name, [*states, *self.iface.events],
                                             "states and events")))
        for ident in (p.reach, p.before):
            if ident.name not in place_of:
                self._unknown_state(ident, states)
        if len(self.sink.errors) != before:
            return None
        return nm.LeadsTo(name, place_of.get(p.after.name, p.after.name),
                          after_kind, place_of[p.reach.name],  # type: ignore[arg-type]
                          place_of[p.before.name], source_ref(p.span))

    def formula(self, f: ast.StateFormula, states: dict[str, ast.State],
                place_of: dict[str, str]) -> nm.StateFormula:
        if isinstance(f, ast.SfMarked):
            if f.state.name not in place_of:
                self._unknown_state(f.state, states)
            return nm.Marked(place_of.get(f.state.name, f.state.name))
        if isinstance(f, ast.SfNot):
            return nm.StateNot(self.formula(f.operand, states, place_of))
        left = self.formula(f.left, states, place_of)
        right = self.formula(f.right, states, place_of)
        return nm.StateAnd(left, right) if isinstance(f, ast.SfAnd) else nm.StateOr(left, right)


MAX_TOGETHER_MARKINGS = 10_000  # skeleton markings explored before giving up (then: no error)


def _marked_together(places: list[nm.Place],
                     transitions: list[nm.Transition]) -> set[frozenset[str]] | None:
    """Pairs of places that can hold a token at the same time, over the net's skeleton (every
    transition may fire: guards and triggers ignored, so this over-approximates); None when
    the skeleton has more than MAX_TOGETHER_MARKINGS markings. A net without forks marks one
    place at a time, which is the common case and needs no exploration. (The checker's state
    space is a later stage and cannot be used here; this is its tiny untimed cousin.)"""
    if all(len(t.outputs) <= 1 for t in transitions) and \
            sum(p.initial for p in places) <= 1:
        return set()
    start = frozenset(p.id for p in places if p.initial)
    seen = {start}
    todo = [start]
    pairs: set[frozenset[str]] = set()
    while todo:
        marking = todo.pop()
        pairs |= {frozenset((a, b)) for a in marking for b in marking if a != b}
        for t in transitions:
            if t.inputs and set(t.inputs) <= marking:
                nxt = (marking - set(t.inputs)) | set(t.outputs)
                if nxt not in seen:
                    if len(seen) >= MAX_TOGETHER_MARKINGS:
                        return None
                    seen.add(nxt)
                    todo.append(nxt)
    return pairs
