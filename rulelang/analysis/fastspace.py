"""The explorer for nets of up to 63 places: breadth-first, one layer at a time on numpy arrays.

Markings are `uint64` bitsets. A layer's successors are computed per transition over the whole
frontier, each tagged with the key (source, transition) in the order the one-state-at-a-time
explorer would meet it; they are sorted (numpy's vectorised sort), grouped, and each distinct
successor takes the smallest key of its group — so new states are numbered in the one-at-a-time
explorer's discovery order, and the state numbers, parents and witnesses are the same as
`statespace._bfs`'s (tests/test_analysis.py compares them). The distinct successors, sorted,
are looked up in a sorted array of the markings seen so far and merged into it.

No edge is stored: a firing from a reachable marking leads to a marking found in the sorted
index, so successors are recomputed on demand (`successors`), and "which states can reach
these" is a backward search from them (`backward_reach`: the predecessor of a marking by a
transition is unique in a net where no firing doubles a token). Per marking this keeps 8 bytes
of marking, 4 of parent, 2 of firing and 12 of sorted index; the biggest layer's successors
are the working memory.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from rulelang.analysis.space import StateSpace, Unsafe

MAX_PLACES = 63  # a marking is one uint64 (the top bit kept free for the complement)
PACK_BITS = 64  # (successor, key) pairs are sorted packed when they fit in this many bits
_ALL = 2 ** 64 - 1


def _firable(ss: StateSpace) -> list[tuple[int, np.uint64, np.uint64, np.uint64]]:
    u64 = np.uint64
    return [(t, u64(pre), u64(post), u64(~pre & _ALL))
            for t, (pre, post, ok) in enumerate(zip(ss.pre, ss.post, ss.can_fire)) if ok]


def _empty(dtype: type) -> np.ndarray:
    return np.zeros(0, dtype=dtype)


@dataclass
class ArraySpace(StateSpace):
    """A state space explored in layers on numpy arrays: no edges, a sorted index instead."""

    markings: np.ndarray = field(default_factory=lambda: _empty(np.uint64))
    parent: np.ndarray = field(default_factory=lambda: _empty(np.int32))
    via: np.ndarray = field(default_factory=lambda: _empty(np.int16))
    seen: np.ndarray = field(default_factory=lambda: _empty(np.uint64))  # sorted markings
    seen_id: np.ndarray = field(default_factory=lambda: _empty(np.int32))  # their states
    stuck: np.ndarray = field(default_factory=lambda: _empty(np.int64))  # deadlocks, BFS order
    edge_count: int = 0

    @property
    def num_states(self) -> int:
        return len(self.markings)

    @property
    def num_edges(self) -> int:
        return self.edge_count

    def marking(self, state: int) -> int:
        return int(self.markings[state])

    def step_into(self, state: int) -> tuple[int, int]:
        return int(self.parent[state]), int(self.via[state])

    def state_of(self, marking: int) -> int | None:
        if not 0 <= marking < 2 ** 64:
            return None
        hit = int(lookup(self, np.array([marking], dtype=np.uint64))[0])
        return hit if hit >= 0 else None

    def marking_array(self) -> np.ndarray:
        return self.markings

    def stuck_states(self) -> np.ndarray:
        return self.stuck

    def reach_mask(self, targets: Iterable[int]) -> np.ndarray:
        goal = np.asarray(list(targets), dtype=np.int64)
        if not self.unsafe:
            return backward_reach(self, goal)
        first, dst, _ = csr_edges(self)
        return reach_mask(first, dst, self.num_states, goal)

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return csr_edges(self)  # recomputed: this explorer keeps no edges

    def successors(self, state: int) -> Iterator[tuple[int, int]]:
        yield from successors(self, state)


def bfs(ss: ArraySpace, initial: int, max_markings: int) -> ArraySpace:
    u64 = np.uint64
    firable = _firable(ss)
    n_t = max(len(ss.pre), 1)
    t_dtype = np.int16 if len(ss.pre) < 2 ** 15 else np.int32
    end = u64(ss.end_mask)
    marks = [np.array([initial], dtype=u64)]
    parents = [np.array([-1], dtype=np.int32)]
    vias = [np.array([-1], dtype=t_dtype)]
    seen = np.array([initial], dtype=u64)  # sorted
    seen_id = np.array([0], dtype=np.int32)
    # The frontier sorted by marking (with its state numbers): firing a transition without
    # doubling a token shifts every marking by one constant, so each transition's successors
    # come out sorted too, which the sort below is quick on.
    frontier, f_ids = marks[0], np.array([0], dtype=np.int64)
    n = 1
    edges = 0
    stuck: list[np.ndarray] = []
    enabled = 0
    unsafe_mask = 0
    while len(frontier):
        live = (frontier & end) == 0  # END reached: the instance ends there
        F, Fid = frontier[live], f_ids[live]
        # The frontier's states are numbered base..base+len-1 (one BFS layer): a key
        # (source - base, transition) fits in `kb` bits, and where the marking's bits and
        # those fit in 64, (successor, key) pairs sort as one packed uint64 (numpy's sort,
        # several times quicker than an argsort and its gathers).
        base = int(f_ids.min()) if len(f_ids) else 0
        kb = (len(frontier) * n_t).bit_length()
        packed = len(ss.place_ids) + kb <= PACK_BITS
        keys, succs = [], []
        doubled: list[tuple[int, int, int]] = []
        fires = np.zeros(len(F), dtype=bool)
        for t, pre, post, notpre in firable:
            idx = np.flatnonzero((F & pre) == pre)
            if not len(idx):
                continue
            fires[idx] = True
            enabled |= 1 << t
            rest = F[idx] & notpre
            dbl = rest & post
            if dbl.any():
                for k in np.flatnonzero(dbl != 0):
                    doubled.append((int(Fid[idx[k]]), t, int(dbl[k])))
            local = (Fid[idx] - base) * n_t + t
            if packed:
                succs.append(((rest | post) << u64(kb)) | local.astype(u64))
            else:
                keys.append(local)
                succs.append(rest | post)
        stuck.append(Fid[~fires])  # no firing, END not marked: a deadlock
        for state, t, bits in sorted(doubled):  # the first per place, in BFS order
            new = bits & ~unsafe_mask
            for i in range(new.bit_length()):
                if new >> i & 1:
                    ss.unsafe.append(Unsafe(state, t, i))
            unsafe_mask |= new
        if not succs:
            break
        if packed:
            pairs = np.concatenate(succs)
            del succs
            pairs.sort()  # by successor, then key: a group's first key is its smallest
            succ = pairs >> u64(kb)
            key = (pairs & u64((1 << kb) - 1)).astype(np.int64)
            del pairs
            starts = np.flatnonzero(np.concatenate(([True], succ[1:] != succ[:-1])))
            min_key = key[starts]
        else:
            succ = np.concatenate(succs)
            key = np.concatenate(keys)
            del succs, keys
            order = np.argsort(succ)
            succ, key = succ[order], key[order]
            del order
            starts = np.flatnonzero(np.concatenate(([True], succ[1:] != succ[:-1])))
            min_key = np.minimum.reduceat(key, starts)  # a key fires one successor: distinct
        min_key += base * n_t
        uniq = succ[starts]
        pos = np.searchsorted(seen, uniq)
        found = seen[np.minimum(pos, len(seen) - 1)] == uniq
        fresh = np.flatnonzero(~found)
        disc = fresh[np.argsort(min_key[fresh])]  # discovery order -> new state numbers
        keep = min(max_markings - n, len(disc))
        kept_edges = len(succ)
        if keep < len(disc):
            ss.complete = False
            dropped = np.zeros(len(uniq), dtype=bool)
            dropped[disc[keep:]] = True
            group = np.cumsum(np.concatenate(([False], succ[1:] != succ[:-1])))
            cut_keys = key[dropped[group]] + base * n_t
            kept_edges -= len(cut_keys)
            ss.cut.update(int(s) for s in np.unique(cut_keys // n_t))
            disc = disc[:keep]
        del succ, key
        edges += kept_edges
        chosen_key = min_key[disc]
        layer = uniq[disc]
        marks.append(layer)
        parents.append((chosen_key // n_t).astype(np.int32))
        vias.append((chosen_key % n_t).astype(t_dtype))
        # Merge the new markings into the sorted index (they are sorted among themselves).
        in_order = np.sort(disc)
        ids = np.empty(len(uniq), dtype=np.int32)
        ids[disc] = n + np.arange(keep, dtype=np.int32)
        seen = np.insert(seen, pos[in_order], uniq[in_order])
        seen_id = np.insert(seen_id, pos[in_order], ids[in_order])
        frontier, f_ids = uniq[in_order], ids[in_order].astype(np.int64)
        n += keep
    ss.markings = np.concatenate(marks)
    del marks
    ss.parent = np.concatenate(parents)
    ss.via = np.concatenate(vias)
    ss.seen, ss.seen_id = seen, seen_id
    ss.stuck = np.sort(np.concatenate(stuck)) if stuck else np.zeros(0, dtype=np.int64)
    ss.edge_count = edges
    ss.enabled_somewhere = enabled
    ss.ever_marked = int(np.bitwise_or.reduce(ss.markings)) if n else 0
    ss.unsafe_mask = unsafe_mask
    return ss


def lookup(ss: ArraySpace, markings: np.ndarray) -> np.ndarray:
    """The state numbers of `markings` (uint64), -1 for those not reached."""
    seen, seen_id = ss.seen, ss.seen_id
    pos = np.minimum(np.searchsorted(seen, markings), len(seen) - 1)
    return np.where(seen[pos] == markings, seen_id[pos], -1)


def successors(ss: ArraySpace, state: int) -> list[tuple[int, int]]:
    """(transition, successor state) of every firing from `state`, in transition order."""
    m = int(ss.markings[state])
    if m & ss.end_mask:
        return []
    fired = [(t, (m & ~pre) | post) for t, (pre, post, ok)
             in enumerate(zip(ss.pre, ss.post, ss.can_fire)) if ok and m & pre == pre]
    if not fired:
        return []
    dst = lookup(ss, np.array([x for _, x in fired], dtype=np.uint64))
    return [(t, int(d)) for (t, _), d in zip(fired, dst) if d >= 0]


def backward_reach(ss: ArraySpace, targets: np.ndarray) -> np.ndarray:
    """Which states can reach one of `targets` (indices), in a net where no firing doubles a
    token: then the marking before firing t into m is (m - post(t)) + pre(t), so a backward
    breadth-first search needs no stored edges — each layer's predecessors are computed per
    transition, sorted, looked up in the sorted index. A predecessor counts if it was
    reached and is not an END marking (those fire nothing)."""
    assert not ss.unsafe
    m = np.asarray(ss.markings)
    n = len(m)
    ok = np.zeros(n, dtype=bool)
    frontier = np.unique(np.asarray(targets, dtype=np.int64))
    if not len(frontier):
        return ok
    ok[frontier] = True
    end = np.uint64(ss.end_mask)
    back = [(pre, post, np.uint64(ss.post[t] & ~ss.pre[t]), np.uint64(ss.pre[t] & ~ss.post[t]))
            for t, pre, post, _ in _firable(ss)]
    while len(frontier):
        fm = m[frontier]
        cands = []
        for pre, post, post_only, pre_only in back:
            sel = ((fm & post) == post) & ((fm & pre_only) == 0)
            if sel.any():
                cands.append((fm[sel] & ~post_only) | pre)
        if not cands:
            break
        c = np.concatenate(cands)
        c.sort()  # sorted needles, each once: the index search walks forward
        ids = lookup(ss, c[np.concatenate(([True], c[1:] != c[:-1]))])
        ids = ids[ids >= 0]
        ids = ids[~ok[ids]]
        ids = ids[(m[ids] & end) == 0]
        ok[ids] = True
        frontier = ids
    return ok


def reach_mask(first: np.ndarray, dst: np.ndarray, n: int, targets: np.ndarray) -> np.ndarray:
    """Which states can reach one of `targets` (indices), on stored CSR edges. A fixpoint over
    the forward edges — a state is in when one of its successors is — computed for all states
    at once per round (`np.logical_or.reduceat` over each state's edges), so no reverse graph
    is built: one byte per edge of working memory. Rounds: the longest distance to a target."""
    ok = np.zeros(n, dtype=bool)
    if len(targets) == 0:
        return ok
    ok[targets] = True
    has = first[1:] > first[:-1]
    starts = first[:-1][has]
    while True:
        via = np.logical_or.reduceat(ok[dst], starts) if len(starts) else np.zeros(0, bool)
        grown = ok.copy()
        grown[has] |= via
        if np.array_equal(grown, ok):
            return ok
        ok = grown


def csr_edges(ss: ArraySpace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edges as compressed sparse rows (first, dst, transition), ordered by source then
    transition, recomputed from the markings: for the nets where `backward_reach` does not
    apply (a firing doubles a token)."""
    m = np.asarray(ss.markings)
    live = np.flatnonzero((m & np.uint64(ss.end_mask)) == 0)
    srcs, dsts, ts = [], [], []
    for t, pre, post, notpre in _firable(ss):
        src = live[(m[live] & pre) == pre]
        d = lookup(ss, (m[src] & notpre) | post)
        keep = d >= 0
        srcs.append(src[keep])
        dsts.append(d[keep])
        ts.append(np.full(int(keep.sum()), t, dtype=np.int32))
    if not srcs:
        return np.zeros(len(m) + 1, dtype=np.int64), np.zeros(0, np.int64), np.zeros(0, np.int32)
    src = np.concatenate(srcs)
    order = np.argsort(src, kind="stable")  # chunks are per transition: (source, t) order
    first = np.zeros(len(m) + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=len(m)), out=first[1:])
    return first, np.concatenate(dsts)[order], np.concatenate(ts)[order]
