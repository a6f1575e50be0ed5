"""Endpoints of another type on the topics a bundle binds, found in the ROS graph: a module that
publishes `std_msgs/String` where a net listens for `std_msgs/Bool` is never heard.

DDS never matches endpoints whose types differ, and the rmw of the PyPI wheels (rmw_fastrtps,
Fast DDS 2.14) does not deliver rclpy's incompatible-type event for it (tried: the event never
fires, benchmarks/bench_qos_events.py `--experiment`), so without this such messages leave no
trace. The ROS graph still lists the foreign endpoint with its type; `TypeWatch.check` compares
it with the bundle's, periodically (the graph is a local cache of discovery: no traffic).
Each foreign endpoint (by its gid) is reported once while it exists. Discovery tells an
endpoint's node a little after the endpoint itself; a report waits up to `NAME_GRACE` checks for
the name, so that it says who to look at, and goes out without one after that.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

NAME_GRACE = 3  # checks (about a second each) a report waits for discovery to name the node


@dataclass(frozen=True, slots=True)
class Foreign:
    """An endpoint of another type on a bound topic."""

    topic: str  # as the bundle and the log name it
    endpoint: str  # the resolved name on the wire
    kind: str  # "publisher" (of an event topic) or "subscriber" (of a command topic)
    node: str  # its node's fully qualified name ("" when discovery has not told it yet)
    type: str  # its type
    bound_type: str  # the type the bundle binds

    def reason(self) -> str:
        who = self.node or "a node not yet named by discovery"
        if self.kind == "publisher":
            return (f"incompatible type: {who} publishes {self.type} on {self.endpoint}, which "
                    f"the bundle binds as {self.bound_type}; DDS never delivers its messages")
        return (f"incompatible type: {who} subscribes to {self.endpoint} as {self.type}, the "
                f"bundle commands {self.bound_type} there; it never receives a command")


def _node(info: Any) -> str:
    name, ns = str(info.node_name), str(info.node_namespace)
    if not name or name.startswith("_NODE_NAME_UNKNOWN"):
        return ""
    return (ns.rstrip("/") + "/" + name) if ns else name


@dataclass
class TypeWatch:
    """Remembers which foreign endpoints were reported, so each is reported once."""

    reported: set[tuple[str, bytes]] = field(default_factory=set)
    _unnamed: dict[tuple[str, bytes], int] = field(default_factory=dict)  # checks seen nameless
    _resolved: dict[str, str] = field(default_factory=dict)

    def check(self, node: Any, bound: Iterable[tuple[str, str, str, str]]) -> list[Foreign]:
        """`bound`: (topic, endpoint name, type, "publisher"|"subscriber" — the kind of peer
        that must share the type). Returns the foreign endpoints not reported before."""
        listed = dict(node.get_topic_names_and_types())
        new: list[Foreign] = []
        alive: set[tuple[str, bytes]] = set()
        for topic, endpoint, type_, kind in bound:
            resolved = self._resolved.get(endpoint)
            if resolved is None:  # namespace and remappings are fixed for the node's life
                resolved = self._resolved[endpoint] = node.resolve_topic_name(endpoint)
            if all(t == type_ for t in listed.get(resolved, ())):
                continue  # the cheap case: nobody on the topic has another type
            infos = node.get_publishers_info_by_topic(resolved) if kind == "publisher" \
                else node.get_subscriptions_info_by_topic(resolved)
            for info in infos:
                if info.topic_type == type_:
                    continue
                key = (resolved, bytes(info.endpoint_gid))
                alive.add(key)
                if key in self.reported:
                    continue
                who = _node(info)
                if not who and self._unnamed.get(key, 0) < NAME_GRACE:
                    self._unnamed[key] = self._unnamed.get(key, 0) + 1
                    continue
                self.reported.add(key)
                self._unnamed.pop(key, None)
                new.append(Foreign(topic, resolved, kind, who, str(info.topic_type), type_))
        self.reported &= alive  # one that went away and comes back is reported again
        self._unnamed = {k: n for k, n in self._unnamed.items() if k in alive}
        return new
