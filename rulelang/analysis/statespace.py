"""State-space exploration of one net: reachable markings as integer bitsets, and graph queries.

A marking of a binary (1-safe) net is an `int` whose bit *i* is place *i*. Exploration is a
breadth-first search, so the parent pointers it keeps give *shortest* firing sequences for
every witness. Nets of up to 63 places are explored on numpy arrays (`fastspace`), which keeps
no edges: successors are recomputed from a marking and the sorted index of markings, and
"which states can reach these" is a backward search. Larger nets are explored one state at a
time on Python ints, with the edges kept compactly (CSR: the edges leaving state *s* are
``edges[first[s]:first[s + 1]]``).

The abstraction (see `docs/checker.md`): every transition whose input places are marked may
fire — message, timeout, ended and immediate triggers alike, guards assumed satisfiable — with
one refinement that only removes firings that cannot happen: a timeout of a timer that no
action of the net ever starts. (The END of a sub-net declared `forever` can happen: the
engine reports a sub-net killed from outside, or unable to start, as ended to its parent.) A marking
with an END place marked is a proper end: the instance stops there, so it has no successors.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

from rulecore.netmodel import Net, StartTimer, TimeoutTrigger
from rulelang.analysis import fastspace
from rulelang.analysis.fastspace import MAX_PLACES, bfs, reach_mask
from rulelang.analysis.space import DEFAULT_MAX_MARKINGS


@dataclass(frozen=True, slots=True)
class Unsafe:
    """A firing that puts a second token into `place` (index) from state `state`."""

    state: int
    transition: int
    place: int


@dataclass
class StateSpace:
    """The reachable markings of one net and the firings between them."""

    net: Net
    place_ids: tuple[str, ...]
    pre: tuple[int, ...]  # per transition: bitset of its input places
    post: tuple[int, ...]  # per transition: bitset of its output places
    can_fire: tuple[bool, ...]  # False: the refinements rule the transition out
    end_mask: int
    markings: list[int] = field(default_factory=list)
    index: dict[int, int] = field(default_factory=dict)
    parent: array[int] = field(default_factory=lambda: array("q"))
    via: array[int] = field(default_factory=lambda: array("q"))
    first: array[int] = field(default_factory=lambda: array("q", [0]))
    edge_dst: array[int] = field(default_factory=lambda: array("q"))
    edge_t: array[int] = field(default_factory=lambda: array("q"))
    enabled_somewhere: int = 0  # bitset over transitions
    ever_marked: int = 0  # bitset over places
    unsafe: list[Unsafe] = field(default_factory=list)
    unsafe_mask: int = 0  # places that some firing doubles
    complete: bool = True  # False when the exploration stopped at the marking limit
    # States with at least one firing to a marking over the limit (its edge is not kept):
    # they are not stuck, whatever their edge list says.
    cut: set[int] = field(default_factory=set)
    # The numpy explorer's sorted index instead of edges (None: edges are stored).
    seen: np.ndarray | None = None
    seen_id: np.ndarray | None = None
    stuck: np.ndarray | None = None  # the deadlocks it met, in BFS order
    edge_count: int = 0
    seconds: float = 0.0
    _graph: nx.DiGraph | None = None

    # ---- sizes

    @property
    def num_states(self) -> int:
        return len(self.markings)

    @property
    def num_edges(self) -> int:
        return len(self.edge_dst) if self.seen is None else self.edge_count

    @property
    def edges_stored(self) -> bool:
        return self.seen is None

    # ---- reading states

    def places_of(self, marking: int) -> list[str]:
        """The ids of the places marked in `marking`, in net order."""
        return [pid for i, pid in enumerate(self.place_ids) if marking >> i & 1]

    def marking(self, state: int) -> int:
        return int(self.markings[state])

    def state_of(self, marking: int) -> int | None:
        """The state number of a reachable marking (None if not reached)."""
        if self.seen is not None:
            if not 0 <= marking < 2 ** 64:
                return None
            hit = int(fastspace.lookup(self, np.array([marking], dtype=np.uint64))[0])
            return hit if hit >= 0 else None
        return self.index.get(marking)

    def is_end(self, state: int) -> bool:
        return bool(int(self.markings[state]) & self.end_mask)

    def marking_array(self) -> np.ndarray:
        """The markings as uint64 (nets of up to 63 places) or Python ints (object array)."""
        if isinstance(self.markings, np.ndarray):
            return self.markings
        if len(self.place_ids) <= MAX_PLACES:
            return np.array(self.markings, dtype=np.uint64).reshape(-1)
        return np.array(self.markings, dtype=object)

    def stuck_states(self) -> np.ndarray:
        """Every deadlock (see `is_stuck`), in BFS order."""
        if self.stuck is not None:
            return self.stuck
        m = self.marking_array()
        first = np.asarray(self.first)
        stuck = (first[1:] == first[:-1]) & ((m & self.end_mask) == 0)
        for s in self.cut:
            stuck[s] = False
        return np.flatnonzero(stuck)

    def reach_mask(self, targets: Iterable[int]) -> np.ndarray:
        """Per state: can it reach a state of `targets`? (A backward search.)"""
        goal = np.asarray(list(targets), dtype=np.int64)
        if self.seen is not None and not self.unsafe:
            return fastspace.backward_reach(self, goal)
        first, dst, _ = self.csr()
        return reach_mask(first, dst, self.num_states, goal)

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges as compressed sparse rows (first, dst, transition); recomputed when the
        explorer kept none."""
        if self.seen is not None:
            return fastspace.csr_edges(self)
        return np.asarray(self.first), np.asarray(self.edge_dst), np.asarray(self.edge_t)

    def is_stuck(self, state: int) -> bool:
        """No transition enabled (so no firing at all) and END not marked: a deadlock. Decided
        from the state itself, so it holds on an incomplete exploration too."""
        if self.seen is not None:
            return not self.enabled(state) and not self.is_end(state)
        return (self.first[state] == self.first[state + 1] and state not in self.cut
                and not self.is_end(state))

    def successors(self, state: int) -> Iterator[tuple[int, int]]:
        """(transition index, successor state) of every firing from `state` (to a marking
        that was kept), in transition order."""
        if self.seen is not None:
            yield from fastspace.successors(self, state)
            return
        for e in range(self.first[state], self.first[state + 1]):
            yield self.edge_t[e], self.edge_dst[e]

    def enabled(self, state: int) -> list[int]:
        """Transitions enabled in `state` (that the abstraction lets fire)."""
        m = int(self.markings[state])
        return [t for t, pre in enumerate(self.pre) if self.can_fire[t] and m & pre == pre]

    def path_to(self, state: int) -> list[int]:
        """The shortest firing sequence (transition indices) from the initial marking."""
        seq: list[int] = []
        while state > 0:
            seq.append(self.via[state])
            state = self.parent[state]
        seq.reverse()
        return seq

    def names(self, transitions: Iterable[int]) -> tuple[str, ...]:
        return tuple(self.net.transitions[t].name for t in transitions)

    def witness(self, state: int) -> tuple[str, ...]:
        return self.names(self.path_to(state))

    # ---- graph queries (networkx)

    def graph(self) -> nx.DiGraph:
        """The reachability graph: nodes are state numbers, one edge per pair of markings
        joined by a firing (which transitions: `successors`)."""
        if self._graph is None:
            g = nx.DiGraph()
            g.add_nodes_from(range(self.num_states))
            first, dst, _ = self.csr()
            g.add_edges_from((s, int(dst[e])) for s in range(self.num_states)
                             for e in range(first[s], first[s + 1]))
            self._graph = g
        return self._graph

    def can_reach(self, targets: Iterable[int]) -> set[int]:
        """Every state from which some state of `targets` is reachable (targets included)."""
        sources = list(targets)
        if not sources:
            return set()
        reverse = self.graph().reverse(copy=False)
        return {n for layer in nx.bfs_layers(reverse, sources) for n in layer}


