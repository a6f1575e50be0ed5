"""The ROS 2 dispatcher node `rulelang-dispatcher`: the engine on real topics (the only rclpy user).

Started as ``rulelang-dispatcher --ros-args -p nets:=generated_nets -p log:=run1``; with
``--managed`` it is a lifecycle node (dispatcher/ros/lifecycle.py) that waits unconfigured for
a manager; without (the default) it configures and activates itself at start.

Parameters (``--ros-args -p name:=value``; declared with descriptors, the table is
`dispatcher.ros.params.SPECS`, docs/ros2.md prints it; parameter services are on):
  nets               bundle to run: a `rulelang deploy` target (follows `current`), a bundle
                     folder, a compiled nets folder or its manifest.json   [generated_nets]
  start              string array of nets started on activation; unset: the manifest's
                     `start`; `[]`: none (the old `a,b` / `none` string still works, warned)
  log                folder of the MCAP log (rosbag2 layout); empty: rulelang_logs/<time>-<pid>;
                     `none`: no log
  params             parameter-overrides YAML {net: {param: value}}; empty: the bundle's
                     params.yaml if it has one
  safe_command       command of the bundle sent on deactivation and on shutdown of an active
                     node (default fields)                                   [emergency_stop]
  snapshot_period    seconds between periodic snapshots (steady clock)               [5.0]
  diagnostics_period seconds between /diagnostics messages                           [1.0]
  trusted_keys       comma-separated public key files (or folders of *.pub) whose signature a
                     bundle must carry (docs/security.md); required unless insecure_dev_mode
  bundle_root        the folder bundles may be loaded from, at start and on reload  [nets]
  policy             YAML: which key may run, kill or reload which nets, as which owner and
                     priority (dispatcher/deploy/policy.py); empty: no requests are taken
  heartbeat_period   seconds (steady clock) between heartbeats on rulelang/heartbeat; the car
                     stops when they stop (docs/dispatcher.md, the heartbeat contract)  [0.1]
  resume             after a crash (the newest log beside ours unclosed): rebuild the state from
                     that log, or go to the declared safe state (dispatcher/ros/resume.py) [true]
  insecure_dev_mode  true: unsigned bundles from anywhere and unsigned requests with the owner
                     and priority they claim; loud (stderr, the log, the snapshot), never the
                     default                                                       [false]
  use_sim_time       the standard ROS parameter: the engine's timers then run on /clock

Topics (car topics as the bundle binds them: relative names resolve in the node's namespace,
`-r from:=to` remaps them; the control plane is relative, `rulelang/...` in the namespace):
  subscribed   every topic the bundle's nets bind, with the declared type (any installed
               message type) and QoS, created at activation (so nothing published after a
               net starts is lost to discovery; messages no running net binds are ignored and
               counted) and kept while the bundle is loaded and the node active;
               rulelang/run (RunRequest), rulelang/kill (KillRequest), rulelang/reload
               (ReloadRequest)
  published    every command topic of the bundle, with its declared type and QoS (publishers
               made at configure, so discovery has matched before the first command);
               rulelang/status (NetStatus, every change), rulelang/snapshot (Snapshot, on
               change at most 10 Hz, and every snapshot_period; transient-local for late
               joiners), rulelang/reload_result (ReloadResult), rulelang/dropped (Dropped:
               malformed messages, impossible values (NaN, infinities, outside a `valid`
               range), unknown nets, bad requests, incompatible QoS, endpoints of another
               type on a bound topic — the ROS graph —, messages DDS lost; every WIRE_CHECK_PERIOD);
               rulelang/heartbeat (std_msgs/Header, every heartbeat_period from the
               executor thread; frame_id: the state); /diagnostics
               (diagnostic_msgs/DiagnosticArray: bundle, drops, running nets, log health,
               lifecycle state)

Log (MCAP, rosbag2 layout, see mcaplog): every input as received, every command, status,
request, reload result and drop, /rulelang/config (std_msgs/String, JSON: the bundle and its
parameters) at configure and on each accepted reload, /rulelang/lifecycle at activation and
deactivation. Records carry the names as the bundle and protocol.py write them (namespace-free:
`/rulelang/status`), so one log reader serves every namespace; the config names the node.

Non-blocking: only publish/subscribe, one single-threaded executor; nothing waits for another
module. Every callback reads the node clock once and hands that time to the engine and the log,
so `rulelang replay` can re-run the log on the same times. Reload: the whole new bundle is
validated first; a broken one is refused (ReloadResult.accepted false, errors listed) and the
old one stays active; running instances finish on the version they started with. A reload is
read and verified on a worker thread (every file with a regular-file check and a size limit),
so a slow or hostile folder never blocks a reaction; every request gets an answer.

Security (docs/security.md): a bundle loads only when a trusted key signed it and it lies in
`bundle_root`; a run, kill or reload request is carried out only when it is signed by a key of
the policy, fresh (not a replay) and granted; it then runs as the policy's owner and priority.
"""

