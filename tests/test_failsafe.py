"""Fail-safe: the heartbeat contract (a killed dispatcher is a stopped car), with the real
dispatcher and the real simulated car over DDS on loopback."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, Proc, simcar_argv, start_dispatcher, wait_for

from dispatcher.engine.heartbeat import HEARTBEAT_TIMEOUT, SAFE_STATE, HeartbeatWatch

NETS = ROOT / "generated_nets"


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
