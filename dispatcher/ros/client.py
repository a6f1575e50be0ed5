"""Clients of the dispatcher for the project's other processes: a plain-dict ROS port
(simulated car, tests, soak), the live monitor's status feed, and the reload request of
`rulelang deploy --reload`. Callers never see a message object."""

from __future__ import annotations

import importlib
import os
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
import rclpy.context
import rclpy.executors
import rclpy.parameter
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from dispatcher.deploy import signing
from dispatcher.engine import records
from dispatcher.log.protocol import T_RELOAD, T_RELOAD_RESULT, T_SNAPSHOT, T_STATUS, TOPIC_TYPES
from dispatcher.ros import convert
from dispatcher.ros import env as ros_env
from dispatcher.ros.qos import LATCHED, RELIABLE, STATUS_QOS, profile
from rulecore.netmodel import Qos


class RosSession:
    """A plain-dict view of one rclpy node, for the other processes of the project (the
    simulated car, tools): publish and subscribe by topic and type name, timers, the clock.
    Keeps rclpy inside this module; the callers never see a message object."""

    def __init__(self, name: str, *, use_sim_time: bool = False,
                 args: list[str] | None = None) -> None:
        ros_env.require_messages()
        if not rclpy.ok():
            rclpy.init(args=args)
        self.node = Node(name)
        if use_sim_time:
            self.node.set_parameters([rclpy.parameter.Parameter(
                "use_sim_time", rclpy.parameter.Parameter.Type.BOOL, True)])
        self._pubs: dict[str, Any] = {}
        self._clients: dict[str, Any] = {}
        self._subs: dict[str, list[Any]] = {}
        self._clock_pub: Any = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

    def publisher(self, topic: str, type_: str,
                  qos: Qos | None = None) -> Callable[[dict[str, Any]], None]:
        """A function publishing a dict on `topic` (raises ConvertError for a bad dict);
        `qos` as a binding declares it (default: reliable, keep-last 50)."""
        key = topic if qos is None else f"{topic} {qos}"
        pub = self._pubs.get(key)
        if pub is None:
            pub = self.node.create_publisher(convert.message_class(type_), topic, profile(qos))
            self._pubs[key] = pub

        def publish(fields: dict[str, Any]) -> None:
            pub.publish(convert.dict_to_msg(type_, fields))

        return publish

    def publish_raw(self, topic: str, type_: str, data: bytes) -> None:
        """Publish already-serialized bytes (tests use it to send a malformed message)."""
        self.publisher(topic, type_)
        self._pubs[topic].publish(data)

    def wait_matched(self, topic: str, timeout: float = 30.0) -> bool:
        """Wait until every subscriber of `topic` in the ROS graph (at least one) has matched
        our publisher (DDS discovery): a new subscriber that the graph already lists but DDS
        has not matched yet would otherwise miss what we publish next."""
        def matched() -> bool:
            count = self.subscriber_count(topic)
            return count > 0 and count >= int(self.node.count_subscribers(topic))
        return self.spin_until(matched, timeout)

    def subscribe(self, topic: str, type_: str, callback: Callable[[dict[str, Any]], None],
                  latched: bool = False, qos: Qos | None = None) -> None:
        """`latched`: also receive what a transient-local publisher (the snapshot) last sent;
        `qos` as a binding declares it (a sensor_data topic needs a best-effort reader)."""
        self._subs.setdefault(topic, []).append(self.node.create_subscription(
            convert.message_class(type_), topic, lambda m: callback(convert.msg_to_dict(m)),
            LATCHED if latched else RELIABLE if qos is None else profile(qos)))

    def publisher_count(self, topic: str) -> int:
        """Publishers our subscriptions of `topic` have matched (QoS-compatible, discovered
        both ways): after this, a reliable message sent to us arrives."""
        return sum(int(s.get_publisher_count()) for s in self._subs.get(topic, []))

    def subscriber_count(self, topic: str) -> int:
        pub = self._pubs.get(topic)
        return int(pub.get_subscription_count()) if pub is not None else \
            int(self.node.count_subscribers(topic))

    def node_subscriptions(self, node_name: str, namespace: str = "/") -> dict[str, str]:
        """The topics another node subscribes to now (from the ROS graph), with their types."""
        try:
            pairs = self.node.get_subscriber_names_and_types_by_node(node_name, namespace)
        except Exception:  # noqa: BLE001 - the node is not (yet) in the graph
            return {}
        return {topic: types[0] for topic, types in pairs}

    def call(self, service: str, type_name: str, fields: dict[str, Any],
             timeout: float = 10.0, *, idempotent: bool = False) -> dict[str, Any] | None:
        """Call `service` (type `pkg/srv/Type`) with a request built from `fields`; the
        response as a dict, or None when the service is not there or does not answer in
        `timeout` s. What `ros2 param` and `ros2 lifecycle` do, without ros2cli.

        `idempotent`: a query that may be asked again. Fast DDS can lose a response sent
        before the server has matched the client's reply reader (wait_for_service only proves
        the request path; ros2/rmw_fastrtps#390), so a query is re-sent every 2 s until an
        answer comes or `timeout` runs out. A state change is never re-sent."""
        package, _, name = type_name.partition("/srv/")
        srv = getattr(importlib.import_module(f"{package}.srv"), name)
        client = self._clients.get(service)
        if client is None:
            client = self._clients[service] = self.node.create_client(srv, service)
        if not client.wait_for_service(timeout_sec=timeout):
            return None
        request = convert.fill(srv.Request(), fields, type_name)
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            future = client.call_async(request)
            self.spin_until(future.done, min(left, 2.0) if idempotent else left)
            if future.done() or not idempotent or time.monotonic() >= end:
                break
        result = future.result() if future.done() else None
        return None if result is None else convert.msg_to_dict(result)

    def publish_clock(self, seconds: float) -> None:
        """Drive /clock (for nodes with use_sim_time)."""
        if self._clock_pub is None:
            self._clock_pub = self.node.create_publisher(
                convert.message_class("rosgraph_msgs/msg/Clock"), "/clock",
                QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        self._clock_pub.publish(convert.dict_to_msg("rosgraph_msgs/msg/Clock",
                                                    {"clock": records.time_fields(seconds)}))

    def now(self) -> float:
        """The node clock (ROS time, or /clock time with use_sim_time), in seconds."""
        return float(self.node.get_clock().now().nanoseconds) / 1e9

    def every(self, seconds: float, callback: Callable[[], None]) -> None:
        """A periodic callback on the steady clock."""
        self.node.create_timer(seconds, callback, clock=self._steady)

    def spin_once(self, timeout: float = 0.05) -> None:
        rclpy.spin_once(self.node, timeout_sec=timeout)

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done():
            if time.monotonic() > end:
                return False
            rclpy.spin_once(self.node, timeout_sec=0.02)
        return True

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()


# --------------------------------------------------------------------------- live monitor


def watch_status(feed: Any, stop: threading.Event) -> None:
    """The live source of `rulelang monitor --live` (docs/monitor.md): follow the dispatcher's
    /rulelang/status and its latched /rulelang/snapshot (a late joiner gets the last one at
    once) and push every message, as a plain dict, into `feed` until `stop` is set. Runs in
    the monitor's thread on a node and executor of its own."""
    ros_env.require_messages()
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = Node(f"rulelang_monitor_{os.getpid()}", context=context,
                start_parameter_services=False)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        node.create_subscription(convert.message_class(TOPIC_TYPES[T_STATUS]), T_STATUS,
                                 lambda m: feed.status(convert.msg_to_dict(m)), STATUS_QOS)
        node.create_subscription(convert.message_class(TOPIC_TYPES[T_SNAPSHOT]), T_SNAPSHOT,
                                 lambda m: feed.snapshot(convert.msg_to_dict(m)), LATCHED)
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)



