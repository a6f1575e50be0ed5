"""The explorer of nets of any size, one state at a time on Python ints, and `explore`, which
picks an explorer for a net (the interface: `rulelang.analysis.space`).

Breadth-first, with the edges kept compactly (CSR: the edges leaving state *s* are
``edges[first[s]:first[s + 1]]``). Nets of up to 63 places are explored on numpy arrays
instead (`fastspace`): the same states in the same order.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from rulecore.netmodel import Net
from rulelang.analysis.fastspace import MAX_PLACES, ArraySpace, bfs, reach_mask
from rulelang.analysis.space import (
    DEFAULT_MAX_MARKINGS,
    StateSpace,
    Unsafe,
    firing_allowed,
)

__all__ = ["DEFAULT_MAX_MARKINGS", "ArraySpace", "ListSpace", "StateSpace", "Unsafe",
           "explore", "firing_allowed"]


@dataclass
class ListSpace(StateSpace):
    """A state space explored one state at a time, its edges kept."""

    markings: list[int] = field(default_factory=list)
    index: dict[int, int] = field(default_factory=dict)
    parent: array[int] = field(default_factory=lambda: array("q"))
    via: array[int] = field(default_factory=lambda: array("q"))
    first: array[int] = field(default_factory=lambda: array("q", [0]))
    edge_dst: array[int] = field(default_factory=lambda: array("q"))
    edge_t: array[int] = field(default_factory=lambda: array("q"))

    @property
    def num_states(self) -> int:
        return len(self.markings)

    @property
    def num_edges(self) -> int:
        return len(self.edge_dst)

    def marking(self, state: int) -> int:
        return self.markings[state]

    def step_into(self, state: int) -> tuple[int, int]:
        return self.parent[state], self.via[state]

    def state_of(self, marking: int) -> int | None:
        return self.index.get(marking)

    def marking_array(self) -> np.ndarray:
        if len(self.place_ids) <= MAX_PLACES:
            return np.array(self.markings, dtype=np.uint64).reshape(-1)
        return np.array(self.markings, dtype=object)

    def stuck_states(self) -> np.ndarray:
        m = self.marking_array()
        first = np.asarray(self.first)
        stuck = (first[1:] == first[:-1]) & ((m & self.end_mask) == 0)
        for s in self.cut:
            stuck[s] = False
        return np.flatnonzero(stuck)

    def reach_mask(self, targets: Iterable[int]) -> np.ndarray:
        first, dst, _ = self.csr()
        return reach_mask(first, dst, self.num_states,
                          np.asarray(list(targets), dtype=np.int64))

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.asarray(self.first), np.asarray(self.edge_dst), np.asarray(self.edge_t)

    def successors(self, state: int) -> Iterator[tuple[int, int]]:
        for e in range(self.first[state], self.first[state + 1]):
            yield self.edge_t[e], self.edge_dst[e]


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
    cls: type[ArraySpace | ListSpace] = ArraySpace if fast and len(net.places) <= MAX_PLACES \
        else ListSpace
    ss = cls(net=net, place_ids=tuple(p.id for p in net.places), pre=pre, post=post,
             can_fire=tuple(ok and t not in never_fire for t, ok
                            in enumerate(firing_allowed(net))),
             end_mask=_mask(bit, [p.id for p in net.end_places]))
    initial = _mask(bit, [p.id for p in net.initial_places])
    if isinstance(ss, ArraySpace):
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


def _bfs(ss: ListSpace, initial: int, max_markings: int) -> ListSpace:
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
    return ss


def _record_unsafe(ss: StateSpace, state: int, t: int, doubled: int) -> int:
    # Keep the first (so shortest, BFS order) unsafe firing per place. The successor is
    # still explored with the place "saturated" at one token, so the other analyses go on.
    for i in range(doubled.bit_length()):
        if doubled >> i & 1:
            ss.unsafe.append(Unsafe(state, t, i))
    return doubled