def _timers_started(net: Net) -> set[str]:
    actions = [a for p in net.places for a in p.entry]
    actions += [a for t in net.transitions for a in t.actions]
    return {a.timer for a in actions if isinstance(a, StartTimer)}


def firing_allowed(net: Net) -> tuple[bool, ...]:
    """Per transition: can its trigger happen at all? (The refinement of the module doc.)"""
    started = _timers_started(net)
    return tuple(not isinstance(t.trigger, TimeoutTrigger) or t.trigger.timer in started
                 for t in net.transitions)


def explore(net: Net, *, max_markings: int = DEFAULT_MAX_MARKINGS,
            never_fire: frozenset[int] = frozenset(), fast: bool = True) -> StateSpace:
    """Breadth-first exploration of the reachable markings of `net`; `never_fire` are
    transitions known never to fire (a guard that cannot be true). Nets of up to 63 places
    are explored on numpy arrays (`fastspace`), others (or `fast=False`) one state at a time
    on Python ints: the same states in the same order."""
    started = time.perf_counter()
    bit = {p.id: 1 << i for i, p in enumerate(net.places)}
    pre = tuple(_mask(bit, t.inputs) for t in net.transitions)
    post = tuple(_mask(bit, t.outputs) for t in net.transitions)
    ss = StateSpace(net=net, place_ids=tuple(p.id for p in net.places), pre=pre, post=post,
                    can_fire=tuple(ok and t not in never_fire for t, ok
                                   in enumerate(firing_allowed(net))),
                    end_mask=_mask(bit, [p.id for p in net.end_places]))
    initial = _mask(bit, [p.id for p in net.initial_places])
    if fast and len(net.places) <= MAX_PLACES:
        bfs(ss, initial, max_markings)
    else:
        _bfs(ss, initial, max_markings)
    ss.seconds = time.perf_counter() - started
    return ss


