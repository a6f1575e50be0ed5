"""The explorer for nets of up to 63 places: breadth-first, one layer at a time on numpy arrays.

Markings are `uint64` bitsets; a layer's successors are computed per transition over the whole
frontier, sorted into the order the one-state-at-a-time explorer would find them (by source
state, then transition), deduplicated with `np.unique`, and looked up in a sorted array of
the markings seen so far. So the state numbers, parents and witnesses are the same as those of
`statespace._bfs` (tests/test_analysis.py compares them), at a fraction of the time and memory:
per marking 8 bytes of marking, 4 of parent, 2 of firing, 12 in the sorted index, 8 of CSR
offset, and 6 per edge. Edges are kept as compressed sparse rows (the edges leaving state s are
`edge_dst[first[s]:first[s + 1]]`), ordered by source because layers are.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rulelang.analysis.statespace import StateSpace

MAX_PLACES = 63  # a marking is one uint64 (the top bit kept free for the complement)


def bfs(ss: StateSpace, initial: int, max_markings: int) -> None:
    from rulelang.analysis.statespace import Unsafe

    u64 = np.uint64
    firable = [(t, u64(pre), u64(post), u64(~pre & (2 ** 64 - 1)))
               for t, (pre, post, ok) in enumerate(zip(ss.pre, ss.post, ss.can_fire)) if ok]
    t_dtype = np.int16 if len(ss.pre) < 2 ** 15 else np.int32
    end = u64(ss.end_mask)
    marks = [np.array([initial], dtype=u64)]
    parents = [np.array([-1], dtype=np.int32)]
    vias = [np.array([-1], dtype=t_dtype)]
    seen = np.array([initial], dtype=u64)  # sorted
    seen_id = np.array([0], dtype=np.int32)
    e_dst: list[np.ndarray] = []
    e_t: list[np.ndarray] = []
    e_src: list[np.ndarray] = []
    frontier, f_ids = marks[0], np.array([0], dtype=np.int32)
    n = 1
    enabled = 0
    unsafe_mask = 0
    while len(frontier):
        live = (frontier & end) == 0  # END reached: the instance ends there
        F, Fid = frontier[live], f_ids[live]
        srcs, ts, succs = [], [], []
        doubled: list[tuple[int, int, int]] = []
        for t, pre, post, notpre in firable:
            sel = (F & pre) == pre
            if not sel.any():
                continue
            enabled |= 1 << t
            rest = F[sel] & notpre
            src = Fid[sel]
            dbl = rest & post
            if dbl.any():
                for k in np.flatnonzero(dbl != 0):
                    doubled.append((int(src[k]), t, int(dbl[k])))
            srcs.append(src)
            ts.append(np.full(len(src), t, dtype=t_dtype))
            succs.append(rest | post)
        for state, t, bits in sorted(doubled):  # the first per place, in BFS order
            new = bits & ~unsafe_mask
            for i in range(new.bit_length()):
                if new >> i & 1:
                    ss.unsafe.append(Unsafe(state, t, i))
            unsafe_mask |= new
        if not srcs:
            break
        src = np.concatenate(srcs)
        tt = np.concatenate(ts)
        succ = np.concatenate(succs)
        # Chunks are in transition order and ascending by source inside each: a stable sort by
        # source gives (source, transition) order, the one-state-at-a-time explorer's.
        order = np.argsort(src, kind="stable")
        src, tt, succ = src[order], tt[order], succ[order]
        pos = np.searchsorted(seen, succ)
        pos_c = np.minimum(pos, len(seen) - 1)
        found = seen[pos_c] == succ
        dst = np.where(found, seen_id[pos_c], -1).astype(np.int32)
        fresh = np.flatnonzero(~found)
        uniq, first_idx, inverse = np.unique(succ[fresh], return_index=True,
                                             return_inverse=True)
        disc = np.argsort(first_idx, kind="stable")  # discovery order -> new state numbers
        rank = np.empty(len(uniq), dtype=np.int64)
        rank[disc] = np.arange(len(uniq))
        room = max_markings - n
        keep = min(room, len(uniq))
        new_num = np.where(rank < keep, n + rank, -1).astype(np.int32)
        dst[fresh] = new_num[inverse]
        if keep < len(uniq):
            ss.complete = False
            ss.cut.update(int(s) for s in np.unique(src[dst < 0]))
        kept = dst >= 0
        e_src.append(src[kept])
        e_dst.append(dst[kept])
        e_t.append(tt[kept])
        order_new = disc[:keep]
        layer = uniq[order_new]
        hit = fresh[first_idx[order_new]]
        marks.append(layer)
        parents.append(src[hit].astype(np.int32))
        vias.append(tt[hit])
        # Merge the new markings into the sorted index (both sorted: one insert pass).
        s_order = np.argsort(layer)
        ins = np.searchsorted(seen, layer[s_order])
        seen = np.insert(seen, ins, layer[s_order])
        seen_id = np.insert(seen_id, ins, (n + np.arange(keep, dtype=np.int32))[s_order])
        frontier, f_ids = layer, n + np.arange(keep, dtype=np.int32)
        n += keep
    ss.markings = np.concatenate(marks)  # type: ignore[assignment]
    ss.parent = np.concatenate(parents)  # type: ignore[assignment]
    ss.via = np.concatenate(vias)  # type: ignore[assignment]
    src_all = np.concatenate(e_src) if e_src else np.zeros(0, dtype=np.int32)
    ss.edge_dst = np.concatenate(e_dst) if e_dst else np.zeros(0, dtype=np.int32)  # type: ignore[assignment]
    ss.edge_t = np.concatenate(e_t) if e_t else np.zeros(0, dtype=t_dtype)  # type: ignore[assignment]
    first = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src_all, minlength=n), out=first[1:])
    ss.first = first  # type: ignore[assignment]
    ss.enabled_somewhere = enabled
    ss.ever_marked = int(np.bitwise_or.reduce(ss.markings)) if n else 0
    ss.unsafe_mask = unsafe_mask


def reach_mask(first: np.ndarray, dst: np.ndarray, n: int, targets: np.ndarray) -> np.ndarray:
    """Which states can reach one of `targets` (indices). A fixpoint over the forward CSR
    edges — a state is in when one of its successors is — computed for all states at once
    per round (`np.logical_or.reduceat` over each state's edges), so no reverse graph is
    built: one byte per edge of working memory. Rounds: the longest distance to a target."""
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
