"""QoS on the wire: the profiles of the dispatcher's own topics (control plane, status, latched
snapshot), the rclpy profile of a binding's declared QoS, and the QoS events of the car's
endpoints (incompatible QoS, messages DDS lost), polled."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from rulecore.netmodel import Net, Qos

RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)
STATUS_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)

# No QoS-event callbacks at all (rclpy's default adds one waitable per endpoint to every
# executor wait, which costs more than the rest of a reaction); the car's endpoints have their
# incompatible-QoS and message-lost events polled instead (PolledEvents below), because a
# mismatch or a loss there silently starves a net. Every node of the project makes its
# endpoints with these.
PUB_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
SUB_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)

_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE,
                "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"volatile": DurabilityPolicy.VOLATILE,
               "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


def profile(qos: Qos | None) -> QoSProfile:
    """The endpoint profile of a binding: its declared QoS, or the dispatcher's default
    (reliable, volatile, keep-last 50) where the interface declares none."""
    if qos is None:
        return RELIABLE
    reliability, durability, depth = qos.resolved()
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                      reliability=_RELIABILITY[reliability], durability=_DURABILITY[durability])


def binding_qos(nets: Iterable[Net]) -> tuple[dict[str, Qos | None], dict[str, Qos | None]]:
    """(event topic -> QoS, command topic -> QoS) of a bundle's nets. The compiler makes the
    bindings of one topic agree; across separately compiled nets the first declared wins."""
    events: dict[str, Qos | None] = {}
    commands: dict[str, Qos | None] = {}
    for net in nets:
        for e in net.events:
            if events.get(e.topic) is None:
                events[e.topic] = e.qos
        for c in net.commands:
            if commands.get(c.topic) is None:
                commands[c.topic] = c.qos
    return events, commands


def describe(p: QoSProfile) -> str:
    """`best_effort/volatile/keep_last(5)`: a profile in a report."""
    return (f"{p.reliability.name.lower()}/{p.durability.name.lower()}/"
            f"{p.history.name.lower()}({p.depth})")


def _policy(info: Any) -> str:
    kind = getattr(info, "last_policy_kind", None)
    name = getattr(kind, "name", str(kind))
    return str(name).removeprefix("RMW_QOS_POLICY_").lower()


SUBSCRIBER, PUBLISHER = "subscriber", "publisher"
QOS, LOST = "qos_incompatible", "dds_lost"


@dataclass(frozen=True, slots=True)
class WireEvent:
    """What DDS said about one endpoint since the last poll."""

    topic: str
    kind: str  # QOS or LOST
    count: int  # new incompatible peers, or messages lost since the last poll
    text: str


class PolledEvents:
    """The QoS events of the car's endpoints, taken by polling instead of callbacks.

    Why polled: an event callback makes every event one more waitable in every executor
    wait, and rclpy walks the waitables in Python; with the bundle's ~30 endpoints the
    incompatible-QoS callbacks alone cost ~20 % of a reaction over DDS, and message-lost on
    every subscription as much again (docs/performance.md, benchmarks/bench_qos_events.py).
    The event handles exist (so DDS keeps their status) but are not in the executor; `poll`
    takes each status once per call (the node calls it once a second), which is where the
    reports come from:

    - incompatible QoS (a subscription's requested, a publisher's offered): a peer that DDS
      will never match;
    - message lost (subscriptions): samples DDS knows it dropped — sequence gaps of a
      best-effort sender, samples a reliable sender's history dropped before delivering
      (verified with the PyPI Fast DDS: `bench_qos_events.py --experiment`). Samples that a
      full keep-last reader history overwrote are not counted by DDS, so they are not either.
    """

    def __init__(self) -> None:
        self._handles: dict[tuple[str, str], list[tuple[str, Any]]] = {}

    def watch(self, topic: str, kind: str, endpoint: Any) -> None:
        """Start taking the events of a subscription or publisher (`kind`)."""
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        from rclpy.event_handler import (
            EventHandler,
            QoSPublisherEventType,
            QoSSubscriptionEventType,
            UnsupportedEventTypeError,
        )

        types = ([(QOS, QoSSubscriptionEventType.RCL_SUBSCRIPTION_REQUESTED_INCOMPATIBLE_QOS),
                  (LOST, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)]
                 if kind == SUBSCRIBER else
                 [(QOS, QoSPublisherEventType.RCL_PUBLISHER_OFFERED_INCOMPATIBLE_QOS)])
        self.forget(topic, kind)
        handles = []
        for what, event_type in types:
            try:
                handles.append((what, EventHandler(
                    callback_group=MutuallyExclusiveCallbackGroup(), callback=_never,
                    event_type=event_type, parent_impl=endpoint.handle)))
            except UnsupportedEventTypeError:
                continue  # an rmw without it: nothing to report, nothing to poll
        self._handles[(topic, kind)] = handles

    def forget(self, topic: str, kind: str) -> None:
        """Before the endpoint is destroyed."""
        for _, handle in self._handles.pop((topic, kind), []):
            handle.destroy()

    def forget_all(self) -> None:
        for topic, kind in list(self._handles):
            self.forget(topic, kind)

    def poll(self) -> list[WireEvent]:
        out: list[WireEvent] = []
        for (topic, kind), handles in self._handles.items():
            for what, handle in handles:
                # take_data() takes only after a wait set said "ready"; this handle is in no
                # wait set, so say it here (rcl_take_event reads the status either way).
                handle._ready_to_take_data = True
                info = handle.take_data()
                change = int(getattr(info, "total_count_change", 0) or 0)
                if change > 0:
                    out.append(WireEvent(topic, what, change, _text(what, kind, info, change)))
        return out


def _never(_: Any) -> None:  # the handles are polled, never executed
    return None


def _text(what: str, kind: str, info: Any, change: int) -> str:
    if what == LOST:
        return (f"DDS lost {change} message(s) on this topic ({info.total_count} so far): "
                "the sender outran this subscription; they never reached the engine")
    if kind == SUBSCRIBER:
        return (f"incompatible QoS: a publisher cannot offer what this subscription requests "
                f"(policy {_policy(info)}; {info.total_count} publisher(s) so far)")
    return (f"incompatible QoS: a subscriber requests more than this publisher offers "
            f"(policy {_policy(info)}; {info.total_count} subscriber(s) so far)")


# The heartbeat: only the newest counts, and a late one is not worth a retransmission queue.
HEARTBEAT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST)