def _mask(bit: dict[str, int], ids: Iterable[str]) -> int:
    m = 0
    for pid in ids:
        m |= bit[pid]
    return m


def _bfs(ss: StateSpace, initial: int, max_markings: int) -> None:
    # The hot loop: locals instead of attribute look-ups, and one pass over the transitions
    # per state (nets here have tens of transitions; an index by place would not pay).
    markings, index = ss.markings, ss.index
    add_marking, add_parent, add_via = markings.append, ss.parent.append, ss.via.append
    add_first, add_dst, add_t = ss.first.append, ss.edge_dst.append, ss.edge_t.append
    firable = [(t, pre, post) for t, (pre, post, ok)
               in enumerate(zip(ss.pre, ss.post, ss.can_fire)) if ok]
    end_mask = ss.end_mask
    add_marking(initial)
    index[initial] = 0
    add_parent(-1)
    add_via(-1)
    enabled_somewhere = 0
    ever = 0
    unsafe_mask = 0  # places already reported doubled
    state = 0
    edges = 0
    while state < len(markings):
        m = markings[state]
        ever |= m
        if not m & end_mask:  # END reached: the instance ends here
            for t, pre, post in firable:
                if m & pre != pre:
                    continue
                enabled_somewhere |= 1 << t
                rest = m & ~pre
                if rest & post & ~unsafe_mask:
                    unsafe_mask |= _record_unsafe(ss, state, t, rest & post & ~unsafe_mask)
                nxt = rest | post
                dst = index.get(nxt)
                if dst is None:
                    if len(markings) >= max_markings:
                        ss.complete = False
                        ss.cut.add(state)
                        continue
                    dst = len(markings)
                    index[nxt] = dst
                    add_marking(nxt)
                    add_parent(state)
                    add_via(t)
                add_dst(dst)
                add_t(t)
                edges += 1
        add_first(edges)
        state += 1
    ss.enabled_somewhere = enabled_somewhere
    ss.ever_marked = ever
    ss.unsafe_mask = unsafe_mask


def _record_unsafe(ss: StateSpace, state: int, t: int, doubled: int) -> int:
    # Keep the first (so shortest, BFS order) unsafe firing per place. The successor is
    # still explored with the place "saturated" at one token, so the other analyses go on.
    for i in range(doubled.bit_length()):
        if doubled >> i & 1:
            ss.unsafe.append(Unsafe(state, t, i))
    return doubled
