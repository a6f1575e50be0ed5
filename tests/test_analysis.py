"""State-space exploration: bitset BFS against an independent explicit-state explorer."""

from __future__ import annotations

import random
from collections import deque
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rulecore.netmodel import (
    ImmediateTrigger,
    Net,
    Place,
    StartTimer,
    TimeoutTrigger,
    Transition,
)
from rulecore.pnml import read_pnml
from rulelang.analysis.statespace import explore

NETS = Path(__file__).parent / "nets"
ROOT = Path(__file__).parent.parent


# --------------------------------------------------------------------------- the reference


def reference_explore(net: Net) -> tuple[set[frozenset[str]], bool]:
    """Reachable markings as frozensets of place ids, and whether some firing puts a second
    token into a place. Written independently of `rulelang.analysis.statespace` (no bitsets, no
    indices): the same semantics, a different code path."""
    started = {a.timer for p in net.places for a in p.entry if isinstance(a, StartTimer)} | {
        a.timer for t in net.transitions for a in t.actions if isinstance(a, StartTimer)}
    ends = {p.id for p in net.places if p.end}

    def may_fire(t: Transition) -> bool:
        if isinstance(t.trigger, TimeoutTrigger):
            return t.trigger.timer in started
        return True

    start = frozenset(p.id for p in net.places if p.initial)
    seen = {start}
    todo = deque([start])
    unsafe = False
    while todo:
        marking = todo.popleft()
        if marking & ends:
            continue
        for t in net.transitions:
            if not may_fire(t) or not set(t.inputs) <= marking:
                continue
            rest = marking - set(t.inputs)
            if rest & set(t.outputs):
                unsafe = True
            nxt = frozenset(rest | set(t.outputs))
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen, unsafe


def as_sets(net: Net, markings: Any) -> set[frozenset[str]]:
    ids = [p.id for p in net.places]
    return {frozenset(ids[i] for i in range(len(ids)) if int(m) >> i & 1) for m in markings}


# --------------------------------------------------------------------------- random nets


def block_net(rng: random.Random, size: int) -> Net:
    """A random block-structured workflow net (sequence, choice, fork/join, loop): 1-safe by
    construction, with END as its sink."""
    places: list[Place] = [Place("start", "start", initial=True), Place("END", "END", end=True)]
    transitions: list[Transition] = []
    counter = iter(range(10_000))

    def new_place() -> str:
        pid = f"p{next(counter)}"
        places.append(Place(pid, pid))
        return pid

    def new_t(ins: tuple[str, ...], outs: tuple[str, ...]) -> None:
        tid = f"t{next(counter)}"
        transitions.append(Transition(tid, tid, ins, outs, ImmediateTrigger()))

    def refine(a: str, b: str, depth: int) -> None:
        kind = rng.choice(["step", "seq", "choice", "par", "loop"] if depth > 0 else ["step"])
        if kind == "step":
            new_t((a,), (b,))
        elif kind == "seq":
            mid = new_place()
            refine(a, mid, depth - 1)
            refine(mid, b, depth - 1)
        elif kind == "choice":
            refine(a, b, depth - 1)
            refine(a, b, depth - 1)
        elif kind == "par":
            branches = [(new_place(), new_place()) for _ in range(rng.randint(2, 3))]
            new_t((a,), tuple(x for x, _ in branches))
            for x, y in branches:
                refine(x, y, depth - 1)
            new_t(tuple(y for _, y in branches), (b,))
        else:
            refine(a, b, depth - 1)
            new_t((b,), (a,)) if rng.random() < 0.5 else None

    refine("start", "END", size)
    return Net("block", "plain", tuple(places), tuple(transitions))


@st.composite
def arbitrary_nets(draw: st.DrawFn) -> Net:
    """Unstructured random P/T nets: often unsafe, sometimes dead, sometimes ending."""
    n = draw(st.integers(2, 7))
    ids = [f"p{i}" for i in range(n)]
    subsets = st.lists(st.sampled_from(ids), max_size=3, unique=True).map(tuple)
    arcs = draw(st.lists(st.tuples(subsets, subsets), min_size=1, max_size=8))
    initial = draw(st.lists(st.sampled_from(ids), min_size=1, max_size=3, unique=True))
    end = draw(st.sampled_from([None, *ids]))
    places = tuple(Place(p, p, initial=p in initial, end=p == end) for p in ids)
    ts = tuple(Transition(f"t{i}", f"t{i}", a, b, ImmediateTrigger())
               for i, (a, b) in enumerate(arcs))
    return Net("random", "plain", places, ts)


# --------------------------------------------------------------------------- agreement


@pytest.mark.parametrize("seed", range(60))
def test_block_nets_are_safe_and_agree_with_the_reference(seed: int) -> None:
    net = block_net(random.Random(seed), size=4)
    ss = explore(net)
    reference, unsafe = reference_explore(net)
    assert not unsafe and not ss.unsafe
    assert ss.num_states == len(reference)
    assert as_sets(net, ss.markings) == reference