from __future__ import annotations

import concurrent.futures
import json
import queue
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import rclpy
import rclpy.context
import rclpy.executors
import rclpy.parameter
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions

from dispatcher.deploy.bundle import LoadedBundle
from dispatcher.deploy.policy import Gatekeeper, PolicyError
from dispatcher.engine import records
from dispatcher.engine.executive import (
    Drop,
    Effect,
    Engine,
    ParamError,
    ProgramError,
    Receptivity,
    Status,
)
from dispatcher.engine.heartbeat import (
    HEARTBEAT_TYPE,
    RUNNING,
    T_HEARTBEAT,
)
from dispatcher.log.mcaplog import (
    LogError,
    LogWriter,
)
from dispatcher.log.protocol import (
    LIFECYCLE_OWNER,
    T_CONFIG,
    T_DROPPED,
    T_KILL,
    T_LIFECYCLE,
    T_RELOAD,
    T_RELOAD_RESULT,
    T_RUN,
    T_SNAPSHOT,
    T_STATUS,
    TOPIC_TYPES,
    local_name,
)
from dispatcher.log.replay import ReplayResult, record_effect, record_status
from dispatcher.ros import convert, reload, reports, requests, startup
from dispatcher.ros import diagnostics as ros_diag
from dispatcher.ros import env as ros_env
from dispatcher.ros import graph as ros_graph
from dispatcher.ros import params as ros_params
from dispatcher.ros import qos as ros_qos
from dispatcher.ros import resume as ros_resume
from dispatcher.ros.lifecycle import ManagedDispatcher
from dispatcher.ros.process import StopRequest, split_flags
from dispatcher.ros.qos import HEARTBEAT_QOS, LATCHED, RELIABLE, STATUS_QOS
from dispatcher.ros.resume import RESUMED, ResumeOutcome
from dispatcher.ros.startup import StartupError
from rulecore.bindings import endpoint_name

NODE_NAME = "rulelang_dispatcher"
SNAPSHOT_RATE = 10.0  # Hz, at most, for snapshots on change
LIFECYCLE_PRIORITY = 2**31 - 1  # above any request: a deactivation kills every instance
SAFE_ACK_TIMEOUT = 0.5  # s a deactivation waits for reliable subscribers to get the command
SPIN_TIMEOUT = 0.25  # s: the executor wakes this often, so a signal is handled promptly
WIRE_CHECK_PERIOD = 1.0  # s (steady) between looks at the QoS events and the ROS graph


# No QoS-event callbacks at all (rclpy's default adds one waitable per endpoint to every
# executor wait, which costs more than the rest of a reaction); the car's endpoints have their
# incompatible-QoS and message-lost events polled instead (dispatcher/ros/qos.PolledEvents),
# because a mismatch or a loss there silently starves a net.
PUB_EVENTS = PublisherEventCallbacks(use_default_callbacks=False)
SUB_EVENTS = SubscriptionEventCallbacks(use_default_callbacks=False)


@dataclass(slots=True)
class _Sub:
    type: str
    handle: Any


