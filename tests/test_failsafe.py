"""Fail-safe: the heartbeat contract (a killed dispatcher is a stopped car), crash resume and
the declared safe state, the log after a crash; real processes over DDS on loopback."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, Proc, security, sign, simcar_argv, start_dispatcher, wait_for

from dispatcher.engine.heartbeat import HEARTBEAT_TIMEOUT, SAFE_STATE, HeartbeatWatch

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"


def test_the_watch_stops_once_after_the_timeout_and_only_motion_with_a_heartbeat_ends_it():
    w = HeartbeatWatch(timeout=0.5)
    assert not w.check(100.0), "not armed before the first heartbeat"
    w.beat(0.0)
    assert not w.check(0.4)
    assert w.check(0.51) and w.stopped
    assert not w.check(0.9), "the stop begins once"
    w.motion_commanded()  # the heartbeat is still old: nothing changes...
    w.beat(1.0)
    w.motion_commanded()  # ...now it is back and motion is commanded: driving again
    assert not w.stopped
    w.beat(1.1, SAFE_STATE)
    assert w.stopped and w.stops == 2


@pytest.mark.ros
def test_a_sigkilled_dispatcher_is_a_stopped_car(tmp_path: Path) -> None:
    """The simulated local navigator watches the heartbeat; the dispatcher is SIGKILLed; the
    car makes its controlled stop within the contract's timeout (plus DDS and polling)."""
    scenario = tmp_path / "nav.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": "nav", "until": 120,
        "steps": [{"at": 0.0, "topic": "/user_gui/go_to_point",  # the start net listens
                   "data": {"pose": {"position": {"x": 300.0}}}},
                  {"at": 0.1, "every": 0.5, "until": 120.0, "topic": "/local_nav/velocity",
                   "data": {"data": 3.0}}]}))
    disp = start_dispatcher(tmp_path, NETS, tmp_path / "log")
    car = Proc("simcar", simcar_argv(scenario, "--clock", "wall", "--wait", "120",
                                     "--report", str(tmp_path / "car.json")), tmp_path)
    try:
        assert wait_for(lambda: "playing" in car.out or not car.alive(), 120), car.err
        # Alive and beating: no stop for a while.
        assert not wait_for(lambda: "controlled stop" in car.err, 2.0), car.err
        disp.kill9()
        assert wait_for(lambda: "controlled stop" in car.err, HEARTBEAT_TIMEOUT + 5.0), car.err
        assert "no dispatcher heartbeat" in car.err
    finally:
        disp.stop()
        car.stop()
    report = json.loads((tmp_path / "car.json").read_text())
    assert len(report["safe_stops"]) == 1
    # The killed dispatcher's log: cut, and `rulelang log repair` makes it one that mcap's
    # indexed reader and rosbags open, holding every record the cut left.
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    from dispatcher.log.mcaplog import read_log, repair

    cut = read_log(tmp_path / "log")
    assert cut.truncated and cut.records
    repair(tmp_path / "log", tmp_path / "fixed")
    (fixed,) = (tmp_path / "fixed").glob("*.mcap")
    with open(fixed, "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(cut.records)
    with Reader(tmp_path / "fixed") as rb:
        assert sum(1 for _ in rb.messages()) == len(cut.records)


@pytest.mark.ros
def test_a_closed_log_is_indexed_with_the_qos_and_type_hashes_the_wire_has(tmp_path, probe):
    """At a clean close the log is a chunked, indexed MCAP with its summary; metadata.yaml
    records each topic's QoS (the latched snapshot as transient-local) and the RIHS01 type
    hash that DDS reports for the dispatcher's own publisher."""
    from mcap.reader import make_reader

    disp = start_dispatcher(tmp_path, NETS, tmp_path / "log")
    try:
        def own_publishers() -> list[Any]:
            # DDS may announce the endpoint before the node's name (_NODE_NAME_UNKNOWN_).
            return [i for i in probe.node.get_publishers_info_by_topic("/rulelang/status")
                    if i.node_name == disp.node_name]

        assert probe.spin_until(lambda: bool(own_publishers()), 60)
        wire = {str(i.topic_type_hash) for i in own_publishers()}
        # A metadata.yaml of the running node (it is rewritten every snapshot period).
        assert (tmp_path / "log" / "metadata.yaml").is_file()
    finally:
        assert disp.stop() == 0
    (mcap_file,) = (tmp_path / "log").glob("*.mcap")
    with open(mcap_file, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes and summary.statistics is not None
    meta = yaml.safe_load((tmp_path / "log" / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
              for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
    snap = yaml.safe_load(topics["/rulelang/snapshot"]["offered_qos_profiles"])[0]
    assert (snap["durability"], snap["reliability"], snap["depth"]) == (1, 1, 1)
    status = yaml.safe_load(topics["/rulelang/status"]["offered_qos_profiles"])[0]
    assert status["durability"] == 2
    assert {str(h) for h in wire} == {topics["/rulelang/status"]["type_description_hash"]}
    assert all(t["type_description_hash"].startswith("RIHS01_") for t in topics.values())


# --------------------------------------------------------------------------- crash resume


@pytest.mark.ros
def test_a_sigkilled_dispatcher_resumes_to_the_same_marking_with_its_timers_at_the_recorded_times(
        tmp_path: Path, probe: Any, inbox: Any) -> None:
    """The crosswalk waits for its monitors (a 6 s confirmation timer); the dispatcher is
    SIGKILLed; a new one beside the old log rebuilds the same instance in the same marking,
    says so, and the timer fires at the deadline the dead one armed, not 6 s after the resume."""
    status = inbox("/rulelang/status", M + "NetStatus")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    s0 = status.mark()
    params = tmp_path / "params.yaml"
    params.write_text("crosswalk: {confirm_timeout: 6.0}\n")
    logs = tmp_path / "logs"
    # No periodic refresh of its metadata.yaml (snapshot_period): it is stale at the kill.
    first = start_dispatcher(tmp_path, NETS, logs / "a", name="first", start="none",
                             params=params, snapshot_period=600.0)
    try:
        run = probe.publisher("/rulelang/run", M + "RunRequest")
        # This dispatcher's own subscription, not a match left from an earlier test's one.
        assert probe.spin_until(lambda: "/rulelang/run" in probe.node_subscriptions(
            first.node_name), 60)
        assert probe.wait_matched("/rulelang/run", 60)
        probe.spin_until(lambda: False, 0.5)
        run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps(
            {"element": {"kind": "crosswalk", "id": 4, "distance": 20.0,
                         "position": {"x": 50.0, "y": 1.0, "z": 0.0}}})}))
        watching = status.wait(lambda m: m["net"] == "crosswalk"
                               and m["marking"] == ["watch_for_pedestrians"], 30, s0)
        assert watching is not None, first.err
        armed = watching["stamp"]["sec"] + watching["stamp"]["nanosec"] / 1e9
        # Inputs that change no state (another element passed): logged, and (unless a drop
        # or a status comes after them, which in a shared session it may) no snapshot
        # refreshes the metadata after them.
        passed = probe.publisher("/map_manager/element_passed", M + "RegulatoryElement")
        assert probe.wait_matched("/map_manager/element_passed", 30)
        for _ in range(3):
            passed({"kind": "stop", "id": 999, "distance": 0.0})
        probe.spin_until(lambda: False, 1.0)
    finally:
        first.kill9()
    s1, n1 = status.mark(), snapshots.mark()
    second = start_dispatcher(tmp_path, NETS, logs / "b", name="second", start="none",
                              params=params)
    try:
        # The latched snapshot (a status sent before we matched may not reach us).
        snap = snapshots.wait(lambda m: json.loads(m["stats_json"] or "{}").get(
            "resumed_instances") == 1, 30, n1)
        assert snap is not None, second.err
        assert [(i["net"], i["instance"], i["marking"]) for i in snap["instances"]] == [
            ("crosswalk", watching["instance"], ["watch_for_pedestrians"])]
        assert "resumed after a crash" in second.err
        fired = status.wait(lambda m: m["net"] == "crosswalk" and m["event"] == "evolved"
                            and m["cause"].startswith("timeout"), 30, s1)
        assert fired is not None, second.err
        at = fired["stamp"]["sec"] + fired["stamp"]["nanosec"] / 1e9
        assert abs(at - (armed + 6.0)) < 0.5, (at - armed)
        assert fired["instance"] == watching["instance"]
    finally:
        assert second.stop() == 0
    # The new log says it resumed, and replaying it (it continues the old one) decides alike.
    from dispatcher.log.protocol import read_dispatcher_log
    from dispatcher.log.replay import replay

    new_log = read_dispatcher_log(logs / "b")
    config = new_log.configs[0].raw
    assert config["resumed_from"] == str((logs / "a").resolve())
    assert config["resume"]["outcome"] == "resumed"
    (timer,) = config["resume"]["instances"][0]["timers"].values()
    assert abs(timer - (armed + 6.0)) < 0.05, "the timer is the one the dead dispatcher armed"
    told = [e.data for e in new_log.entries(only=("/rulelang/status",))
            if e.data and e.data["event"] == "resumed"]
    assert [(d["net"], d["instance"]) for d in told] == [("crosswalk", watching["instance"])]
    again = replay(logs / "b")
    assert again.same, again.mismatches
    # The dead dispatcher's metadata.yaml is current: the second one rewrote it from the MCAP.
    assert _metadata_counts(logs / "a") == _mcap_counts(logs / "a")


def _metadata_counts(bag: Path) -> dict[str, int]:
    import yaml

    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"] if t["message_count"]}
    assert info["message_count"] == sum(counts.values())
    return counts


def _mcap_counts(bag: Path) -> dict[str, int]:
    from collections import Counter

    from dispatcher.log.mcaplog import read_log

    return dict(Counter(r.topic for r in read_log(bag).records))


@pytest.mark.ros
def test_a_crash_log_of_another_bundle_is_a_declared_safe_state_not_a_fresh_start(
        tmp_path: Path, probe: Any, inbox: Any) -> None:
    from dispatcher.deploy.bundle import deploy
    from dispatcher.deploy.signing import load_private

    status = inbox("/rulelang/status", M + "NetStatus")
    beats = inbox("/rulelang/heartbeat", "std_msgs/msg/Header")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    logs = tmp_path / "logs"
    first = start_dispatcher(tmp_path, NETS, logs / "a", name="first")
    first.kill9()
    sec = security()
    (tmp_path / "p.yaml").write_text("crosswalk: {slow_speed: 2.0}\n")
    other = sec.bundles / f"other-{tmp_path.name}"
    deploy(NETS, other, params_file=tmp_path / "p.yaml",
           key=load_private(sec.bundle_key_file))
    s0, b0, n0 = status.mark(), beats.mark(), snapshots.mark()
    t_second = time.time_ns()  # the killed one's late statuses do not count
    second = start_dispatcher(tmp_path, other, logs / "b", name="second")
    try:
        assert beats.wait(lambda m: m["frame_id"] == "safe_state", 30, b0), second.err
        assert snapshots.wait(lambda m: json.loads(m["stats_json"] or "{}").get(
            "safe_state") == 1 and not m["instances"], 30, n0), second.err
        assert "SAFE STATE" in second.err and "bundle" in second.err
        probe.spin_until(lambda: False, 1.0)
        assert not [m for m in status.items[s0:] if m["event"] == "started"
                    and m["stamp"]["sec"] * 10**9 + m["stamp"]["nanosec"] >= t_second], \
            "started fresh"
        # The operator ends it with an authorised run of the start task.
        b1 = beats.mark()
        probe.publisher("/rulelang/run", M + "RunRequest")(
            sign("/rulelang/run", {"net": "start"}, "admin"))
        assert status.wait(lambda m: m["event"] == "started" and m["net"] == "start", 30, s0)
        assert beats.wait(lambda m: m["frame_id"] == "running", 30, b1)
    finally:
        second.stop()
    from dispatcher.log.protocol import read_dispatcher_log

    told = [e.data for e in read_dispatcher_log(logs / "b").entries(only=("/rulelang/status",))
            if e.data and e.data["event"] == "safe_state"]
    assert len(told) == 1 and "bundle" in told[0]["detail"]


@pytest.mark.ros
def test_a_running_neighbours_log_is_not_taken_for_a_crashed_predecessor(tmp_path: Path) -> None:
    """Two dispatchers logging into one folder (the default rulelang_logs/): the second must
    not resume from, or go to its safe state over, the first's log, which is open because
    its writer is alive (the writer holds a lock the kernel drops only when it dies)."""
    logs = tmp_path / "logs"
    first = start_dispatcher(tmp_path, NETS, logs / "a", name="first")
    try:
        second = start_dispatcher(tmp_path, NETS, logs / "b", name="second")
        try:
            assert "restarting after a crash" not in second.err
            assert "SAFE STATE" not in second.err and "started start" in second.err
        finally:
            second.stop()
    finally:
        first.kill9()


def test_a_chain_of_resumes_longer_than_replay_follows_is_refused_not_cut(tmp_path: Path) -> None:
    """Fed from the middle of a chain of crash resumes, an engine is not in the state the
    chain left: replay (and so a resume, which then declares its safe state) refuses it."""
    from dispatcher.log.mcaplog import LogWriter, encoder
    from dispatcher.log.replay import MAX_RESUME_CHAIN, ReplayError, replay

    config = encoder("std_msgs/msg/String")
    prior = ""
    for k in range(MAX_RESUME_CHAIN + 2):
        bag = tmp_path / f"{k:03d}"
        with LogWriter(bag) as log:
            log.write("/rulelang/config", "std_msgs/msg/String", config({"data": json.dumps(
                {"bundle": str(NETS), "version": "", "params": {}, "resumed_from": prior})}),
                k * 10**9 + 1)
        prior = str(bag)
    assert replay(tmp_path / f"{MAX_RESUME_CHAIN:03d}", nets=NETS).same  # the longest followed
    with pytest.raises(ReplayError, match="chain of more than"):
        replay(tmp_path / f"{MAX_RESUME_CHAIN + 1:03d}", nets=NETS)