# --------------------------------------------------------------------------- reload request


def request_reload(path: str, timeout: float = 20.0,
                   key_file: str | None = None) -> dict[str, Any] | None:
    """Ask a running dispatcher to reload `path` and wait for its answer (`rulelang deploy
    --reload`), the request signed with the private key in `key_file` (unsigned: only a
    dispatcher in development mode listens); None if no answer came within `timeout` s."""
    fields: dict[str, Any] = {"path": path}
    key = signing.load_private(key_file) if key_file else None
    ros_env.require_messages()
    rclpy.init()
    node = Node(f"rulelang_deploy_{os.getpid()}")
    answer: list[dict[str, Any]] = []
    request_id = f"deploy-{os.getpid()}-{time.time_ns()}"
    try:
        node.create_subscription(
            convert.message_class(TOPIC_TYPES[T_RELOAD_RESULT]), T_RELOAD_RESULT,
            lambda m: answer.append(convert.msg_to_dict(m))
            if m.request_id == request_id else None, STATUS_QOS)
        pub = node.create_publisher(convert.message_class(TOPIC_TYPES[T_RELOAD]), T_RELOAD,
                                    RELIABLE)
        fields["request_id"] = request_id
        if key is not None:
            fields = signing.sign_request(T_RELOAD, fields, key, time.time_ns())
        msg = convert.dict_to_msg(TOPIC_TYPES[T_RELOAD], fields)
        end = time.monotonic() + timeout
        while time.monotonic() < end and not pub.get_subscription_count():
            rclpy.spin_once(node, timeout_sec=0.05)
        if pub.get_subscription_count():
            pub.publish(msg)
        while time.monotonic() < end and not answer:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return answer[0] if answer else None
