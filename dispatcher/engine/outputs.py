"""What the engine hands its host: commands, status changes, drops, receptivity, run tickets.

Ports: `on_effect(Effect)` for every command (topic, type, fields dict); `on_status(Status)` for
every change (started, evolved = a firing, ended, killed, queued, refused, error) with the time,
the fired transition, the trigger and the new marking; `on_receptivity(Receptivity)` after any
call that changed the subscriptions, the receptive topics or the monitors; `on_drop(Drop)` for
every incoming message refused as impossible (see dispatcher/engine/executive.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

StatusKind = Literal["started", "evolved", "ended", "killed", "queued", "refused", "error"]
Mode = Literal["serial", "parallel"]


@dataclass(frozen=True, slots=True)
class Effect:
    """A command to publish."""

    topic: str
    type: str
    fields: dict[str, Any]
    command: str
    net: str
    instance: int
    time: float

    def to_json(self) -> dict[str, Any]:
        return {"topic": self.topic, "type": self.type, "data": self.fields,
                "command": self.command, "net": self.net, "instance": self.instance,
                "t": self.time}


@dataclass(frozen=True, slots=True)
class Status:
    """One change of one instance."""

    kind: StatusKind
    time: float
    net: str
    instance: int | None
    owner: str = ""
    parent: int | None = None
    transition: str = ""
    trigger: dict[str, Any] | None = None
    marking: tuple[str, ...] = ()
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"status": self.kind, "t": self.time, "net": self.net,
                               "instance": self.instance, "owner": self.owner,
                               "parent": self.parent, "marking": list(self.marking)}
        if self.transition:
            out["transition"] = self.transition
        if self.trigger is not None:
            out["trigger"] = self.trigger
        if self.detail:
            out["detail"] = self.detail
        return out


@dataclass(frozen=True, slots=True)
class Drop:
    """An incoming message refused because it holds an impossible value; `events` are the
    events it was refused for (all that bind its topic, for a non-finite number)."""

    topic: str
    reason: str
    events: tuple[str, ...]
    time: float

    def to_json(self) -> dict[str, Any]:
        return {"topic": self.topic, "reason": self.reason, "events": list(self.events),
                "t": self.time}


@dataclass(frozen=True, slots=True)
class Receptivity:
    """What changed in what the host must listen to."""

    subscribe: dict[str, str]  # topic -> type
    unsubscribe: tuple[str, ...]
    listen_on: tuple[str, ...]  # topics that some enabled transition now waits on
    listen_off: tuple[str, ...]
    monitors_on: tuple[str, ...]  # event monitors to enable (MonitorRequest.monitor)
    monitors_off: tuple[str, ...]

    @classmethod
    def between(cls, old_subs: Mapping[str, str], subs: Mapping[str, str],
                old_listen: set[str], listen: set[str],
                monitors: Mapping[str, str]) -> Receptivity:
        """The change from what was announced to what holds now; `monitors`: topic -> monitor."""
        mon_now = {monitors[t] for t in listen if t in monitors}
        mon_old = {monitors[t] for t in old_listen if t in monitors}
        return cls(
            subscribe={t: ty for t, ty in sorted(subs.items()) if old_subs.get(t) != ty},
            unsubscribe=tuple(sorted(t for t in old_subs if t not in subs)),
            listen_on=tuple(sorted(listen - old_listen)),
            listen_off=tuple(sorted(old_listen - listen)),
            monitors_on=tuple(sorted(mon_now - mon_old)),
            monitors_off=tuple(sorted(mon_old - mon_now)))


@dataclass(frozen=True, slots=True)
class RunTicket:
    instance: int | None  # None when queued or refused
    queued: bool = False
    error: str = ""
