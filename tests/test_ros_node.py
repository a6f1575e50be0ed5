"""The dispatcher node: conversions with the real message classes, parameters, sim time,
subscriptions made at load, run/kill/reload requests, snapshots, start-up errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from typing import Any

import pytest
from conftest import BIN, ROOT, dispatcher_argv, ros_child_env, sign, start_dispatcher

from dispatcher.engine import records
from dispatcher.log.mcaplog import Decoder, MsgDefs
from dispatcher.ros import convert

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
ELEMENT = {"kind": "crosswalk", "id": 4, "distance": 20.0,
           "position": {"x": 50.0, "y": 1.0, "z": 0.0}}


# --------------------------------------------------------------------------- conversions

SAMPLES: dict[str, dict[str, Any]] = {
    M + "RegulatoryElement": {"header": {"stamp": {"sec": 3, "nanosec": 7}, "frame_id": "map"},
                              **ELEMENT},
    M + "TrafficLight": {"element_id": 2, "color": "amber", "distance": 12.5},
    M + "LaneInfo": {"clear": True, "free_distance": 80.0},
    M + "PedestrianReading": {"header": {"frame_id": "map"}, "element_id": 4, "present": True},
    M + "MergeReading": {"element_id": 7, "safe": False},
    M + "MonitorRequest": {"monitor": "merge", "enable": True, "element_id": 7,
                           "position": {"x": 1.0, "y": 2.0, "z": 3.0}},
    M + "StopAt": {"element_id": 7, "distance": 29.5, "position": {"x": 100.0, "y": 0.0,
                                                                   "z": 0.0}},
    M + "LaneChange": {"direction": "left", "max_distance": 300.0},
    M + "NetStatus": {"event": "evolved", "instance": 3, "net": "stop", "owner": "selector#2",
                      "parent": 2, "marking": ["stop", "x"], "transition": "stopped",
                      "cause": "message:velocity", "detail": "", "bundle_version": "abc"},
    M + "Snapshot": {"bundle_version": "v", "instances": [{"net": "a", "marking": ["p"]}]},
    "geometry_msgs/msg/PoseStamped": {"pose": {"position": {"x": 1.5},
                                               "orientation": {"w": 1.0}}},
    "std_msgs/msg/Float64": {"data": 9.0},
    "std_msgs/msg/Bool": {"data": True},
    "std_msgs/msg/String": {"data": "autonomous driving"},
    "std_msgs/msg/Empty": {},
}


def contains(small: Any, big: Any) -> bool:
    if isinstance(small, dict):
        return all(k in big and contains(v, big[k]) for k, v in small.items())
    if isinstance(small, list):
        return len(small) == len(big) and all(contains(a, b) for a, b in zip(small, big,
                                                                             strict=True))
    return bool(small == big)


@pytest.mark.parametrize("type_name", sorted(SAMPLES))
def test_a_dict_becomes_a_message_and_back_and_the_log_decoder_reads_it_alike(type_name):
    from rclpy.serialization import serialize_message

    msg = convert.dict_to_msg(type_name, SAMPLES[type_name])
    assert type(msg).__name__ == type_name.rsplit("/", 1)[1]
    back = convert.msg_to_dict(msg)
    assert contains(SAMPLES[type_name], back)
    # What replay sees (pure-Python CDR decoding with the logged schema) equals what the
    # node handed the engine: the determinism of `rulelang replay` rests on this.
    schema = MsgDefs().definition(type_name)
    assert Decoder({type_name: schema}).decode(type_name, serialize_message(msg)) == back


@pytest.mark.parametrize(("type_name", "data", "error"), [
    ("std_msgs/msg/Float64", {"dat": 1.0}, "has no field 'dat'"),
    ("std_msgs/msg/Float64", {"data": "fast"}, "expected a number"),
    ("std_msgs/msg/Bool", {"data": 1}, "expected true/false"),
    ("std_msgs/msg/Int8", {"data": 300}, "out of range"),
    (M + "StopAt", {"position": 3}, "expected a message"),
    (M + "NetStatus", {"marking": "stop"}, "expected a list"),
    ("antigravity/msg/Fly", {}, "not installed"),
    ("std_msgs/msg/NoSuchType", {}, "has no message"),
    ("std_msgs.msg.Float64", {}, "not a ROS 2 message type name"),
])
def test_a_value_that_does_not_fit_is_a_clear_error(type_name, data, error):
    with pytest.raises(convert.ConvertError, match=error):
        convert.dict_to_msg(type_name, data)


def test_any_installed_message_type_is_imported_by_name():
    cls = convert.message_class("rosgraph_msgs/msg/Clock")
    assert cls.__name__ == "Clock"
    assert convert.message_class("builtin_interfaces/msg/Duration").__name__ == "Duration"


def test_run_requests_are_checked_before_they_reach_the_engine():
    order = records.run_order({"net": "stop", "owner": "gui", "priority": 5, "mode": "serial",
                               "args_json": json.dumps({"element": ELEMENT})})
    assert (order.net, order.owner, order.priority, order.mode) == ("stop", "gui", 5, "serial")
    assert order.args == {"element": ELEMENT}
    for bad, why in (({"net": ""}, "without a net"), ({"net": "a", "mode": "x"}, "mode"),
                     ({"net": "a", "args_json": "[1]"}, "JSON object"),
                     ({"net": "a", "args_json": "{"}, "not JSON")):
        with pytest.raises(convert.ConvertError, match=why):
            records.run_order(bad)
    with pytest.raises(convert.ConvertError, match="neither"):
        records.kill_order({"net": "", "instance": 0})


# --------------------------------------------------------------------------- start-up


@pytest.mark.ros
def test_a_dispatcher_with_no_nets_exits_with_a_clear_error(tmp_path):
    out = subprocess.run(dispatcher_argv(tmp_path / "nothing", None), check=False,
                         capture_output=True, text=True, timeout=120,
                         env=ros_child_env())
    assert out.returncode == 2
    assert "cannot load the nets" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.ros
def test_a_log_folder_that_holds_a_log_is_refused_at_start(tmp_path):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "x_0.mcap").write_bytes(b"old")
    out = subprocess.run(dispatcher_argv(NETS, tmp_path / "used"), check=False,
                         capture_output=True, text=True, timeout=120,
                         env=ros_child_env())
    assert out.returncode == 2 and "already holds files" in out.stderr
    assert (tmp_path / "used" / "x_0.mcap").read_bytes() == b"old"


@pytest.mark.ros
def test_parameter_overrides_that_do_not_fit_stop_the_start(tmp_path):
    (tmp_path / "p.yaml").write_text("crosswalk: {slow_speed: fast}\n")
    out = subprocess.run(dispatcher_argv(NETS, None, params=tmp_path / "p.yaml"), check=False,
                         capture_output=True, text=True, timeout=120,
                         env=ros_child_env())
    assert out.returncode == 2 and "slow_speed" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.ros
def test_an_override_outside_a_parameters_declared_range_stops_the_start_naming_it(tmp_path):
    (tmp_path / "p.yaml").write_text("overtaking: {desired_speed: 45.0}\n")  # range 1..40
    out = subprocess.run(dispatcher_argv(NETS, None, params=tmp_path / "p.yaml"), check=False,
                         capture_output=True, text=True, timeout=120,
                         env=ros_child_env())
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "overtaking.desired_speed (set by the deployment): 45.0 is outside its range " \
        "1..40" in out.stderr


@pytest.mark.ros
def test_a_duration_overridden_to_zero_stops_the_start_naming_it(tmp_path):
    (tmp_path / "p.yaml").write_text("stop: {hold_time: 0}\n")
    out = subprocess.run(dispatcher_argv(NETS, None, params=tmp_path / "p.yaml"), check=False,
                         capture_output=True, text=True, timeout=120,
                         env=ros_child_env())
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "timer 'safety' waits 0 s (parameter hold_time = 0.0, set by the deployment as " \
        "stop.hold_time)" in out.stderr


# --------------------------------------------------------------------------- sim time


@pytest.mark.ros
def test_the_nets_timers_run_on_the_node_clock_so_use_sim_time_works(tmp_path, probe, inbox):
    """The crosswalk's confirmation timer (2 s, started as it starts) on /clock."""
    status = inbox("/rulelang/status", M + "NetStatus")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    s0, n0 = status.mark(), snapshots.mark()
    disp = start_dispatcher(tmp_path, NETS, None, use_sim_time=True, start="crosswalk")
    try:
        probe.publish_clock(0.0)
        first = snapshots.wait(lambda m: any(i["net"] == "crosswalk" for i in m["instances"]),
                               60, n0)
        assert first is not None
        assert probe.wait_matched("/clock", 60)

        def marking() -> list[str]:
            snaps = [m for m in snapshots.items[n0:] if m["instances"]]
            return snaps[-1]["instances"][0]["marking"] if snaps else []

        confirm = "watch_for_pedestrians_timeout_confirm"
        # Wall time passes, /clock stays below the 2 s of the confirm timer: nothing fires.
        for t in (0.5, 1.5, 1.99):
            probe.publish_clock(t)
            probe.spin_until(lambda: False, 0.5)
        assert marking() == ["watch_for_pedestrians"]
        assert not any(m["transition"] == confirm for m in status.items[s0:])
        # /clock passes 2 s: the timer expires at once.
        probe.publish_clock(2.01)
        fired = status.wait(lambda m: m["transition"] == confirm and m["net"] == "crosswalk",
                            30, s0)
        assert fired is not None and fired["stamp"]["sec"] == 2
        assert fired["stamp"]["nanosec"] / 1e9 <= 0.01
    finally:
        disp.stop()


