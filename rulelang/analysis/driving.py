"""Driving-semantics analyses over a set of nets: one behaviour commanding at a time through
every interruption where nothing arbitrates (nets other than the selector), motion commands
the arbiter sees, no net that nothing starts, readings matched to the behaviour's own
element, and manoeuvres that handle their aborts in every state.

Each is a function of the nets returning diagnostics; `driving_findings` runs them all (the
checker calls it once per `rulelang check`). They read only the net model, so they apply to
compiled nets and to nets read back from PNML alike.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterable

from rulecore import messages
from rulecore.diagnostics import Diagnostic, Span
from rulecore.netmodel import (
    Action,
    Binary,
    EndedTrigger,
    Expr,
    KillNet,
    MessageTrigger,
    Net,
    Publish,
    Ref,
    RunNet,
    SourceRef,
    StartTimer,
    TimeoutTrigger,
    refs_in,
)

MAX_COMMAND_STATES = 100_000  # (marking, running behaviours) pairs; selectors have a few dozen


def _span(src: SourceRef | None) -> Span | None:
    return None if src is None else Span.point(src.file, src.line, src.col)


def driving_findings(nets: list[Net]) -> list[Diagnostic]:
    """Every finding of this module on a set of nets (a bundle, or the nets of one check)."""
    behaviours = frozenset(n.name for n in nets if n.kind == "behaviour")
    out: list[Diagnostic] = []
    for net in nets:
        if net.kind != "selector":  # the selector's behaviours run at once, arbitrated
            out += one_commanding(net, behaviours)
        out += element_matching(net)
        out += manoeuvre_aborts(net)
        out += motion_arbitrated(net)
    out += never_started(nets)
    return out


# --------------------------------------------------------------------------- arbitration


def motion_arbitrated(net: Net) -> list[Diagnostic]:
    """Every command a net sends on the topic of an arbitrated motion command is that
    command (so the arbiter sees it), and no behaviour's `finally` sends motion (its request
    ends with it: the command would have no effect)."""
    motion = {c.topic: c for c in net.commands if c.motion}
    out: list[Diagnostic] = []
    for c in net.commands:
        m = motion.get(c.topic)
        if m is not None and not c.motion:
            out.append(messages.make("motion-not-arbitrated", _span(c.source), net=net.name,
                                     owner=net.name, command=c.name, topic=c.topic,
                                     motion=m.name))
    roles = {c.name for c in net.commands if c.motion}
    if net.kind == "behaviour":
        for p in net.end_places:
            for a in p.entry:
                if isinstance(a, Publish) and a.command in roles:
                    out.append(messages.make("finally-sends-motion", _span(p.source),
                                             net=net.name, owner=net.name,
                                             command=a.command))
    return out


# --------------------------------------------------------------------------- one at a time


def one_commanding(net: Net, behaviours: frozenset[str]) -> list[Diagnostic]:
    """Prove on `net` (the selector, or any net that runs behaviours) that no firing leaves
    two behaviours running at once — deadline kills, ENDs and interruptions included.

    The search runs over (marking, behaviours running) pairs: a firing kills what its
    actions kill, then starts what its actions and the entry actions of the places it marks
    run, in the engine's order; `Ended(B)` fires only while B runs (and takes it off). Guards
    are assumed satisfiable, as in the rest of the checker, so "cannot" holds for every
    message sequence."""
    def counts(target: str) -> bool:
        return target in behaviours or (not behaviours and net.kind == "selector")

    runs_any = any(isinstance(a, RunNet) and counts(a.net)
                   for acts in _all_actions(net) for a in acts)
    if net.kind == "plain" or not runs_any:
        return []
    index = {p.id: i for i, p in enumerate(net.places)}
    pre = [sum(1 << index[p] for p in t.inputs) for t in net.transitions]
    post = [sum(1 << index[p] for p in t.outputs) for t in net.transitions]
    started = {a.timer for acts in _all_actions(net) for a in acts if isinstance(a, StartTimer)}
    start_mark = sum(1 << i for i, p in enumerate(net.places) if p.initial)
    running0: tuple[str, ...] = ()
    for i, p in enumerate(net.places):
        if p.initial:
            running0, clash = _apply(running0, p.entry, counts)
            if clash:
                return [_two(net, "the start", clash, net.source, ())]
    seen: dict[tuple[int, tuple[str, ...]], tuple[tuple[int, tuple[str, ...]] | None, str]] = {
        (start_mark, running0): (None, "")}
    queue = deque([(start_mark, running0)])
    while queue and len(seen) < MAX_COMMAND_STATES:
        marking, running = queue.popleft()
        if any(marking >> index[p.id] & 1 for p in net.end_places):
            continue
        for ti, t in enumerate(net.transitions):
            if marking & pre[ti] != pre[ti]:
                continue
            trig = t.trigger
            if isinstance(trig, EndedTrigger) and trig.net not in running:
                continue
            if isinstance(trig, TimeoutTrigger) and trig.timer not in started:
                continue
            now = running
            if isinstance(trig, EndedTrigger):
                now = tuple(r for r in now if r != trig.net)
            now, clash = _apply(now, t.actions, counts)
            after = (marking & ~pre[ti]) | post[ti]
            for pi in range(len(net.places)):  # (an internal transition enters no place)
                if not clash and not t.internal and post[ti] >> pi & 1 and \
                        (not marking >> pi & 1 or pre[ti] >> pi & 1):
                    now, clash = _apply(now, net.places[pi].entry, counts)
            key = (after, now)
            if clash:
                witness = _witness(seen, (marking, running)) + (t.name,)
                return [_two(net, t.name, clash, t.source, witness, t.id)]
            if key not in seen:
                seen[key] = ((marking, running), t.name)
                queue.append(key)
    return []


def _all_actions(net: Net) -> Iterable[tuple[Action, ...]]:
    for p in net.places:
        yield p.entry
    for t in net.transitions:
        yield t.actions


def _apply(running: tuple[str, ...], actions: tuple[Action, ...],
           counts: Callable[[str], bool]) -> tuple[tuple[str, ...], tuple[str, str] | None]:
    """Running behaviours after `actions`, and the pair that clashes (or None)."""
    now = list(running)
    for a in actions:
        if isinstance(a, KillNet):
            now = [r for r in now if r != a.net]
        elif isinstance(a, RunNet) and counts(a.net):
            if now:
                return tuple(sorted(now + [a.net])), (now[0], a.net)
            now.append(a.net)
    return tuple(sorted(now)), None


def _witness(seen: dict[tuple[int, tuple[str, ...]],
                        tuple[tuple[int, tuple[str, ...]] | None, str]],
             key: tuple[int, tuple[str, ...]]) -> tuple[str, ...]:
    names: list[str] = []
    cur: tuple[int, tuple[str, ...]] | None = key
    while cur is not None:
        parent, name = seen[cur]
        if name:
            names.append(name)
        cur = parent
    return tuple(reversed(names))


def _two(net: Net, transition: str, pair: tuple[str, str], source: SourceRef | None,
         witness: tuple[str, ...], element: str | None = None) -> Diagnostic:
    return messages.make("two-behaviours-commanding", _span(source), net=net.name,
                         element=element, witness=witness or None, transition=transition,
                         first=pair[0], second=pair[1])


# --------------------------------------------------------------------------- who starts it


def never_started(nets: list[Net]) -> list[Diagnostic]:
    """Nets that nothing starts: not `autostart`, run by no net (the selector runs every
    behaviour with an activation). Only decided on a whole bundle — a set with a selector or
    an `autostart` net — since one file alone cannot know who runs it."""
    if not any(n.kind == "selector" or n.autostart for n in nets):
        return []
    run = {a.net for n in nets for acts in _all_actions(n) for a in acts
           if isinstance(a, RunNet) and a.net != n.name}
    out = []
    for n in nets:
        if n.kind == "plain" or n.autostart or n.name in run:
            continue
        out.append(messages.make("net-never-started", _span(n.source), net=n.name,
                                 kind=n.kind, name=n.name))
    return out


# --------------------------------------------------------------------------- own element


def own_element(net: Net) -> tuple[str, tuple[str, ...]] | None:
    """(input, field) of the element a behaviour was activated for: the input receiving an
    activating message that names an element (`about`). None when there is none."""
    act = net.activation
    if act is None:
        return None
    trig = net.event(act.trigger.event)
    if trig is None or not trig.about:
        return None
    for v in net.variables:
        if v.kind == "input" and (v.follows == trig.name or v.message_type == trig.type):
            return v.name, trig.about
    return None


def _conjuncts(e: Expr | None) -> Iterable[Expr]:
    if isinstance(e, Binary) and e.op == "and":
        yield from _conjuncts(e.left)
        yield from _conjuncts(e.right)
    elif e is not None:
        yield e


def _matches(c: Expr, event: str, about: tuple[str, ...], element: str,
             key: tuple[str, ...]) -> bool:
    if not (isinstance(c, Binary) and c.op == "=="):
        return False
    sides = {c.left, c.right}
    return Ref("event", event, about) in sides and Ref("input", element, key) in sides


def element_matching(net: Net) -> list[Diagnostic]:
    """A behaviour with an element input that decides on a reading about an element without
    checking it is about *its* element (a green for another light), or that sends a field of
    such a reading (the latest report about any element) instead of its own element's."""
    own = own_element(net)
    if own is None:
        return []
    element, key = own
    out = []
    for t in net.transitions:
        read = [r.name for r in refs_in(t.trigger.guard) if r.kind == "event"]
        if isinstance(t.trigger, MessageTrigger):
            read.insert(0, t.trigger.event)
        for name in dict.fromkeys(read):
            ev = net.event(name)
            if ev is None or not ev.about:
                continue
            if not any(_matches(c, ev.name, ev.about, element, key)
                       for c in _conjuncts(t.trigger.guard)):
                out.append(messages.make(
                    "element-not-matched", _span(t.source), net=net.name, element=t.id,
                    transition=t.name, event=ev.name, about=".".join(ev.about),
                    input=element, key=".".join(key)))
    for actions, where, src in [(p.entry, p.id, p.source) for p in net.places] + \
            [(t.actions, t.id, t.source) for t in net.transitions]:
        for a in actions:
            if not isinstance(a, Publish):
                continue
            for path, value in a.fields:
                for r in refs_in(value):
                    ev = net.event(r.name) if r.kind == "event" else None
                    if ev is not None and ev.about and ev.type == _element_type(net, element):
                        out.append(messages.make(
                            "command-reads-any-element", _span(src), net=net.name,
                            element=where, command=a.command, field=".".join(path),
                            event=ev.name, input=element, path=".".join(r.path)))
    return out


