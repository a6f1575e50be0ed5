"""QoS and types per binding on the wire: a sensor-data event hears a best-effort publisher, a
reliable event reports the one it can never hear, and a publisher of another type on a bound
topic is reported (log, /rulelang/dropped, the snapshot's counters)."""

from __future__ import annotations

import json
from typing import Any

import pytest
from conftest import ROOT, sign, start_dispatcher

from rulecore.netmodel import Qos

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
ELEMENT = {"kind": "crosswalk", "id": 4, "distance": 20.0,
           "position": {"x": 50.0, "y": 1.0, "z": 0.0}}
SENSOR_DATA = Qos("sensor_data")


@pytest.fixture(scope="module")
def crosswalk(tmp_path_factory: pytest.TempPathFactory, probe: Any, inbox: Any) -> Any:
    """A dispatcher running the crosswalk net alone, past its monitor check (no pedestrian):
    it hears the pedestrian monitor (reliable) and the pose (sensor data)."""
    work = tmp_path_factory.mktemp("qos")
    (work / "params.yaml").write_text("crosswalk: {confirm_timeout: 600.0}\n")
    status = inbox("/rulelang/status", M + "NetStatus")
    s0 = status.mark()
    disp = start_dispatcher(work, NETS, work / "log", start="[]", snapshot_period=0.5,
                            params=work / "params.yaml")
    try:
        _bring_up(disp, probe, status, s0)
    except BaseException:
        disp.stop()  # a dispatcher left running would take the next module's requests
        raise
    disp.log_dir = work / "log"
    yield disp
    disp.stop()


def _bring_up(disp: Any, probe: Any, status: Any, s0: int) -> None:
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run", 60)
    run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps({"element": ELEMENT})},
             "qos"))
    started = status.wait(lambda m: m["event"] == "started" and m["owner"] == "qos", 30, s0)
    assert started is not None
    pedestrian = probe.publisher("/event_monitor/pedestrian", M + "PedestrianReading")
    assert probe.wait_matched("/event_monitor/pedestrian", 30)
    pedestrian({"element_id": ELEMENT["id"], "present": False})
    assert status.wait(lambda m: m["instance"] == started["instance"]
                       and m["marking"] == ["follow_path"], 30, s0)
    disp.instance = started["instance"]


@pytest.mark.ros
def test_a_sensor_data_event_hears_a_best_effort_publisher(crosswalk, probe, inbox):
    status = inbox("/rulelang/status", M + "NetStatus")
    s0 = status.mark()
    pose = probe.publisher("/localization/pose", "geometry_msgs/msg/PoseStamped", SENSOR_DATA)
    assert probe.spin_until(lambda: probe.node.count_subscribers("/localization/pose") > 0, 30)
    near = {"pose": {"position": {"x": 49.0, "y": 1.0, "z": 0.0}}}

    def fired() -> bool:
        pose(near)  # best effort: repeated until the net reacts, as a sensor stream would
        return any(m["instance"] == crosswalk.instance and m["marking"] == ["reduce_speed"]
                   for m in status.items[s0:])

    assert probe.spin_until(fired, 30), status.items[s0:]


@pytest.mark.ros
def test_a_reliable_event_reports_a_best_effort_publisher_as_incompatible_qos(
        crosswalk, probe, inbox):
    dropped = inbox("/rulelang/dropped", M + "Dropped")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    d0 = dropped.mark()
    # /event_monitor/pedestrian is declared without qos: the dispatcher subscribes reliably,
    # which a best-effort publisher cannot serve. DDS never matches them; the node says so.
    probe.publisher("/event_monitor/pedestrian", M + "PedestrianReading", SENSOR_DATA)
    report = dropped.wait(lambda m: m["topic"] == "/event_monitor/pedestrian"
                          and "incompatible QoS" in m["reason"], 30, d0)
    assert report is not None and "reliability" in report["reason"]
    assert "incompatible QoS" in crosswalk.err

    def counted() -> int:
        stats = [json.loads(m["stats_json"]) for m in snapshots.items if m["stats_json"]]
        return int(stats[-1].get("qos_incompatible", 0)) if stats else 0

    assert probe.spin_until(lambda: counted() >= 1, 30), snapshots.items[-1:]


