"""Deadlock and termination decided on a reduced state space: stubborn sets (partial-order
reduction), so that independent parallel branches are not interleaved in every order.

In each marking only the enabled transitions of a *stubborn set* are fired (Valmari): start
from one enabled transition; for an enabled member add every transition that takes a token
from one of its input places (they conflict), for a disabled member pick one unmarked input
place and add every transition that puts a token there (only they can enable it). Firing only
those preserves every reachable deadlock (a marking with nothing enabled is reached in the
reduced space iff it is reachable). For termination the reduced space must also keep the
*terminal strongly connected components* that avoid END: a terminal component of the reduced
graph in which no marking was fully expanded is expanded fully in one of its markings, until
every terminal component has one (the "ignoring" proviso in its SCC form). Then a marking from
which END and the deadlocks cannot be reached exists iff a terminal component without END and
without a deadlock does.

**Reachability of a set of places marked together** (`Reacher`: is a transition enabled in a
reachable marking, is a place ever marked, are two transitions enabled together), as LoLA
decides dead transitions: in a marking where a place of the target set is unmarked, the
stubborn set is closed from every transition that puts a token there (an *up-set*: one of them
must fire before the target holds), and only its enabled members are fired. If a full firing
sequence reaches the target, its first member of the stubborn set can fire first and the rest
still reaches it (the set's closure makes it commute with what fires before it), so every
step of the reduced search shortens some path to the target: no proviso is needed, and a
stubborn set with no enabled member proves the target unreachable from that marking. A
marking with END marked fires nothing, so where an enabled member would mark END the marking
is expanded fully (firing it first would end the instance before what it commutes with). The
commutation holds in 1-safe nets (the checker says when a net is not one). What needs every
reachable marking and cannot be put as such a target — a home marking (from *every* marking
the home marking can be reached), shadowed transitions (*every* marking that enables one),
declared properties over the whole space — is not decided this way.

Hand-written because no maintained Python library implements stubborn sets for P/T nets; the
components come from networkx on the reduced graph, which is small by construction.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import networkx as nx

from rulecore.netmodel import Net
from rulelang.analysis.space import firing_allowed


@dataclass
class Reduced:
    """What the reduced exploration decided (`complete` False: the limit was hit first)."""

    states: int = 0
    edges: int = 0
    complete: bool = True
    deadlock: tuple[str, ...] | None = None  # a firing sequence to one, or None: none exists
    deadlocks: int = 0
    no_termination: tuple[str, ...] | None = None  # to a marking that cannot reach END
    seconds: float = 0.0
    fully_expanded: int = 0
    markings: list[int] = field(default_factory=list, repr=False)


def decide(net: Net, *, never_fire: frozenset[int] = frozenset(), max_markings: int = 1_000_000) -> Reduced:
    started = time.perf_counter()
    bit = {p.id: 1 << i for i, p in enumerate(net.places)}
    allowed = firing_allowed(net)
    ts = [i for i, ok in enumerate(allowed) if ok and i not in never_fire]
    pre = {t: sum(bit[p] for p in set(net.transitions[t].inputs)) for t in ts}
    post = {t: sum(bit[p] for p in set(net.transitions[t].outputs)) for t in ts}
    consumers: dict[int, list[int]] = {}
    producers: dict[int, list[int]] = {}
    for t in ts:
        for i in range(len(net.places)):
            if pre[t] >> i & 1:
                consumers.setdefault(i, []).append(t)
            if post[t] >> i & 1:
                producers.setdefault(i, []).append(t)
    end = sum(bit[p.id] for p in net.end_places)
    initial = sum(bit[p.id] for p in net.initial_places)

    def enabled(m: int) -> list[int]:
        return [t for t in ts if m & pre[t] == pre[t]]

    def stubborn(m: int, seed: int) -> set[int]:
        s, work = {seed}, [seed]
        while work:
            t = work.pop()
            if m & pre[t] == pre[t]:
                more = [u for i in _bits(pre[t]) for u in consumers.get(i, ())]
            else:
                hole = next(i for i in _bits(pre[t]) if not m >> i & 1)
                more = list(producers.get(hole, ()))
            for u in more:
                if u not in s:
                    s.add(u)
                    work.append(u)
        return s

    def reduced(m: int) -> list[int]:
        en = enabled(m)
        if not en:
            return []
        best: list[int] | None = None
        for seed in en:  # the smallest stubborn set's enabled part
            cand = sorted(stubborn(m, seed) & set(en))
            if best is None or len(cand) < len(best):
                best = cand
            if len(best) == 1:
                break
        assert best is not None
        return best

    index = {initial: 0}
    marks = [initial]
    parent, via = [-1], [-1]
    succ: list[list[tuple[int, int]]] = [[]]
    full: set[int] = set()
    out = Reduced()

    def add(m: int, src: int, t: int) -> int | None:
        dst = index.get(m)
        if dst is None:
            if len(marks) >= max_markings:
                out.complete = False
                return None
            dst = len(marks)
            index[m] = dst
            marks.append(m)
            parent.append(src)
            via.append(t)
            succ.append([])
        return dst

    def expand(s: int, fully: bool) -> list[int]:
        m = marks[s]
        if m & end:
            return []
        chosen = enabled(m) if fully else reduced(m)
        if fully or len(chosen) == len(enabled(m)):
            full.add(s)
        new = []
        have = {t for t, _ in succ[s]}
        for t in chosen:
            if t in have:
                continue
            before = len(marks)
            dst = add((m & ~pre[t]) | post[t], s, t)
            if dst is None:
                continue
            succ[s].append((t, dst))
            if dst >= before:
                new.append(dst)
        return new

    queue = deque([0])
    while True:
        while queue:
            s = queue.popleft()
            queue.extend(expand(s, False))
        if not out.complete:
            break
        # The proviso: every terminal component must hold a fully expanded marking.
        g = nx.DiGraph()
        g.add_nodes_from(range(len(marks)))
        g.add_edges_from((s, d) for s in range(len(marks)) for _, d in succ[s])
        todo = []
        for comp in nx.strongly_connected_components(g):
            terminal = all(d in comp for s in comp for _, d in succ[s])
            if terminal and not comp & full and not any(marks[s] & end for s in comp):
                todo.append(min(comp))
        if not todo:
            break
        for s in todo:
            queue.extend(expand(s, True))

    def path(s: int) -> tuple[str, ...]:
        seq = []
        while s > 0:
            seq.append(net.transitions[via[s]].name)
            s = parent[s]
        return tuple(reversed(seq))

    stuck = [s for s in range(len(marks)) if not marks[s] & end and not enabled(marks[s])]
    out.states, out.edges = len(marks), sum(len(x) for x in succ)
    out.deadlocks, out.fully_expanded = len(stuck), len(full)
    out.deadlock = path(stuck[0]) if stuck else None
    if out.complete and end and not net.forever:
        g = nx.DiGraph()
        g.add_nodes_from(range(len(marks)))
        g.add_edges_from((s, d) for s in range(len(marks)) for _, d in succ[s])
        goal = [s for s in range(len(marks)) if marks[s] & end] + stuck
        ok = {n for layer in nx.bfs_layers(g.reverse(copy=False), goal) for n in layer} \
            if goal else set()
        bad = [s for s in range(len(marks)) if s not in ok]
        out.no_termination = path(bad[0]) if bad else None
    out.markings = marks
    out.seconds = time.perf_counter() - started
    return out


def _bits(mask: int) -> list[int]:
    return [i for i in range(mask.bit_length()) if mask >> i & 1]


# --------------------------------------------------------------------------- reachability


class Reacher:
    """Reduced searches for markings where a set of places is marked (see the module doc)."""

    def __init__(self, net: Net, *, never_fire: frozenset[int] = frozenset(),
                 max_markings: int = 200_000) -> None:
        bit = {p.id: 1 << i for i, p in enumerate(net.places)}
        allowed = firing_allowed(net)
        self.net = net
        self.ts = [i for i, ok in enumerate(allowed) if ok and i not in never_fire]
        self.pre = {t: sum(bit[p] for p in set(net.transitions[t].inputs)) for t in self.ts}
        self.post = {t: sum(bit[p] for p in set(net.transitions[t].outputs)) for t in self.ts}
        self.consumers: dict[int, list[int]] = {}
        self.producers: dict[int, list[int]] = {}
        for t in self.ts:
            for i in _bits(self.pre[t]):
                self.consumers.setdefault(i, []).append(t)
            for i in _bits(self.post[t]):
                self.producers.setdefault(i, []).append(t)
        self.end = sum(bit[p.id] for p in net.end_places)
        self.initial = sum(bit[p.id] for p in net.initial_places)
        self.max_markings = max_markings
        self.states = 0  # markings visited, over every search
        # Seen in some reached marking (every one is reachable): transitions enabled in a
        # marking without END, places marked.
        self.enabled_seen = 0
        self.marked_seen = 0

    def _enabled(self, m: int) -> list[int]:
        return [t for t in self.ts if m & self.pre[t] == self.pre[t]]

    def _stubborn(self, m: int, hole: int) -> set[int]:
        """The closure of the transitions that put a token into place `hole`."""
        s = set(self.producers.get(hole, ()))
        work = list(s)
        while work:
            t = work.pop()
            if m & self.pre[t] == self.pre[t]:
                more = [u for i in _bits(self.pre[t]) for u in self.consumers.get(i, ())]
            else:
                gap = next(i for i in _bits(self.pre[t]) if not m >> i & 1)
                more = list(self.producers.get(gap, ()))
            for u in more:
                if u not in s:
                    s.add(u)
                    work.append(u)
        return s

    def find(self, target: int, *, at_end: bool) -> tuple[str, ...] | bool | None:
        """A firing sequence to a reachable marking where every place of `target` is marked
        (`at_end`: an END marking counts), False when there is none, None when the search
        stopped at the marking limit."""
        parent: dict[int, tuple[int, int]] = {self.initial: (-1, -1)}
        queue = deque([self.initial])
        while queue:
            m = queue.popleft()
            self.states += 1
            self.marked_seen |= m
            ended = bool(m & self.end)
            if m & target == target and (at_end or not ended):
                return self._path(parent, m)
            if ended:
                continue
            enabled = self._enabled(m)
            for t in enabled:
                self.enabled_seen |= 1 << t
            hole = next(i for i in _bits(target & ~m))  # an END marking was left above
            chosen = sorted(self._stubborn(m, hole) & set(enabled))
            if any(self.post[t] & self.end for t in chosen):
                chosen = enabled
            for t in chosen:
                nxt = (m & ~self.pre[t]) | self.post[t]
                if nxt not in parent:
                    if len(parent) >= self.max_markings:
                        return None
                    parent[nxt] = (m, t)
                    queue.append(nxt)
        return False

    def _path(self, parent: dict[int, tuple[int, int]], m: int) -> tuple[str, ...]:
        seq = []
        while parent[m][0] >= 0:
            m, t = parent[m]
            seq.append(self.net.transitions[t].name)
        return tuple(reversed(seq))


@dataclass
class Universal:
    """Dead transitions and unreachable places decided by reduced searches: `dead`/`unmarked`
    proved, `unknown_*` left undecided by the marking limit."""

    dead: set[int] = field(default_factory=set)
    unmarked: set[int] = field(default_factory=set)
    unknown_transitions: set[int] = field(default_factory=set)
    unknown_places: set[int] = field(default_factory=set)
    states: int = 0
    seconds: float = 0.0


def decide_universal(net: Net, *, never_fire: frozenset[int] = frozenset(),
                     enabled_known: int = 0, marked_known: int = 0,
                     max_markings: int = 200_000) -> Universal:
    """Which transitions are enabled in no reachable marking (without END) and which places
    are marked in none, by one reduced search per transition not already known enabled
    (`enabled_known`: seen so in an explored part of the state space). A place is marked in
    a reachable marking iff it is initially marked or a transition that puts a token there
    is enabled in one (firing it then marks the place)."""
    started = time.perf_counter()
    r = Reacher(net, never_fire=never_fire, max_markings=max_markings)
    out = Universal()
    firable = set(r.ts)
    for t in range(len(net.transitions)):
        if t not in firable:
            out.dead.add(t)
            continue
        if (enabled_known | r.enabled_seen) >> t & 1:
            continue
        found = r.find(r.pre[t], at_end=False)
        if found is False:
            out.dead.add(t)
        elif found is None:
            out.unknown_transitions.add(t)
    for i in range(len(net.places)):
        if (r.initial | marked_known | r.marked_seen) >> i & 1:
            continue
        makers = r.producers.get(i, [])
        if any(t not in out.dead and t not in out.unknown_transitions for t in makers):
            continue
        if any(t in out.unknown_transitions for t in makers):
            out.unknown_places.add(i)
        else:
            out.unmarked.add(i)
    out.states, out.seconds = r.states, time.perf_counter() - started
    return out
