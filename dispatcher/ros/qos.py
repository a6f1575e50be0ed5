"""QoS on the wire: the profiles of the dispatcher's own topics (control plane, status, latched
snapshot), the rclpy profile of a binding's declared QoS, and incompatible-QoS reporting."""

from __future__ import annotations

from collections.abc import Callable, Iterable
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


# Only the incompatible-QoS event is handled: every handler is one more waitable in every
# executor wait, so the default set (deadline, liveliness, matched, ...) would cost reaction
# time for nothing the dispatcher acts on (docs/performance.md has the measured cost).
def subscription_events(report: Callable[[str], None]) -> SubscriptionEventCallbacks:
    """Callbacks that call `report(text)` when a publisher's QoS cannot serve this
    subscription (a best-effort publisher for a reliable event, say)."""
    def on_incompatible(info: Any) -> None:
        report(f"incompatible QoS: a publisher cannot offer what this subscription requests "
               f"(policy {_policy(info)}; {info.total_count} publisher(s) so far)")
    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible,
                                      use_default_callbacks=False)


def publisher_events(report: Callable[[str], None]) -> PublisherEventCallbacks:
    """Callbacks that call `report(text)` when a subscriber requests more than this publisher
    offers (it will never receive the command)."""
    def on_incompatible(info: Any) -> None:
        report(f"incompatible QoS: a subscriber requests more than this publisher offers "
               f"(policy {_policy(info)}; {info.total_count} subscriber(s) so far)")
    return PublisherEventCallbacks(incompatible_qos=on_incompatible, use_default_callbacks=False)


# The heartbeat: only the newest counts, and a late one is not worth a retransmission queue.
HEARTBEAT_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           history=HistoryPolicy.KEEP_LAST)
