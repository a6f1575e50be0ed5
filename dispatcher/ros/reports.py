"""The dispatcher node's reports on itself: snapshots, /diagnostics, and the wire checks."""

from __future__ import annotations

from typing import TYPE_CHECKING

from dispatcher.engine import records
from dispatcher.engine.heartbeat import SAFE_STATE
from dispatcher.log.protocol import T_SNAPSHOT
from dispatcher.ros import convert
from dispatcher.ros import diagnostics as ros_diag
from dispatcher.ros import qos as ros_qos

if TYPE_CHECKING:
    from dispatcher.ros.node import Dispatcher


def check_wire(disp: Dispatcher) -> None:
    """What DDS never delivers, reported like a drop (stderr, log, /rulelang/dropped)
    and counted for the snapshot: incompatible QoS and messages DDS lost (the polled
    events), endpoints of another type on a bound topic (the ROS graph: DDS never
    matches them and this rmw sends no event for it; once per endpoint)."""
    for event in disp._wire.poll():
        disp._tick()
        counter = disp.qos_incompatible if event.kind == ros_qos.QOS else disp.dds_lost
        counter[event.topic] = counter.get(event.topic, 0) + event.count
        disp._drop(event.topic, event.text)
        disp._snapshot_due = True
    bound = [(t, disp._endpoint_name(t), s.type, "publisher") for t, s in disp._subs.items()]
    bound += [(t, disp._endpoint_name(t), ty, "subscriber")
              for t, (ty, _) in disp._pubs.items()]
    for foreign in disp._types.check(disp.node, bound):
        disp._tick()
        disp.type_incompatible[foreign.topic] = disp.type_incompatible.get(
            foreign.topic, 0) + 1
        disp._drop(foreign.topic, foreign.reason())
        disp._snapshot_due = True


def publish_snapshot(disp: Dispatcher) -> None:
    stats = dict(disp.engine.stats)
    stats["qos_incompatible"] = sum(disp.qos_incompatible.values())
    stats["type_incompatible"] = sum(disp.type_incompatible.values())
    stats["dds_lost"] = sum(disp.dds_lost.values())
    if disp.gate.dev:  # loud: every monitor sees it
        stats["insecure_dev_mode"] = 1
    if disp.heartbeat_state == SAFE_STATE:  # the latched snapshot tells a late joiner too
        stats["safe_state"] = 1
    if disp.resume is not None and disp.resume.resumed:
        stats["resumed_instances"] = len(disp.resume.instances)
    fields = records.snapshot_fields(disp.engine.instances(), disp._versions, disp.version,
                                     disp._t_ns / 1e9, stats)
    disp._publish_own(T_SNAPSHOT, fields)


def changed_snapshot(disp: Dispatcher) -> None:
    # Only the snapshot: metadata.yaml is rewritten on the periodic timer alone (it may be
    # one period stale after a crash, as it says), not after every step the car makes.
    if disp._snapshot_due:
        disp._snapshot_due = False
        disp._tick()
        publish_snapshot(disp)


def periodic_snapshot(disp: Dispatcher) -> None:
    disp._tick()
    publish_snapshot(disp)
    if disp.log is not None:  # metadata.yaml at most one period stale after a crash
        disp.log.refresh_metadata()


def publish_diagnostics(disp: Dispatcher) -> None:
    health = ros_diag.Health(
        node=disp.node.get_fully_qualified_name(),
        state="active" if disp.active else "inactive",
        bundle_version=disp.version, bundle_dir=str(disp.bundle.directory),
        running=[i["net"] for i in disp.engine.instances()], drops=disp._drops,
        qos_incompatible=sum(disp.qos_incompatible.values()),
        log_dir=str(disp.log.dir) if disp.log else "", log_failed=disp._log_failed,
        stats=dict(disp.engine.stats))
    fields = ros_diag.status_fields(health, disp._drops_reported,
                                    records.time_fields(disp._clock_ns() / 1e9))
    disp._drops_reported = disp._drops
    disp._diag_pub.publish(convert.dict_to_msg(ros_diag.TYPE, fields))
