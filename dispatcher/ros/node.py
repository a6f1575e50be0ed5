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
import os
import queue
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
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

from dispatcher.deploy.bundle import LoadedBundle, load_for_dispatch
from dispatcher.deploy.policy import Action, Gatekeeper, PolicyError, Refused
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
    SAFE_STATE,
    T_HEARTBEAT,
)
from dispatcher.engine.heartbeat import RESUMED as HB_RESUMED
from dispatcher.log.mcaplog import (
    LogError,
    LogWriter,
    bag_file,
    in_use,
    regenerate_metadata,
    was_finished,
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
    accepted_stamps,
    local_name,
    read_dispatcher_log,
)
from dispatcher.log.replay import ReplayResult, record_effect, record_status
from dispatcher.ros import convert
from dispatcher.ros import diagnostics as ros_diag
from dispatcher.ros import env as ros_env
from dispatcher.ros import graph as ros_graph
from dispatcher.ros import params as ros_params
from dispatcher.ros import qos as ros_qos
from dispatcher.ros.lifecycle import ManagedDispatcher
from dispatcher.ros.qos import HEARTBEAT_QOS, LATCHED, RELIABLE, STATUS_QOS
from dispatcher.ros.resume import RESUMED, ResumeOutcome
from dispatcher.ros.resume import rebuild as rebuild_state
from rulecore.bindings import endpoint_name

NODE_NAME = "rulelang_dispatcher"
SNAPSHOT_RATE = 10.0  # Hz, at most, for snapshots on change
MAX_PENDING_RELOADS = 4  # reload requests waiting for the worker; more are refused at once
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


def _log_qos(qos: Any) -> tuple[str, str, int] | None:
    """A binding's declared QoS (rulecore.netmodel.Qos) as the log records it."""
    if qos is None:
        return None
    reliability, durability, depth = qos.resolved()
    return str(reliability), str(durability), int(depth)


