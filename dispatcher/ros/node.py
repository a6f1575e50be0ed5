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
               type on a bound topic — the ROS graph —, messages DDS lost; every reports.WIRE_CHECK_PERIOD);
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

import json
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import rclpy
import rclpy.context
import rclpy.executors
import rclpy.parameter
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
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
from dispatcher.engine.heartbeat import RUNNING
from dispatcher.engine.instance import InstanceView, views
from dispatcher.log.protocol import (
    LIFECYCLE_OWNER,
    T_CONFIG,
    T_KILL,
    T_LIFECYCLE,
    T_RELOAD,
    T_RUN,
    T_STATUS,
)
from dispatcher.log.replay import ReplayResult, record_effect, record_status
from dispatcher.ros import convert, requests, startup
from dispatcher.ros import env as ros_env
from dispatcher.ros import params as ros_params
from dispatcher.ros import resume as ros_resume
from dispatcher.ros.lifecycle import ManagedDispatcher
from dispatcher.ros.process import StopRequest, split_flags
from dispatcher.ros.recorder import Recorder
from dispatcher.ros.reload import Reloader
from dispatcher.ros.reports import Reports
from dispatcher.ros.resume import ResumeOutcome
from dispatcher.ros.startup import StartupError
from dispatcher.ros.stepper import Stepper
from dispatcher.ros.wiring import Wiring

NODE_NAME = "rulelang_dispatcher"
LIFECYCLE_PRIORITY = 2**31 - 1  # above any request: a deactivation kills every instance
SAFE_ACK_TIMEOUT = 2.0  # s a deactivation waits for reliable subscribers to get the command
# s it waits for a first subscriber when none is matched yet: the car's navigator exists, and
# under load DDS may match it (or even list it in the graph) only after the signal came.
SAFE_FIRST_MATCH = 1.0
SPIN_TIMEOUT = 0.25  # s: the executor wakes this often, so a signal is handled promptly