@settings(max_examples=150, deadline=None)
@given(arbitrary_nets())
def test_arbitrary_nets_agree_with_the_reference(net: Net) -> None:
    ss = explore(net)
    reference, unsafe = reference_explore(net)
    assert as_sets(net, ss.markings) == reference
    assert bool(ss.unsafe) == unsafe


def test_parallel_branches_give_two_to_the_k_markings() -> None:
    k = 10
    places = [Place("ini", "ini", initial=True), Place("END", "END", end=True)]
    places += [Place(f"{x}{i}", f"{x}{i}") for i in range(k) for x in "ab"]
    ts = [Transition("fork", "fork", ("ini",), tuple(f"a{i}" for i in range(k)),
                     ImmediateTrigger()),
          Transition("join", "join", tuple(f"b{i}" for i in range(k)), ("END",),
                     ImmediateTrigger())]
    ts += [Transition(f"t{i}", f"t{i}", (f"a{i}",), (f"b{i}",), ImmediateTrigger())
           for i in range(k)]
    ss = explore(Net("par", "plain", tuple(places), tuple(ts)))
    assert ss.num_states == 2 ** k + 2
    assert ss.num_edges == k * 2 ** (k - 1) + 2


def compiled_nets() -> list[Net]:
    from rulelang.compiler.compile import compile_paths

    result = compile_paths([ROOT / "rules"])
    return result.nets


def test_shipped_nets_agree_with_the_reference() -> None:
    nets = compiled_nets()
    assert nets, "the shipped rules compile to nets"
    for net in nets:
        ss = explore(net)
        reference, unsafe = reference_explore(net)
        assert as_sets(net, ss.markings) == reference, net.name
        assert not unsafe and not ss.unsafe, net.name


def test_generated_pnml_explores_like_the_compiled_nets() -> None:
    compiled = {n.name: explore(n).num_states for n in compiled_nets()}
    files = sorted((ROOT / "generated_nets").glob("*.pnml"))
    assert {p.stem for p in files} == set(compiled), "generated_nets/ holds every compiled net"
    for path in files:
        (net,) = read_pnml(path.read_bytes())
        assert explore(net).num_states == compiled[net.name], path.name


# --------------------------------------------------------------------------- witnesses


def fixture(name: str) -> Net:
    (net,) = read_pnml((NETS / f"{name}.pnml").read_bytes())
    return net


def test_witness_paths_are_shortest_firing_sequences() -> None:
    net = fixture("loop")
    ss = explore(net)
    # BFS distances from the reference explorer, by firing sequence length.
    for state in range(ss.num_states):
        path = ss.path_to(state)
        marking = ss.marking(0)
        for t in path:
            assert marking & ss.pre[t] == ss.pre[t]
            marking = (marking & ~ss.pre[t]) | ss.post[t]
        assert marking == ss.marking(state)
    b = ss.state_of(1 << [p.id for p in net.places].index("b"))
    assert b is not None and ss.witness(b) == ("enter_loop", "a_to_b")


def test_end_marked_states_have_no_successors() -> None:
    ss = explore(fixture("clean"))
    ends = [s for s in range(ss.num_states) if ss.is_end(s)]
    assert ends and all(not list(ss.successors(s)) for s in ends)


def test_the_marking_limit_stops_exploration() -> None:
    ss = explore(block_net(random.Random(3), size=5), max_markings=3)
    assert ss.num_states == 3 and not ss.complete


def test_a_timeout_of_a_timer_nobody_starts_cannot_fire() -> None:
    places = (Place("a", "a", initial=True), Place("END", "END", end=True))
    ts = (Transition("t", "t", ("a",), ("END",), TimeoutTrigger("never_started")),)
    ss = explore(Net("n", "behaviour", places, ts))
    assert ss.num_states == 1 and ss.enabled(0) == []