# A sensor that outruns the dispatcher: large best-effort poses (a 60 kB frame id), as fast as
# it can, once the dispatcher's subscription is in the graph.
FLOOD = """
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from geometry_msgs.msg import PoseStamped
rclpy.init()
node = Node("flooding_sensor")
pub = node.create_publisher(PoseStamped, "/localization/pose", qos_profile_sensor_data)
while not node.get_subscriptions_info_by_topic("/localization/pose"):
    rclpy.spin_once(node, timeout_sec=0.1)
time.sleep(1.0)
msg = PoseStamped()
msg.header.frame_id = "x" * 60000
msg.pose.position.x = -1000.0  # far from every element: no net reacts
for _ in range(int(sys.argv[1])):
    pub.publish(msg)
print("flooded", flush=True)
time.sleep(600)
"""


@pytest.mark.ros
def test_messages_dds_lost_in_a_flood_are_counted_and_reported(crosswalk, probe, inbox,
                                                                tmp_path):
    import sys

    from conftest import Proc

    dropped = inbox("/rulelang/dropped", M + "Dropped")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    d0 = dropped.mark()
    flood = Proc("flood", [sys.executable, "-c", FLOOD, "3000"], tmp_path)
    try:
        report = dropped.wait(lambda m: m["topic"] == "/localization/pose"
                              and "DDS lost" in m["reason"], 60, d0)
        assert report is not None, (dropped.items[d0:], flood.err, flood.out)

        def lost() -> int:
            stats = [json.loads(m["stats_json"]) for m in snapshots.items if m["stats_json"]]
            return int(stats[-1].get("dds_lost", 0)) if stats else 0

        assert probe.spin_until(lambda: lost() >= 1, 30), snapshots.items[-1:]
        assert lost() <= 3000
    finally:
        flood.stop()
    assert "DDS lost" in crosswalk.err


# A module of another process that publishes the wrong type on a topic the bundle binds
# (the crosswalk hears /event_monitor/pedestrian as rulelang_msgs/PedestrianReading).
WRONG_TYPE_MODULE = """
import time, rclpy
from rclpy.node import Node
from std_msgs.msg import String
rclpy.init()
node = Node("wrong_type_module")
pub = node.create_publisher(String, "/event_monitor/pedestrian", 10)
while True:
    pub.publish(String(data="pedestrian!"))
    rclpy.spin_once(node, timeout_sec=0.2)
"""


@pytest.mark.ros
def test_a_publisher_of_another_type_on_a_bound_topic_is_reported(crosswalk, probe, inbox,
                                                                  tmp_path):
    import sys

    from conftest import Proc

    from dispatcher.log.mcaplog import Decoder, read_log

    dropped = inbox("/rulelang/dropped", M + "Dropped")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    d0 = dropped.mark()
    module = Proc("wrong_type", [sys.executable, "-c", WRONG_TYPE_MODULE], tmp_path)
    try:
        report = dropped.wait(lambda m: m["topic"] == "/event_monitor/pedestrian"
                              and "incompatible type" in m["reason"], 30, d0)
        assert report is not None, (dropped.items[d0:], module.err)
        assert "/wrong_type_module publishes std_msgs/msg/String" in report["reason"]
        assert "rulelang_msgs/msg/PedestrianReading" in report["reason"]

        def counted() -> int:
            stats = [json.loads(m["stats_json"]) for m in snapshots.items if m["stats_json"]]
            return int(stats[-1].get("type_incompatible", 0)) if stats else 0

        assert probe.spin_until(lambda: counted() >= 1, 30), snapshots.items[-1:]
        # Once per endpoint: the next periodic looks at the graph do not repeat it.
        probe.spin_until(lambda: False, 2.5)
        assert [m["reason"] for m in dropped.items[d0:]
                if "incompatible type" in m["reason"]] == [report["reason"]]
    finally:
        module.stop()
    assert "incompatible type" in crosswalk.err  # the dispatcher's log on stderr
    contents = read_log(crosswalk.log_dir)  # and in its MCAP log
    dec = Decoder(contents.schemas)
    assert any("incompatible type" in dec.decode(r.type, r.data)["reason"]
               for r in contents.on("/rulelang/dropped"))
