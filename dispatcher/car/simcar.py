"""`rulelang-simcar`: the car's modules played from a scenario file over real ROS 2 topics.

It publishes a scenario's timed messages (the map manager, event monitors, local navigator,
localization, user GUI), listens to every command the nets can send, and applies the
scenario's `reactions` as the real module would (a stop command -> zero velocity a while
later). The same scenario file `rulelang simulate` plays on virtual time (dispatcher/sim/scenario.py
owns the format; its expectations are not checked here, a report lists what was received).

Time: with `--clock master` (default) this process drives /clock at `--rate` times real time
and the dispatcher runs with `use_sim_time:=true`, so a 50 s scenario takes 50/rate seconds and
the dispatcher's timers scale with it; it holds the clock at 0 until the dispatcher listens to
the scenario's first topic. `--clock follow` follows another simcar's /clock (to split the
modules over processes with `--modules`, e.g. to kill one); `--clock wall` uses real time.

The heartbeat contract (docs/dispatcher.md): when this process plays the local navigator, it
watches /rulelang/heartbeat; no heartbeat for HEARTBEAT_TIMEOUT s of real time (or a
`safe_state` one) -> a controlled stop: /local_nav/velocity 0 and /local_nav/safe_stop (the
reason), in force until the heartbeat is back and a motion command arrives (in the report
as `safe_stops`).

Names (docs/ros2.md): the car topics are made as the nets' bindings wrote them, like the
dispatcher does, so relative ones (`local_nav/follow_path` in rules/car.rl) resolve in this
node's namespace and a dispatcher and a simulated car started with the same `-r __ns:=/car1`
meet there; the heartbeat is the dispatcher's `rulelang/heartbeat` in that namespace. /clock
stays absolute, as ROS has it: two simulated cars on one domain remap it apart
(`-r /clock:=/car1/clock`, for the dispatcher too). The report names topics root-resolved.

Talks ROS only through `dispatcher.ros.client.RosSession` (the one rclpy module).
"""

from __future__ import annotations

import argparse
import heapq
import json
import sys
import time
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dispatcher.deploy.loader import load_bundle
from dispatcher.engine.heartbeat import (
    HEARTBEAT_TYPE,
    SAFE_STOP_TOPIC,
    SAFE_STOP_TYPE,
    T_HEARTBEAT,
    HeartbeatWatch,
)
from dispatcher.log.protocol import local_name
from dispatcher.sim.scenario import Message, Scenario, ScenarioError, load_scenario
from rulecore.bindings import endpoint_name
from rulecore.car import topic_modules

VELOCITY_TOPIC = "/local_nav/velocity"
MOTION_TOPICS = ("/local_nav/follow_path", "/local_nav/max_speed")
TICK = 0.005  # s of real time between clock steps / publication checks


def module_of(topic: str, known: dict[str, str]) -> str:
    """The car module of a topic, as the nets' bindings name it (rules/car.rl); a topic no net
    binds belongs to its first name part."""
    return known.get(topic) or topic.strip("/").split("/", 1)[0]


