"""The closed loop over ROS 2: the SUMO bridge node against the real rulelang-dispatcher on sim
time takes the in-process loop's decisions, and stops the ego when the dispatcher dies."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from conftest import BIN, ROOT, Proc, tracked, wait_for

pytestmark = pytest.mark.ros

pytest.importorskip("libsumo", reason="needs the sim extra (make setup installs it)")

from dispatcher.car.sumo_run import RosDrive
from dispatcher.log.replay import logged_decisions, replay
from dispatcher.sim.sumo.loop import STEP, run
from dispatcher.sim.sumo.world import load_world
from rulecore.netmodel import Qos

NETS = ROOT / "generated_nets"


@pytest.fixture(scope="module")
def ros_drive(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosDrive]:
    """The shipped nets deployed as a signed bundle; runs on this session's domain."""
    with RosDrive(NETS, tmp_path_factory.mktemp("drive") / "car",
                  domain=int(os.environ["ROS_DOMAIN_ID"]), launch=tracked) as drive:
        yield drive


def test_over_ros_the_stop_world_takes_the_same_decisions_as_in_process(
        ros_drive: RosDrive, tmp_path: Path) -> None:
    world = ROOT / "worlds" / "stop" / "world.yaml"
    local = run(load_world(world), "executive", 2, nets=NETS, log_dir=tmp_path / "local",
                samples=False)
    row = ros_drive.run(world, 2, tmp_path / "ros", log=tmp_path / "ros-log", samples=False)
    assert "error" not in row, row.get("error")
    here = logged_decisions(tmp_path / "local", STEP)
    there = logged_decisions(tmp_path / "ros-log", STEP)
    # The stop sign's behaviour ran: started, stopped at the line, went on.
    assert any(s[1] == "started" and s[2] == "stop" for s in here.status)
    assert any(c[1] == "/local_nav/stop_at" for c in here.commands)
    assert there.status == here.status
    assert there.commands == here.commands
    # Measured on the road: the same outcome, and no violation over ROS.
    assert row["arrived"] and local.arrived
    assert row["travel_time"] == local.travel_time
    assert row["violations"] == [] and row["late_barriers"] == 0
    assert row["log"] == str(tmp_path / "ros-log")
    assert replay(tmp_path / "ros-log").same  # the dispatcher's own log is the run's


def test_the_bridge_brings_the_ego_to_a_controlled_stop_when_the_dispatcher_is_killed(
        ros_drive: RosDrive, tmp_path: Path, probe: Any, inbox: Any) -> None:
    speeds: list[float] = []
    probe.subscribe("/local_nav/velocity", "std_msgs/msg/Float64",
                    lambda m: speeds.append(float(m["data"])), qos=Qos("sensor_data"))
    stops = inbox("/local_nav/safe_stop", "std_msgs/msg/String")
    since = stops.mark()
    name = f"rulelang_dispatcher_hb_{os.getpid()}"
    dispatcher = ros_drive.start_dispatcher(None, tmp_path, name)
    bridge, report = ros_drive.start_bridge(ROOT / "worlds" / "plain_road" / "world.yaml", 1,
                                            tmp_path, name, None, samples=False)
    try:
        assert probe.spin_until(lambda: bool(speeds) and speeds[-1] > 6.0, 60), \
            f"the ego never drove:\n{bridge.err[-2000:]}"
        dispatcher.popen.kill()  # SIGKILL: no safe command, no goodbye
        dispatcher.popen.wait()
        killed_at = len(speeds)
        stop = stops.wait(lambda m: "heartbeat" in m["data"], timeout=20, since=since)
        assert stop is not None, f"no controlled stop:\n{bridge.err[-2000:]}"
        assert probe.spin_until(lambda: speeds[-1] == 0.0, 30), "the ego did not stop"
        stopped_at = len(speeds)
        probe.spin_until(lambda: False, 1.5)  # and it stays stopped
        assert bridge.alive()
        after = speeds[killed_at:]
        assert max(after) > 1.0  # it was moving when the dispatcher died ...
        assert all(v == 0.0 for v in speeds[stopped_at:])  # ... and is stopped now
        # Controlled: at most the comfortable deceleration (2.5 m/s^2) per 0.1 s step.
        drops = [a - b for a, b in itertools.pairwise(after)]
        assert max(drops) <= 0.26, max(drops)
    finally:
        bridge.stop()
        dispatcher.stop()
    assert wait_for(report.is_file, 10)
    assert "heartbeat" in report.read_text()


def test_rulelang_drive_ros_reports_the_run_with_its_figure_and_the_dispatchers_log(
        tmp_path: Path) -> None:
    from conftest import BIN, ros_child_env

    out = tmp_path / "drive"
    proc = subprocess.run(
        [str(BIN / "rulelang"), "drive", str(NETS), str(ROOT / "worlds" / "traffic_light"),
         "--ros", "-o", str(out)], env=ros_child_env(), capture_output=True, text=True,
        timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "PASSED" in proc.stdout
    report = json.loads((out / "report.json").read_text())
    modes = sorted(r["mode"] for r in report["runs"])
    assert modes == ["executive", "no_executive", "sumo"]
    ex = next(r for r in report["runs"] if r["mode"] == "executive")
    assert ex["arrived"] and ex["violations"] == [] and ex["safe_stops"] == []
    # The baseline without the executive runs the red light, measured the same way.
    nx = next(r for r in report["runs"] if r["mode"] == "no_executive")
    assert any(v["kind"] == "red_light" for v in nx["violations"])
    assert Path(ex["figure"]).is_file()
    # The run's log is the dispatcher's own (its config names the node), and it replays.
    config = (out / "ros").glob("*/dispatcher.out")
    assert any("running bundle" in p.read_text() for p in config)
    result = replay(ex["log"])
    assert result.same and result.recorded_commands



def test_sigint_ends_a_waiting_bridge_with_130_and_its_report_not_a_traceback(tmp_path, probe):
    """The bridge's signal handler only sets a flag (tests/test_layers.py: no handler
    raises); the bridge looks at it while it waits and between steps, so one waiting for a
    dispatcher that never comes still ends at the signal, exit 130, with its report."""
    report = tmp_path / "run.json"
    clock = "/sigint_bridge/clock"  # its /clock, where nobody else publishes
    bridge = Proc("bridge", [str(BIN / "rulelang-sumo-bridge"), str(ROOT / "worlds" / "town"),
                             "--nets", str(NETS), "--wait", "120", "--report", str(report),
                             "--dispatcher", "/nobody_here", "--ros-args", "-r",
                             f"/clock:={clock}"], tmp_path)
    try:
        # Publishing its clock: it waits for the dispatcher (its stop request is installed).
        assert probe.spin_until(lambda: probe.node.count_publishers(clock) > 0, 60), bridge.err
    finally:
        code = bridge.stop(timeout=30)
    assert code == 130, bridge.err
    assert "Traceback" not in bridge.err
    assert json.loads(report.read_text())["error"] == "the run did not finish"
