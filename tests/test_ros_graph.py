"""The type watch over the ROS graph (dispatcher/ros/graph.py): what it reports and when.

The graph is given as the plain data rclpy's graph queries return (no ROS needed: the watch is
pure bookkeeping over it); tests/test_ros_qos.py shows it over real DDS."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from dispatcher.ros.graph import NAME_GRACE, TypeWatch

BOUND = [("/event_monitor/pedestrian", "/event_monitor/pedestrian",
          "rulelang_msgs/msg/PedestrianReading", "publisher")]


@dataclass
class Info:
    topic_type: str
    endpoint_gid: bytes
    node_name: str = ""
    node_namespace: str = "/"


@dataclass
class Graph:
    publishers: list[Info] = field(default_factory=list)

    def get_topic_names_and_types(self) -> list[tuple[str, list[str]]]:
        return [("/event_monitor/pedestrian", sorted({i.topic_type for i in self.publishers}))]

    def resolve_topic_name(self, name: str) -> str:
        return name

    def get_publishers_info_by_topic(self, topic: str) -> list[Info]:
        return list(self.publishers)

    def get_subscriptions_info_by_topic(self, topic: str) -> list[Any]:
        return []


def test_a_foreign_publisher_is_reported_once_with_its_node_name() -> None:
    graph = Graph([Info("std_msgs/msg/String", b"g1", "liar")])
    watch = TypeWatch()
    (found,) = watch.check(graph, BOUND)
    assert found.node == "/liar" and "/liar publishes std_msgs/msg/String" in found.reason()
    assert watch.check(graph, BOUND) == []


def test_a_report_waits_for_discovery_to_name_the_node_then_goes_out_without_it() -> None:
    info = Info("std_msgs/msg/String", b"g2")
    graph = Graph([info])
    watch = TypeWatch()
    assert watch.check(graph, BOUND) == []  # nameless: held back
    info.node_name = "late"
    (found,) = watch.check(graph, BOUND)
    assert found.node == "/late"
    nameless = Graph([Info("std_msgs/msg/String", b"g3")])
    watch = TypeWatch()
    held = [watch.check(nameless, BOUND) for _ in range(NAME_GRACE)]
    assert held == [[]] * NAME_GRACE
    (found,) = watch.check(nameless, BOUND)
    assert "not yet named" in found.reason()


def test_an_endpoint_of_the_bound_type_is_never_reported() -> None:
    graph = Graph([Info("rulelang_msgs/msg/PedestrianReading", b"g4", "good")])
    assert TypeWatch().check(graph, BOUND) == []
