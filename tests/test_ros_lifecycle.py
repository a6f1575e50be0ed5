"""The dispatcher as ROS tools see it: parameters with descriptors over the parameter
services, `start` a string array, the managed (lifecycle) node driven through every
transition, the safe command on deactivation, /diagnostics."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Proc, dispatcher_argv, wait_for

from dispatcher.log.mcaplog import read_log
from dispatcher.log.replay import replay
from dispatcher.ros import params as ros_params

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
STRING_ARRAY, STRING = 9, 4  # rcl_interfaces/msg/ParameterType
_count = iter(range(1, 1000))


def launch(workdir: Path, *extra: str, managed: bool = False, log: Path | None = None,
           **params: Any) -> tuple[Proc, str]:
    """A dispatcher in a namespace of its own: (process, fully qualified node name)."""
    ns = f"/lc{next(_count)}"
    argv = dispatcher_argv(NETS, log, insecure_dev_mode=True, **params)
    if managed:
        argv.insert(1, "--managed")
    proc = Proc(ns.strip("/"), [*argv, "-r", f"__ns:={ns}", *extra], workdir)
    ready = "unconfigured" if managed else "running bundle"
    if not wait_for(lambda: ready in proc.out or not proc.alive(), 60):
        proc.stop()
        raise AssertionError(proc.err)
    return proc, f"{ns}/rulelang_dispatcher"


def lifecycle(probe: Any, node: str, label: str) -> bool:
    answer = probe.call(f"{node}/change_state", "lifecycle_msgs/srv/ChangeState",
                        {"transition": {"label": label}}, 30)
    return bool(answer and answer["success"])


def state(probe: Any, node: str) -> str:
    answer = probe.call(f"{node}/get_state", "lifecycle_msgs/srv/GetState", {}, 30,
                        idempotent=True)
    return answer["current_state"]["label"] if answer else "?"


@pytest.mark.ros
def test_parameters_are_listed_and_described_over_the_parameter_services(tmp_path, probe):
    proc, node = launch(tmp_path)
    try:
        listed = probe.call(f"{node}/list_parameters", "rcl_interfaces/srv/ListParameters",
                            {}, 30, idempotent=True)
        assert listed is not None
        assert {s.name for s in ros_params.SPECS} <= set(listed["result"]["names"])
        described = probe.call(f"{node}/describe_parameters",
                               "rcl_interfaces/srv/DescribeParameters",
                               {"names": ["start", "nets", "snapshot_period"]}, 30,
                               idempotent=True)
        assert described is not None
        start, nets, period = described["descriptors"]
        assert start["type"] == STRING_ARRAY and start["read_only"]
        assert nets["type"] == STRING and nets["read_only"] and "bundle" in nets["description"]
        assert period["floating_point_range"][0]["from_value"] == 0.1
        got = probe.call(f"{node}/get_parameters", "rcl_interfaces/srv/GetParameters",
                         {"names": ["start"]}, 30, idempotent=True)
        assert got is not None
        assert got["values"][0]["string_array_value"] == ["start"]  # the bundle's start list
        # Read-only means read-only: a set is refused with a reason.
        refused = probe.call(f"{node}/set_parameters", "rcl_interfaces/srv/SetParameters",
                             {"parameters": [{"name": "nets", "value": {
                                 "type": STRING, "string_value": "/elsewhere"}}]}, 30)
        assert refused is not None and not refused["results"][0]["successful"]
    finally:
        proc.stop()


@pytest.mark.ros
def test_start_is_a_string_array_and_an_empty_one_starts_nothing(tmp_path, probe, inbox):
    snapshots = inbox("/lc_empty/rulelang/snapshot", M + "Snapshot")
    argv = [*dispatcher_argv(NETS, None, insecure_dev_mode=True), "-p", "start:=[]",
            "-r", "__ns:=/lc_empty"]
    proc = Proc("empty", argv, tmp_path)
    try:
        assert wait_for(lambda: "running bundle" in proc.out or not proc.alive(), 60), proc.err
        assert "started none" in proc.err
        assert snapshots.wait(lambda m: True, 30) is not None
        assert all(not m["instances"] for m in snapshots.items)
    finally:
        proc.stop()
    legacy = Proc("legacy", [*dispatcher_argv(NETS, None, start="none", insecure_dev_mode=True),
                             "-r", "__ns:=/lc_legacy"], tmp_path)
    try:
        assert wait_for(lambda: "running bundle" in legacy.out or not legacy.alive(), 60)
        assert "started none" in legacy.err and "string array" in legacy.err
    finally:
        legacy.stop()


@pytest.mark.ros
def test_the_managed_node_goes_through_its_lifecycle_and_stops_the_car_on_deactivate(
        tmp_path, probe, inbox):
    proc, node = launch(tmp_path, managed=True, log=tmp_path / "log")
    ns = node.rsplit("/", 1)[0]
    status = inbox(f"{ns}/rulelang/status", M + "NetStatus")
    diagnostics = inbox("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
    stops = inbox(f"{ns}/local_nav/emergency_stop", "std_msgs/msg/Empty")  # relative in car.rl
    e0 = stops.mark()
    try:
        assert state(probe, node) == "unconfigured"
        assert not (tmp_path / "log").exists()  # the log opens at configure
        assert lifecycle(probe, node, "configure")
        assert state(probe, node) == "inactive"
        assert (tmp_path / "log").is_dir()

        def mine(m: dict[str, Any], level: int | None = None) -> bool:
            return any(s["name"] == f"{node.lstrip('/')}: executive"
                       and (level is None or s["level"] == level) for s in m["status"])

        inactive = diagnostics.wait(lambda m: mine(m, 1), 30)
        assert inactive is not None, "no WARN diagnostics while inactive"
        assert not status.items  # nothing runs before activate
        assert lifecycle(probe, node, "activate")
        started = status.wait(lambda m: m["event"] == "started" and m["net"] == "start", 30)
        assert started is not None
        active = diagnostics.wait(lambda m: mine(m, 0) and any(
            v["key"] == "running_nets" and "start" in v["value"]
            for s in m["status"] for v in s["values"]), 30)
        assert active is not None
        values = {v["key"]: v["value"] for v in active["status"][0]["values"]}
        assert values["bundle_version"] == started["bundle_version"]
        assert values["log_health"] == "ok"

        assert lifecycle(probe, node, "deactivate")
        assert status.wait(lambda m: m["event"] == "killed" and m["net"] == "start", 30)
        assert stops.wait(lambda m: True, 30, e0) is not None, "no safe command"
        assert state(probe, node) == "inactive"
        assert lifecycle(probe, node, "cleanup")
        assert state(probe, node) == "unconfigured"
        log = read_log(tmp_path / "log")  # closed by cleanup: a finished log
        assert not log.truncated
        topics = [r.topic for r in log.records]
        assert "/rulelang/lifecycle" in topics and "/local_nav/emergency_stop" in topics
        # The deactivation is in the log as the node did it: a replay takes the same decisions.
        assert replay(tmp_path / "log").same
        # Configure again (a new log folder is needed: the old one holds a log).
        assert lifecycle(probe, node, "shutdown")
        assert state(probe, node) == "finalized"
    finally:
        proc.stop()


@pytest.mark.ros
def test_a_configure_that_fails_leaves_the_node_unconfigured_with_the_reason(tmp_path, probe):
    argv = [*dispatcher_argv(tmp_path / "missing", None, insecure_dev_mode=True)]
    argv.insert(1, "--managed")
    proc = Proc("bad", [*argv, "-r", "__ns:=/lc_bad"], tmp_path)
    node = "/lc_bad/rulelang_dispatcher"
    try:
        assert wait_for(lambda: "unconfigured" in proc.out or not proc.alive(), 60), proc.err
        assert not lifecycle(probe, node, "configure")
        assert state(probe, node) == "unconfigured"
        assert wait_for(lambda: "configure failed" in proc.err, 10), proc.err
        assert "Traceback" not in proc.err
    finally:
        proc.stop()


@pytest.mark.ros
def test_sigint_of_a_running_plain_dispatcher_sends_the_safe_command(tmp_path, inbox):
    proc, node = launch(tmp_path, log=tmp_path / "log")
    topic = node.rsplit("/", 1)[0] + "/local_nav/emergency_stop"
    stops = inbox(topic, "std_msgs/msg/Empty")
    e0 = stops.mark()
    # The probe hears the dispatcher's publisher before the signal (DDS discovery).
    assert stops.probe.spin_until(lambda: stops.probe.publisher_count(topic) > 0, 30)
    assert proc.stop() == 0
    assert stops.wait(lambda m: True, 10, e0) is not None
    log = read_log(tmp_path / "log")
    assert not log.truncated and "/local_nav/emergency_stop" in {r.topic for r in log.records}