class StartupError(Exception):
    """The node cannot start (bad parameters, no nets); the text is for the user."""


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
        self.bundle = self._load_initial(p["nets"], p["params"])
        self.version = self.bundle.version
        self._start_nets = self._start_list(ros_params.declare_start(
            node, list(self.bundle.bundle.start)))
        self._safe = self._safe_command(str(p["safe_command"]))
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
        self._reload_signal = node.create_guard_condition(self._apply_reloads)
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
        self.log = self._open_log(p["log"])  # last of what can fail: no half-made log then
        self._log_requested = self.log is not None
        self._restarted_after = self._crashed_predecessor()
        self._guard_from = self._restore_replay_guard()
        self._bundle_topics: dict[str, str] = {}  # subscribed at activation
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # Diagnostics run from configure on: an inactive node reports that it is inactive.
        self._diag_timer = node.create_timer(max(0.1, float(p["diagnostics_period"])),
                                             self._publish_diagnostics, clock=self._steady)
        self._start_heartbeat(float(p["heartbeat_period"]), self._steady)
        self._wire_names: dict[str, str] = {}  # control topic -> its resolved name
        self.restoring: ReplayResult | None = None  # set while a crash resume drives the engine
        self.resume: ResumeOutcome | None = None
        # After a crash, the state is rebuilt from the dead dispatcher's log at configure (the
        # config record says so); activation then carries on from it instead of starting.
        if self._restarted_after and p["resume"]:
            self.resume = self._resume(self._restarted_after)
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
        for topic, handler in ((T_RUN, self._on_run), (T_KILL, self._on_kill),
                               (T_RELOAD, self._on_reload)):
            # Requests are logged as authorised (owner and priority of the policy) by their
            # handler, refused ones as drops: a replay carries out exactly what this did.
            self._entities.append(("subscription", node.create_subscription(
                convert.message_class(TOPIC_TYPES[topic]), local_name(topic),
                partial(self._on_raw, topic, TOPIC_TYPES[topic], handler, log_raw=False),
                RELIABLE, raw=True, event_callbacks=SUB_EVENTS)))
        self._entities.append(("timer", node.create_timer(
            max(0.1, self._snapshot_period), self._periodic_snapshot, clock=self._steady)))
        # Snapshots on change, coalesced to at most SNAPSHOT_RATE a second (a burst of
        # firings is one snapshot, and the reaction path never waits for one).
        self._entities.append(("timer", node.create_timer(
            1.0 / SNAPSHOT_RATE, self._changed_snapshot, clock=self._steady)))
        self._entities.append(("timer", node.create_timer(
            WIRE_CHECK_PERIOD, self._check_wire, clock=self._steady)))
        self.active = True
        self._tick()
        self._log_lifecycle("activate")
        start = self._start_nets
        if self.resume is None:
            self._step(lambda: self._start(start))
        else:  # after a crash: the state rebuilt from the dead dispatcher's log carries on
            self._announce_resume(self.resume)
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
        self._publish_snapshot()
        self.log_.info(f"inactive: killed {', '.join(names) or 'nothing'}; safe command "
                       f"{self._safe[0] if self._safe else 'none'} sent")

    def _kill_all(self, names: list[str]) -> None:
        for name in names:
            # Logged as a kill request so that a replay kills the same nets at the same time.
            self._log_message(T_KILL, {"net": name, "instance": 0, "owner": LIFECYCLE_OWNER,
                                       "priority": LIFECYCLE_PRIORITY})
            self.engine.request_kill(name, owner=LIFECYCLE_OWNER, priority=LIFECYCLE_PRIORITY)

    def _safe_command(self, name: str) -> tuple[str, str, str] | None:
        """(command, topic, type) of the `safe_command` parameter; None for ''."""
        if not name:
            self.log_.warning("safe_command is empty: deactivation sends no command")
            return None
        binding = self.bundle.bundle.commands.get(name)
        if binding is None and name == ros_params.DEFAULT_SAFE_COMMAND:
            self.log_.warning(f"the bundle has no command {name!r}: deactivation sends no "
                              "command (set safe_command to one of its commands)")
            return None
        if binding is None:
            raise StartupError(f"safe_command {name!r} is not a command of the bundle (known: "
                               f"{', '.join(sorted(self.bundle.bundle.commands)) or 'none'})")
        return name, binding[0], binding[1]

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

    def _load_initial(self, nets: str, params: str) -> LoadedBundle:
        loaded = load_for_dispatch(nets, params or None, trust=self.gate.trust)
        if self.gate.trust is not None and loaded.problems and not loaded.bundle.programs:
            raise StartupError(f"cannot load the nets from {nets!r}: "
                               + "; ".join(loaded.problems))
        for text in loaded.errors:
            self.log_.error(text)
        for d in loaded.bundle.diagnostics:
            if d.severity != "error":
                self.log_.warning(f"{d.location}: {d.message}")
        # A bad net file is reported and the others run (the loader's promise); a bundle
        # without nets, or parameters that do not fit, cannot run at all.
        if loaded.problems or not loaded.bundle.programs:
            raise StartupError("; ".join(loaded.problems)
                               or f"no net could be loaded from {nets!r}")
        return loaded

    def _open_log(self, value: str) -> LogWriter | None:
        if value == "none":
            return None
        path = Path(value) if value else Path("rulelang_logs") / (
            time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}")
        try:
            log = LogWriter(path)
            # Recorded with the QoS they are offered with (the snapshot is latched), so
            # `ros2 bag play` offers the same; commands with their binding's QoS.
            for topic, type_ in TOPIC_TYPES.items():
                log.add_topic(topic, type_, ("reliable", "transient_local", 1)
                              if topic == T_SNAPSHOT else None)
            for topic, (type_, _) in sorted(self._pubs.items()):
                log.add_topic(topic, type_, _log_qos(self._command_qos.get(topic)))
        except LogError as exc:
            raise StartupError(str(exc)) from None
        return log

    def _start_list(self, names: list[str]) -> list[str]:
        unknown = [n for n in names if n not in self.bundle.bundle.programs]
        if unknown:
            raise StartupError(f"cannot start {', '.join(unknown)}: not in the bundle")
        return names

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

    def _protected(self) -> frozenset[str]:
        """The nets that keep the executive alive: the start tasks and the selector."""
        return frozenset(self.bundle.bundle.start) | {
            n for n, prog in self.bundle.bundle.programs.items() if prog.net.kind == "selector"}

    def _authorise(self, action: Action, topic: str, fields: dict[str, Any],
                   net: str) -> tuple[str, int] | None:
        """The owner and priority of a request the policy grants; None (dropped) if not.
        The authorised request is logged (with that owner and priority)."""
        try:
            # The signature covers the topic as this node hears it (its namespace included):
            # a request signed for one car does not verify at another car on the domain.
            wire = self._wire_names.get(topic)
            if wire is None:
                wire = self._wire_names[topic] = self.node.resolve_topic_name(local_name(topic))
            who = self.gate.authorise(action, wire, fields, net, self._protected())
        except Refused as exc:
            key = records.name_of(fields.get("key_id", ""))
            self._drop(topic, f"{exc} (key {key}, net {records.name_of(net)})")
            return None
        if topic != T_RELOAD:
            logged = dict(fields, owner=who.owner, priority=who.priority)
            self._log_message(topic, logged)
        else:
            self._log_message(topic, fields)
        return who.owner, who.priority

    def _on_run(self, topic: str, fields: dict[str, Any]) -> None:
        try:
            order = records.run_order(fields)
        except records.ConvertError as exc:
            self._drop(topic, str(exc))
            return
        if order.net not in self.engine.nets:
            self._drop(topic, f"run request for unknown net {records.name_of(order.net)} "
                       f"(known: {records.clip(', '.join(sorted(self.engine.nets)))})")
            return
        who = self._authorise("run", topic, fields, order.net)
        if who is None:
            return
        order = records.RunOrder(order.net, who[0], who[1], order.mode, order.args)
        self._step(lambda: self._run(order))

    def _run(self, order: records.RunOrder) -> None:
        if self.heartbeat_state == SAFE_STATE:  # the operator takes over
            self.log_.warning(f"safe state ended by a run of {order.net} ({order.owner})")
            self.heartbeat_state = RUNNING
        self.engine.request_run(order.net, owner=order.owner, priority=order.priority,
                                mode=order.mode, args=order.args)

    def _on_kill(self, topic: str, fields: dict[str, Any]) -> None:
        try:
            order = records.kill_order(fields)
        except records.ConvertError as exc:
            self._drop(topic, str(exc))
            return
        if isinstance(order.target, str) and order.target not in self.engine.nets:
            self._drop(topic, f"kill request for unknown net {records.name_of(order.target)}")
            return
        running = {i["instance"]: i["net"] for i in self.engine.instances()}
        if isinstance(order.target, int) and order.target not in running:
            self._drop(topic, f"kill request for instance {order.target}, which is not running")
            return
        net = order.target if isinstance(order.target, str) else str(running[order.target])
        who = self._authorise("kill", topic, fields, net)
        if who is None:
            return
        order = records.KillOrder(order.target, who[0], who[1])
        self._step(lambda: self._kill(order))

    def _kill(self, order: records.KillOrder) -> None:
        self.engine.request_kill(order.target, owner=order.owner, priority=order.priority)

    def _start(self, names: list[str]) -> None:
        for name in names:
            # Logged as a run request so that a replay starts the same nets at the same time.
            self._log_message(T_RUN, {"net": name, "owner": "dispatcher", "priority": 0,
                                      "mode": "parallel", "args_json": ""})
            self.engine.request_run(name, owner="dispatcher")

    # ------------------------------------------------------------------ reload

    def _on_reload(self, topic: str, fields: dict[str, Any]) -> None:
        """Authorise on the executor thread; read and verify on the worker; answer always."""
        path = str(fields.get("path", "")) or str(self._nets_param())
        request_id = records.clip(str(fields.get("request_id", "")), records.MAX_NAME)
        if self._authorise("reload", topic, fields, "") is None:
            self._answer_reload(request_id, [f"reload of {records.name_of(path)} refused: "
                                             "the request is not authorised (see /rulelang/"
                                             "dropped)"])
            return
        if self._reloads_pending >= MAX_PENDING_RELOADS:
            self._answer_reload(request_id, [f"reload refused: {self._reloads_pending} "
                                             "reloads are being read already"])
            return
        self._reloads_pending += 1
        params, trust = self._params_param() or None, self.gate.trust

        def read() -> Any:
            return load_for_dispatch(path, params, trust=trust)

        def finished(future: concurrent.futures.Future[Any]) -> None:
            self._reload_done.put((request_id, path, future))
            self._reload_signal.trigger()

        self._reload_worker.submit(read).add_done_callback(finished)

    def _apply_reloads(self) -> None:
        """On the executor thread: swap in every bundle the worker has read."""
        self._tick()
        while True:
            try:
                request_id, path, future = self._reload_done.get_nowait()
            except queue.Empty:
                return
            self._reloads_pending -= 1
            try:
                loaded: LoadedBundle = future.result()
                errors = [records.clip(e) for e in loaded.errors]
            except Exception as exc:  # noqa: BLE001 - every request gets an answer
                errors = [records.clip(f"cannot read the bundle: {exc!r}")]
            self._finish_reload(request_id, path, loaded if not errors else None, errors)

    def _finish_reload(self, request_id: str, path: str, loaded: LoadedBundle | None,
                       errors: list[str]) -> None:
        previous = self.version
        if loaded is not None:
            try:
                self._step(lambda: self.engine.swap(loaded.bundle.programs.values(),
                                                    loaded.params))
            except (ProgramError, ParamError) as exc:
                errors = [records.clip(str(exc))]
        if errors or loaded is None:
            self.log_.error(f"reload of {records.name_of(path)} refused; bundle {previous} "
                            "stays active: " + records.clip("; ".join(errors)))
        else:
            self.bundle, self.version = loaded, loaded.version
            events_qos, commands_qos = ros_qos.binding_qos(
                p.net for p in loaded.bundle.programs.values())
            # New subscriptions follow the new bundle; endpoints that exist keep theirs.
            self._event_qos.update(events_qos)
            self._command_qos.update(commands_qos)
            self._relative |= loaded.bundle.relative
            self._make_command_publishers(loaded)
            self._subscribe_bundle(loaded)
            self._log_config()
            self.log_.info(f"reloaded: bundle {self.version} from {loaded.directory} is active "
                           "for new runs")
            self._snapshot_due = True
        self._answer_reload(request_id, errors, previous)
        if self._snapshot_due:
            self._snapshot_due = False
            self._publish_snapshot()

    def _answer_reload(self, request_id: str, errors: list[str],
                       previous: str | None = None) -> None:
        result = {"stamp": records.time_fields(self._t_ns / 1e9), "request_id": request_id,
                  "accepted": not errors, "bundle_version": self.version,
                  "previous_version": previous or self.version, "errors": errors[:20]}
        self._publish_own(T_RELOAD_RESULT, result)

    def _nets_param(self) -> str:
        return str(self.node.get_parameter("nets").value)

    def _params_param(self) -> str:
        return str(self.node.get_parameter("params").value)

    def _crashed_predecessor(self) -> str:
        """The newest other log beside ours, if its dispatcher died without closing it: this
        start is then a restart after a crash, and the log says so."""
        if self.log is None:
            return ""
        here = self.log.dir.resolve()
        # A log another running dispatcher holds is not a predecessor (its writer is alive).
        others = [d for d in here.parent.iterdir()
                  if d.is_dir() and d.resolve() != here and bag_file(d).is_file()
                  and not in_use(d)]
        if not others:
            return ""
        newest = max(others, key=lambda d: bag_file(d).stat().st_mtime)
        if was_finished(newest):
            return ""
        self.log_.warning(f"restarting after a crash: the previous log {newest} was not closed")
        try:  # its metadata.yaml was as stale as its last refresh: current from the MCAP now
            regenerate_metadata(newest)
        except LogError as exc:
            self.log_.warning(f"cannot bring {newest}/metadata.yaml up to date: {exc}")
        return str(newest)

    def _restore_replay_guard(self) -> list[str]:
        """Seed the replay guard with the newest stamp per key that the logs beside ours
        recorded as accepted, so a request replayed across a restart (a crash or not) is
        still a replay. Only logs written to within two replay windows can matter: a stamp
        is at most one window ahead of the dispatcher that accepted it, and a replay is
        refused anyway once its stamp is one window behind now. Without a log
        (`log:=none`) there is nothing to rebuild from (docs/security.md)."""
        guard = self.gate.guard
        if guard is None or self.log is None:
            return []
        since = time.time() - 2 * guard.policy.window_s
        here = self.log.dir.resolve()
        used: list[str] = []
        for d in sorted(here.parent.iterdir()):
            try:
                if d.resolve() == here or bag_file(d).stat().st_mtime < since:
                    continue
                stamps = accepted_stamps(read_dispatcher_log(d))
            except (OSError, LogError):
                continue  # not a log (or not readable): it cannot have accepted anything
            guard.remember(stamps)
            used.append(str(d))
        if used:
            self.log_.info(f"replay guard: the newest accepted stamps of {len(guard.last_stamp)}"
                           f" keys rebuilt from {', '.join(used)}")
        return used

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

    # ------------------------------------------------------------------ engine ports

    # ------------------------------------------------------------------ crash resume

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

    def _resume(self, predecessor: str) -> ResumeOutcome:
        outcome = rebuild_state(self, predecessor)
        self._tick()  # back to the node clock
        if outcome.kind != RESUMED:
            # Nothing of a half-rebuilt state survives: a fresh engine, no subscriptions.
            self._queue.clear()
            self._versions.clear()
            self.engine = self._make_engine()
        return outcome

    def _announce_resume(self, outcome: ResumeOutcome) -> None:
        """Say what the resume did (log, status, heartbeat), then carry on."""
        self._tick()
        if outcome.kind == RESUMED:
            self.heartbeat_state = HB_RESUMED
            running = ", ".join(f"{i['net']}#{i['instance']} {i['marking']}"
                                for i in outcome.instances) or "no net"
            self.log_.warning(f"resumed after a crash from {outcome.source}: {running}")
            for i in outcome.instances:
                self._publish_own(T_STATUS, self._node_status(
                    "resumed", i["net"], i["instance"], i["marking"],
                    f"rebuilt from {outcome.source}", i.get("owner", "")))
            # Subscriptions of the rebuilt nets, then timers that expired meanwhile fire.
            self._step(self.engine.advance)
        else:
            self.heartbeat_state = SAFE_STATE
            self.log_.error(f"SAFE STATE after a crash: {outcome.reason}; no net runs until "
                            "an authorised run request")
            self._publish_own(T_STATUS, self._node_status(
                "safe_state", "dispatcher", 0, [], records.clip(outcome.reason)))
        self._heartbeat()
        self._publish_snapshot()

    def _node_status(self, event: str, net: str, instance: int, marking: list[str],
                     detail: str, owner: str = "") -> dict[str, Any]:
        return {"stamp": records.time_fields(self._t_ns / 1e9), "event": event,
                "instance": instance, "net": net, "owner": owner, "parent": 0,
                "marking": list(marking), "transition": "", "cause": "resume",
                "detail": detail, "bundle_version": self.version}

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
                self.log.add_topic(topic, type_, _log_qos(self._event_qos.get(topic)))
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

    def _check_wire(self) -> None:
        """What DDS never delivers, reported like a drop (stderr, log, /rulelang/dropped)
        and counted for the snapshot: incompatible QoS and messages DDS lost (the polled
        events), endpoints of another type on a bound topic (the ROS graph: DDS never
        matches them and this rmw sends no event for it; once per endpoint)."""
        for event in self._wire.poll():
            self._tick()
            counter = self.qos_incompatible if event.kind == ros_qos.QOS else self.dds_lost
            counter[event.topic] = counter.get(event.topic, 0) + event.count
            self._drop(event.topic, event.text)
            self._snapshot_due = True
        bound = [(t, self._endpoint_name(t), s.type, "publisher") for t, s in self._subs.items()]
        bound += [(t, self._endpoint_name(t), ty, "subscriber")
                  for t, (ty, _) in self._pubs.items()]
        for foreign in self._types.check(self.node, bound):
            self._tick()
            self.type_incompatible[foreign.topic] = self.type_incompatible.get(
                foreign.topic, 0) + 1
            self._drop(foreign.topic, foreign.reason())
            self._snapshot_due = True

    def _publish_snapshot(self) -> None:
        stats = dict(self.engine.stats)
        stats["qos_incompatible"] = sum(self.qos_incompatible.values())
        stats["type_incompatible"] = sum(self.type_incompatible.values())
        stats["dds_lost"] = sum(self.dds_lost.values())
        if self.gate.dev:  # loud: every monitor sees it
            stats["insecure_dev_mode"] = 1
        if self.heartbeat_state == SAFE_STATE:  # the latched snapshot tells a late joiner too
            stats["safe_state"] = 1
        if self.resume is not None and self.resume.kind == RESUMED:
            stats["resumed_instances"] = len(self.resume.instances)
        fields = records.snapshot_fields(self.engine.instances(), self._versions, self.version,
                                         self._t_ns / 1e9, stats)
        self._publish_own(T_SNAPSHOT, fields)

    def _changed_snapshot(self) -> None:
        # Only the snapshot: metadata.yaml is rewritten on the periodic timer alone (it may be
        # one period stale after a crash, as it says), not after every step the car makes.
        if self._snapshot_due:
            self._snapshot_due = False
            self._tick()
            self._publish_snapshot()

    def _periodic_snapshot(self) -> None:
        self._tick()
        self._publish_snapshot()
        if self.log is not None:  # metadata.yaml at most one period stale after a crash
            self.log.refresh_metadata()

    def _publish_diagnostics(self) -> None:
        health = ros_diag.Health(
            node=self.node.get_fully_qualified_name(),
            state="active" if self.active else "inactive",
            bundle_version=self.version, bundle_dir=str(self.bundle.directory),
            running=[i["net"] for i in self.engine.instances()], drops=self._drops,
            qos_incompatible=sum(self.qos_incompatible.values()),
            log_dir=str(self.log.dir) if self.log else "", log_failed=self._log_failed,
            stats=dict(self.engine.stats))
        fields = ros_diag.status_fields(health, self._drops_reported,
                                        records.time_fields(self._clock_ns() / 1e9))
        self._drops_reported = self._drops
        self._diag_pub.publish(convert.dict_to_msg(ros_diag.TYPE, fields))

    def close(self) -> None:
        """Close the log (cleanup, shutdown); the node may be configured again."""
        self._reload_worker.shutdown(wait=False, cancel_futures=True)
        if self.log is not None:
            self.log.close()
            self.log = None


