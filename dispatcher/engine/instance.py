"""A running instance of a net (marking, enabled set, timers, children) and a run request."""

from __future__ import annotations

import heapq
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from dispatcher.engine.expr import ANY_KEY, Scope, Value
from dispatcher.engine.outputs import Mode
from dispatcher.engine.program import Program

# (deadline, sequence, instance id, timer, the sequence the instance holds it under)
TimerEntry = tuple[float, int, int, str, int]


@dataclass(slots=True)
class Instance:
    id: int
    prog: Program
    owner: str
    parent: Instance | None
    priority: int
    depth: int
    scope: Scope
    marking: set[int] = field(default_factory=set)
    enabled: set[int] = field(default_factory=set)
    timers: dict[str, tuple[float, int]] = field(default_factory=dict)
    timer_place: dict[str, int] = field(default_factory=dict)
    children: list[Instance] = field(default_factory=list)
    # (sub-net, killed at its deadline): ENDs of children waiting for this instance to take
    ended_pending: list[tuple[str, bool]] = field(default_factory=list)
    # `current` message transitions just enabled: they fire at once on the latest value.
    fresh: set[int] = field(default_factory=set)
    alive: bool = True
    # The key its parent ran it for (`RunNet.key`: the selector's element), NO_KEY if none.
    key: Any = None
    keyed: bool = False
    # The selector instance whose arbitration its motion commands go to (itself, for a
    # selector), or None: its motion commands go to the car as they are.
    group: int | None = None
    dying: bool = False  # running its `finally`

    @property
    def label(self) -> str:
        return f"{self.prog.name}#{self.id}"

    def cancel(self, timer: str) -> None:
        self.timers.pop(timer, None)  # the heap entry goes stale; TimerQueue skips it
        self.timer_place.pop(timer, None)

    def snapshot(self) -> dict[str, Any]:
        """What a host shows of this instance."""
        return {"instance": self.id, "net": self.prog.name, "owner": self.owner,
                "priority": self.priority, "parent": self.parent.id if self.parent else None,
                "marking": list(self.prog.marking_names(self.marking)),
                "timers": {k: v[0] for k, v in sorted(self.timers.items())},
                "globals": dict(self.scope.globals)}


@dataclass(frozen=True, slots=True)
class InstanceView:
    """A running instance as a host sees it: `Engine.instances()` typed (`of` reads one of its
    snapshots; the host code reads fields, never string keys)."""

    instance: int
    net: str
    owner: str
    priority: int
    parent: int | None  # the instance that started it; None: started from outside
    marking: tuple[str, ...]  # the marked places
    timers: dict[str, float]  # running timer -> its deadline on the engine clock
    globals: dict[str, Value]

    @classmethod
    def of(cls, snapshot: Mapping[str, Any]) -> InstanceView:
        return cls(int(snapshot["instance"]), str(snapshot["net"]), str(snapshot["owner"]),
                   int(snapshot["priority"]), snapshot["parent"], tuple(snapshot["marking"]),
                   dict(snapshot["timers"]), dict(snapshot["globals"]))


def views(snapshots: list[dict[str, Any]]) -> list[InstanceView]:
    """`Engine.instances()`, typed."""
    return [InstanceView.of(s) for s in snapshots]


@dataclass(slots=True)
class Run:
    net: str
    owner: str
    priority: int
    args: dict[str, Value]
    parent: Instance | None
    mode: Mode
    key: Any = None
    keyed: bool = False
    deadline: float | None = None  # seconds the run may take


def child_marked(inst: Instance, only: Instance | None = None) -> Callable[[str, str], bool]:
    """What a `state` reference of `inst` reads: is `place` marked in its running `net` (in
    the child `only`, when a kill asks about each instance it may spare)?"""
    def marked(net: str, place: str) -> bool:
        for child in inst.children if only is None else [only]:
            if child.alive and child.prog.name == net:
                index = child.prog.place_index(place)
                return index is not None and index in child.marking
        return False
    return marked


def child_running(inst: Instance) -> Callable[[str, Any], bool]:
    """What `running(net)` / `running_for(net, key)` of `inst` read."""
    def running(net: str, key: Any) -> bool:
        return any(c.alive and c.prog.name == net and (key is ANY_KEY or (c.keyed and c.key == key))
                   for c in inst.children)
    return running


class TimerQueue:
    """Every instance's running timers by deadline. A cancelled or restarted timer's entry goes
    stale (its instance no longer holds that deadline and sequence) and is skipped."""

    def __init__(self) -> None:
        self._heap: list[TimerEntry] = []
        self._seq = 0

    def start(self, inst: Instance, timer: str, deadline: float) -> None:
        self._seq += 1
        inst.timers[timer] = (deadline, self._seq)
        heapq.heappush(self._heap, (deadline, self._seq, inst.id, timer, self._seq))

    def next_deadline(self, instances: Mapping[int, Instance]) -> float | None:
        while self._heap and not _live(self._heap[0], instances):
            heapq.heappop(self._heap)
        return self._heap[0][0] if self._heap else None

    def pop(self) -> TimerEntry:
        return heapq.heappop(self._heap)


def _live(entry: TimerEntry, instances: Mapping[int, Instance]) -> bool:
    inst = instances.get(entry[2])
    return inst is not None and inst.timers.get(entry[3]) == (entry[0], entry[4])
