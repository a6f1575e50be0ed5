"""The state-space interface: what every explorer of one net's reachable markings answers, and
the abstraction they share.

Two explorers stand behind it and neither imports the other: `fastspace.ArraySpace` (nets of
up to 63 places, layers on numpy arrays, no edges kept) and `statespace.ListSpace` (one state
at a time on Python ints, edges kept); `statespace.explore` chooses. A marking of a binary
(1-safe) net is an `int` whose bit *i* is place *i*; states are numbered in breadth-first
order, so the parent pointers give *shortest* firing sequences for every witness.

The abstraction (see `docs/checker.md`): every transition whose input places are marked may
fire — message, timeout, ended and immediate triggers alike, guards assumed satisfiable — with
one refinement that only removes firings that cannot happen: a timeout of a timer that no
action of the net ever starts (`firing_allowed`). A marking with an END place marked is a
proper end: the instance stops there, so it has no successors.
"""

from __future__ import annotations

import abc
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from rulecore.netmodel import Net, StartTimer, TimeoutTrigger

if TYPE_CHECKING:
    import numpy as np

DEFAULT_MAX_MARKINGS = 1_000_000


@dataclass(frozen=True, slots=True)
class Unsafe:
    """A firing that puts a second token into `place` (index) from state `state`."""

    state: int
    transition: int
    place: int


def _timers_started(net: Net) -> set[str]:
    actions = [a for p in net.places for a in p.entry]
    actions += [a for t in net.transitions for a in t.actions]
    return {a.timer for a in actions if isinstance(a, StartTimer)}


def firing_allowed(net: Net) -> tuple[bool, ...]:
    """Per transition: can its trigger happen at all? (The refinement of the module doc.)"""
    started = _timers_started(net)
    return tuple(not isinstance(t.trigger, TimeoutTrigger) or t.trigger.timer in started
                 for t in net.transitions)


@dataclass
class StateSpace(abc.ABC):
    """The reachable markings of one net and the firings between them (what an explorer
    fills in; the queries below are answered from it)."""

    net: Net
    place_ids: tuple[str, ...]
    pre: tuple[int, ...]  # per transition: bitset of its input places
    post: tuple[int, ...]  # per transition: bitset of its output places
    can_fire: tuple[bool, ...]  # False: the refinements rule the transition out
    end_mask: int
    enabled_somewhere: int = 0  # bitset over transitions
    ever_marked: int = 0  # bitset over places
    unsafe: list[Unsafe] = field(default_factory=list)
    unsafe_mask: int = 0  # places that some firing doubles
    complete: bool = True  # False when the exploration stopped at the marking limit
    # States with at least one firing to a marking over the limit (its edge is not kept):
    # they are not stuck, whatever their edge list says.
    cut: set[int] = field(default_factory=set)
    seconds: float = 0.0

    # ---- what each explorer answers

    @property
    @abc.abstractmethod
    def num_states(self) -> int: ...

    @property
    @abc.abstractmethod
    def num_edges(self) -> int: ...

    @abc.abstractmethod
    def marking(self, state: int) -> int: ...

    @abc.abstractmethod
    def step_into(self, state: int) -> tuple[int, int]:
        """(parent state, transition) of the firing that first reached `state` (-1, -1 for
        the initial one)."""

    @abc.abstractmethod
    def state_of(self, marking: int) -> int | None:
        """The state number of a reachable marking (None if not reached)."""

    @abc.abstractmethod
    def marking_array(self) -> np.ndarray:
        """The markings as uint64 (nets of up to 63 places) or Python ints (object array)."""

    @abc.abstractmethod
    def stuck_states(self) -> np.ndarray:
        """Every deadlock (no firing, END not marked), in BFS order."""

    @abc.abstractmethod
    def reach_mask(self, targets: Iterable[int]) -> np.ndarray:
        """Per state: can it reach a state of `targets`? (A backward search.)"""

    @abc.abstractmethod
    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The edges as compressed sparse rows (first, dst, transition), ordered by source
        then transition."""

    @abc.abstractmethod
    def successors(self, state: int) -> Iterator[tuple[int, int]]:
        """(transition index, successor state) of every firing from `state` (to a marking
        that was kept), in transition order."""

    # ---- answered from those

    def places_of(self, marking: int) -> list[str]:
        """The ids of the places marked in `marking`, in net order."""
        return [pid for i, pid in enumerate(self.place_ids) if marking >> i & 1]

    def is_end(self, state: int) -> bool:
        return bool(self.marking(state) & self.end_mask)

    def enabled(self, state: int) -> list[int]:
        """Transitions enabled in `state` (that the abstraction lets fire)."""
        m = self.marking(state)
        return [t for t, pre in enumerate(self.pre) if self.can_fire[t] and m & pre == pre]

    def path_to(self, state: int) -> list[int]:
        """The shortest firing sequence (transition indices) from the initial marking."""
        seq: list[int] = []
        while state > 0:
            state, t = self.step_into(state)
            seq.append(t)
        seq.reverse()
        return seq

    def names(self, transitions: Iterable[int]) -> tuple[str, ...]:
        return tuple(self.net.transitions[t].name for t in transitions)

    def witness(self, state: int) -> tuple[str, ...]:
        return self.names(self.path_to(state))