# --------------------------------------------------------------------------- entry points


class StopRequest:
    """SIGINT and SIGTERM as a request that the spin loop honours between two callbacks.

    Not an exception raised from the handler (KeyboardInterrupt): Python runs a handler
    between any two bytecodes, so the exception would end whatever callback runs at that
    moment — a step whose commands went out but whose queued log writes (`_step`) did not,
    an engine firing between a state's entry and its command, a half-written log record.
    The log of such a run lacks a command the car got, and its replay differs (seen as an
    entry command missing right before a stop). A callback always finishes; the loop wakes at
    least every SPIN_TIMEOUT, so the shutdown is still prompt."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None

    def install(self) -> None:
        signal.signal(signal.SIGTERM, self)
        signal.signal(signal.SIGINT, self)  # also where a shell started us with it ignored


FLAGS = ("--managed", "--no-parameter-services")


def _split_flags(args: list[str]) -> tuple[set[str], list[str]]:
    """Our flags (before `--ros-args`) and the arguments left for rclpy."""
    end = args.index("--ros-args") if "--ros-args" in args else len(args)
    ours = {a for a in args[1:end] if a in FLAGS}
    return ours, [a for k, a in enumerate(args) if not (a in FLAGS and 0 < k < end)]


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
    flags, args = _split_flags(sys.argv if argv is None else argv)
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
