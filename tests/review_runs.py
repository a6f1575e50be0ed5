"""Recorded runs for the timeline and monitor tests: a real simulation of the shipped nets,
as a JSON-lines trace and as the MCAP log the dispatcher node writes."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dispatcher.deploy.loader import load_bundle
from dispatcher.engine.executive import Status
from dispatcher.engine.records import status_fields
from dispatcher.log.mcaplog import LogWriter, MsgDefs, encoder
from dispatcher.log.protocol import T_CONFIG, T_DROPPED, TOPIC_TYPES
from dispatcher.sim.scenario import Simulation, parse_scenario

REPO = Path(__file__).resolve().parent.parent
NETS = REPO / "generated_nets"
ELEMENT = {"kind": "stop", "id": 7, "position": {"x": 100.0, "y": 0.0, "z": 0.0}}
LOG_START_NS = 1_000_000_000  # the log's clock starts at 1 s; times in a run count from it

# A short stop at an intersection, every step of which the tests assert on.
SHORT_STOP: dict[str, Any] = {
    "name": "short stop",
    "until": 20,
    "steps": [
        {"at": 1.0, "topic": "/user_gui/go_to_point",
         "data": {"header": {"frame_id": "map"}, "pose": {"position": {"x": 1.0}}}},
        {"at": 2.0, "topic": "/user_gui/start"},
        {"at": 4.0, "topic": "/map_manager/next_element", "data": {**ELEMENT, "distance": 20.0}},
        {"at": 6.0, "topic": "/local_nav/velocity", "data": {"data": 0.0}},
        {"at": 8.0, "topic": "/event_monitor/merge", "data": {"element_id": 7, "safe": False}},
        {"at": 9.0, "topic": "/event_monitor/merge", "data": {"element_id": 7, "safe": False}},
        {"at": 10.0, "topic": "/event_monitor/merge", "data": {"element_id": 7, "safe": True}},
        {"at": 14.0, "topic": "/map_manager/element_passed", "data": {**ELEMENT, "distance": 0.0}},
    ],
}


def simulate(scenario: dict[str, Any]) -> list[dict[str, Any]]:
    result = Simulation(load_bundle(NETS), parse_scenario(scenario)).run()
    assert result.passed, result.failures
    return result.records


def write_trace(records: list[dict[str, Any]], path: Path) -> Path:
    path.write_text("".join(json.dumps(r) + "\n" for r in records))
    return path


def status_of(rec: dict[str, Any]) -> Status:
    """A trace's fire/status record as the engine's `Status` it was made from."""
    return Status("evolved" if rec["kind"] == "fire" else rec["status"], rec["t"], rec["net"],
                  rec["instance"], rec.get("owner", ""), rec.get("parent"),
                  rec.get("transition", ""), rec.get("trigger"), tuple(rec["marking"]),
                  rec.get("detail", ""))


def write_mcap(records: list[dict[str, Any]], bag: Path, *, bundle: Path | None = None,
               malformed_at: float | None = None) -> Path:
    """The run as the node logs it: inputs and commands on their topics, every status change
    as a NetStatus on /rulelang/status (made by the node's own converter). With `bundle`, the
    log opens with the node's /rulelang/config record naming it; with `malformed_at`, a
    message that does not decode arrives then on an input topic, logged as received, with
    the node's drop report after it."""
    defs = MsgDefs()
    encoders: dict[str, Any] = {}
    with LogWriter(bag, defs) as log:
        if bundle is not None:
            config = {"bundle": str(bundle.resolve()), "version": "v1", "params": {}}
            log.write(T_CONFIG, TOPIC_TYPES[T_CONFIG],
                      encoder(TOPIC_TYPES[T_CONFIG], defs)({"data": json.dumps(config)}),
                      log_time_ns=LOG_START_NS)
        for rec in records:
            if malformed_at is not None and rec["t"] >= malformed_at:
                t_ns = int(malformed_at * 1e9) + LOG_START_NS
                log.write("/map_manager/next_element", "rulelang_msgs/msg/RegulatoryElement",
                          b"\x00\x01\x00\x00\xff", log_time_ns=t_ns)
                log.write(T_DROPPED, TOPIC_TYPES[T_DROPPED], encoder(TOPIC_TYPES[T_DROPPED], defs)(
                    {"topic": "/map_manager/next_element", "reason": "malformed"}),
                    log_time_ns=t_ns)
                malformed_at = None
            if rec["kind"] in ("message", "command"):
                topic, type_, data = rec["topic"], rec["type"], rec["data"]
            elif rec["kind"] in ("fire", "status"):
                topic, type_ = "/rulelang/status", "rulelang_msgs/msg/NetStatus"
                data = status_fields(status_of(rec), "v1")
            else:
                continue
            enc = encoders.setdefault(type_, encoder(type_, defs))
            log.write(topic, type_, enc(data), log_time_ns=int(rec["t"] * 1e9) + LOG_START_NS)
    return bag
