"""Motion arbitration: the behaviours running at once under one selector, and one command.

Each instance under a selector (the selector itself, whose request is the default behaviour,
and every behaviour it runs, with their sub-nets) holds at most one motion *request*: the last
motion command it sent (car.rl `motion ROLE(field)`), until it sends another or ends. What the
car is told is the most restrictive of them, as Autoware's behavior_velocity_planner folds its
scene modules' stop lines and slow-downs (the nearest stop and the lowest limit win, whatever
the order):

  1. any ``halt`` (an emergency stop): that;
  2. else any ``stop``: the stop at the nearest line (each request's distance read live, from
     its instance's element);
  3. else the lowest ``go`` speed, and the lowest ``cap`` on top of it (of equal speeds,
     the latest request's command is sent).

A ``go`` is "follow the path at up to v" and a ``cap`` "no faster than v": the local navigator
keeps one of each and a stop line (rules/car.rl), so the arbiter tracks what it last told the
navigator and sends only what changes that state — `follow_path` clears the navigator's cap
and stop, `reduce_speed` its stop — so the navigator always holds exactly the decision.
A request withdrawn (its instance ended or was killed) is re-decided at once: a behaviour that
ends never releases another one's stop. Motion commands sent from a `finally` (a dying
instance) are dropped: a behaviour's request ends with it.

Pure: the engine calls `decide` after each step with a function reading a request's live
value; nothing here knows about nets, ROS or time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True, slots=True)
class Request:
    """One instance's motion request: the command as it sent it."""

    instance: int
    role: str  # halt | stop | cap | go
    command: str
    topic: str
    type: str
    fields: dict[str, Any]
    value: float  # the motion field as sent (a distance or a speed); 0 for halt
    seq: int  # the order requests were made in (ties: the earliest wins)


@dataclass(frozen=True, slots=True)
class Decision:
    """A command the arbiter sends: on behalf of `request`'s instance."""

    request: Request
    fields: dict[str, Any]


@dataclass
class _Navigator:
    """What the local navigator holds after the commands sent so far (None: unknown)."""

    go: float | None = None
    cap: float | None = None
    stop: tuple[int, int] | None = None  # (instance, seq) of the stop in force
    halted: bool = False


@dataclass
class Arbiter:
    """The requests of one selector's instances and the navigator's state they produced."""

    requests: dict[int, Request] = field(default_factory=dict)
    nav: _Navigator = field(default_factory=_Navigator)
    dirty: bool = False
    _seq: int = 0

    def request(self, instance: int, role: str, command: str, topic: str, type_: str,
                fields: dict[str, Any], value: float) -> None:
        self._seq += 1
        self.requests[instance] = Request(instance, role, command, topic, type_, fields,
                                          value, self._seq)
        self.dirty = True

    def withdraw(self, instance: int) -> None:
        if self.requests.pop(instance, None) is not None:
            self.dirty = True

    def decide(self, live: Callable[[Request], tuple[float, dict[str, Any]]]
               ) -> list[Decision]:
        """The commands that bring the navigator to the most restrictive request. `live`
        gives a stop request's distance and fields now (its element has moved closer)."""
        if not self.dirty:
            return []
        self.dirty = False
        by_role: dict[str, list[Request]] = {}
        for r in self.requests.values():
            by_role.setdefault(r.role, []).append(r)
        out: list[Decision] = []
        nav = self.nav
        if by_role.get("halt"):
            first = min(by_role["halt"], key=lambda r: r.seq)
            if not nav.halted:
                out.append(Decision(first, first.fields))
                nav.halted, nav.stop = True, None
            return out
        go = _lowest(by_role.get("go", []))
        cap = _lowest(by_role.get("cap", []))
        stops = [(live(r), r) for r in by_role.get("stop", [])]
        if stops:
            # A stop governs whatever speed is in force: the speeds are brought up to date
            # once no stop holds the car any more.
            (_, fields), winner = min(stops, key=lambda x: (x[0][0], x[1].seq))
            if nav.halted and go is not None:
                out.append(Decision(go, go.fields))  # the navigator leaves its emergency stop
                nav.go, nav.cap, nav.stop, nav.halted = go.value, None, None, False
            if nav.stop != (winner.instance, winner.seq):
                out.append(Decision(winner, fields))
                nav.stop = (winner.instance, winner.seq)
            return out
        if go is not None and (nav.go != go.value or nav.halted or (
                cap is None and (nav.cap is not None or nav.stop is not None))):
            out.append(Decision(go, go.fields))
            nav.go, nav.cap, nav.stop, nav.halted = go.value, None, None, False
        if cap is not None and (nav.cap != cap.value or nav.halted or nav.stop is not None):
            out.append(Decision(cap, cap.fields))
            nav.cap, nav.stop, nav.halted = cap.value, None, False
        return out


def _lowest(requests: list[Request]) -> Request | None:
    """The lowest speed; of equal ones the latest request (the one that decided it now)."""
    return min(requests, key=lambda r: (r.value, -r.seq)) if requests else None
