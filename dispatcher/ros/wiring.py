"""The dispatcher node's endpoints: the car's publishers and subscriptions with their bindings' QoS, the control plane, its own reports' publishers, and what the wire says about them.

Gets the rclpy node in its constructor and makes every endpoint through the node's public
surface (create_publisher/subscription, destroy_*), as py_trees_ros' SnapshotStream does; what
happens to a message it hears is a callable it is given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from typing import Any

from dispatcher.deploy.loader import Bundle
from dispatcher.engine import records
from dispatcher.engine.executive import Receptivity
from dispatcher.engine.heartbeat import HEARTBEAT_TYPE, T_HEARTBEAT
from dispatcher.log.protocol import (
    T_DROPPED,
    T_RELOAD_RESULT,
    T_SNAPSHOT,
    T_STATUS,
    TOPIC_TYPES,
    local_name,
)
from dispatcher.ros import convert
from dispatcher.ros import diagnostics as ros_diag
from dispatcher.ros import graph as ros_graph
from dispatcher.ros import qos as ros_qos
from dispatcher.ros.qos import HEARTBEAT_QOS, LATCHED, PUB_EVENTS, RELIABLE, STATUS_QOS, SUB_EVENTS
from rulecore.bindings import endpoint_name

OWN_TOPICS = (T_STATUS, T_SNAPSHOT, T_RELOAD_RESULT, T_DROPPED)

# (topic, type, data) of a message heard on a car topic or the control plane
RawHandler = Callable[[str, str, bytes], None]


@dataclass(slots=True)
class _Sub:
    type: str
    handle: Any


class Wiring:
    """Every endpoint the dispatcher node has, made and destroyed here."""

    def __init__(self, node: Any, bundle: Bundle, on_car_message: RawHandler,
                 on_subscribed: Callable[[str, str, Any], None],
                 drop: Callable[[str, str], None]) -> None:
        self.node = node
        self.on_car_message = on_car_message
        self.on_subscribed = on_subscribed  # (topic, type, QoS): a new car subscription
        self.drop = drop
        self.event_qos, self.command_qos = ros_qos.binding_qos(
            p.net for p in bundle.programs.values())
        # Relative car topics of every bundle loaded (instances may outlive a reload).
        self.relative = set(bundle.relative)
        self.bundle_topics: dict[str, str] = {}  # subscribed at activation
        self._subs: dict[str, _Sub] = {}
        self._pubs: dict[str, tuple[str, Any]] = {}
        self._control: list[Any] = []  # the control plane's subscriptions (while active)
        self._types = ros_graph.TypeWatch()
        self._wire = ros_qos.PolledEvents()
        self._status_cls = convert.message_class(TOPIC_TYPES[T_STATUS])
        self.time_cls = convert.message_class("builtin_interfaces/msg/Time")
        # The control plane and the reports live in the node's namespace (relative names:
        # `rulelang/status` is /rulelang/status at the root, /car1/rulelang/status in /car1).
        self._own = {t: node.create_publisher(convert.message_class(TOPIC_TYPES[t]),
                                              local_name(t),
                                              LATCHED if t == T_SNAPSHOT else STATUS_QOS,
                                              event_callbacks=PUB_EVENTS)
                     for t in OWN_TOPICS}
        self._diag_pub = node.create_publisher(convert.message_class(ros_diag.TYPE),
                                               ros_diag.TOPIC, STATUS_QOS,
                                               event_callbacks=PUB_EVENTS)
        self._hb_cls = convert.message_class(HEARTBEAT_TYPE)
        self._hb_pub = node.create_publisher(self._hb_cls, local_name(T_HEARTBEAT),
                                             HEARTBEAT_QOS, event_callbacks=PUB_EVENTS)

    # ------------------------------------------------------------------ bundles

    def adopt(self, bundle: Bundle) -> None:
        """A reloaded bundle: new endpoints follow its QoS; endpoints that exist keep theirs."""
        events_qos, commands_qos = ros_qos.binding_qos(p.net for p in bundle.programs.values())
        self.event_qos.update(events_qos)
        self.command_qos.update(commands_qos)
        self.relative |= bundle.relative
        self.make_command_publishers(bundle)

    def make_command_publishers(self, bundle: Bundle) -> None:
        """At configure (and reload), so discovery has matched before the first command."""
        for topic, type_ in sorted(bundle.command_topics().items()):
            self.publisher(topic, type_)

    def command_endpoints(self) -> list[tuple[str, str, Any]]:
        """(topic, type, QoS) of every command publisher, for the log's topic table."""
        return [(t, ty, self.command_qos.get(t)) for t, (ty, _) in sorted(self._pubs.items())]

    def endpoint_name(self, topic: str) -> str:
        """The name an endpoint of a car topic is made with: as the rule wrote it (a relative
        one resolves in the node's namespace). Engine and log use the root-resolved name."""
        return endpoint_name(topic, self.relative)

    def publisher(self, topic: str, type_: str) -> Any:
        """The command publisher of `topic` (made on first use); ConvertError if the topic
        is published as another type or the type is not installed."""
        known = self._pubs.get(topic)
        if known is not None:
            if known[0] != type_:
                raise records.ConvertError(f"{topic} is published as {known[0]}, not {type_}")
            return known[1]
        pub = self.node.create_publisher(
            convert.message_class(type_), self.endpoint_name(topic),
            ros_qos.profile(self.command_qos.get(topic)), event_callbacks=PUB_EVENTS)
        self._wire.watch(topic, ros_qos.PUBLISHER, pub)
        self._pubs[topic] = (type_, pub)
        return pub

    # ------------------------------------------------------------------ car subscriptions

    def subscribe_bundle(self, bundle: Bundle, running: Iterable[str]) -> None:
        """Subscribe to every topic the bundle binds as it loads, not when a net starts to
        listen: a subscription made later waits for DDS discovery (hundreds of ms across
        processes) and loses what is published meanwhile, so a behaviour would miss the
        reports right after its start. Topics of a replaced bundle that no running net
        (`running`) binds any more are dropped."""
        topics: dict[str, str] = {}
        for prog in bundle.programs.values():
            for b in prog.bindings.values():
                topics.setdefault(b.topic, b.type)  # one type per topic (the checker's rule)
        keep = set(running)
        for topic in [t for t in self._subs if t not in topics and t not in keep]:
            self.unsubscribe(topic)
        self.bundle_topics = topics
        for topic, type_ in sorted(topics.items()):
            self.subscribe(topic, type_)

    def apply_receptivity(self, r: Receptivity) -> None:
        """What the running nets bind beyond the bundle (instances still on a bundle a reload
        replaced); the bundle's own topics stay subscribed while it is loaded."""
        for topic in r.unsubscribe:
            if topic not in self.bundle_topics:
                self.unsubscribe(topic)
        for topic, type_ in r.subscribe.items():
            self.subscribe(topic, type_)

    def subscribe(self, topic: str, type_: str) -> None:
        known = self._subs.get(topic)
        if known is not None and known.type == type_:
            return  # matched already: a new subscription would start discovery again
        self.unsubscribe(topic)
        try:
            cls = convert.message_class(type_)
        except records.ConvertError as exc:
            self.drop(topic, f"cannot subscribe: {exc}")
            return
        handle = self.node.create_subscription(
            cls, self.endpoint_name(topic), partial(self.on_car_message, topic, type_),
            ros_qos.profile(self.event_qos.get(topic)), raw=True, event_callbacks=SUB_EVENTS)
        self._wire.watch(topic, ros_qos.SUBSCRIBER, handle)
        self._subs[topic] = _Sub(type_, handle)
        self.on_subscribed(topic, type_, self.event_qos.get(topic))

    def unsubscribe(self, topic: str) -> None:
        sub = self._subs.pop(topic, None)
        if sub is not None:
            self._wire.forget(topic, ros_qos.SUBSCRIBER)
            self.node.destroy_subscription(sub.handle)

    # ------------------------------------------------------------------ control plane

    def subscribe_control(self, handlers: dict[str, RawHandler]) -> None:
        """The request topics (rulelang/run, kill, reload), relative: in the namespace."""
        for topic, handler in handlers.items():
            self._control.append(self.node.create_subscription(
                convert.message_class(TOPIC_TYPES[topic]), local_name(topic),
                partial(handler, topic, TOPIC_TYPES[topic]), RELIABLE, raw=True,
                event_callbacks=SUB_EVENTS))

    def unsubscribe_all(self) -> None:
        """Deactivation: nothing is heard until the next activation."""
        for handle in self._control:
            self.node.destroy_subscription(handle)
        self._control.clear()
        for topic in list(self._subs):
            self.unsubscribe(topic)
        self.bundle_topics = {}

    # ------------------------------------------------------------------ own reports

    def own_message(self, topic: str, fields: dict[str, Any]) -> Any:
        """A report message from its fields. NetStatus is built directly: the generic
        converter is the slow part of a status record, and our own message has a fixed
        shape (a stamp and flat fields)."""
        if topic != T_STATUS:
            return convert.dict_to_msg(TOPIC_TYPES[topic], fields)
        flat = {k: v for k, v in fields.items() if k != "stamp"}
        return self._status_cls(stamp=self.time_cls(**fields["stamp"]), **flat)

    def publish_own(self, topic: str, data: bytes) -> None:
        pub = self._own[topic]
        # Nobody listening: DDS would only file it in the writer's history (the snapshot is
        # latched, so it is always sent).
        if topic == T_SNAPSHOT or pub.get_subscription_count():
            pub.publish(data)

    def publish_diagnostics(self, msg: Any) -> None:
        self._diag_pub.publish(msg)

    def publish_heartbeat(self, ns: int, state: str) -> None:
        self._hb_pub.publish(self._hb_cls(stamp=self.time_cls(sec=ns // 1_000_000_000,
                                                              nanosec=ns % 1_000_000_000),
                                          frame_id=state))

    # ------------------------------------------------------------------ what the wire says

    def wire_events(self) -> list[ros_qos.WireEvent]:
        """Incompatible QoS and messages DDS lost since the last call (polled)."""
        return self._wire.poll()

    def foreign_endpoints(self) -> list[ros_graph.Foreign]:
        """Endpoints of another type on a bound topic (the ROS graph), each once."""
        bound = [(t, self.endpoint_name(t), s.type, "publisher") for t, s in self._subs.items()]
        bound += [(t, self.endpoint_name(t), ty, "subscriber")
                  for t, (ty, _) in self._pubs.items()]
        return list(self._types.check(self.node, bound))

    def destroy(self) -> None:
        """Cleanup: every endpoint made here (the node lives on)."""
        self.unsubscribe_all()
        self._wire.forget_all()
        for _, pub in self._pubs.values():
            self.node.destroy_publisher(pub)
        # The heartbeat's publisher stays, as its timer does (the node's): as before the
        # split, a cleaned-up managed node keeps beating.
        for pub in (*self._own.values(), self._diag_pub):
            self.node.destroy_publisher(pub)
        self._pubs.clear()