# --------------------------------------------------------------------------- requests


@pytest.fixture(scope="module")
def idle_dispatcher(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A dispatcher that starts no net: the tests drive it with run/kill requests."""
    work = tmp_path_factory.mktemp("idle")
    disp = start_dispatcher(work, NETS, work / "log", start="none", snapshot_period=0.5)
    yield disp
    disp.stop()


def subscriptions(probe: Any, disp: Any) -> dict[str, str]:
    return {t: ty for t, ty in probe.node_subscriptions(disp.node_name).items()
            if not t.startswith(("/rulelang/", "/parameter_events", "/clock"))}


@pytest.mark.ros
def test_every_topic_of_the_bundle_is_subscribed_at_load_and_stays_while_nets_come_and_go(
        idle_dispatcher, probe, inbox):
    """Subscriptions are made when the bundle loads, not when a net starts to listen: a
    subscription made later would wait for discovery and lose what is published meanwhile."""
    from dispatcher.deploy.loader import load_bundle

    bundle = load_bundle(NETS)
    want = {b.topic: b.type for p in bundle.programs.values() for b in p.bindings.values()}
    assert "/event_monitor/pedestrian" in want and "/local_nav/velocity" in want
    status = inbox("/rulelang/status", M + "NetStatus")
    requests = inbox("/event_monitor/request", M + "MonitorRequest")
    s0, r0 = status.mark(), requests.mark()
    assert probe.spin_until(lambda: "/rulelang/run" in probe.node_subscriptions(
        idle_dispatcher.node_name), 60)
    # No net runs, yet every topic of the bundle is heard.
    assert probe.spin_until(lambda: subscriptions(probe, idle_dispatcher) == want, 30), \
        subscriptions(probe, idle_dispatcher)
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run")
    # The owner and priority come from the policy entry of the signing key ("test", 3).
    run(sign("/rulelang/run", {"net": "crosswalk", "owner": "someone", "priority": 99,
                               "args_json": json.dumps({"element": ELEMENT})}, "test"))
    started = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk", 30, s0)
    assert started is not None and started["owner"] == "test"
    # Another owner of lower priority may not kill it; its owner may.
    kill = probe.publisher("/rulelang/kill", M + "KillRequest")
    assert probe.wait_matched("/rulelang/kill")
    kill(sign("/rulelang/kill", {"net": "crosswalk"}, "intruder"))
    refused = status.wait(lambda m: m["event"] == "refused", 30, s0)
    assert refused is not None and "may not kill" in refused["detail"]
    kill(sign("/rulelang/kill", {"instance": started["instance"]}, "test"))
    assert status.wait(lambda m: m["event"] == "killed" and
                       m["instance"] == started["instance"], 30, s0)
    # killed from outside, its `finally` still switched the pedestrian monitor off
    assert requests.wait(lambda m: m["monitor"] == "pedestrians" and not m["enable"], 30, r0)
    probe.spin_until(lambda: False, 0.5)
    assert subscriptions(probe, idle_dispatcher) == want


@pytest.mark.ros
def test_a_report_right_after_a_behaviour_starts_is_acted_on_in_its_first_state(
        idle_dispatcher, probe, inbox):
    """Issue 11, point 10: no start delay and nothing lost to discovery. The module's
    publisher is matched before any net runs (the dispatcher subscribed at load); a pedestrian
    reported the moment the crosswalk has started stops the car from its very first state."""
    status = inbox("/rulelang/status", M + "NetStatus")
    stops = inbox("/local_nav/stop_at", M + "StopAt")
    s0, c0 = status.mark(), stops.mark()
    pedestrian = probe.publisher("/event_monitor/pedestrian", M + "PedestrianReading")
    assert probe.wait_matched("/event_monitor/pedestrian", 30)  # no net runs yet
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run")
    run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps({"element": ELEMENT})},
             "early"))
    started = status.wait(lambda m: m["event"] == "started" and m["owner"] == "early", 30, s0)
    assert started is not None and started["marking"] == ["watch_for_pedestrians"]
    pedestrian({"element_id": ELEMENT["id"], "present": True})  # at once: no wait for anything
    fired = status.wait(lambda m: m["instance"] == started["instance"]
                        and m["transition"] == "watch_for_pedestrians_pedestrian", 30, s0)
    assert fired is not None and fired["marking"] == ["stop"]
    stop = stops.wait(lambda m: m["element_id"] == ELEMENT["id"], 30, c0)
    assert stop is not None
    probe.publisher("/rulelang/kill", M + "KillRequest")(
        sign("/rulelang/kill", {"net": "crosswalk"}, "early"))
    assert status.wait(lambda m: m["event"] == "killed" and m["owner"] == "early", 30, s0)


@pytest.mark.ros
def test_a_late_joiner_gets_the_snapshot_of_the_running_nets(idle_dispatcher, probe, inbox):
    status = inbox("/rulelang/status", M + "NetStatus")
    s0 = status.mark()
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run")
    run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps({"element": ELEMENT})},
             "late"))
    started = status.wait(lambda m: m["event"] == "started" and m["owner"] == "late", 30, s0)
    assert started is not None
    # A monitor that joins now (a new latched subscription) still learns what runs.
    late: list[dict[str, Any]] = []
    probe.subscribe("/rulelang/snapshot", M + "Snapshot", late.append, latched=True)
    assert probe.spin_until(lambda: any(
        i["instance"] == started["instance"] and i["marking"] == ["watch_for_pedestrians"]
        for m in late for i in m["instances"]), 30), late[-1:] if late else "no snapshot"
    assert late[-1]["bundle_version"] == started["bundle_version"]
    probe.publisher("/rulelang/kill", M + "KillRequest")(
        sign("/rulelang/kill", {"net": "crosswalk"}, "late"))
    assert status.wait(lambda m: m["event"] == "killed" and m["owner"] == "late", 30, s0)


@pytest.mark.ros
def test_a_reload_of_a_missing_bundle_is_refused_and_the_bundle_stays(idle_dispatcher, probe,
                                                                      inbox, tmp_path):
    results = inbox("/rulelang/reload_result", M + "ReloadResult")
    r0 = results.mark()
    reload = probe.publisher("/rulelang/reload", M + "ReloadRequest")
    assert probe.wait_matched("/rulelang/reload")
    reload(sign("/rulelang/reload", {"path": str(tmp_path / "gone"), "request_id": "t1"}))
    answer = results.wait(lambda m: m["request_id"] == "t1", 30, r0)
    assert answer is not None and not answer["accepted"]
    assert answer["bundle_version"] == answer["previous_version"]
    assert any("bundle.json" in e and "gone" in e for e in answer["errors"]), answer
    assert "reload" in idle_dispatcher.err and "refused" in idle_dispatcher.err
    # The same bundle again is accepted (the version stays: same content).
    reload(sign("/rulelang/reload", {"path": "", "request_id": "t2"}))
    again = results.wait(lambda m: m["request_id"] == "t2", 30, r0)
    assert again is not None and again["accepted"]
    assert again["bundle_version"] == answer["bundle_version"]


@pytest.mark.ros
def test_sigint_closes_the_log_cleanly(tmp_path):
    disp = start_dispatcher(tmp_path, NETS, tmp_path / "log")
    assert disp.stop() == 0
    from dispatcher.log.mcaplog import read_log

    log = read_log(tmp_path / "log")
    assert not log.truncated
    assert {"/rulelang/config", "/rulelang/run", "/rulelang/status"} <= {r.topic for r in
                                                                        log.records}


@pytest.mark.ros
def test_the_console_scripts_find_the_message_package_without_any_ros_environment(tmp_path):
    """Outside make, nothing sourced: the venv's .pth hook (dispatcher/ros/env.py) suffices."""
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"]}
    code = ("import rclpy; from rulelang_msgs.msg import NetStatus; rclpy.init(); "
            "n = rclpy.create_node('envcheck'); n.create_publisher(NetStatus, '/x', 1); "
            "print('ok')")
    out = subprocess.run([str(BIN / "python"), "-c", code], check=False, capture_output=True,
                         text=True, timeout=120, env=env, cwd=tmp_path)
    assert out.stdout.strip() == "ok", out.stderr
    # The dispatcher itself: it creates its rulelang_msgs publishers, so it gets going only if
    # the typesupport libraries were found.
    proc = subprocess.Popen(dispatcher_argv(NETS, None), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "running bundle" in line, proc.stderr.read() if proc.stderr else ""
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0


@pytest.mark.ros
def test_the_snapshot_carries_the_engines_counters_of_what_it_heard(
        idle_dispatcher, probe, inbox):
    """Messages are counted where a monitor can see them: a flood on a topic the running
    net hears is in the engine's counters that every snapshot carries."""
    status = inbox("/rulelang/status", M + "NetStatus")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    s0 = status.mark()
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run")
    run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps({"element": ELEMENT})},
             "count"))
    started = status.wait(lambda m: m["event"] == "started" and m["owner"] == "count", 30, s0)
    assert started is not None

    def heard() -> int:
        snaps = [json.loads(m["stats_json"]) for m in snapshots.items if m["stats_json"]]
        return snaps[-1].get("messages", 0) if snaps else -1

    assert probe.spin_until(lambda: heard() >= 0, 30)
    before = heard()
    # A reliable topic of the net (the pose is sensor data: best effort, keep-last 5, so a
    # burst of 50 may lose messages by design), with an element the net is not waiting for.
    passed = probe.publisher("/map_manager/element_passed", M + "RegulatoryElement")
    assert probe.spin_until(lambda: probe.subscriber_count("/map_manager/element_passed") > 0,
                            30)
    other = {**ELEMENT, "id": 999}
    for _ in range(50):
        passed(other)
    assert probe.spin_until(lambda: heard() >= before + 50, 30), (before, heard())
    probe.publisher("/rulelang/kill", M + "KillRequest")(
        sign("/rulelang/kill", {"net": "crosswalk"}, "count"))
    assert status.wait(lambda m: m["event"] == "killed" and m["owner"] == "count", 30, s0)


