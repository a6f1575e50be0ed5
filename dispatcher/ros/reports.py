"""The dispatcher node's reports on itself: status, drops, snapshots, /diagnostics, and the wire checks behind them."""

from __future__ import annotations

from typing import Any

from rclpy.serialization import serialize_message

from dispatcher.engine import records
from dispatcher.engine.heartbeat import SAFE_STATE
from dispatcher.log.protocol import T_DROPPED, T_SNAPSHOT, TOPIC_TYPES
from dispatcher.ros import convert
from dispatcher.ros import diagnostics as ros_diag
from dispatcher.ros import qos as ros_qos
from dispatcher.ros.host import Host
from dispatcher.ros.recorder import Recorder
from dispatcher.ros.stepper import Stepper
from dispatcher.ros.wiring import Wiring

SNAPSHOT_RATE = 10.0  # Hz, at most, for snapshots on change
WIRE_CHECK_PERIOD = 1.0  # s (steady) between looks at the QoS events and the ROS graph


class Reports:
    """Owns the counters the reports carry and the timers that send them."""

    def __init__(self, host: Host, wiring: Wiring, stepper: Stepper, recorder: Recorder,
                 steady: Any) -> None:
        self.host = host
        self.wiring = wiring
        self.stepper = stepper
        self.recorder = recorder
        self.steady = steady  # the steady clock the periodic reports run on
        self.qos_incompatible: dict[str, int] = {}  # topic -> incompatible-QoS reports
        self.type_incompatible: dict[str, int] = {}  # topic -> endpoints of another type
        self.dds_lost: dict[str, int] = {}  # topic -> messages DDS reported lost
        self.drops = 0
        self.resumed_instances: int | None = None  # a crash resume: the instances it rebuilt
        self._drops_reported = 0
        self._snapshot_due = False
        self._timers: list[Any] = []  # while active
        self._diag_timer: Any = None

    # ------------------------------------------------------------------ sending

    def publish(self, topic: str, fields: dict[str, Any]) -> None:
        """One of the node's own reports: logged first (what a monitor saw is in the log
        after a crash; the snapshot is not logged), then sent."""
        data = serialize_message(self.wiring.own_message(topic, fields))
        if topic != T_SNAPSHOT:
            self.recorder.write(topic, TOPIC_TYPES[topic], data)
        self.wiring.publish_own(topic, data)

    def drop(self, topic: str, reason: str) -> None:
        self.stepper.flush_input()  # the dropped message itself comes first in the log
        reason = records.clip(reason)
        self.drops += 1
        self.host.logger.warning(f"dropped ({topic}): {reason}")
        self.publish(T_DROPPED, {"stamp": records.time_fields(self.stepper.seconds()),
                                 "topic": topic, "reason": reason})

    # ------------------------------------------------------------------ timers

    def start_diagnostics(self, period: float) -> None:
        """From configure on: an inactive node reports that it is inactive."""
        self._diag_timer = self.host.node.create_timer(max(0.1, period),
                                                       self.publish_diagnostics,
                                                       clock=self.steady)

    def start(self, snapshot_period: float) -> None:
        """Activation: the periodic snapshot, snapshots on change, the wire checks."""
        node = self.host.node
        self._timers.append(node.create_timer(max(0.1, snapshot_period),
                                              self.periodic_snapshot, clock=self.steady))
        # Snapshots on change, coalesced to at most SNAPSHOT_RATE a second (a burst of
        # firings is one snapshot, and the reaction path never waits for one).
        self._timers.append(node.create_timer(1.0 / SNAPSHOT_RATE, self.changed_snapshot,
                                              clock=self.steady))
        self._timers.append(node.create_timer(WIRE_CHECK_PERIOD, self.check_wire,
                                              clock=self.steady))

    def stop(self) -> None:
        for timer in self._timers:
            self.host.node.destroy_timer(timer)
        self._timers.clear()

    def destroy(self) -> None:
        self.stop()
        if self._diag_timer is not None:
            self.host.node.destroy_timer(self._diag_timer)
            self._diag_timer = None

    # ------------------------------------------------------------------ the wire

    def check_wire(self) -> None:
        """What DDS never delivers, reported like a drop (stderr, log, /rulelang/dropped)
        and counted for the snapshot: incompatible QoS and messages DDS lost (the polled
        events), endpoints of another type on a bound topic (the ROS graph: DDS never
        matches them and this rmw sends no event for it; once per endpoint)."""
        for event in self.wiring.wire_events():
            self.host.tick()
            counter = self.qos_incompatible if event.kind == ros_qos.QOS else self.dds_lost
            counter[event.topic] = counter.get(event.topic, 0) + event.count
            self.drop(event.topic, event.text)
            self._snapshot_due = True
        for foreign in self.wiring.foreign_endpoints():
            self.host.tick()
            self.type_incompatible[foreign.topic] = self.type_incompatible.get(
                foreign.topic, 0) + 1
            self.drop(foreign.topic, foreign.reason())
            self._snapshot_due = True

    # ------------------------------------------------------------------ snapshots

    def changed(self) -> None:
        """The state changed: a snapshot goes out with the next on-change timer."""
        self._snapshot_due = True

    def flush_snapshot(self) -> None:
        """The snapshot now, if the state changed since the last one."""
        if self._snapshot_due:
            self._snapshot_due = False
            self.publish_snapshot()

    def publish_snapshot(self) -> None:
        host = self.host
        stats = dict(host.engine.stats)
        stats["qos_incompatible"] = sum(self.qos_incompatible.values())
        stats["type_incompatible"] = sum(self.type_incompatible.values())
        stats["dds_lost"] = sum(self.dds_lost.values())
        if host.gate.dev:  # loud: every monitor sees it
            stats["insecure_dev_mode"] = 1
        if host.heartbeat_state == SAFE_STATE:  # the latched snapshot tells a late joiner too
            stats["safe_state"] = 1
        if self.resumed_instances is not None:
            stats["resumed_instances"] = self.resumed_instances
        fields = records.snapshot_fields(host.running(), host.instance_versions,
                                         host.version, self.stepper.seconds(), stats)
        self.publish(T_SNAPSHOT, fields)

    def changed_snapshot(self) -> None:
        # Only the snapshot: metadata.yaml is rewritten on the periodic timer alone (it may be
        # one period stale after a crash, as it says), not after every step the car makes.
        if self._snapshot_due:
            self.host.tick()
            self.flush_snapshot()

    def periodic_snapshot(self) -> None:
        self.host.tick()
        self.publish_snapshot()
        self.recorder.refresh_metadata()  # metadata.yaml at most one period stale

    # ------------------------------------------------------------------ /diagnostics

    def publish_diagnostics(self) -> None:
        host = self.host
        health = ros_diag.Health(
            node=host.node.get_fully_qualified_name(),
            state="active" if host.active else "inactive",
            bundle_version=host.version, bundle_dir=str(host.bundle.directory),
            running=[i.net for i in host.running()], drops=self.drops,
            qos_incompatible=sum(self.qos_incompatible.values()),
            log_dir=str(self.recorder.dir or ""), log_failed=self.recorder.failed,
            stats=dict(host.engine.stats))
        fields = ros_diag.status_fields(health, self._drops_reported,
                                        records.time_fields(self.stepper.clock_ns() / 1e9))
        self._drops_reported = self.drops
        self.wiring.publish_diagnostics(convert.dict_to_msg(ros_diag.TYPE, fields))