class Dispatcher:
    """The engine, its ports wired to topics and the log. Owns one rclpy node.

    Composed of parts that own their state and get what they need in their constructors
    (they see this object only as a `dispatcher.ros.host.Host`): the stepper (clock, steps,
    deadline timer), the recorder (the log), the wiring (every endpoint and its QoS), the
    reports (status, drops, snapshots, /diagnostics, wire checks) and the reloader (the
    reload worker). What stays here is what joins them: the engine and its ports, the
    bundle, the lifecycle."""

    def __init__(self, node: Node) -> None:
        """Configure: load and verify the bundle, make the publishers and the engine, open
        the log. Nothing is heard and no net runs until `activate()`."""
        self.node = node
        self.logger = node.get_logger()
        p = ros_params.declare(node)
        self.active = False
        try:
            self.gate = Gatekeeper.from_params(p["nets"], p["trusted_keys"], p["bundle_root"],
                                               p["policy"], bool(p["insecure_dev_mode"]))
        except PolicyError as exc:
            raise StartupError(str(exc)) from None
        if self.gate.dev:
            self.logger.warning("*** " + self.gate.describe() + ": never run a car like this ***")
        self.bundle = startup.load_initial(self.gate.trust, p["nets"], p["params"], self.logger)
        self.version = self.bundle.version
        self.start_nets = startup.start_list(self.bundle.bundle, ros_params.declare_start(
            node, list(self.bundle.bundle.start)))
        self.safe = startup.safe_command(self.bundle.bundle, str(p["safe_command"]),
                                         self.logger)
        self.snapshot_period = float(p["snapshot_period"])
        self.instance_versions: dict[int, str] = {}
        self.heartbeat_state = RUNNING
        self.restoring: ReplayResult | None = None  # set while a crash resume drives the engine
        self.resume: ResumeOutcome | None = None
        self.stepper = Stepper(node, self._record, self._next_deadline, self._on_deadline)
        self.recorder = Recorder(None, self.logger, lambda: self.stepper.t_ns)
        self.wiring = Wiring(node, self.bundle.bundle, self._on_car_message,
                             self.recorder.add_topic, self.drop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.reports = Reports(self, self.wiring, self.stepper, self.recorder, steady)
        # Reloads: read and verified on one worker thread, applied on the executor's.
        self.reloader = Reloader(self, self.reports, self.adopt)
        self.wiring.make_command_publishers(self.bundle.bundle)
        try:
            self.engine = self._make_engine()
        except (ParamError, ProgramError) as exc:
            raise StartupError(f"cannot run the bundle: {exc}") from None
        # Last of what can fail: no half-made log then.
        self.recorder.attach(startup.open_log(p["log"], self.wiring.command_endpoints()))
        self.restarted_after = ros_resume.crashed_predecessor(self.recorder.dir, self.logger)
        self.guard_from = ros_resume.restore_replay_guard(self.gate, self.recorder.dir,
                                                          self.logger)
        self.reports.start_diagnostics(float(p["diagnostics_period"]))
        self._start_heartbeat(float(p["heartbeat_period"]), steady)
        # After a crash, the state is rebuilt from the dead dispatcher's log at configure (the
        # config record says so); activation then carries on from it instead of starting.
        if self.restarted_after and p["resume"]:
            self.resume = ros_resume.resume(self, self.restarted_after)
            if self.resume.resumed:
                self.reports.resumed_instances = len(self.resume.instances)
        self.tick()
        self._log_config()
        self.logger.info(f"bundle {self.version} from {self.bundle.directory}: "
                         f"{len(self.bundle.bundle.programs)} nets; log: "
                         f"{self.recorder.dir or 'none'}")

    # ------------------------------------------------------------------ the parts' surface

    def running(self) -> list[InstanceView]:
        return views(self.engine.instances())

    def tick(self) -> None:
        self.stepper.tick()

    def seconds(self) -> float:
        return self.stepper.seconds()

    def step(self, action: Callable[[], None]) -> None:
        self.stepper.step(action)

    def drop(self, topic: str, reason: str) -> None:
        self.reports.drop(topic, reason)

    def log_message(self, topic: str, fields: dict[str, Any]) -> None:
        self.recorder.write_message(topic, fields)

    def publish(self, topic: str, fields: dict[str, Any]) -> None:
        self.reports.publish(topic, fields)

    def adopt(self, loaded: LoadedBundle) -> None:
        """An accepted reload: the new bundle for new runs; running instances finish on the
        version they started with."""
        self.bundle, self.version = loaded, loaded.version
        self.wiring.adopt(loaded.bundle)
        self.wiring.subscribe_bundle(loaded.bundle, self.engine.subscriptions())
        self._log_config()

    # ------------------------------------------------------------------ lifecycle

    def activate(self) -> None:
        """Subscribe the bundle's topics and the control plane, start the snapshot timers and
        the start nets."""
        self.wiring.subscribe_bundle(self.bundle.bundle, self.engine.subscriptions())
        # Requests are logged as authorised (owner and priority of the policy) by their
        # handler, refused ones as drops: a replay carries out exactly what this did.
        self.wiring.subscribe_control({
            T_RUN: partial(self._on_request, partial(requests.on_run, self)),
            T_KILL: partial(self._on_request, partial(requests.on_kill, self)),
            T_RELOAD: partial(self._on_request, self.reloader.on_reload)})
        self.reports.start(self.snapshot_period)
        self.active = True
        self.tick()
        self._log_lifecycle("activate")
        start = self.start_nets
        if self.resume is None:
            self.step(lambda: requests.start(self, start))
        else:  # after a crash: the state rebuilt from the dead dispatcher's log carries on
            ros_resume.announce_resume(self, self.resume, self.reports)
        self.logger.info(f"active: started {', '.join(start) or 'none'}; "
                         f"{self.gate.describe()}")

    def deactivate(self) -> None:
        """Kill every instance (their `finally` actions run), send the safe command, and stop
        reacting: no input, request or timer reaches the engine until `activate()`."""
        self.tick()
        # The nets nothing started first (the start task): their sub-nets go with them, as
        # killed by their parent. Killing the selector on its own first would be a kill from
        # outside, which the start task answers with its own safe state and a user error.
        running = sorted(self.running(), key=lambda i: i.parent is not None)
        names = list(dict.fromkeys(i.net for i in running))
        self.step(lambda: self._kill_all(names))
        self._log_lifecycle("deactivate")  # after the kills' own commands, before the safe one
        self._send_safe_command()
        self.active = False
        self.reports.stop()
        self.wiring.unsubscribe_all()
        self.stepper.cancel()
        self.reports.publish_snapshot()
        self.logger.info(f"inactive: killed {', '.join(names) or 'nothing'}; safe command "
                         f"{self.safe[0] if self.safe else 'none'} sent")

    def _kill_all(self, names: list[str]) -> None:
        for name in names:
            # Logged as a kill request so that a replay kills the same nets at the same time.
            self.log_message(T_KILL, {"net": name, "instance": 0, "owner": LIFECYCLE_OWNER,
                                      "priority": LIFECYCLE_PRIORITY})
            self.engine.request_kill(name, owner=LIFECYCLE_OWNER, priority=LIFECYCLE_PRIORITY)

    def _send_safe_command(self) -> None:
        if self.safe is None:
            return
        name, topic, type_ = self.safe
        try:
            data = serialize_message(convert.dict_to_msg(type_, {}))
            pub = self.wiring.publisher(topic, type_)
        except records.ConvertError as exc:
            self.logger.error(f"safe command {name!r} not sent: {exc}")
            return
        # On shutdown the process ends next: a subscriber the graph lists but DDS has not
        # matched yet (discovery is not symmetric) would never get it, nor would one whose
        # acknowledgement is still out. Both waits share SAFE_ACK_TIMEOUT.
        start = time.monotonic()
        until = start + SAFE_ACK_TIMEOUT
        resolved = pub.topic_name

        def unmatched() -> bool:
            matched = pub.get_subscription_count()
            return matched < self.node.count_subscribers(resolved) or (
                matched == 0 and time.monotonic() < start + SAFE_FIRST_MATCH)

        while unmatched() and time.monotonic() < until:
            time.sleep(0.01)
        sent_to = pub.get_subscription_count()
        pub.publish(data)
        self.recorder.write(topic, type_, data)
        pub.wait_for_all_acked(Duration(seconds=max(0.05, until - time.monotonic())))
        # A subscriber matched after the command went out (volatile: it never got it) gets
        # it again, within the same budget: an emergency stop twice is harmless.
        while time.monotonic() < until:
            if pub.get_subscription_count() > sent_to:
                sent_to = pub.get_subscription_count()
                pub.publish(data)
                pub.wait_for_all_acked(Duration(seconds=max(0.05, until - time.monotonic())))
            elif not unmatched():
                break
            time.sleep(0.01)

    def _log_lifecycle(self, transition: str) -> None:
        """A lifecycle record: replay then knows that the safe command after a deactivate
        came from the node, not from a net."""
        safe = {"command": self.safe[0], "topic": self.safe[1], "fields": {}} \
            if self.safe and transition == "deactivate" else None
        self.log_message(T_LIFECYCLE, {"data": json.dumps(
            {"lifecycle": transition, "safe_command": safe}, sort_keys=True)})

    def destroy(self) -> None:
        """Cleanup: every endpoint and timer this object made (the node lives on)."""
        if self.active:
            self.deactivate()
        self.wiring.destroy()
        self.reports.destroy()

    def close(self) -> None:
        """Close the log (cleanup, shutdown); the node may be configured again."""
        self.reloader.close()
        self.recorder.close()

    # ------------------------------------------------------------------ heartbeat

    def _start_heartbeat(self, period: float, steady: Clock) -> None:
        """The dispatcher's side of the heartbeat contract: from the executor thread, so a
        heartbeat means alive and reacting (a blocked executor stops the car too)."""
        self.node.create_timer(max(0.01, period), self.heartbeat, clock=steady)
        self.heartbeat()

    def heartbeat(self) -> None:
        self.wiring.publish_heartbeat(self.stepper.clock_ns(), self.heartbeat_state)

    # ------------------------------------------------------------------ time and steps

    def _record(self, topic: str, type_: str, data: bytes) -> None:
        self.recorder.write(topic, type_, data)

    def _next_deadline(self) -> float | None:
        return self.engine.next_deadline()

    def _on_deadline(self) -> None:
        if not self.active:
            return
        self.tick()
        self.step(self.engine.advance)

    # ------------------------------------------------------------------ inputs

    def _on_car_message(self, topic: str, type_: str, data: bytes) -> None:
        self._on_raw(topic, type_, self._on_input, data, log_raw=True)

    def _on_request(self, handler: Callable[[str, dict[str, Any]], None], topic: str,
                    type_: str, data: bytes) -> None:
        self._on_raw(topic, type_, handler, data, log_raw=False)

    def _on_raw(self, topic: str, type_: str, handler: Callable[[str, dict[str, Any]], None],
                data: bytes, log_raw: bool = True) -> None:
        """Every subscription: decode, hand on, log the bytes as received; never raise.
        The input's record is written right after the step's commands went out (not before:
        that is on the reaction path), and before anything else the step wrote."""
        if not self.active:
            return  # inactive (lifecycle): the node does not react
        self.tick()
        if log_raw:
            self.stepper.hold_input(topic, type_, data)
        try:
            msg = deserialize_message(data, convert.message_class(type_))
            fields = convert.msg_to_dict(msg)
        except Exception as exc:  # noqa: BLE001 - any decoding failure means: drop it
            self.drop(topic, f"malformed {type_} message ({len(data)} bytes): "
                      f"{str(exc).split(',')[0]}")
            return
        try:
            handler(topic, fields)
        except Exception as exc:  # noqa: BLE001 - a bug must not stop the dispatcher
            self.logger.error(f"while handling a message on {topic}: {exc!r}")
        finally:
            self.stepper.flush_input()

    def _on_input(self, topic: str, fields: dict[str, Any]) -> None:
        self.step(lambda: self.engine.on_message(topic, fields))

    # ------------------------------------------------------------------ config record

    def _log_config(self) -> None:
        """What a replay needs besides the inputs: the bundle and its parameters (and, after a
        crash, which log the dead dispatcher left)."""
        config = {"bundle": str(self.bundle.directory.resolve()), "version": self.version,
                  "params": self.bundle.params, "node": NODE_NAME,
                  "fully_qualified_name": self.node.get_fully_qualified_name(),
                  "restarted_after_crash": self.restarted_after,
                  "resumed_from": self.restarted_after if self.resume is not None
                  and self.resume.resumed else "",
                  "resume": self.resume.to_json() if self.resume is not None else None,
                  "security": self.gate.describe(), "signed_by": self.bundle.signed_by,
                  "replay_guard_from": self.guard_from}
        self.log_message(T_CONFIG, {"data": json.dumps(config, sort_keys=True, default=str)})

    # ------------------------------------------------------------------ engine and its ports

    def _make_engine(self) -> Engine:
        return Engine(self.bundle.bundle.programs.values(), clock=self.stepper.seconds,
                      on_effect=self._on_effect, on_status=self._on_status,
                      on_receptivity=self._on_receptivity, params=self.bundle.params,
                      on_drop=self._on_drop)

    def set_engine_time(self, seconds: float) -> None:
        """The engine's clock during a resume: the logged times of the dead dispatcher."""
        self.stepper.set_time(seconds)

    def fresh_engine(self, seconds: float) -> None:
        """A new, empty engine whose clock starts at `seconds` (a resume replays from there)."""
        self.set_engine_time(seconds)
        self.engine = self._make_engine()

    def reset_engine(self) -> None:
        """A new, empty engine; nothing of the old one's work or instances survives."""
        self.stepper.discard()
        self.instance_versions.clear()
        self.engine = self._make_engine()

    def _on_effect(self, effect: Effect) -> None:
        if self.restoring is not None:  # a resume: decided again, not sent again
            record_effect(self.restoring, effect)
            return
        try:
            msg = convert.dict_to_msg(effect.type, effect.fields)
            pub = self.wiring.publisher(effect.topic, effect.type)
        except records.ConvertError as exc:
            self.drop(effect.topic, f"command {effect.command!r} of {effect.net} not sent: {exc}")
            return
        data = serialize_message(msg)  # once, for the wire and for the log
        pub.publish(data)  # at once: the reaction time ends here; the log write can wait
        self.stepper.defer(lambda: self.recorder.write(effect.topic, effect.type, data))

    def _on_status(self, status: Status) -> None:
        versions = self.instance_versions
        if self.restoring is not None:
            record_status(self.restoring, status)
            if status.instance is not None and status.kind == "started":
                versions[status.instance] = self.version
            elif status.instance is not None and status.kind in ("ended", "killed"):
                versions.pop(status.instance, None)
            return
        if status.instance is not None:
            if status.kind == "started":
                versions[status.instance] = self.version
            version = versions.get(status.instance, self.version)
            if status.kind in ("ended", "killed"):
                versions.pop(status.instance, None)
        else:
            version = self.version
        fields = records.status_fields(status, version)
        # Published right after the step (commands of the same step go out first).
        self.stepper.defer(lambda: self.reports.publish(T_STATUS, fields))
        if status.kind == "error":
            self.logger.warning(f"{status.net}: {status.detail}")
        self.reports.changed()

    def _on_drop(self, drop: Drop) -> None:
        if self.restoring is not None:  # reported when it first happened
            return
        # An impossible value (NaN, infinity, outside its `valid` range): logged, reported.
        self.stepper.defer(lambda: self.drop(drop.topic, drop.reason))

    def _on_receptivity(self, r: Receptivity) -> None:
        # Subscriptions change only after the engine step (callbacks must not re-enter it).
        self.stepper.defer(lambda: self.wiring.apply_receptivity(r))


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
    node: Node = ManagedDispatcher(NODE_NAME, Dispatcher,
                                                       start_parameter_services=services) if managed \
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
                  f"{dispatcher.recorder.dir or 'none'}", flush=True)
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