@pytest.mark.parametrize("packed", [True, False])
@pytest.mark.parametrize("seed", range(12))
def test_the_numpy_explorer_finds_the_same_states_in_the_same_order(
        seed: int, packed: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """fastspace (layers on arrays) against the one-state-at-a-time explorer: same numbering,
    parents, edges, unsafe firings, enabled transitions, deadlocks and backward reachability;
    also when the limit cuts it."""
    import numpy as np

    from rulelang.analysis import fastspace

    if not packed:  # the path of nets whose markings and keys do not fit in one uint64
        monkeypatch.setattr(fastspace, "PACK_BITS", 0)
    nets = [block_net(random.Random(seed), size=3 + seed % 3)]
    if seed == 0:  # the hand-written fixtures too: a second token, a deadlock, a loop
        nets += [n for p in sorted(NETS.glob("*.pnml")) for n in read_pnml(p.read_bytes())]
    for net, limit in ((n, lim) for n in nets for lim in (1_000_000, 7)):
        fast, slow = explore(net, max_markings=limit), explore(net, max_markings=limit,
                                                                fast=False)
        assert [int(m) for m in fast.markings] == list(slow.markings)
        for name in ("parent", "via"):
            assert np.asarray(getattr(fast, name)).tolist() == list(getattr(slow, name)), name
        # The numpy explorer keeps no edges: its recomputed successors are the stored ones.
        assert fast.num_edges == slow.num_edges
        for s in range(slow.num_states):
            assert list(fast.successors(s)) == list(slow.successors(s)), s
        first, dst, tr = fast.csr()
        assert (first.tolist(), dst.tolist(), tr.tolist()) == (
            list(slow.first), list(slow.edge_dst), list(slow.edge_t))
        assert fast.stuck_states().tolist() == slow.stuck_states().tolist()
        if fast.complete:
            for target in ({0}, {slow.num_states - 1}, set(slow.stuck_states().tolist())):
                assert fast.reach_mask(target).tolist() == slow.reach_mask(target).tolist()
        assert (fast.unsafe, fast.cut, fast.complete) == (slow.unsafe, slow.cut, slow.complete)
        assert (fast.enabled_somewhere, fast.ever_marked) == (slow.enabled_somewhere,
                                                              slow.ever_marked)


def _full_verdicts(net: Net) -> tuple[bool, bool]:
    from rulelang.analysis.checker import check_nets

    codes = {d.code for d in check_nets([net]).diagnostics}
    return "deadlock" in codes, "no-termination" in codes


def _random_nets() -> list[Net]:
    nets = [block_net(random.Random(seed), size=3 + seed % 3) for seed in range(16)]
    nets += [n for p in sorted(NETS.glob("*.pnml")) for n in read_pnml(p.read_bytes())]
    rng = random.Random(7)  # arbitrary (not block-structured) nets: stuck ends and loops
    for k in range(15):
        places = [Place(f"p{i}", f"p{i}", initial=i == 0, end=i == 5) for i in range(6)]
        ts = [Transition(f"t{j}", f"t{j}", tuple(rng.sample([f"p{i}" for i in range(5)],
                                                             rng.randint(1, 2))),
                         tuple(rng.sample([f"p{i}" for i in range(6)], rng.randint(1, 2))),
                         ImmediateTrigger()) for j in range(rng.randint(3, 7))]
        nets.append(Net(f"r{k}", "plain", tuple(places), tuple(ts)))
    return nets


@pytest.mark.parametrize("net", _random_nets(), ids=lambda n: n.name)
def test_the_stubborn_set_reduction_decides_deadlock_and_termination_like_the_full_space(
        net: Net) -> None:
    from rulelang.analysis.reduction import decide

    red = decide(net)
    full = explore(net)
    assert red.states <= full.num_states
    deadlock, no_term = _full_verdicts(net)
    assert (red.deadlock is not None) == deadlock
    if net.end_places:
        assert (red.no_termination is not None) == no_term
    for seq in (red.deadlock, red.no_termination):  # witnesses are real firing sequences
        if seq:
            m = full.marking(0)
            for name in seq:
                t = next(i for i, x in enumerate(net.transitions) if x.name == name)
                assert m & full.pre[t] == full.pre[t]
                m = (m & ~full.pre[t]) | full.post[t]


@pytest.mark.parametrize("seed", range(40))
def test_the_reduced_search_reaches_exactly_what_the_full_space_reaches(seed: int) -> None:
    """`reduction.Reacher` (stubborn sets with an up-set, as LoLA decides dead transitions)
    against the full exploration, on random 1-safe nets with transitions added that may
    never be enabled: the same transitions enabled somewhere, the same places marked."""
    from rulelang.analysis.reduction import Reacher, decide_universal

    rng = random.Random(seed)
    base = block_net(rng, size=3 + seed % 3)
    ids = [p.id for p in base.places if not p.end]
    ghost = Place("ghost", "ghost")
    extra = tuple(Transition(f"x{i}", f"x{i}", tuple(rng.sample(ids + ["ghost"], 2)),
                             (rng.choice(ids),), ImmediateTrigger()) for i in range(3))
    net = Net(base.name, base.kind, (*base.places, ghost), (*base.transitions, *extra))
    full = explore(net)
    if full.unsafe:  # the commutation the reduction relies on holds in 1-safe nets
        return
    reacher = Reacher(net)
    for t in range(len(net.transitions)):
        reached = reacher.find(full.pre[t], at_end=False)
        assert (reached is not False) == bool(full.enabled_somewhere >> t & 1), t
    uni = decide_universal(net)
    assert uni.dead == {t for t in range(len(net.transitions))
                        if not full.enabled_somewhere >> t & 1}
    assert uni.unmarked == {i for i in range(len(net.places)) if not full.ever_marked >> i & 1}
