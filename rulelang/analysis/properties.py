"""Declared properties of a net (`Never`, `NeverSendAfter`, `LeadsTo`), decided on its state space.

Properties that speak of events run a small monitor automaton in step with the net: the
product of the reachability graph and the monitor is explored breadth-first, so every
counterexample is a shortest firing sequence. The monitors' semantics:

- `NeverSendAfter(command, after, until)`: a last-event variable, set to "after" when a
  transition triggered by one of `after` fires and to "until" for one of `until` (the net's
  own observations of those reports). Violated by a firing that publishes `command` — in its
  actions or in the entry actions of the places it marks — while the variable is "after".
- `LeadsTo(after, reach, before)`: pending from the firing of a transition on event `after`
  (or one that marks place `after`) until a firing leaves `reach` marked. Violated by a
  firing that marks `before` while pending, and by a pending state from which `reach` can
  no longer be reached (a dead end or a loop that avoids it).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import networkx as nx

from rulecore.netmodel import (
    LeadsTo,
    Marked,
    MessageTrigger,
    Net,
    Never,
    NeverSendAfter,
    Property,
    Publish,
    StateAnd,
    StateFormula,
    StateNot,
    StateOr,
)
from rulelang.analysis.space import StateSpace


@dataclass(frozen=True)
class Verdict:
    """A failed property (`why`, `witness`) or a property that names unknown things."""

    prop: Property
    code: str  # property-violated | property-unknown
    values: tuple[tuple[str, str], ...]
    witness: tuple[str, ...] | None = None


def place_index(net: Net, name: str) -> int | None:
    """A place named in a property: by id, else by name."""
    for i, p in enumerate(net.places):
        if p.id == name:
            return i
    return next((i for i, p in enumerate(net.places) if p.name == name), None)


def _unknown(prop: Property, what: str, item: str) -> Verdict:
    return Verdict(prop, "property-unknown", (("item", item), ("name", prop.name),
                                              ("what", what)))


def _vacuous(prop: Property, what: str, item: str) -> Verdict:
    return Verdict(prop, "property-vacuous", (("item", item), ("name", prop.name),
                                              ("what", what)))


def _violated(prop: Property, why: str, witness: tuple[str, ...]) -> Verdict:
    return Verdict(prop, "property-violated", (("name", prop.name), ("why", why)), witness)


def check_properties(ss: StateSpace) -> list[Verdict]:
    out: list[Verdict] = []
    for prop in ss.net.properties:
        if isinstance(prop, Never):
            out += _never(ss, prop)
        elif isinstance(prop, NeverSendAfter):
            out += _never_send(ss, prop)
        else:
            out += _leads_to(ss, prop)
    return out


# --------------------------------------------------------------------------- Never


def _formula_places(f: StateFormula) -> Iterator[str]:
    if isinstance(f, Marked):
        yield f.place
    elif isinstance(f, StateNot):
        yield from _formula_places(f.operand)
    else:
        yield from _formula_places(f.left)
        yield from _formula_places(f.right)


def _compile(f: StateFormula, bits: dict[str, int]) -> Callable[[int], bool]:
    if isinstance(f, Marked):
        mask = bits[f.place]
        return lambda m: bool(m & mask)
    if isinstance(f, StateNot):
        inner = _compile(f.operand, bits)
        return lambda m: not inner(m)
    left, right = _compile(f.left, bits), _compile(f.right, bits)
    if isinstance(f, StateAnd):
        return lambda m: left(m) and right(m)
    assert isinstance(f, StateOr)
    return lambda m: left(m) or right(m)


def _never(ss: StateSpace, prop: Never) -> list[Verdict]:
    bits: dict[str, int] = {}
    for name in _formula_places(prop.formula):
        i = place_index(ss.net, name)
        if i is None:
            return [_unknown(prop, "place", name)]
        bits[name] = 1 << i
    holds = _compile(prop.formula, bits)
    for state in range(ss.num_states):  # BFS order: the first is the closest
        m = ss.marking(state)
        if holds(m):
            marked = ", ".join(ss.net.place(p).name for p in ss.places_of(m))
            return [_violated(prop, f"a reachable marking satisfies it: {{{marked}}}",
                              ss.witness(state))]
    return []


# --------------------------------------------------------------------------- monitors


def _publishes(net: Net, command: str) -> list[bool]:
    """Per transition: does firing it publish `command` (actions or entered places)?"""
    entering = {p.id for p in net.places
                if any(isinstance(a, Publish) and a.command == command for a in p.entry)}
    # An internal transition (`stay`) enters no place: its state's entry does not run again.
    return [any(isinstance(a, Publish) and a.command == command for a in t.actions)
            or (bool(entering & set(t.outputs)) and not t.internal) for t in net.transitions]


def _event_of(net: Net) -> list[str | None]:
    return [t.trigger.event if isinstance(t.trigger, MessageTrigger) else None
            for t in net.transitions]


Step = Callable[[int, int, int], tuple[int, str | None]]  # (q, t, dst) -> (q', violation)


def _product(ss: StateSpace, q0: int, step: Step) -> tuple[list[int], list[int], list[int],
                                                            dict[int, int], nx.DiGraph,
                                                            tuple[int, int, str] | None]:
    """BFS of (state, monitor) pairs, encoded as state * 2 + q. Returns the order, parents,
    firings, index, the product graph and the first violating firing (node, t, why)."""
    start = q0
    order, parent, via = [start], [-1], [-1]
    index = {start: 0}
    graph = nx.DiGraph()
    graph.add_node(start)
    i = 0
    while i < len(order):
        node = order[i]
        state, q = divmod(node, 2)
        for t, dst in ss.successors(state):
            q2, why = step(q, t, dst)
            if why is not None:
                return order, parent, via, index, graph, (node, t, why)
            nxt = dst * 2 + q2
            graph.add_edge(node, nxt)
            if nxt not in index:
                index[nxt] = len(order)
                order.append(nxt)
                parent.append(i)
                via.append(t)
        i += 1
    return order, parent, via, index, graph, None


def _product_path(parent: list[int], via: list[int], i: int) -> list[int]:
    seq: list[int] = []
    while i > 0:
        seq.append(via[i])
        i = parent[i]
    seq.reverse()
    return seq


def _never_send(ss: StateSpace, prop: NeverSendAfter) -> list[Verdict]:
    # The compiler keeps only the bindings a net uses, so a command it never publishes or
    # events it never fires on are not "unknown": the property just cannot fail here.
    net = ss.net
    sends, events = _publishes(net, prop.command), _event_of(net)
    if not any(sends):
        return [_vacuous(prop, "publishes", prop.command)]
    if not set(prop.after) & set(events):
        return [_vacuous(prop, "fires on", " or ".join(prop.after))]
    after, until = set(prop.after), set(prop.until)

    def step(q: int, t: int, dst: int) -> tuple[int, str | None]:
        ev = events[t]
        q2 = 1 if ev in after else 0 if ev in until else q
        if q2 and sends[t]:
            return q2, (f"{net.transitions[t].name!r} publishes {prop.command!r} while the "
                        f"last of {', '.join(sorted(after | until))} was one of "
                        f"{', '.join(sorted(after))}")
        return q2, None

    _, parent, via, index, _, bad = _product(ss, 0, step)
    if bad is None:
        return []
    node, t, why = bad
    seq = _product_path(parent, via, index[node]) + [t]
    return [_violated(prop, why, ss.names(seq))]


def _leads_to(ss: StateSpace, prop: LeadsTo) -> list[Verdict]:
    net = ss.net
    reach, before = place_index(net, prop.reach), place_index(net, prop.before)
    for name, idx in ((prop.reach, reach), (prop.before, before)):
        if idx is None:
            return [_unknown(prop, "place", name)]
    assert reach is not None and before is not None
    after_place = place_index(net, prop.after) if prop.after_kind == "place" else None
    if prop.after_kind == "place" and after_place is None:
        return [_unknown(prop, "place", prop.after)]
    events = _event_of(net)
    if prop.after_kind == "event" and prop.after not in events:
        return [_vacuous(prop, "fires on", prop.after)]
    reach_bit, before_id = 1 << reach, net.places[before].id
    # The rule's state names in the messages, never the net's internal place ids.
    reach_name, before_name = net.places[reach].name, net.places[before].name
    after_name = net.places[after_place].name if after_place is not None else prop.after
    after_id = net.places[after_place].id if after_place is not None else None
    marks = [set(t.outputs) for t in net.transitions]

    def step(q: int, t: int, dst: int) -> tuple[int, str | None]:
        fired = events[t] == prop.after if after_id is None else after_id in marks[t]
        pending = 1 if fired else q
        if pending and ss.marking(dst) & reach_bit:
            return 0, None
        if pending and before_id in marks[t]:
            return pending, (f"{net.transitions[t].name!r} marks {before_name!r} after "
                             f"{after_name!r}, before {reach_name!r} was reached")
        return pending, None

    initially = after_place is not None and bool(ss.marking(0) >> after_place & 1) \
        and not ss.marking(0) & reach_bit
    order, parent, via, index, graph, bad = _product(ss, int(initially), step)
    if bad is not None:
        node, t, why = bad
        seq = _product_path(parent, via, index[node]) + [t]
        return [_violated(prop, why, ss.names(seq))]
    if not ss.complete:
        return []  # "can still reach it" speaks of every marking: undecided on a partial space
    settled = [n for n in order if n % 2 == 0]
    can = {n for layer in nx.bfs_layers(graph.reverse(copy=False), settled) for n in layer} \
        if settled else set()
    for i, node in enumerate(order):
        if node % 2 == 1 and node not in can:
            why = f"after {after_name!r}, {reach_name!r} can no longer be reached"
            return [_violated(prop, why, ss.names(_product_path(parent, via, i)))]
    return []
