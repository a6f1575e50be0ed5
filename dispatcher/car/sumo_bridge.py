"""`rulelang-sumo-bridge`: the SUMO bridge as a ROS 2 node — every car module of rules/car.rl
played from an Eclipse SUMO simulation, against a running `rulelang-dispatcher` with
`use_sim_time:=true` (docs/drive.md, "Over ROS 2").

    rulelang-sumo-bridge WORLD --nets NETS [--seed N] [--report FILE] [--log LOG]
        [--dispatcher /rulelang_dispatcher] [--wait 60] [--samples] [--ros-args ...]

One run of the world with the executive's closed loop (`dispatcher.sim.sumo.loop`, the same
loop, bridge and detectors as the in-process mode) whose executive is the dispatcher process.

Options:
  WORLD         the world file (worlds/*/world.yaml) or its folder
  --nets        the bundle the dispatcher runs (a deploy target, a bundle or a compiled
                folder): the topics, their message types and QoS come from its bindings
  --seed        SUMO's seed                                                         [1]
  --report      write the run (as `rulelang drive` reports one) as JSON to this file
  --log         the dispatcher's log folder, named in the report (the run's log)
  --dispatcher  the dispatcher node (its parameter service is the lock-step barrier)
                                                                   [/rulelang_dispatcher]
  --wait        seconds to wait for the dispatcher before giving up                 [60]
  --samples     keep the run's samples in the report (for its figure)
  --step-timeout seconds one barrier waits for a live dispatcher before going on (the
                report counts them: `late_barriers`; lock-step is lost there)       [5]

Topics:
  published   /clock (rosgraph_msgs/Clock): SUMO's time, one step (0.1 s) at a time;
              every event topic of the bundle the bridge produces (localization/pose,
              local_nav/velocity, map_manager/*, event_monitor/*, user_gui/*), with the
              bundle's message type and QoS;
              /local_nav/safe_stop (std_msgs/String): the reason of a controlled stop
  subscribed  every command topic of the bundle (local_nav/*, map_manager/plan_route,
              event_monitor/request, user_gui/*), with its declared QoS;
              /rulelang/status (which behaviours run, for the figure);
              /rulelang/heartbeat (the heartbeat contract)
  client      DISPATCHER/get_parameters (rcl_interfaces/GetParameters), the barrier
Names as the dispatcher makes them (docs/ros2.md): car topics as the bindings wrote them
(relative ones resolve in this node's namespace), rulelang/status and rulelang/heartbeat
relative; /clock absolute.

Lock-step: SUMO waits for the dispatcher. Each step the bridge publishes /clock, then each car
message followed by a barrier — a parameter-service request, which the dispatcher's
single-threaded executor answers only after it has handled what arrived before it (its
subscriptions come before its services in each wait), so each message is handled at the
step's time, in the order the in-process loop delivers it, and the commands it caused are
here before the next one goes out. The commands are handed to the bridge in the order the
dispatcher sent them (their source timestamps), then SUMO steps. The decisions are then the
in-process mode's for the same world and seed (tests/test_drive_ros.py).

The heartbeat contract (docs/dispatcher.md): armed at the first heartbeat; no heartbeat for
HEARTBEAT_TIMEOUT s of steady time, or a `safe_state` one -> the local navigator brings the ego
to a controlled stop (COMFORT_DECEL) and keeps it there until heartbeats are back and the
dispatcher commands motion (follow_path / reduce_speed). Meanwhile SUMO runs at real time
with no barrier (nobody to wait for); the stop is in the report (`safe_stops`) and on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import rclpy
import rclpy.executors
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from dispatcher.deploy.bundle import load_for_dispatch
from dispatcher.deploy.loader import Bundle
from dispatcher.engine.heartbeat import (
    HEARTBEAT_TYPE,
    SAFE_STOP_TOPIC,
    SAFE_STOP_TYPE,
    T_HEARTBEAT,
    HeartbeatWatch,
)
from dispatcher.engine.records import time_fields
from dispatcher.log.protocol import T_STATUS, TOPIC_TYPES, local_name
from dispatcher.ros import convert
from dispatcher.ros import env as ros_env
from dispatcher.ros import qos as ros_qos
from dispatcher.ros.process import StopRequest
from dispatcher.ros.qos import PUB_EVENTS, SUB_EVENTS
from dispatcher.sim.sumo.bridge import Bridge
from dispatcher.sim.sumo.kinds import handled_kinds
from dispatcher.sim.sumo.loop import STEP
from rulecore.bindings import endpoint_name
from rulecore.car import SPEED_COMMANDS, VELOCITY_EVENT
from rulecore.errors import Interrupted

Commands = list[tuple[str, dict[str, Any]]]
# No QoS-event handlers (dispatcher/ros/qos.py PUB_EVENTS, SUB_EVENTS): each is one more
# waitable in every executor wait, and a wait per car message is the bridge's hot path.
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as rclpy reads it


class Stopped(Interrupted):
    """The bridge was asked to end (SIGINT/SIGTERM): raised by the executive between two
    steps, or while it waits for the dispatcher, never from the signal handler (which only
    sets the StopRequest: an exception there could cut a step anywhere, a message published
    and its barrier not, or SUMO mid-call)."""


class RosExecutive:
    """The loop's executive (dispatcher.sim.sumo.loop.Executive) on the other side of ROS 2:
    a dispatcher process, in lock-step with SUMO (see the module text)."""

    def __init__(self, node: Node, bundle: Bundle, dispatcher: str = "/rulelang_dispatcher",
                 log: str = "", step_timeout: float = 5.0,
                 stop: StopRequest | None = None) -> None:
        from rcl_interfaces.srv import GetParameters

        self.node, self.log, self.step_timeout = node, log, step_timeout
        self.stop = stop if stop is not None else StopRequest()
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(node)
        self.running: dict[int, str] = {}
        # The element kinds the bundle's behaviours handle: the map sends the others as
        # their fallback (kinds.yaml), as the in-process executive's does.
        self.handled = handled_kinds(bundle.programs.values())
        self.safe_stops: list[dict[str, Any]] = []
        self.late_barriers = 0  # barriers a live dispatcher did not answer in step_timeout
        self.watch = HeartbeatWatch()
        self.bridge: Bridge | None = None
        self.t = 0.0
        self._inbox: list[tuple[int, int, str, dict[str, Any]]] = []
        self._delivered = False
        self._received = 0
        self._paced_at: float | None = None
        events_qos, commands_qos = ros_qos.binding_qos(p.net for p in bundle.programs.values())
        # Car topics as the bindings wrote them (relative ones resolve in our namespace, as
        # the dispatcher's do); the control plane is the dispatcher's, relative too.
        relative = set(bundle.relative)
        if bundle.events.get(VELOCITY_EVENT, ("", ""))[0] in relative:
            relative.add(SAFE_STOP_TOPIC)  # the navigator's report, beside its velocity
        # What the dispatcher subscribes: every topic its nets bind (node.py).
        self.pubs: dict[str, tuple[str, Any]] = {}
        for prog in bundle.programs.values():
            for b in prog.bindings.values():
                if b.topic not in self.pubs:
                    self.pubs[b.topic] = (b.type, node.create_publisher(
                        convert.message_class(b.type), endpoint_name(b.topic, relative),
                        ros_qos.profile(events_qos.get(b.topic)), event_callbacks=PUB_EVENTS))
        self.topics = bundle.event_topics()  # the interface: event name -> topic
        self.commands = bundle.command_topics()
        # The bridge takes commands by their car.rl name; the interface gives the topics.
        self.names = {topic: name for name, (topic, _) in bundle.commands.items()}
        self.names.update({c.topic: c.name for p in bundle.programs.values()
                           for c in p.net.commands})
        self.subs = [node.create_subscription(
            convert.message_class(type_), endpoint_name(topic, relative), self._receiver(topic),
            ros_qos.profile(commands_qos.get(topic)), event_callbacks=SUB_EVENTS)
            for topic, type_ in sorted(
                self.commands.items())]
        node.create_subscription(convert.message_class(TOPIC_TYPES[T_STATUS]),
                                 local_name(T_STATUS),
                                 self._on_status, ros_qos.STATUS_QOS,
                                 event_callbacks=SUB_EVENTS)
        node.create_subscription(convert.message_class(HEARTBEAT_TYPE), local_name(T_HEARTBEAT),
                                 self._on_heartbeat, ros_qos.HEARTBEAT_QOS,
                                 event_callbacks=SUB_EVENTS)
        self._clock = node.create_publisher(convert.message_class("rosgraph_msgs/msg/Clock"),
                                            "/clock", CLOCK_QOS, event_callbacks=PUB_EVENTS)
        self._safe_pub = node.create_publisher(convert.message_class(SAFE_STOP_TYPE),
                                               endpoint_name(SAFE_STOP_TOPIC, relative),
                                               ros_qos.RELIABLE,
                                               event_callbacks=PUB_EVENTS)
        self._srv = GetParameters
        self._barrier = node.create_client(GetParameters,
                                           dispatcher.rstrip("/") + "/get_parameters")

    # ---- ROS callbacks

    def _receiver(self, topic: str) -> Any:
        def receive(msg: Any, info: dict[str, Any]) -> None:
            # The sender's clock orders the commands of different topics; arrival order
            # breaks ties (rmw gives no reception sequence number here).
            self._received += 1
            self._inbox.append((int(info.get("source_timestamp") or 0), self._received,
                                topic, convert.msg_to_dict(msg)))
        return receive

    def _on_status(self, msg: Any) -> None:
        s = convert.msg_to_dict(msg)
        if s["event"] == "started" and s["instance"]:
            self.running[int(s["instance"])] = str(s["net"])
        elif s["event"] in ("ended", "killed", "error") and s["instance"]:
            self.running.pop(int(s["instance"]), None)

    def _on_heartbeat(self, msg: Any) -> None:
        was = self.watch.stopped
        self.watch.beat(time.monotonic(), str(msg.frame_id))
        if self.watch.stopped and not was:
            self._safe_stop("the dispatcher declared its safe state")

    # ---- the heartbeat contract

    def _check_heartbeat(self) -> None:
        if self.watch.check(time.monotonic()):
            self._safe_stop(f"no dispatcher heartbeat for {self.watch.timeout:g} s")

    def _safe_stop(self, reason: str) -> None:
        self.safe_stops.append({"t": round(self.t, 3), "reason": reason})
        if self.bridge is not None:
            self.bridge.nav.halt = True
        self._safe_pub.publish(convert.dict_to_msg(SAFE_STOP_TYPE, {"data": reason}))
        print(f"rulelang-sumo-bridge: controlled stop at {self.t:.1f} s: {reason}",
              file=sys.stderr, flush=True)

    # ---- start

    def wait_ready(self, timeout: float) -> bool:
        """Hold the clock at 0 until the dispatcher hears every topic we publish, we hear its
        commands, its barrier service answers and its heartbeat arrived."""
        def ready() -> bool:
            self.publish_clock(0.0)
            return (self.watch.last is not None and self._barrier.service_is_ready()
                    and all(p.get_subscription_count() > 0 for _, p in self.pubs.values())
                    and all(s.get_publisher_count() > 0 for s in self.subs))

        if not self._spin_until(ready, timeout):
            return False
        settle = time.monotonic() + 0.3  # both sides of each match see each other
        return self._spin_until(lambda: time.monotonic() > settle, 1.0) or True

    def publish_clock(self, t: float) -> None:
        self._clock.publish(convert.dict_to_msg("rosgraph_msgs/msg/Clock",
                                                {"clock": time_fields(t)}))

    # ---- the loop's executive

    def begin(self, bridge: Bridge, t: float) -> Commands:
        self.bridge = bridge
        self.t = t
        return self._collect()

    def tick(self, t: float) -> Commands:
        if self.stop.requested:  # between two steps: the run ends here
            raise Stopped
        self.t = t
        self._delivered = False
        self._check_heartbeat()
        if self.watch.stopped:
            self._pace()
        else:
            self._paced_at = None
        self.publish_clock(t)
        return []

    def deliver(self, name: str, fields: dict[str, Any], t: float) -> Commands:
        pub = self.pubs.get(self.topics.get(name, ""))
        if pub is None:
            return []  # no net binds it: the dispatcher does not subscribe to it
        pub[1].publish(convert.dict_to_msg(pub[0], fields))
        self._delivered = True
        self._sync()
        return self._collect()

    def advance(self, t: float) -> Commands:
        if not self._delivered:  # a step without a message: its timers still fire now
            self._sync()
        return self._collect()

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.executor.shutdown()

    # ---- lock-step

    def _sync(self) -> None:
        """Wait until the dispatcher has handled everything published so far (no waiting
        while the heartbeat is lost: there is nobody to wait for)."""
        if self.watch.stopped or self.watch.last is None:
            self.executor.spin_once(timeout_sec=0)
            return
        future = self._barrier.call_async(self._srv.Request(names=[]))
        end = time.monotonic() + self.step_timeout

        def done() -> bool:
            self._check_heartbeat()
            return future.done() or self.watch.stopped or time.monotonic() > end

        self._spin_until(done, self.step_timeout + 1.0)
        if not future.done():
            self._barrier.remove_pending_request(future)
            if not self.watch.stopped:  # alive but not answering: lock-step is lost here
                self.late_barriers += 1

    def _collect(self) -> Commands:
        """The commands received, in the order the dispatcher sent them."""
        self.executor.spin_once(timeout_sec=0)
        inbox, self._inbox = sorted(self._inbox), []
        out = [(self.names[topic], fields) for _, _, topic, fields in inbox
               if topic in self.names]
        if any(name in SPEED_COMMANDS for name, _ in out):
            self.watch.motion_commanded()
            if self.bridge is not None and not self.watch.stopped:
                self.bridge.nav.halt = False
        return out

    def _pace(self) -> None:
        """Without a dispatcher, simulated time passes at real time."""
        if self._paced_at is not None:
            due = self._paced_at + STEP
            self._spin_until(lambda: time.monotonic() >= due, STEP + 0.05)
        self._paced_at = time.monotonic()

    def _spin_until(self, done: Any, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while not done():
            if self.stop.requested:
                raise Stopped
            if time.monotonic() > end:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rulelang-sumo-bridge",
                                description=__doc__.splitlines()[0])
    p.add_argument("world", type=Path)
    p.add_argument("--nets", type=Path, default=Path("generated_nets"))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--report", type=Path)
    p.add_argument("--log", default="")
    p.add_argument("--dispatcher", default="/rulelang_dispatcher")
    p.add_argument("--wait", type=float, default=60.0)
    p.add_argument("--samples", action="store_true")
    p.add_argument("--step-timeout", type=float, default=5.0)
    p.add_argument("--name", default="rulelang_sumo_bridge")
    return p


def main(argv: list[str] | None = None) -> int:
    args, ros_args = _parser().parse_known_args(argv)
    from dispatcher.sim.sumo.loop import RunError, run
    from dispatcher.sim.sumo.world import WorldError, load_world
    from rulecore.diagnostics import render

    try:
        world = load_world(args.world)
    except WorldError as exc:
        print(render(exc.diagnostic), file=sys.stderr)
        return 1
    loaded = load_for_dispatch(args.nets)
    if loaded.errors or not loaded.bundle.programs:
        print(f"rulelang-sumo-bridge: the nets in {args.nets} do not load: "
              + "; ".join(loaded.errors), file=sys.stderr)
        return 2
    try:
        ros_env.require_messages()
    except ros_env.MessagesMissing as exc:
        print(f"rulelang-sumo-bridge: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=["rulelang-sumo-bridge", *ros_args],
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    stop.install()
    node = Node(args.name)
    exe = RosExecutive(node, loaded.bundle, args.dispatcher, args.log, args.step_timeout,
                       stop)
    code = 0
    row: dict[str, Any] | None = None
    try:
        if not exe.wait_ready(args.wait):
            print(f"rulelang-sumo-bridge: no dispatcher ({args.dispatcher}) within "
                  f"{args.wait:g} s; is it running on this ROS_DOMAIN_ID with "
                  "use_sim_time?", file=sys.stderr)
            return 3
        print(f"rulelang-sumo-bridge: driving {world.name} (seed {args.seed})", flush=True)
        started = time.perf_counter()
        result = run(world, "executive", args.seed, samples=args.samples, executive=exe)
        row = result.to_json()
        row["wall_seconds"] = round(time.perf_counter() - started, 3)  # the loop's, for speed
        if args.samples:
            row["samples"] = result.samples_json()
        code = 0 if not result.violations else 1
    except RunError as exc:
        print(render(exc.diagnostic), file=sys.stderr)
        return 1
    except Stopped:
        code = 130
    finally:
        if args.report is not None:
            doc = row if row is not None else {"error": "the run did not finish", "world": str(args.world),
                                                "mode": "executive", "seed": args.seed}
            doc["safe_stops"] = exe.safe_stops
            doc["late_barriers"] = exe.late_barriers
            args.report.write_text(json.dumps(doc, indent=1))
        exe.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