def _element_type(net: Net, element: str) -> str:
    return next((v.message_type for v in net.variables if v.name == element), "")


# --------------------------------------------------------------------------- manoeuvres


def _trigger_name(t: object) -> str | None:
    trig = getattr(t, "trigger", None)
    if isinstance(trig, MessageTrigger):
        return trig.event
    if isinstance(trig, TimeoutTrigger):
        return f"timeout {trig.timer}"
    return None


def manoeuvre_aborts(net: Net) -> list[Diagnostic]:
    """Every state of a manoeuvre handles every event some state of it treats as an abort.

    The manoeuvre's states are the sources of `abort` transitions and what they reach
    without an abort, short of the abort targets (the recovery states) and END."""
    aborts = [t for t in net.transitions if t.abort]
    if not aborts:
        return []
    recovery = {p for t in aborts for p in t.outputs} | {p.id for p in net.end_places}
    states = {p for t in aborts for p in t.inputs}
    frontier = list(states)
    while frontier:
        p = frontier.pop()
        for t in net.transitions:
            if p in t.inputs and not t.abort:
                for q in t.outputs:
                    if q not in recovery and q not in states:
                        states.add(q)
                        frontier.append(q)
    out = []
    names = {p.id: p.name for p in net.places}
    for place in sorted(states, key=lambda pid: [p.id for p in net.places].index(pid)):
        handled = {_trigger_name(t) for t in net.transitions if place in t.inputs}
        reported: set[str] = set()
        for a in aborts:
            event = _trigger_name(a)
            if event is None or event in handled or event in reported or place in a.inputs:
                continue
            reported.add(event)
            src = net.place(place).source
            out.append(messages.make(
                "manoeuvre-ignores-abort", _span(src), net=net.name, element=place,
                state=names[place], event=event.removeprefix("timeout "),
                other=names[a.inputs[0]] if a.inputs else "?", transition=a.name))
    return out