@dataclass
class Report:
    scenario: str
    rate: float
    published: list[dict[str, Any]] = field(default_factory=list)
    received: list[dict[str, Any]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    safe_stops: list[dict[str, Any]] = field(default_factory=list)
    finished: bool = False

    def to_json(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "rate": self.rate, "finished": self.finished,
                "published": self.published, "received": self.received, "errors": self.errors,
                "safe_stops": self.safe_stops}


class SimCar:
    """The scenario's messages and reactions, on one time line (the logic, no ROS calls
    except through the session)."""

    def __init__(self, scenario: Scenario, types: dict[str, str], commands: dict[str, str],
                 ros: Any, modules: set[str] | None = None, rate: float = 1.0,
                 clock: str = "master", topic_modules: dict[str, str] | None = None,
                 relative: Collection[str] = ()) -> None:
        self.sc, self.types, self.ros = scenario, types, ros
        # The topics the nets wrote relative (Bundle.relative); the navigator's own safe-stop
        # report sits beside its velocity.
        self.relative = set(relative) | ({SAFE_STOP_TOPIC} if VELOCITY_TOPIC in relative
                                         else set())
        self.modules = modules
        self.topic_modules = topic_modules or {}
        self.rate, self.clock = rate, clock
        self.report = Report(scenario.name, rate)
        self._queue: list[tuple[float, int, Message]] = []
        self._seq = 0
        self._pubs: dict[str, Any] = {}
        self._t0: float | None = None
        for m in scenario.messages:
            self._push(m)
        for topic in sorted({m.topic for _, _, m in self._queue} | self._reaction_topics()):
            self._pubs[topic] = ros.publisher(self._name(topic), self._type(topic))
        for topic, type_ in sorted(commands.items()):
            ros.subscribe(self._name(topic), type_, lambda d, t=topic: self._on_command(t, d))
        self.watch: HeartbeatWatch | None = None
        if self._plays(VELOCITY_TOPIC):  # we are the local navigator: the contract is ours
            self.watch = HeartbeatWatch()
            self._safe_pubs = {SAFE_STOP_TOPIC: ros.publisher(self._name(SAFE_STOP_TOPIC),
                                                              SAFE_STOP_TYPE),
                               VELOCITY_TOPIC: ros.publisher(self._name(VELOCITY_TOPIC),
                                                             "std_msgs/msg/Float64")}
            ros.subscribe(local_name(T_HEARTBEAT), HEARTBEAT_TYPE, self._on_heartbeat)

    def _name(self, topic: str) -> str:
        """The name this node makes a car topic's endpoint with (as the dispatcher does)."""
        return endpoint_name(topic, self.relative)

    # ---- the heartbeat contract

    def _on_heartbeat(self, data: dict[str, Any]) -> None:
        assert self.watch is not None
        was = self.watch.stopped
        self.watch.beat(time.monotonic(), str(data.get("frame_id", "")))
        if self.watch.stopped and not was:
            self._safe_stop("the dispatcher declared its safe state")

    def _check_heartbeat(self) -> None:
        if self.watch is not None and self.watch.check(time.monotonic()):
            self._safe_stop(f"no dispatcher heartbeat for {self.watch.timeout:g} s")

    def _safe_stop(self, reason: str) -> None:
        """The local navigator's controlled stop."""
        self.report.safe_stops.append({"t": round(self.now(), 4), "reason": reason})
        self._safe_pubs[VELOCITY_TOPIC]({"data": 0.0})
        self._safe_pubs[SAFE_STOP_TOPIC]({"data": reason})
        print(f"rulelang-simcar: controlled stop: {reason}", file=sys.stderr, flush=True)

    def _plays(self, topic: str) -> bool:
        return self.modules is None or module_of(topic, self.topic_modules) in self.modules

    def _reaction_topics(self) -> set[str]:
        return {p.topic for r in self.sc.reactions for p in r.publish if self._plays(p.topic)}

    def _type(self, topic: str) -> str:
        for m in self.sc.messages:
            if m.topic == topic and m.type:
                return m.type
        type_ = self.types.get(topic)
        if not type_:
            raise ScenarioError(f"no net declares topic {topic}; give its `type:` in the step")
        return type_

    def _push(self, m: Message) -> None:
        if self._plays(m.topic):
            self._seq += 1
            heapq.heappush(self._queue, (m.at, self._seq, m))

    # ---- time

    def now(self) -> float:
        if self.clock == "follow":
            return float(self.ros.now())
        if self._t0 is None:
            return 0.0
        return (time.monotonic() - self._t0) * (self.rate if self.clock == "master" else 1.0)

    def wait_ready(self, timeout: float) -> bool:
        """Hold time at 0 until the dispatcher listens to the first topic we publish."""
        first = next((m.topic for _, _, m in sorted(self._queue)), None)
        if self.clock == "follow":
            return bool(self.ros.spin_until(lambda: self.ros.now() > 0, timeout))

        def ready() -> bool:
            if self.clock == "master":
                self.ros.publish_clock(0.0)
            return first is None or self.ros.subscriber_count(self._name(first)) > 0

        ok = bool(self.ros.spin_until(ready, timeout))
        settle = time.monotonic() + 0.3  # both sides of the match see each other

        def settled() -> bool:
            ready()  # keeps /clock at 0 meanwhile
            return time.monotonic() > settle

        self.ros.spin_until(settled, 1.0)
        self._t0 = time.monotonic()
        return ok

    # ---- running

    def _on_command(self, topic: str, data: dict[str, Any]) -> None:
        t = self.now()
        self.report.received.append({"t": round(t, 4), "topic": topic, "data": data})
        if self.watch is not None and topic in MOTION_TOPICS:
            self.watch.motion_commanded()
        for r in self.sc.reactions:
            if r.matches(topic, data):
                for p in r.publish:
                    self._push(Message(t + r.after, p.topic, p.data, p.type))

    def tick(self) -> bool:
        """Publish what is due; False once the scenario is over."""
        t = self.now()
        self._check_heartbeat()
        if self.clock == "master":
            self.ros.publish_clock(t)
        while self._queue and self._queue[0][0] <= t:
            at, _, m = heapq.heappop(self._queue)
            try:
                self._pubs[m.topic](m.data)
            except Exception as exc:  # noqa: BLE001 - a bad step is reported, the rest plays
                self.report.errors.append(f"{m.topic} at {at:g} s: {exc}")
                continue
            self.report.published.append({"t": round(t, 4), "at": at, "topic": m.topic})
        return t < self.sc.end

    def run(self) -> Report:
        while self.tick():
            self.ros.spin_once(TICK)
        self.report.finished = True
        return self.report


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rulelang-simcar", description=__doc__.splitlines()[0])
    p.add_argument("scenario", type=Path)
    p.add_argument("--nets", type=Path, default=Path("generated_nets"),
                   help="compiled nets (for the message types of the topics)")
    p.add_argument("--rate", type=float, default=1.0, help="virtual seconds per real second")
    p.add_argument("--clock", choices=("master", "follow", "wall"), default="master")
    p.add_argument("--modules", default="", help="comma-separated car modules to play, as "
                   "rules/car.rl names them (default: all)")
    p.add_argument("--report", type=Path, default=None, help="write what was sent and received "
                   "as JSON")
    p.add_argument("--wait", type=float, default=60.0,
                   help="seconds to wait for the dispatcher before giving up")
    p.add_argument("--name", default="rulelang_simcar")
    return p


def main(argv: list[str] | None = None) -> int:
    args, ros_args = _parser().parse_known_args(argv)
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"rulelang-simcar: {args.scenario}: {exc}", file=sys.stderr)
        return 2
    bundle = load_bundle(args.nets)
    if not bundle.programs:
        print(f"rulelang-simcar: no nets in {args.nets}", file=sys.stderr)
        return 2
    modules = {m.strip() for m in args.modules.split(",") if m.strip()} or None
    known = topic_modules(bundle.nets.values())
    if modules and not modules <= set(known.values()):
        print(f"rulelang-simcar: unknown module(s) {', '.join(sorted(modules - set(known.values())))}"
              f" (the nets name {', '.join(sorted(set(known.values())))})", file=sys.stderr)
        return 2
    from dispatcher.ros.client import RosSession

    ros = RosSession(args.name, use_sim_time=args.clock == "follow",
                     args=["rulelang-simcar", *ros_args])
    report: Report | None = None
    car: SimCar | None = None
    try:
        car = SimCar(scenario, bundle.topic_types(), bundle.command_topics(), ros, modules,
                     max(args.rate, 0.01), args.clock, topic_modules=known,
                     relative=bundle.relative)
        if not car.wait_ready(args.wait):
            print("rulelang-simcar: no dispatcher listened within "
                  f"{args.wait:g} s; is it running on this ROS_DOMAIN_ID?", file=sys.stderr)
            return 3
        print(f"rulelang-simcar: playing {scenario.name!r} at {args.rate:g}x", flush=True)
        report = car.run()
        return 0 if not report.errors else 1
    except ScenarioError as exc:
        print(f"rulelang-simcar: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        report = report or (car.report if car is not None else None)
        if args.report is not None and report is not None:
            args.report.write_text(json.dumps(report.to_json(), indent=1))
        ros.close()


if __name__ == "__main__":
    sys.exit(main())