class Dispatcher:
    """The engine, its ports wired to topics and the log. Owns one rclpy node."""

    def __init__(self, node: Node) -> None:
        """Configure: load and verify the bundle, make the publishers and the engine, open
        the log. Nothing is heard and no net runs until `activate()`."""
        self.node = node
        self.log_ = node.get_logger()
        p = ros_params.declare(node)
        self.active = False
        self._entities: list[tuple[str, Any]] = []  # (kind, handle) made while active
        try:
            self.gate = Gatekeeper.from_params(p["nets"], p["trusted_keys"], p["bundle_root"],
                                               p["policy"], bool(p["insecure_dev_mode"]))
        except PolicyError as exc:
            raise StartupError(str(exc)) from None
        if self.gate.dev:
            self.log_.warning("*** " + self.gate.describe() + ": never run a car like this ***")
        self.bundle = startup.load_initial(self, p["nets"], p["params"])
        self.version = self.bundle.version
        self._start_nets = startup.start_list(self, ros_params.declare_start(
            node, list(self.bundle.bundle.start)))
        self._safe = startup.safe_command(self, str(p["safe_command"]))
        self._snapshot_period = float(p["snapshot_period"])
        self._t_ns = self._clock_ns()
        self._queue: list[Callable[[], None]] = []
        self._unlogged: tuple[str, str, bytes] | None = None
        self._snapshot_due = False
        self._versions: dict[int, str] = {}  # instance -> bundle version it started on
        self._subs: dict[str, _Sub] = {}
        self._pubs: dict[str, tuple[str, Any]] = {}
        self._event_qos, self._command_qos = ros_qos.binding_qos(
            p.net for p in self.bundle.bundle.programs.values())
        # Relative car topics of every bundle loaded (instances may outlive a reload).
        self._relative = set(self.bundle.bundle.relative)
        self.qos_incompatible: dict[str, int] = {}  # topic -> incompatible-QoS reports
        self.type_incompatible: dict[str, int] = {}  # topic -> endpoints of another type
        self.dds_lost: dict[str, int] = {}  # topic -> messages DDS reported lost
        self._types = ros_graph.TypeWatch()
        self._wire = ros_qos.PolledEvents()
        self._deadline_timer: Any = None
        self._deadline: float | None = None
        self.log: LogWriter | None = None
        # Reloads: read and verified on one worker thread, applied on the executor's.
        self._reload_worker = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="rulelang-reload")
        self._reload_done: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self._reloads_pending = 0
        self._reload_signal = node.create_guard_condition(partial(reload.apply_reloads, self))
        self._status_cls = convert.message_class(TOPIC_TYPES[T_STATUS])
        self._time_cls = convert.message_class("builtin_interfaces/msg/Time")
        # The control plane and the reports live in the node's namespace (relative names:
        # `rulelang/status` is /rulelang/status at the root, /car1/rulelang/status in /car1).
        self._own = {t: node.create_publisher(convert.message_class(ty), local_name(t),
                                              LATCHED if t == T_SNAPSHOT else STATUS_QOS,
                                              event_callbacks=PUB_EVENTS)
                     for t, ty in TOPIC_TYPES.items()
                     if t in (T_STATUS, T_SNAPSHOT, T_RELOAD_RESULT, T_DROPPED)}
        self._diag_pub = node.create_publisher(convert.message_class(ros_diag.TYPE),
                                               ros_diag.TOPIC, STATUS_QOS,
                                               event_callbacks=PUB_EVENTS)
        self._drops = 0
        self._drops_reported = 0
        self._log_failed = False
        self._make_command_publishers(self.bundle)
        try:
            self.engine = self._make_engine()
        except (ParamError, ProgramError) as exc:
            raise StartupError(f"cannot run the bundle: {exc}") from None
        self.log = startup.open_log(self, p["log"])  # last of what can fail: no half-made log then
        self._log_requested = self.log is not None
        self._restarted_after = ros_resume.crashed_predecessor(self)
        self._guard_from = ros_resume.restore_replay_guard(self)
        self._bundle_topics: dict[str, str] = {}  # subscribed at activation
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Diagnostics run from configure on: an inactive node reports that it is inactive.
        self._diag_timer = node.create_timer(max(0.1, float(p["diagnostics_period"])),
                                             partial(reports.publish_diagnostics, self),
                                             clock=self._steady)
        self._start_heartbeat(float(p["heartbeat_period"]), self._steady)
        self.restoring: ReplayResult | None = None  # set while a crash resume drives the engine
        self.resume: ResumeOutcome | None = None
        # After a crash, the state is rebuilt from the dead dispatcher's log at configure (the
        # config record says so); activation then carries on from it instead of starting.
        if self._restarted_after and p["resume"]:
            self.resume = ros_resume.resume(self, self._restarted_after)
        self._tick()
        self._log_config()
        self.log_.info(f"bundle {self.version} from {self.bundle.directory}: "
                       f"{len(self.bundle.bundle.programs)} nets; log: "
                       f"{self.log.dir if self.log else 'none'}")

    # ------------------------------------------------------------------ lifecycle

    def activate(self) -> None:
        """Subscribe the bundle's topics and the control plane, start the snapshot timers and
        the start nets."""
        node = self.node
        self._subscribe_bundle(self.bundle)
        for topic, handler in ((T_RUN, partial(requests.on_run, self)),
                               (T_KILL, partial(requests.on_kill, self)),
                               (T_RELOAD, partial(reload.on_reload, self))):
            # Requests are logged as authorised (owner and priority of the policy) by their
            # handler, refused ones as drops: a replay carries out exactly what this did.
            self._entities.append(("subscription", node.create_subscription(
                convert.message_class(TOPIC_TYPES[topic]), local_name(topic),
                partial(self._on_raw, topic, TOPIC_TYPES[topic], handler, log_raw=False),
                RELIABLE, raw=True, event_callbacks=SUB_EVENTS)))
        self._entities.append(("timer", node.create_timer(
            max(0.1, self._snapshot_period), partial(reports.periodic_snapshot, self),
            clock=self._steady)))
        # Snapshots on change, coalesced to at most SNAPSHOT_RATE a second (a burst of
        # firings is one snapshot, and the reaction path never waits for one).
        self._entities.append(("timer", node.create_timer(
            1.0 / SNAPSHOT_RATE, partial(reports.changed_snapshot, self), clock=self._steady)))
        self._entities.append(("timer", node.create_timer(
            WIRE_CHECK_PERIOD, partial(reports.check_wire, self), clock=self._steady)))
        self.active = True
        self._tick()
        self._log_lifecycle("activate")
        start = self._start_nets
        if self.resume is None:
            self._step(lambda: requests.start(self, start))
        else:  # after a crash: the state rebuilt from the dead dispatcher's log carries on
            ros_resume.announce_resume(self, self.resume)
        self.log_.info(f"active: started {', '.join(start) or 'none'}; {self.gate.describe()}")

    def deactivate(self) -> None:
        """Kill every instance (their `finally` actions run), send the safe command, and stop
        reacting: no input, request or timer reaches the engine until `activate()`."""
        self._tick()
        # The nets nothing started first (the start task): their sub-nets go with them, as
        # killed by their parent. Killing the selector on its own first would be a kill from
        # outside, which the start task answers with its own safe state and a user error.
        running = sorted(self.engine.instances(), key=lambda i: i["parent"] is not None)
        names = list(dict.fromkeys(i["net"] for i in running))
        self._step(lambda: self._kill_all(names))
        self._log_lifecycle("deactivate")  # after the kills' own commands, before the safe one
        self._send_safe_command()
        self.active = False
        for kind, handle in self._entities:
            if kind == "timer":
                self.node.destroy_timer(handle)
            else:
                self.node.destroy_subscription(handle)
        self._entities.clear()
        for topic in list(self._subs):
            self._unsubscribe(topic)
        self._bundle_topics = {}
        if self._deadline_timer is not None:
            self.node.destroy_timer(self._deadline_timer)
            self._deadline_timer, self._deadline = None, None
        reports.publish_snapshot(self)
        self.log_.info(f"inactive: killed {', '.join(names) or 'nothing'}; safe command "
                       f"{self._safe[0] if self._safe else 'none'} sent")

    def _kill_all(self, names: list[str]) -> None:
        for name in names:
            # Logged as a kill request so that a replay kills the same nets at the same time.
            self._log_message(T_KILL, {"net": name, "instance": 0, "owner": LIFECYCLE_OWNER,
                                       "priority": LIFECYCLE_PRIORITY})
            self.engine.request_kill(name, owner=LIFECYCLE_OWNER, priority=LIFECYCLE_PRIORITY)

    def _send_safe_command(self) -> None:
        if self._safe is None:
            return
        name, topic, type_ = self._safe
        try:
            data = serialize_message(convert.dict_to_msg(type_, {}))
            pub = self._publisher(topic, type_)
        except records.ConvertError as exc:
            self.log_.error(f"safe command {name!r} not sent: {exc}")
            return
        # On shutdown the process ends next: a subscriber the graph lists but DDS has not
        # matched yet (discovery is not symmetric) would never get it, nor would one whose
        # acknowledgement is still out. Both waits share SAFE_ACK_TIMEOUT.
        until = time.monotonic() + SAFE_ACK_TIMEOUT
        resolved = pub.topic_name
        while (pub.get_subscription_count() < self.node.count_subscribers(resolved)
               and time.monotonic() < until):
            time.sleep(0.01)
        pub.publish(data)
        self._log(topic, type_, data)
        pub.wait_for_all_acked(Duration(seconds=max(0.05, until - time.monotonic())))

    def _log_lifecycle(self, transition: str) -> None:
        """A lifecycle record: replay then knows that the safe command after a deactivate
        came from the node, not from a net."""
        safe = {"command": self._safe[0], "topic": self._safe[1], "fields": {}} \
            if self._safe and transition == "deactivate" else None
        self._log_message(T_LIFECYCLE, {"data": json.dumps(
            {"lifecycle": transition, "safe_command": safe}, sort_keys=True)})

    def destroy(self) -> None:
        """Cleanup: every endpoint and timer this object made (the node lives on)."""
        if self.active:
            self.deactivate()
        self._wire.forget_all()
        for _, pub in self._pubs.values():
            self.node.destroy_publisher(pub)
        for pub in self._own.values():
            self.node.destroy_publisher(pub)
        self.node.destroy_publisher(self._diag_pub)
        self.node.destroy_timer(self._diag_timer)
        for sub in self._subs.values():
            self.node.destroy_subscription(sub.handle)
        self._pubs.clear()
        self._subs.clear()

    # ------------------------------------------------------------------ set-up

    def _make_command_publishers(self, loaded: LoadedBundle) -> None:
        topics = dict(loaded.bundle.commands.values())
        for prog in loaded.bundle.programs.values():
            topics.update({c.topic: c.type for c in prog.net.commands})
        for topic, type_ in sorted(topics.items()):
            self._publisher(topic, type_)

    def _endpoint_name(self, topic: str) -> str:
        """The name an endpoint of a car topic is made with: as the rule wrote it (a relative
        one resolves in the node's namespace). Engine and log use the root-resolved name."""
        return endpoint_name(topic, self._relative)

    def _publisher(self, topic: str, type_: str) -> Any:
        known = self._pubs.get(topic)
        if known is not None:
            if known[0] != type_:
                raise records.ConvertError(f"{topic} is published as {known[0]}, not {type_}")
            return known[1]
        pub = self.node.create_publisher(
            convert.message_class(type_), self._endpoint_name(topic),
            ros_qos.profile(self._command_qos.get(topic)),
            event_callbacks=PUB_EVENTS)
        self._wire.watch(topic, ros_qos.PUBLISHER, pub)
        self._pubs[topic] = (type_, pub)
        return pub

    # ------------------------------------------------------------------ heartbeat

    def _start_heartbeat(self, period: float, steady: Clock) -> None:
        """The dispatcher's side of the heartbeat contract: from the executor thread, so a
        heartbeat means alive and reacting (a blocked executor stops the car too)."""
        self.heartbeat_state = RUNNING
        self._hb_cls = convert.message_class(HEARTBEAT_TYPE)
        self._hb_pub = self.node.create_publisher(
            self._hb_cls, local_name(T_HEARTBEAT), HEARTBEAT_QOS, event_callbacks=PUB_EVENTS)
        self.node.create_timer(max(0.01, period), self._heartbeat, clock=steady)
        self._heartbeat()

    def _heartbeat(self) -> None:
        ns = self._clock_ns()
        self._hb_pub.publish(self._hb_cls(stamp=self._time_cls(sec=ns // 1_000_000_000,
                                                               nanosec=ns % 1_000_000_000),
                                          frame_id=self.heartbeat_state))

    # ------------------------------------------------------------------ time

    def _clock_ns(self) -> int:
        return int(self.node.get_clock().now().nanoseconds)

    def _engine_clock(self) -> float:
        return self._t_ns / 1e9

    def _tick(self) -> None:
        """Read the clock: once per callback, so the engine and the log see the same time
        (a replay feeds the logged time to the engine and must take the same decisions)."""
        self._t_ns = max(self._t_ns, self._clock_ns())

    def _step(self, action: Callable[[], None]) -> None:
        """Run one engine interaction at this callback's time, then do what it asked for:
        the input's log record, then status records, command log writes and subscription
        changes, in the order the engine produced them (commands are already out)."""
        try:
            action()
        finally:
            self._flush_input()
            queued, self._queue = self._queue, []
            for q in queued:
                q()
            self._reschedule()

    def _flush_input(self) -> None:
        if self._unlogged is not None:
            topic, type_, data = self._unlogged
            self._unlogged = None
            self._log(topic, type_, data)

    def _reschedule(self) -> None:
        deadline = self.engine.next_deadline()
        if deadline == self._deadline:
            return
        if self._deadline_timer is not None:
            self.node.destroy_timer(self._deadline_timer)
            self._deadline_timer = None
        self._deadline = deadline
        if deadline is None:
            return
        delay = max(0.0005, deadline - self._clock_ns() / 1e9)
        self._deadline_timer = self.node.create_timer(delay, self._on_deadline,
                                                      clock=self.node.get_clock())

    def _on_deadline(self) -> None:
        if not self.active:
            return
        if self._deadline_timer is not None:
            self.node.destroy_timer(self._deadline_timer)
            self._deadline_timer = None
        self._deadline = None
        self._tick()
        self._step(self.engine.advance)

    # ------------------------------------------------------------------ inputs

    def _on_raw(self, topic: str, type_: str, handler: Callable[[str, dict[str, Any]], None],
                data: bytes, log_raw: bool = True) -> None:
        """Every subscription: decode, hand on, log the bytes as received; never raise.
        The input's record is written right after the step's commands went out (not before:
        that is on the reaction path), and before anything else the step wrote."""
        if not self.active:
            return  # inactive (lifecycle): the node does not react
        self._tick()
        self._unlogged = (topic, type_, data) if log_raw else None
        try:
            msg = deserialize_message(data, convert.message_class(type_))
            fields = convert.msg_to_dict(msg)
        except Exception as exc:  # noqa: BLE001 - any decoding failure means: drop it
            self._drop(topic, f"malformed {type_} message ({len(data)} bytes): "
                       f"{str(exc).split(',')[0]}")
            return
        try:
            handler(topic, fields)
        except Exception as exc:  # noqa: BLE001 - a bug must not stop the dispatcher
            self.log_.error(f"while handling a message on {topic}: {exc!r}")
        finally:
            self._flush_input()

    def _on_input(self, topic: str, fields: dict[str, Any]) -> None:
        self._step(lambda: self.engine.on_message(topic, fields))

    # ------------------------------------------------------------------ config record

    def _log_config(self) -> None:
        """What a replay needs besides the inputs: the bundle and its parameters (and, after a
        crash, which log the dead dispatcher left)."""
        config = {"bundle": str(self.bundle.directory.resolve()), "version": self.version,
                  "params": self.bundle.params, "node": NODE_NAME,
                  "fully_qualified_name": self.node.get_fully_qualified_name(),
                  "restarted_after_crash": self._restarted_after,
                  "resumed_from": self._restarted_after if self.resume is not None
                  and self.resume.kind == RESUMED else "",
                  "resume": self.resume.to_json() if self.resume is not None else None,
                  "security": self.gate.describe(), "signed_by": self.bundle.signed_by,
                  "replay_guard_from": self._guard_from}
        self._log_message(T_CONFIG, {"data": json.dumps(config, sort_keys=True, default=str)})

    # ------------------------------------------------------------------ engine and its ports

    def _make_engine(self) -> Engine:
        return Engine(self.bundle.bundle.programs.values(), clock=self._engine_clock,
                      on_effect=self._on_effect, on_status=self._on_status,
                      on_receptivity=self._on_receptivity, params=self.bundle.params,
                      on_drop=self._on_drop)

    def set_engine_time(self, seconds: float) -> None:
        """The engine's clock during a resume: the logged times of the dead dispatcher."""
        self._t_ns = round(seconds * 1e9)

    def fresh_engine(self, seconds: float) -> None:
        """A new, empty engine whose clock starts at `seconds` (a resume replays from there)."""
        self.set_engine_time(seconds)
        self.engine = self._make_engine()

    def _on_effect(self, effect: Effect) -> None:
        if self.restoring is not None:  # a resume: decided again, not sent again
            record_effect(self.restoring, effect)
            return
        try:
            msg = convert.dict_to_msg(effect.type, effect.fields)
            pub = self._publisher(effect.topic, effect.type)
        except records.ConvertError as exc:
            self._drop(effect.topic, f"command {effect.command!r} of {effect.net} not sent: {exc}")
            return
        data = serialize_message(msg)  # once, for the wire and for the log
        pub.publish(data)  # at once: the reaction time ends here; the log write can wait
        self._queue.append(lambda: self._log(effect.topic, effect.type, data))

    def _on_status(self, status: Status) -> None:
        if self.restoring is not None:
            record_status(self.restoring, status)
            if status.instance is not None and status.kind == "started":
                self._versions[status.instance] = self.version
            elif status.instance is not None and status.kind in ("ended", "killed"):
                self._versions.pop(status.instance, None)
            return
        if status.instance is not None:
            if status.kind == "started":
                self._versions[status.instance] = self.version
            version = self._versions.get(status.instance, self.version)
            if status.kind in ("ended", "killed"):
                self._versions.pop(status.instance, None)
        else:
            version = self.version
        fields = records.status_fields(status, version)
        # Published right after the step (commands of the same step go out first).
        self._queue.append(lambda: self._publish_own(T_STATUS, fields))
        if status.kind == "error":
            self.log_.warning(f"{status.net}: {status.detail}")
        self._snapshot_due = True

    def _on_drop(self, drop: Drop) -> None:
        if self.restoring is not None:  # reported when it first happened
            return
        # An impossible value (NaN, infinity, outside its `valid` range): logged, reported.
        self._queue.append(lambda: self._drop(drop.topic, drop.reason))

    def _on_receptivity(self, r: Receptivity) -> None:
        # Subscriptions change only after the engine step (callbacks must not re-enter it).
        self._queue.append(lambda: self._apply_receptivity(r))

    def _apply_receptivity(self, r: Receptivity) -> None:
        """What the running nets bind beyond the bundle (instances still on a bundle a reload
        replaced); the bundle's own topics stay subscribed while it is loaded."""
        for topic in r.unsubscribe:
            if topic not in self._bundle_topics:
                self._unsubscribe(topic)
        for topic, type_ in r.subscribe.items():
            self._subscribe(topic, type_)

    def _subscribe_bundle(self, loaded: LoadedBundle) -> None:
        """Subscribe to every topic the bundle binds as it loads, not when a net starts to
        listen: a subscription made later waits for DDS discovery (hundreds of ms across
        processes) and loses what is published meanwhile, so a behaviour would miss the
        reports right after its start. Topics of a replaced bundle that no running net binds
        any more are dropped."""
        topics: dict[str, str] = {}
        for prog in loaded.bundle.programs.values():
            for b in prog.bindings.values():
                topics.setdefault(b.topic, b.type)  # one type per topic (the checker's rule)
        running = self.engine.subscriptions()
        for topic in [t for t in self._subs if t not in topics and t not in running]:
            self._unsubscribe(topic)
        self._bundle_topics = topics
        for topic, type_ in sorted(topics.items()):
            self._subscribe(topic, type_)

    def _subscribe(self, topic: str, type_: str) -> None:
        known = self._subs.get(topic)
        if known is not None and known.type == type_:
            return  # matched already: a new subscription would start discovery again
        self._unsubscribe(topic)
        try:
            cls = convert.message_class(type_)
        except records.ConvertError as exc:
            self._drop(topic, f"cannot subscribe: {exc}")
            return
        handle = self.node.create_subscription(
            cls, self._endpoint_name(topic), partial(self._on_raw, topic, type_, self._on_input),
            ros_qos.profile(self._event_qos.get(topic)), raw=True,
            event_callbacks=SUB_EVENTS)
        self._wire.watch(topic, ros_qos.SUBSCRIBER, handle)
        self._subs[topic] = _Sub(type_, handle)
        if self.log is not None:
            try:
                self.log.add_topic(topic, type_, startup.log_qos(self._event_qos.get(topic)))
            except LogError as exc:
                self.log_.warning(str(exc))

    def _unsubscribe(self, topic: str) -> None:
        sub = self._subs.pop(topic, None)
        if sub is not None:
            self._wire.forget(topic, ros_qos.SUBSCRIBER)
            self.node.destroy_subscription(sub.handle)

    # ------------------------------------------------------------------ output helpers

    def _publish_own(self, topic: str, fields: dict[str, Any]) -> None:
        if topic == T_STATUS:
            msg = self._status_msg(fields)
        else:
            msg = convert.dict_to_msg(TOPIC_TYPES[topic], fields)
        data = serialize_message(msg)
        if topic != T_SNAPSHOT:  # logged first: what a monitor saw is in the log after a crash
            self._log(topic, TOPIC_TYPES[topic], data)
        pub = self._own[topic]
        # Nobody listening: DDS would only file it in the writer's history (the snapshot is
        # latched, so it is always sent).
        if topic == T_SNAPSHOT or pub.get_subscription_count():
            pub.publish(data)

    def _status_msg(self, fields: dict[str, Any]) -> Any:
        """NetStatus built directly: the generic converter is the slow part of a status
        record, and our own message has a fixed shape (a stamp and flat fields)."""
        flat = {k: v for k, v in fields.items() if k != "stamp"}
        return self._status_cls(stamp=self._time_cls(**fields["stamp"]), **flat)

    def _log_message(self, topic: str, fields: dict[str, Any]) -> None:
        msg = convert.dict_to_msg(TOPIC_TYPES[topic], fields)
        self._log(topic, TOPIC_TYPES[topic], serialize_message(msg))

    def _log(self, topic: str, type_: str, data: bytes) -> None:
        if self.log is None:
            return
        try:
            self.log.write(topic, type_, data, self._t_ns)
        except (LogError, OSError) as exc:
            self.log_.error(f"log write failed, logging stops: {exc}")
            self.log = None
            self._log_failed = True

    def _drop(self, topic: str, reason: str) -> None:
        self._flush_input()  # the dropped message itself comes first in the log
        reason = records.clip(reason)
        self._drops += 1
        self.log_.warning(f"dropped ({topic}): {reason}")
        self._publish_own(T_DROPPED, {"stamp": records.time_fields(self._t_ns / 1e9),
                                      "topic": topic, "reason": reason})

    def close(self) -> None:
        """Close the log (cleanup, shutdown); the node may be configured again."""
        self._reload_worker.shutdown(wait=False, cancel_futures=True)
        if self.log is not None:
            self.log.close()
            self.log = None