@pytest.mark.ros
def test_a_stop_sign_at_minus_infinity_is_dropped_and_reported_not_sent_to_the_car(
        idle_dispatcher, probe, inbox):
    """Issue 11: `distance = -inf` started the stop behaviour and went to the car as the stop
    distance. Over DDS it is refused, reported on /rulelang/dropped and counted."""
    status = inbox("/rulelang/status", M + "NetStatus")
    dropped = inbox("/rulelang/dropped", M + "Dropped")
    stops = inbox("/local_nav/stop_at", M + "StopAt")
    s0, d0, c0 = status.mark(), dropped.mark(), stops.mark()
    run = probe.publisher("/rulelang/run", M + "RunRequest")
    assert probe.wait_matched("/rulelang/run")
    # The selector is protected: only the policy's `admin` may run it remotely.
    run(sign("/rulelang/run", {"net": "selector"}, "admin"))
    started = status.wait(lambda m: m["event"] == "started" and m["owner"] == "admin", 30, s0)
    assert started is not None
    assert status.wait(lambda m: m["instance"] == started["instance"]
                       and m["marking"] == ["select"], 30, s0)
    element = probe.publisher("/map_manager/next_element", M + "RegulatoryElement")
    assert probe.spin_until(lambda: probe.subscriber_count("/map_manager/next_element") > 0, 30)
    element({"kind": "stop", "id": 7, "distance": float("-inf"),
             "position": {"x": 100.0, "y": 0.0, "z": 0.0}})
    drop = dropped.wait(lambda m: m["topic"] == "/map_manager/next_element", 30, d0)
    assert drop is not None and drop["reason"] == "distance is -inf, not a finite number"
    # The sound report after it does start the stop behaviour: the bad one decided nothing.
    element({"kind": "stop", "id": 7, "distance": 20.0,
             "position": {"x": 100.0, "y": 0.0, "z": 0.0}})
    stop = stops.wait(lambda m: True, 30, c0)
    assert stop is not None and stop["distance"] == 20.0
    assert [m["distance"] for m in stops.items[c0:]] == [20.0]
    assert "dropped (/map_manager/next_element)" in idle_dispatcher.err
    probe.publisher("/rulelang/kill", M + "KillRequest")(
        sign("/rulelang/kill", {"net": "selector"}, "admin"))
    assert status.wait(lambda m: m["event"] == "killed" and m["owner"] == "admin", 30, s0)


def test_a_signal_during_a_step_lets_the_step_finish_and_then_stops_the_node() -> None:
    """SIGINT arriving while a callback drains its queued log writes (a state's entry command
    went out, its log record is queued): every queued write still happens, and the spin loop
    stops afterwards. A handler that raised would lose the rest of the queue: the log would
    lack a command the car got, and its replay would differ."""
    from dispatcher.ros.process import StopRequest

    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    stop = StopRequest()
    written: list[str] = []
    try:
        stop.install()
        queued = [lambda: written.append("status"),
                  lambda: os.kill(os.getpid(), signal.SIGINT),  # the test's stop(), now
                  lambda: written.append("stop_at"), lambda: written.append("snapshot")]
        for q in queued:
            q()
        assert written == ["status", "stop_at", "snapshot"]
        assert stop.requested and stop.signal == signal.SIGINT
    finally:
        signal.signal(signal.SIGINT, before[0])
        signal.signal(signal.SIGTERM, before[1])
