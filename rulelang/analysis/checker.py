"""The checker: the analyses of each net turned into diagnostics with witnesses and locations.

Each net is analysed on its own (a sub-net call is "runs, then ends or is killed", which the
`Ended` transitions and the caller's kill actions model); `rulelang.analysis.statespace` explores the
state space, `rulelang.analysis.properties` decides declared properties, `rulecore.bindings` checks
topics, types and field paths, `rulelang.analysis.guards` decides whether two guards can overlap.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np

from rulecore import messages
from rulecore.bindings import MessageTypes, binding_problems
from rulecore.diagnostics import Diagnostic, Span
from rulecore.netmodel import (
    EndedTrigger,
    ImmediateTrigger,
    MessageTrigger,
    Net,
    RunNet,
    SourceRef,
    StartTimer,
    TimeoutTrigger,
    Transition,
    durations,
    positive_duration,
    static_seconds,
)
from rulelang.analysis.driving import driving_findings
from rulelang.analysis.guards import (
    Context,
    GuardSolver,
    conditions,
    context_for,
    quick_decide,
    solve,
    summary_of,
)
from rulelang.analysis.identity import activation_shadowing, once_per_file, undeclared_monitors
from rulelang.analysis.properties import check_properties
from rulelang.analysis.reduction import Reacher, Reduced, decide, decide_universal
from rulelang.analysis.space import DEFAULT_MAX_MARKINGS, StateSpace
from rulelang.analysis.statespace import explore
from rulelang.analysis.system import SystemResult, check_system

# The conflict scan visits every marking for each candidate pair; above this many markings it
# is skipped, and a `conflicts-unchecked` note says so (never silently).
MAX_CONFLICT_STATES = 2_000_000
# The reduced exploration runs one marking at a time: past this many markings (a net whose
# branches are not independent) it gives up and only the full exploration counts.
MAX_REDUCED = 200_000
# The full exploration's first budget when the reduction is on (see `check_nets`).
FIRST_LOOK = 250_000


@dataclass(frozen=True)
class NetStats:
    net: str
    places: int
    transitions: int
    reachable_markings: int
    edges: int
    seconds: float
    reduced_markings: int | None = None  # the stubborn-set space (None: not run)
    reduced_seconds: float | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"net": self.net, "places": self.places,
                               "transitions": self.transitions,
                               "reachable_markings": self.reachable_markings,
                               "edges": self.edges, "seconds": round(self.seconds, 6)}
        if self.reduced_markings is not None:
            out["reduced_markings"] = self.reduced_markings
            out["reduced_seconds"] = round(self.reduced_seconds or 0.0, 6)
        return out


@dataclass
class CheckResult:
    diagnostics: list[Diagnostic] = field(default_factory=list)
    stats: list[NetStats] = field(default_factory=list)

    @property
    def has_errors(self) -> bool:
        return any(d.severity == "error" for d in self.diagnostics)


def span_of(src: SourceRef | None) -> Span | None:
    return None if src is None else Span.point(src.file, src.line, src.col)


class _At:
    """Builds the diagnostics of one net: rule source when known, else net and element id."""

    def __init__(self, net: Net) -> None:
        self.net = net

    def __call__(self, code: str, element: str | None, source: SourceRef | None, *,
                 witness: tuple[str, ...] | None = None, notes: tuple[str, ...] = (),
                 **values: Any) -> Diagnostic:
        return messages.make(messages.known(code), span_of(source), net=self.net.name,
                             element=element, witness=witness, notes=notes, **values)

    def with_values(self, code: str, element: str | None, source: SourceRef | None,
                    values: dict[str, str], witness: tuple[str, ...] | None = None
                    ) -> Diagnostic:
        return messages.make(messages.known(code), span_of(source), net=self.net.name,
                             element=element, witness=witness,
                             **values)  # type: ignore[arg-type]

    def place(self, code: str, index: int, **kw: Any) -> Diagnostic:
        p = self.net.places[index]
        return self(code, p.id, p.source, **kw)

    def transition(self, code: str, index: int, **kw: Any) -> Diagnostic:
        t = self.net.transitions[index]
        return self(code, t.id, t.source, **kw)


def check_nets(nets: list[Net], *, max_markings: int = DEFAULT_MAX_MARKINGS,
               types: MessageTypes | None = None,
               max_conflict_states: int = MAX_CONFLICT_STATES,
               reduction: bool = True) -> CheckResult:
    """Check every net, one at a time."""
    types = types or MessageTypes()
    result = CheckResult()
    for net in nets:
        started = time.perf_counter()
        at = _At(net)
        result.diagnostics += structural(net, at)
        result.diagnostics += [at.with_values(p.code, p.element, p.source, dict(p.values))
                               for p in binding_problems(net, types)]
        ctx = context_for(net)
        guard_solver = GuardSolver(ctx)
        never, found = unsatisfiable_guards(net, ctx, at, guard_solver)
        result.diagnostics += found
        red = decide(net, never_fire=never,
                     max_markings=min(max_markings, MAX_REDUCED)) if reduction else None
        # With the reduction, a first look at FIRST_LOOK markings: a net bigger than that
        # whose every analysis the reduced spaces decide needs no more (the 3^13 net: 1 s of
        # a 1,000,000-marking exploration saved); otherwise it is explored to the limit. A
        # quarter of the default limit: nets below it are explored in full as before.
        look = min(max_markings, FIRST_LOOK) if red is not None else max_markings
        ss = explore(net, max_markings=look, never_fire=never)
        found = behavioural(ss, at, look, max_conflict_states, ctx, never, red, guard_solver)
        if look < max_markings and not ss.complete and any(
                d.code == "state-space-limit" for d in found):
            ss = explore(net, max_markings=max_markings, never_fire=never)
            found = behavioural(ss, at, max_markings, max_conflict_states, ctx, never, red,
                                guard_solver)
        result.diagnostics += found
        result.stats.append(NetStats(net.name, len(net.places), len(net.transitions),
                                     ss.num_states, ss.num_edges,
                                     time.perf_counter() - started,
                                     red.states if red else None,
                                     red.seconds if red else None))
    result.diagnostics += topic_types(nets)
    result.diagnostics += driving_findings(nets)
    # Element identity (issue 21): activations firing on one report; shared-file findings once.
    result.diagnostics += activation_shadowing(nets) + undeclared_monitors(nets)
    result.diagnostics = once_per_file(result.diagnostics)
    for pkg in sorted(types.unavailable):
        result.diagnostics.append(messages.make("binding-unchecked", package=pkg))
    return result


# --------------------------------------------------------------------------- the system


def system_roots(nets: list[Net]) -> list[str]:
    """The nets the dispatcher starts: tasks no other net runs (the manifest's start)."""
    run = {a.net for n in nets for a, _, _ in _actions(n) if isinstance(a, RunNet)}
    return [n.name for n in nets if n.kind == "task" and n.name not in run]


def check_whole_system(nets: list[Net], properties: list[Any],
                       max_states: int = DEFAULT_MAX_MARKINGS
                       ) -> tuple[list[Diagnostic], SystemResult | None]:
    """The composed executive (rulelang.analysis.system) with its built-in properties and the
    interface's, as findings; None when there is no selector to compose."""
    if not any(n.kind == "selector" for n in nets) or not system_roots(nets):
        return [], None
    res = check_system(nets, system_roots(nets), properties, max_states)
    by_name = {n.name: n for n in nets}
    out: list[Diagnostic] = []
    for v in res.violations:
        src = v.source.source if v.source is not None else None
        target = by_name.get(v.behaviour)
        if src is None and target is not None:
            src = target.activation.source if target.activation else target.source
        out.append(messages.make("system-property-violated", span_of(src),
                                 net=v.behaviour or "system", element=None,
                                 witness=v.witness(), notes=v.story(), name=v.prop, why=v.why))
    if not res.complete:
        out.append(messages.make("system-state-limit", None, net="system", limit=max_states))
    return out, res


# --------------------------------------------------------------------------- structure


def topic_types(nets: list[Net]) -> list[Diagnostic]:
    """A topic bound with two message types, in one net or across nets: a ROS 2 topic has one
    type, so one of the bindings would never match (or the node could not subscribe)."""
    first: dict[str, tuple[str, str, str]] = {}  # topic -> (type, net, binding)
    out: list[Diagnostic] = []
    for net in nets:
        bindings = [("event", b.name, b.topic, b.type, b.source) for b in net.events]
        bindings += [("command", b.name, b.topic, b.type, b.source) for b in net.commands]
        for kind, name, topic, type_, source in bindings:
            seen = first.setdefault(topic, (type_, net.name, name))
            if seen[0] != type_:
                out.append(messages.make(
                    "binding", span_of(source), net=net.name, element=None,
                    what=f"{kind} {name!r} binds topic {topic!r} with type {type_}, but "
                         f"{seen[2]!r} (net {seen[1]!r}) binds it with {seen[0]}: a topic "
                         "has one message type"))
    return list({(d.span, d.message): d for d in out}.values())


def _actions(net: Net) -> Iterator[tuple[Any, str, SourceRef | None]]:
    for p in net.places:
        for a in p.entry:
            yield a, p.id, p.source
    for t in net.transitions:
        for a in t.actions:
            yield a, t.id, t.source


def structural(net: Net, at: _At) -> list[Diagnostic]:
    """Findings that need no state space: END, timers, sub-net calls."""
    out: list[Diagnostic] = []
    if not net.end_places and not net.forever:
        if net.kind == "plain":
            out.append(at("no-end-place", None, net.source, name=net.name))
        else:
            out.append(at("missing-end", None, net.source, name=net.name))
    started: dict[str, tuple[str, SourceRef | None]] = {}
    runs = set()
    for a, element, source in _actions(net):
        if isinstance(a, StartTimer):
            started.setdefault(a.timer, (element, source))
        elif isinstance(a, RunNet):
            runs.add(a.net)
    waited = {t.trigger.timer for t in net.transitions if isinstance(t.trigger, TimeoutTrigger)}
    for timer, (element, source) in started.items():
        if timer not in waited:
            out.append(at("timer-without-timeout", element, source, name=timer))
    defaults = {p.name: p.default for p in net.params}
    for d in durations(net):
        known = static_seconds(d.seconds, defaults)
        if known is not None and not positive_duration(known[0]):
            origin = f"the default of parameter {known[1]!r}" if known[1] else "a number"
            out.append(at("duration-not-positive", d.element, d.source, what=d.what,
                          value=known[0], origin=origin, also=""))
    for i, t in enumerate(net.transitions):
        if isinstance(t.trigger, TimeoutTrigger) and t.trigger.timer not in started:
            out.append(at.transition("timer-never-started", i, name=t.trigger.timer))
        if isinstance(t.trigger, EndedTrigger) and t.trigger.net not in runs:
            out.append(at.transition("ended-never-run", i, transition=t.name,
                                     subnet=t.trigger.net))
    return out


# --------------------------------------------------------------------------- state space


def _marking_text(ss: StateSpace, state: int) -> str:
    return "{" + ", ".join(ss.net.place(p).name for p in ss.places_of(ss.marking(state))) + "}"


def _first_marked(ss: StateSpace, state: int) -> int:
    m = ss.marking(state)
    return (m & -m).bit_length() - 1 if m else -1


def _at_marking(ss: StateSpace, at: _At, code: str, state: int, **kw: Any) -> Diagnostic:
    """A finding about a marking: located at its first marked place (the net if none)."""
    i = _first_marked(ss, state)
    if i < 0:
        return at(code, None, ss.net.source, **kw)
    return at.place(code, i, **kw)


def unsatisfiable_guards(net: Net, ctx: Context, at: _At,
                         solver: GuardSolver | None = None) -> tuple[frozenset[int],
                                                                     list[Diagnostic]]:
    """Transitions whose guard (with their event's filter) no values satisfy: they never
    fire, so the exploration leaves them out (a contradictory guard on the only way to END
    then shows as the deadlock it is). The guards' bounds decide most (`quick_decide`), the
    solver the rest, one query each on the net's incremental solver."""
    solver = solver or GuardSolver(ctx)
    never: set[int] = set()
    out: list[Diagnostic] = []
    for i, t in enumerate(net.transitions):
        conds = conditions(net, t)
        if all(c.expr is None for c in conds):
            continue
        sat = quick_decide(conds, ctx)
        if sat is None:
            sat = solver.sat([(i, conds)])
        if not sat:
            never.add(i)
            out.append(at.transition("guard-never-true", i, name=t.name))
    return frozenset(never), out


def behavioural(ss: StateSpace, at: _At, max_markings: int,
                max_conflict_states: int = MAX_CONFLICT_STATES,
                ctx: Context | None = None,
                never: frozenset[int] = frozenset(),
                reduced: Reduced | None = None,
                solver: GuardSolver | None = None) -> list[Diagnostic]:
    """The findings of one state space. On an incomplete exploration (the marking limit was
    hit) only what the explored part proves is reported: a witness path that exists (a second
    token, a stuck marking, tokens left at END, an immediate loop, a conflict, a property
    violated on the way); whatever speaks of *every* reachable marking is left undecided and
    the `state-space-limit` error says so."""
    net = ss.net
    out: list[Diagnostic] = []
    for u in ss.unsafe:
        t = net.transitions[u.transition]
        out.append(at.transition("not-1-safe", u.transition, witness=ss.witness(u.state)
                                 + (t.name,), transition=t.name,
                                 place=net.places[u.place].name))
    deadlocks = [int(s) for s in ss.stuck_states()]
    if deadlocks:
        s = deadlocks[0]
        more = (f"{len(deadlocks)} reachable markings are stuck",) if len(deadlocks) > 1 else ()
        out.append(_at_marking(ss, at, "deadlock", s, witness=ss.witness(s), notes=more,
                               marking=_marking_text(ss, s)))
    out += tokens_at_end(ss, at)
    out += immediate_livelock(ss, at)
    unfound: dict[tuple[int, int], str] = {}  # candidate pairs the explored part lacks
    if net.kind != "plain":
        ctx = ctx or context_for(net)
        if ss.num_states <= max_conflict_states:
            found, unfound = _scan_conflicts(ss, at, candidate_pairs(net, ctx, solver))
            out += found
        elif candidate_pairs(net, ctx, solver):
            out.append(at("conflicts-unchecked", None, net.source, name=net.name,
                          states=ss.num_states, limit=max_conflict_states))
    for v in check_properties(ss):
        out.append(at.with_values(v.code, None, v.prop.source, dict(v.values), v.witness))
    if not ss.complete:
        return out + beyond_the_limit(ss, at, max_markings, never, reduced, unfound,
                                      deadlocks, {d.code for d in out})
    out += _termination(ss, at, deadlocks)
    out += shadowed(ss, at)
    for i, t in enumerate(net.transitions):
        if not ss.enabled_somewhere >> i & 1 and i not in never:  # never: reported already
            out.append(at.transition("dead-transition", i, name=t.name))
    for i, p in enumerate(net.places):
        if not ss.ever_marked >> i & 1:
            out.append(at.place("unreachable-place", i, name=p.name))
    return out


def beyond_the_limit(ss: StateSpace, at: _At, max_markings: int, never: frozenset[int],
                     reduced: Reduced | None, unfound: dict[tuple[int, int], str],
                     deadlocks: list[int], found: set[str]) -> list[Diagnostic]:
    """What a partial exploration leaves: decided on reduced state spaces where the theory
    allows (`reduction`: deadlock and termination on the stubborn-set space; dead
    transitions, unreachable places and conflicts by a reduced search for each), the rest
    named, with why, in the `state-space-limit` error (a note when nothing is left)."""
    net = ss.net
    out: list[Diagnostic] = []
    undecided: list[str] = []
    decided: list[str] = []
    if reduced is not None and reduced.complete:
        decided.append(f"deadlock{'' if net.forever else ' and termination'} were decided on "
                       f"the reduced state space ({reduced.states} markings, stubborn sets)")
        if reduced.deadlock is not None and not deadlocks:
            out.append(at("deadlock", None, net.source, witness=reduced.deadlock,
                          marking="(see the witness)"))
        if reduced.no_termination is not None and not net.forever:
            out.append(at("no-termination", None, net.source,
                          witness=reduced.no_termination, marking="(see the witness)"))
    elif not net.forever and net.end_places:
        undecided.append("termination")
    if net.forever:
        undecided.append("home marking (from every reachable marking: stubborn sets that keep "
                         "one marking reachable do not keep that)")
    if reduced is None:
        undecided += ["a second token", "tokens left at END", "dead transitions",
                      "unreachable places"] + (["conflicts"] if unfound else [])
    else:
        out += _second_token_and_end(ss, at, max_markings, never, "tokens-at-end" in found,
                                     decided, undecided)
    if reduced is None:
        pass  # named above
    elif ss.unsafe or any(d.code == "not-1-safe" for d in out):
        undecided.append("dead transitions, unreachable places and conflicts (the reduced "
                         "searches assume a 1-safe net, and this one is not)")
    else:
        out += _reached(ss, at, max_markings, never, unfound, undecided, decided)
    if net.kind != "plain" and any(_unguarded_immediate(t) for t in net.transitions):
        undecided.append("shadowed transitions (every marking that enables a transition)")
    if net.properties:
        undecided.append("properties that need every marking")
    notes = tuple(decided)
    if undecided:
        notes = (f"not decided on a partial state space: {', '.join(undecided)}; what is "
                 "reported was found on the explored part and holds",) + notes
    code = "state-space-limit" if undecided else "state-space-reduced"
    out.append(at(code, None, net.source, name=net.name, limit=max_markings, notes=notes))
    return out


def _second_token_and_end(ss: StateSpace, at: _At, max_markings: int, never: frozenset[int],
                          end_found: bool, decided: list[str],
                          undecided: list[str]) -> list[Diagnostic]:
    """A second token and tokens left at END beyond the explored part, by reduced searches:
    a firing of t doubles place p where p and t's input places are marked together; tokens
    are left at END where END and another place are."""
    net = ss.net
    reacher = Reacher(net, never_fire=never, max_markings=min(max_markings, MAX_REDUCED))
    out: list[Diagnostic] = []
    limited = False
    doubled = ss.unsafe_mask
    for t in reacher.ts:
        for i in range(len(net.places)):
            if not (ss.post[t] & ~ss.pre[t]) >> i & 1 or doubled >> i & 1:
                continue
            path = reacher.find(ss.pre[t] | 1 << i, at_end=False)
            limited |= path is None
            if isinstance(path, tuple):
                doubled |= 1 << i
                name = net.transitions[t].name
                out.append(at.transition("not-1-safe", t, witness=path + (name,),
                                         transition=name, place=net.places[i].name))
    if ss.end_mask and not end_found:
        for i in range(len(net.places)):
            if ss.end_mask >> i & 1:
                continue
            path = reacher.find(ss.end_mask | 1 << i, at_end=True)
            limited |= path is None
            if isinstance(path, tuple):
                end = next(p.name for p in net.end_places)
                out.append(at.place("tokens-at-end", i, witness=path,
                                    marking=f"{{{end}, {net.places[i].name}, ...}}",
                                    places=net.places[i].name))
                break
    if limited:
        undecided.append("a second token or tokens left at END (a reduced search hit the "
                         "limit)")
    else:
        decided.append(f"a second token and tokens left at END were searched for on reduced "
                       f"spaces ({reacher.states} markings)")
    return out


def _reached(ss: StateSpace, at: _At, max_markings: int, never: frozenset[int],
             unfound: dict[tuple[int, int], str], undecided: list[str],
             decided: list[str]) -> list[Diagnostic]:
    """Dead transitions, unreachable places and the conflicts the explored part lacks, by
    reduced searches (`reduction.Reacher`), starting from what the explored part saw."""
    net = ss.net
    limit = min(max_markings, MAX_REDUCED)  # the reduced searches obey the limit too
    uni = decide_universal(net, never_fire=never, enabled_known=ss.enabled_somewhere,
                           marked_known=ss.ever_marked, max_markings=limit)
    out = [at.transition("dead-transition", i, name=net.transitions[i].name)
           for i in sorted(uni.dead) if i not in never]
    out += [at.place("unreachable-place", i, name=net.places[i].name)
            for i in sorted(uni.unmarked)]
    if uni.unknown_transitions or uni.unknown_places:
        undecided.append(f"dead transitions and unreachable places (the reduced search for "
                         f"{len(uni.unknown_transitions)} transitions hit the limit)")
    reacher = Reacher(net, never_fire=never, max_markings=limit)
    open_pairs = 0
    keys = [_trigger_key(net, t) for t in net.transitions]
    for (a, b), witness in sorted(unfound.items()):
        path = reacher.find(ss.pre[a] | ss.pre[b], at_end=False)
        if path is None:
            open_pairs += 1
        elif isinstance(path, tuple):
            out.append(_conflict_at(ss, at, path, a, b, _trigger_text(keys[a]), witness))
    if open_pairs:
        undecided.append(f"conflicts ({open_pairs} candidate pairs: the reduced search hit "
                         "the limit)")
    what = "dead transitions, unreachable places and conflicts" if unfound else \
        "dead transitions and unreachable places"
    decided.append(f"{what} were decided by reduced searches ({uni.states + reacher.states} "
                   "markings in all)")
    return out


def _unguarded_immediate(t: Transition) -> bool:
    return isinstance(t.trigger, ImmediateTrigger) and t.trigger.guard is None


def tokens_at_end(ss: StateSpace, at: _At) -> list[Diagnostic]:
    """A marking with END marked and other places still marked: the instance ends there and
    the other tokens (a branch of a fork that was never joined) are dropped with it."""
    end = ss.end_mask
    if not end:
        return []
    marks = ss.marking_array()
    rest = ~end & ((1 << len(ss.place_ids)) - 1)
    hits = np.flatnonzero(((marks & end) != 0) & ((marks & rest) != 0))
    for s in hits[:1]:  # BFS order: the first is the closest
        m = ss.marking(int(s))
        if m & end and m & ~end:
            left = m & ~end
            i = (left & -left).bit_length() - 1
            names = ", ".join(ss.net.place(p).name for p in ss.places_of(left))
            return [at.place("tokens-at-end", i, witness=ss.witness(s),
                             marking=_marking_text(ss, s), places=names)]
    return []


def home_state(ss: StateSpace) -> int:
    """The waiting state of a forever net: the marking after its starting sequence (the only
    successor of the initial marking), or the initial marking itself."""
    succ = {int(d) for _, d in ss.successors(0)}
    if len(succ) == 1 and not ss.reach_mask([0])[next(iter(succ))]:
        return next(iter(succ))  # the initial marking is left for good: a starting sequence
    return 0


def _termination(ss: StateSpace, at: _At, deadlocks: list[int]) -> list[Diagnostic]:
    # Markings that can only get stuck are the deadlock's; this reports loops (livelocks).
    if ss.net.forever:
        home = home_state(ss)
        ok = ss.reach_mask([home, *deadlocks])
        code, extra = "no-home-marking", {"home": _marking_text(ss, home)}
    elif ss.end_mask:
        marks = ss.marking_array()
        ends = np.flatnonzero((marks & ss.end_mask) != 0)
        ok = ss.reach_mask([*ends.tolist(), *deadlocks])
        code, extra = "no-termination", {}
    else:
        return []
    bad = np.flatnonzero(~ok)
    if not len(bad):
        return []
    s = int(bad[0])
    more = (f"{len(bad)} reachable markings cannot get there",) if len(bad) > 1 else ()
    return [_at_marking(ss, at, code, s, witness=ss.witness(s), notes=more,
                        marking=_marking_text(ss, s), **extra)]


def immediate_livelock(ss: StateSpace, at: _At) -> list[Diagnostic]:
    """A cycle of unguarded immediate transitions: the engine would fire round it for ever
    without waiting for anything (it stops such a loop and reports it; this finds it first)."""
    net = ss.net
    auto = [isinstance(t.trigger, ImmediateTrigger) and t.trigger.guard is None
            for t in net.transitions]
    if net.kind == "plain" or not any(auto):
        return []
    # Only the immediate firings go into the graph, taken from the edges as arrays.
    first, dst, tr = ss.csr()
    src = np.repeat(np.arange(ss.num_states), np.diff(first))
    keep = np.asarray(auto, dtype=bool)[tr] if len(tr) else np.zeros(0, dtype=bool)
    g = nx.DiGraph()
    g.add_edges_from((int(a), int(b), {"t": int(t)})
                     for a, b, t in zip(src[keep], dst[keep], tr[keep]))
    for comp in sorted(nx.strongly_connected_components(g), key=min):
        s = min(comp)
        if len(comp) == 1 and not g.has_edge(s, s):
            continue
        cycle = nx.find_cycle(g.subgraph(comp), source=s)
        loop = ss.names(g[u][v]["t"] for u, v in cycle)
        return [_at_marking(ss, at, "immediate-livelock", s, witness=ss.witness(s) + loop,
                            loop=" -> ".join(loop))]
    return []


def shadowed(ss: StateSpace, at: _At) -> list[Diagnostic]:
    """Transitions that are only ever enabled together with an unguarded immediate
    transition that takes one of their input tokens: the immediate one fires first (it
    needs no message), so they never get their turn."""
    net = ss.net
    auto = [isinstance(t.trigger, ImmediateTrigger) and t.trigger.guard is None
            for t in net.transitions]
    if net.kind == "plain" or not any(auto):
        return []
    free = 0  # transitions enabled in some marking without such a rival
    for s in range(ss.num_states):
        if ss.is_end(s):
            continue
        enabled = ss.enabled(s)
        rivals = [u for u in enabled if auto[u]]
        for t in enabled:
            if not any(u != t and ss.pre[u] & ss.pre[t] for u in rivals):
                free |= 1 << t
    out = []
    for i, tr in enumerate(net.transitions):
        if ss.enabled_somewhere >> i & 1 and not free >> i & 1:
            out.append(at.transition("shadowed-transition", i, name=tr.name))
    return out


# --------------------------------------------------------------------------- conflicts


def _trigger_key(net: Net, t: Transition) -> tuple[str, str]:
    trig = t.trigger
    if isinstance(trig, MessageTrigger):
        ev = net.event(trig.event)
        return ("topic", ev.topic) if ev else ("event", trig.event)
    if isinstance(trig, TimeoutTrigger):
        return ("timeout", trig.timer)
    if isinstance(trig, EndedTrigger):
        return ("deadline" if trig.deadline else "ended", trig.net)
    assert isinstance(trig, ImmediateTrigger)
    return ("immediate", "")


def _trigger_text(key: tuple[str, str]) -> str:
    kind, name = key
    return {"topic": f"a message on {name}", "event": f"event {name!r}",
            "timeout": f"the timeout of {name!r}", "ended": f"the END of {name!r}",
            "deadline": f"the deadline kill of {name!r}",
            "immediate": "nothing (immediate)"}[kind]


def candidate_pairs(net: Net, ctx: Context, solver: GuardSolver | None = None, *,
                    prune: bool = True) -> dict[tuple[int, int], str]:
    """Pairs of transitions that could be a conflict if enabled together: one occurrence
    fires both, they share an input place, have one priority and guards that can both hold
    (the value is the solver's witness). Decided without the state space, so the scan over
    markings looks only at these.

    Pruned before it solves (`prune=False`: every pair to `solve`, the reference the tests
    compare with): pairs come from an index by trigger, priority and shared input place, split
    by the value the triggering message is compared equal with (`kind == "stop"` meets only
    `kind == "stop"` and guards that do not say); the guards' bounds (`bounds.Summary`, with
    the parameter ranges) rule out most of what is left, the net's incremental solver the
    rest; a pair that may hold gets its witness from `solve`, so the findings are the
    exhaustive ones."""
    if not prune:
        return _all_pairs(net, ctx)
    solver = solver or GuardSolver(ctx)
    conds = [conditions(net, t) for t in net.transitions]
    summaries = [summary_of(c, ctx) for c in conds]
    out: dict[tuple[int, int], str] = {}
    for a, b in sorted(_indexed_pairs(net, ctx, summaries)):
        if summaries[a].excludes(summaries[b]):
            continue
        if not solver.sat([(a, conds[a]), (b, conds[b])]):
            continue
        answer = solve(conds[a] + conds[b], ctx, isolated=True)
        if answer.sat:
            out[(a, b)] = answer.witness_text()
    return out


def _all_pairs(net: Net, ctx: Context) -> dict[tuple[int, int], str]:
    keys = [_trigger_key(net, t) for t in net.transitions]
    inputs = [set(t.inputs) for t in net.transitions]
    out: dict[tuple[int, int], str] = {}
    for a, ta in enumerate(net.transitions):
        for b in range(a + 1, len(net.transitions)):
            tb = net.transitions[b]
            if keys[a] != keys[b] or not inputs[a] & inputs[b] or ta.priority != tb.priority:
                continue
            answer = solve(conditions(net, ta) + conditions(net, tb), ctx, isolated=True)
            if answer.sat:
                out[(a, b)] = answer.witness_text()
    return out


def _indexed_pairs(net: Net, ctx: Context, summaries: list[Any]) -> set[tuple[int, int]]:
    """(a, b), a < b, with one trigger, one priority and a shared input place, less those
    whose triggering message must equal two different constants."""
    groups: dict[tuple[object, ...], list[int]] = {}
    for i, t in enumerate(net.transitions):
        key = (_trigger_key(net, t), t.priority)
        for place in set(t.inputs):
            groups.setdefault((key, place), []).append(i)
    out: set[tuple[int, int]] = set()
    for members in groups.values():
        if len(members) < 2:
            continue
        split = _equal_split(members, summaries)
        for bucket in split.values():
            out.update((a, b) if a < b else (b, a) for x, a in enumerate(bucket)
                       for b in bucket[x + 1:])
        wild = split.get(None, [])
        others = [i for k, bucket in split.items() if k is not None for i in bucket]
        out.update((min(a, b), max(a, b)) for a in wild for b in others)
    return out


def _equal_split(members: list[int], summaries: list[Any]) -> dict[object, list[int]]:
    """`members` by the one constant the most of them compare one message value equal with
    (None: the members that do not say); one bucket when no value splits them."""
    counts: dict[tuple[object, ...], int] = {}
    for i in members:
        for key, bound in summaries[i].bounds.items():
            if key[0] == "msg" and len(bound.eq) == 1:
                counts[key] = counts.get(key, 0) + 1
    if not counts:
        return {None: members}
    best = max(sorted(counts, key=repr), key=lambda k: counts[k])
    out: dict[object, list[int]] = {}
    for i in members:
        bound = summaries[i].bounds.get(best)
        one = bound is not None and len(bound.eq) == 1 and len(bound.kinds) == 1
        value = next(iter(bound.eq)) if one and bound is not None else None
        out.setdefault(value, []).append(i)
    if len({v[0] for v in out if isinstance(v, tuple)}) > 1:
        return {None: members}  # constants of two kinds: the solver may not tell them apart
    return out


def conflicts(ss: StateSpace, at: _At, ctx: Context,
              solver: GuardSolver | None = None) -> list[Diagnostic]:
    """Pairs of transitions that one occurrence may fire, that take a token from one place,
    have one priority and guards that may both hold: which one fires is up to order. Each
    pair is reported at the first (closest) explored marking enabling both, with values for
    which both guards hold."""
    return _scan_conflicts(ss, at, candidate_pairs(ss.net, ctx, solver))[0]


def _scan_conflicts(ss: StateSpace, at: _At, pairs: dict[tuple[int, int], str]
                    ) -> tuple[list[Diagnostic], dict[tuple[int, int], str]]:
    """The conflicts among `pairs` in the explored markings, and the pairs enabled together
    in none of them."""
    if not pairs:
        return [], {}
    net = ss.net
    keys = [_trigger_key(net, t) for t in net.transitions]
    both = {(a, b): ss.pre[a] | ss.pre[b] for a, b in pairs}
    marks = ss.marking_array()
    live = (marks & ss.end_mask) == 0
    found: dict[tuple[int, int], int] = {}
    for pair, mask in both.items():
        hit = np.flatnonzero(live & ((marks & mask) == mask))
        if len(hit):
            found[pair] = int(hit[0])
    out = [_conflict(ss, at, found[p], p[0], p[1], _trigger_text(keys[p[0]]), pairs[p])
           for p in sorted(found, key=lambda p: (found[p], p))]
    return out, {p: w for p, w in pairs.items() if p not in found}


def _conflict(ss: StateSpace, at: _At, state: int, a: int, b: int, trigger: str,
              witness: str) -> Diagnostic:
    return _conflict_at(ss, at, ss.witness(state), a, b, trigger, witness)


def _conflict_at(ss: StateSpace, at: _At, path: tuple[str, ...], a: int, b: int, trigger: str,
                 witness: str) -> Diagnostic:
    net = ss.net
    ta, tb = net.transitions[a], net.transitions[b]
    shared = ss.pre[a] & ss.pre[b]
    place = net.places[(shared & -shared).bit_length() - 1].name
    first = f"{ta.name!r} is at {span_of(ta.source) or f'{net.name}:{ta.id}'}"
    notes = (first,) + ((f"both guards hold for: {witness}",) if witness else ())
    return at.transition("conflict", b, witness=path, notes=notes,
                         first=ta.name, second=tb.name, trigger=trigger, place=place)