# --------------------------------------------------------------------------- entry points


def main(argv: list[str] | None = None) -> int:
    """`rulelang-dispatcher [--managed] [--no-parameter-services] [--ros-args ...]`.

    Plain (the default): the node configures and activates itself at start, for a car
    without a lifecycle manager. `--managed`: a lifecycle node that waits, unconfigured, for
    a manager (dispatcher/ros/lifecycle.py). SIGINT and SIGTERM shut it down as a lifecycle
    shutdown: an active node kills its nets and sends the safe command before it exits."""
    try:
        ros_env.require_messages()
    except ros_env.MessagesMissing as exc:
        print(f"rulelang-dispatcher: {exc}", file=sys.stderr)
        return 2
    flags, args = split_flags(sys.argv if argv is None else argv)
    managed = "--managed" in flags
    # rclpy's own signal handler would shut the context down first, and a safe command
    # can no longer be published then: the signals become a stop request instead.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    stop.install()
    # Parameter services on: `ros2 param list/describe/get` work. Their cost in reaction
    # time is measured (benchmarks/bench_ros_latency.py); `--no-parameter-services` saves it.
    services = "--no-parameter-services" not in flags
    node: Node = ManagedDispatcher(NODE_NAME, start_parameter_services=services) if managed \
        else Node(NODE_NAME, start_parameter_services=services)
    dispatcher: Dispatcher | None = None
    code = 0
    try:
        if managed:
            print("rulelang-dispatcher: managed node "
                  f"{node.get_fully_qualified_name()}, unconfigured", flush=True)
        else:
            dispatcher = Dispatcher(node)
            if dispatcher.gate.dev:
                print("rulelang-dispatcher: WARNING: " + dispatcher.gate.describe(),
                      file=sys.stderr, flush=True)
            dispatcher.activate()
            print(f"rulelang-dispatcher: running bundle {dispatcher.version}; log: "
                  f"{dispatcher.log.dir if dispatcher.log else 'none'}", flush=True)
        executor = rclpy.executors.SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.requested:
            executor.spin_once(timeout_sec=SPIN_TIMEOUT)
    except StartupError as exc:
        print(f"rulelang-dispatcher: {exc}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if isinstance(node, ManagedDispatcher):
            if node.dispatcher is not None and rclpy.ok():
                node.trigger_shutdown()
        elif dispatcher is not None:
            if dispatcher.active and rclpy.ok():
                dispatcher.deactivate()
            dispatcher.close()
        node.destroy_node()
        if rclpy.ok():
            rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
