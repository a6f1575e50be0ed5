"""Reaction latency over ROS 2: a module publishes an event, the dispatcher fires and publishes
a command, the module receives it. Prints one JSON document.

    .venv/bin/python benchmarks/bench_ros_latency.py [--events 2000] [--block 100] [--cycles 400]

Measured in the same run, each in its own process, DDS on loopback:
  - `dispatcher`: `rulelang-dispatcher` running a one-transition net (event `ping` on
    /bench/dispatcher/in -> command `pong` with the event's value), logging to MCAP as it does
    on the car (every input, status record and command flushed to the file);
  - `dispatcher_nolog`: the same with `log:=none` (what the crash-safe log costs);
  - `behaviour_first_command` / `behaviour_stop_at`: `rulelang-dispatcher` on the shipped
    `generated_nets` (logging), the selector running: a stop sign reported on
    /map_manager/next_element makes the selector start the real `stop` behaviour, whose first
    commands (the merge monitor's `watch`, then `stop_at_line`) are timed from the report.
    Each cycle then drives the behaviour to its END (stopped, the hold — shortened by a
    deployment parameter — a safe merge, the line passed, the selector's default again)
    before the next report, with a new element id;
  - `dispatcher_noparams`: the dispatcher with its log but `--no-parameter-services` (what
    the parameter services `ros2 param` uses cost: `parameter_services_cost`, in ms);
  - `relay`: a minimal rclpy node that only republishes what it receives: the floor of this
    transport (two DDS hops and two Python callbacks).
Events go one at a time (the next after the answer), in blocks of `--block` that alternate
between the paths, so machine load drifts affect all alike. `ratio` divides the dispatcher's
figures by the relay's; the goals: the echo's p50 within 1.5x of the relay, and activation to
the behaviour's first command within 2x of the relay at p50 (issue 11: no start delay). The
paper measured 47 ms on average for RoboGraph's reaction on an i7 (with a 40 ms process loop).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from hashlib import sha256
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never beyond 127.0.0.1
from dispatcher.ros.env import claim_domain

_DOMAIN, _LOCK = claim_domain()  # held for the run: no other run shares the domain
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)

import rclpy  # a benchmark, not part of the package: plain rclpy on purpose
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from dispatcher.ros import env as ros_env

ros_env.activate(str(ros_env.default_prefix()))  # the project's messages, as the node does
from rulelang_msgs.msg import MergeReading, MonitorRequest, RegulatoryElement, StopAt

from rulecore.netmodel import (
    CommandBinding,
    EventBinding,
    MessageTrigger,
    Net,
    Place,
    Publish,
    Ref,
    Transition,
)
from rulecore.pnml_write import render_pnml

F64 = "std_msgs/msg/Float64"
QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)

RELAY = """
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
rclpy.init()
node = Node("bench_relay")
qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(Float64, "/bench/relay/out", qos)
node.create_subscription(Float64, "/bench/relay/in", pub.publish, qos)
print("relay up", flush=True)
try:
    rclpy.spin(node)
except Exception:
    pass
"""


def echo_net() -> Net:
    """The smallest behaviour: every ping fires one transition that sends a pong."""
    listen = Place("echo.p.listen", "listen", initial=True)
    fire = Transition("echo.t.ping", "ping", (listen.id,), (listen.id,), MessageTrigger("ping"),
                      (Publish("pong", "/bench/dispatcher/out", F64,
                               ((("data",), Ref("event", "ping", ("data",))),)),))
    return Net("echo", "task", (listen,), (fire,), forever=True,
               events=(EventBinding("ping", "/bench/dispatcher/in", F64),),
               commands=(CommandBinding("pong", "/bench/dispatcher/out", F64),))


def write_params(folder: Path) -> Path:
    """The deployment parameters of the behaviour run: a short full-stop hold, so a cycle
    takes milliseconds (the hold is not on the measured path)."""
    path = folder / "behaviour_params.yaml"
    path.write_text(f"stop: {{hold_time: {HOLD}}}\n")
    return path


def write_nets(folder: Path) -> Path:
    data = render_pnml(echo_net())
    (folder / "echo.pnml").write_bytes(data)
    manifest = {"format": 1, "compiler": "bench", "start": ["echo"],
                "nets": [{"name": "echo", "file": "echo.pnml", "kind": "task",
                          "sha256": sha256(data).hexdigest()}],
                "events": [{"name": "ping", "topic": "/bench/dispatcher/in", "type": F64}],
                "commands": [{"name": "pong", "topic": "/bench/dispatcher/out", "type": F64}]}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    return folder


class Path_:
    """One measured path: a publisher to its input, a subscription to its output."""

    def __init__(self, node: Node, name: str, prefix: str) -> None:
        self.name = name
        self.pub = node.create_publisher(Float64, f"{prefix}/in", QOS)
        self.got: dict[int, int] = {}
        node.create_subscription(Float64, f"{prefix}/out",
                                 lambda m: self.got.setdefault(int(m.data), time.perf_counter_ns()),
                                 QOS)
        self.samples: list[float] = []
        self.lost = 0
        self.of = name  # the path measured (a twin's is its original's)

    def twin(self, name: str) -> Path_:
        """The same endpoints, its own samples (the same path timed in other conditions);
        `of` names the path it times."""
        other = copy.copy(self)
        other.name, other.samples, other.lost, other.of = name, [], 0, self.name
        return other


NETS = ROOT / "generated_nets"
HOLD = 0.1  # s: the stop behaviour's full-stop hold in this run (a deployment parameter; the
# shortest its declared range allows). Not on the measured path: it only makes a cycle short.
# s of quiet before each activation (and before its relay sample): a stop sign is not
# reported within a millisecond of the previous element's END, whose status and log records
# the dispatcher writes after its commands went out.
PAUSE = 0.02
ELEMENT_AT = {"x": 100.0, "y": 0.0, "z": 0.0}


class Behaviour:
    """The stop behaviour's cycle over the car's topics, as the map manager, the local
    navigator and the merge monitor would play it."""

    def __init__(self, node: Node) -> None:
        self.name = "behaviour"
        self.element = node.create_publisher(RegulatoryElement, "/map_manager/next_element", QOS)
        self.passed = node.create_publisher(RegulatoryElement, "/map_manager/element_passed",
                                            QOS)
        self.velocity = node.create_publisher(Float64, "/local_nav/velocity", QOS)
        self.merge = node.create_publisher(MergeReading, "/event_monitor/merge", QOS)
        self.watch: dict[int, int] = {}
        self.stop_at: dict[int, int] = {}
        self.follow: list[float] = []
        node.create_subscription(MonitorRequest, "/event_monitor/request", lambda m: (
            self.watch.setdefault(m.element_id, time.perf_counter_ns()) if m.enable else None),
            QOS)
        node.create_subscription(StopAt, "/local_nav/stop_at", lambda m: self.stop_at.setdefault(
            m.element_id, time.perf_counter_ns()), QOS)
        node.create_subscription(Float64, "/local_nav/follow_path",
                                 lambda m: self.follow.append(m.data), QOS)
        self.first: list[float] = []
        self.stops: list[float] = []
        self.lost = 0

    def ready(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in
                   (self.element, self.passed, self.velocity, self.merge))

    def _msg(self, eid: int, distance: float) -> RegulatoryElement:
        m = RegulatoryElement(kind="stop", id=eid, distance=distance)
        m.position.x, m.position.y, m.position.z = (ELEMENT_AT[k] for k in "xyz")
        return m

    def _until_follow(self, node: Node, speed: float, timeout: float,
                      also: Any = None) -> bool:
        def done() -> bool:
            if also is not None:
                also()
            return speed in self.follow
        ok = spin_until(node, done, timeout)
        self.follow.clear()
        return ok

    def cycle(self, node: Node, eid: int, relay: Path_, seq: int) -> None:
        """One activation, timed from an idle dispatcher: PAUSE after the previous cycle
        (whose records it is still writing), and the relay timed after the same pause."""
        spin_until(node, lambda: False, PAUSE)
        measure(node, relay, seq)
        spin_until(node, lambda: False, PAUSE)
        self.follow.clear()
        sent = time.perf_counter_ns()
        self.element.publish(self._msg(eid, 20.0))
        if not spin_until(node, lambda: eid in self.watch and eid in self.stop_at, 2.0):
            self.lost += 1
        else:
            self.first.append((min(self.watch[eid], self.stop_at[eid]) - sent) / 1e6)
            self.stops.append((self.stop_at[eid] - sent) / 1e6)
        # To END: stopped, held, a safe merge (repeated: the monitor reports on), the line.
        self.velocity.publish(Float64(data=0.0))
        self._until_follow(node, 3.0, 2.0, also=lambda: self.merge.publish(
            MergeReading(element_id=eid, safe=True)))
        self.passed.publish(self._msg(eid, 0.0))
        self._until_follow(node, 9.0, 2.0)  # the selector's default behaviour again


def spin_until(node: Node, done: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not done():
        if time.monotonic() > end:
            return False
        rclpy.spin_once(node, timeout_sec=0.01)
    return True


def measure(node: Node, path: Path_, seq: int) -> None:
    sent = time.perf_counter_ns()
    path.pub.publish(Float64(data=float(seq)))
    if spin_until(node, lambda: seq in path.got, 2.0):
        path.samples.append((path.got.pop(seq) - sent) / 1e6)
    else:
        path.lost += 1


def summary(samples: list[float]) -> dict[str, float]:
    s = sorted(samples)
    q = statistics.quantiles(s, n=100, method="inclusive")
    return {"n": len(s), "mean_ms": round(statistics.fmean(s), 4), "p50_ms": round(q[49], 4),
            "p99_ms": round(q[98], 4), "min_ms": round(s[0], 4), "max_ms": round(s[-1], 4)}


def start(argv: list[str], ready: str, tmp: Path, name: str) -> subprocess.Popen[str]:
    out = open(tmp / f"{name}.out", "w")  # noqa: SIM115 - the child's output, read below
    proc = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, text=True, cwd=tmp,
                            start_new_session=True)
    end = time.monotonic() + 60
    while ready not in (tmp / f"{name}.out").read_text():
        if proc.poll() is not None or time.monotonic() > end:
            raise SystemExit(f"{name} did not start:\n{(tmp / f'{name}.out').read_text()}")
        time.sleep(0.05)
    return proc


def signed_bundle(nets: Path, tmp: Path, name: str = "car",
                  params: Path | None = None) -> tuple[Path, Path]:
    """The nets deployed as a bundle signed with a key made for this run (the dispatcher
    runs as on a car, not in development mode); the target and the public key file."""
    from dispatcher.deploy.bundle import deploy
    from dispatcher.deploy.signing import generate, load_private

    if not (tmp / "bench.key").exists():
        generate(tmp / "bench.key", tmp / "bench.pub")
    deploy(nets, tmp / name, params, key=load_private(tmp / "bench.key"))
    return tmp / name, tmp / "bench.pub"


def stop(procs: list[subprocess.Popen[str]]) -> None:
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=2000, help="events per path (>= 2000)")
    ap.add_argument("--block", type=int, default=100)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--cycles", type=int, default=400,
                    help="stop-behaviour activations (spread over the blocks)")
    args = ap.parse_args()
    bin_dir = Path(sys.executable).parent
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench-ros-") as t:
        tmp = Path(t)
        nets, trusted = signed_bundle(write_nets(tmp), tmp)
        shipped, _ = signed_bundle(NETS, tmp, "behaviour_car", write_params(tmp))
        procs: list[subprocess.Popen[str]] = []
        launch = [
            lambda: start([str(bin_dir / "rulelang-dispatcher"), "--ros-args", "-p", f"nets:={nets}",
                   "-p", f"trusted_keys:={trusted}",
                   "-p", f"log:={tmp / 'log'}", "-r", "__node:=rulelang_dispatcher"],
                  "running bundle", tmp, "dispatcher"),
            lambda: start([str(bin_dir / "rulelang-dispatcher"), "--ros-args", "-p", f"nets:={nets}",
                   "-p", f"trusted_keys:={trusted}",
                   "-p", "log:=none", "-r", "/bench/dispatcher/in:=/bench/nolog/in",
                   "-r", "/bench/dispatcher/out:=/bench/nolog/out",
                   "-r", "__node:=rulelang_dispatcher_nolog"], "running bundle", tmp, "nolog"),
            # Without the six parameter services (what `ros2 param` needs): their cost.
            lambda: start([str(bin_dir / "rulelang-dispatcher"), "--no-parameter-services",
                   "--ros-args", "-p", f"nets:={nets}", "-p", f"trusted_keys:={trusted}",
                   "-p", f"log:={tmp / 'log_np'}",
                   "-r", "/bench/dispatcher/in:=/bench/noparams/in",
                   "-r", "/bench/dispatcher/out:=/bench/noparams/out",
                   "-r", "__node:=rulelang_dispatcher_noparams"], "running bundle", tmp,
                  "noparams"),
            lambda: start([sys.executable, "-c", RELAY], "relay up", tmp, "relay"),
            lambda: start([str(bin_dir / "rulelang-dispatcher"), "--ros-args", "-p", f"nets:={shipped}",
                   "-p", f"trusted_keys:={trusted}", "-p", "start:=selector",
                   "-p", f"log:={tmp / 'behaviour_log'}",
                   "-r", "__node:=rulelang_dispatcher_behaviour"],
                  "running bundle", tmp, "behaviour"),
        ]
        try:
            for make in launch:
                procs.append(make())
        except SystemExit:
            stop(procs)  # what started must not outlive a failed start
            raise
        rclpy.init()
        node = Node("bench_module")
        paths = [Path_(node, "dispatcher", "/bench/dispatcher"),
                 Path_(node, "dispatcher_nolog", "/bench/nolog"),
                 Path_(node, "dispatcher_noparams", "/bench/noparams"),
                 Path_(node, "relay", "/bench/relay")]
        behaviour = Behaviour(node)
        try:
            for p in paths:  # discovery, then warm-up (first messages pay for lazy set-up)
                if not spin_until(node, lambda p=p: p.pub.get_subscription_count() > 0, 60):
                    raise SystemExit(f"{p.name}: nothing listens")
            if not spin_until(node, behaviour.ready, 60):
                raise SystemExit("behaviour: the dispatcher does not listen to the car")
            time.sleep(1.0)  # discovery settles (the dispatcher subscribed at load)
            seq = 0
            for p in paths:
                for _ in range(args.warmup):
                    seq += 1
                    measure(node, p, seq)
                p.samples.clear()
                p.lost = 0
            eid = 0
            # By name: the list has grown before (paths[2] became the dispatcher without
            # parameter services, and the activations were compared with it).
            relay_idle = next(p for p in paths if p.name == "relay").twin("relay_after_pause")
            for _ in range(10):
                eid += 1
                seq += 1
                behaviour.cycle(node, eid, relay_idle, seq)
            relay_idle.samples.clear()
            relay_idle.lost = 0
            behaviour.first.clear()
            behaviour.stops.clear()
            behaviour.lost = 0
            done = 0
            cycles = 0
            while done < args.events:
                n = min(args.block, args.events - done)
                for p in paths:
                    for _ in range(n):
                        seq += 1
                        measure(node, p, seq)
                done += n
                share = round(args.cycles * done / args.events) - cycles
                for _ in range(share):
                    eid += 1
                    seq += 1
                    behaviour.cycle(node, eid, relay_idle, seq)
                cycles += share
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
            stop(procs)
    figures = {p.name: {**summary(p.samples), "lost": p.lost, "path": p.of}
               for p in (*paths, relay_idle)}
    assert figures["relay_after_pause"]["path"] == "relay"
    figures["behaviour_first_command"] = {**summary(behaviour.first), "lost": behaviour.lost}
    figures["behaviour_stop_at"] = {**summary(behaviour.stops), "lost": behaviour.lost}
    relay = figures["relay"]

    def ratio(name: str, base: dict[str, Any] = relay) -> dict[str, float]:
        return {k: round(figures[name][f"{k}_ms"] / base[f"{k}_ms"], 3)
                for k in ("p50", "p99", "mean")}

    paused = figures["relay_after_pause"]

    print(json.dumps({
        "benchmark": "ros_reaction_latency",
        "events_per_path": args.events,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "platform": platform.platform(),
                    # Other work on the machine moves these figures; the ratio less so.
                    "load_average_1min": {"start": load_start, "end": os.getloadavg()[0]}},
        "paths": figures,
        "ratio_to_relay": {name: ratio(name) for name in (
            "dispatcher", "dispatcher_nolog", "dispatcher_noparams", "behaviour_first_command",
            "behaviour_stop_at")},
        # What the parameter services cost a reaction: the dispatcher with them (default)
        # over the same dispatcher started with --no-parameter-services.
        "parameter_services_cost": {
            k: round(figures["dispatcher"][f"{k}_ms"]
                     - figures["dispatcher_noparams"][f"{k}_ms"], 3)
            for k in ("p50", "p99", "mean")},
        # The activations come after a pause: compared with the relay after the same pause.
        "ratio_to_relay_after_pause": {
            "baseline": f"path {paused['path']!r} timed {PAUSE} s after each activation's "
                        "end, as the activation is",
            **{name: ratio(name, paused) for name in (
                "behaviour_first_command", "behaviour_stop_at")}},
        "goals": {"echo: dispatcher p50 within 1.5x of the relay":
                  ratio("dispatcher")["p50"] <= 1.5,
                  "activation -> the behaviour's first command, p50 within 2x of the relay "
                  "(after the same pause)":
                  ratio("behaviour_first_command", paused)["p50"] <= 2.0},
        "behaviour": {"nets": str(NETS.relative_to(ROOT)), "net": "stop", "cycles":
                      len(behaviour.first) + behaviour.lost, "hold_time_s": HOLD,
                      "activation": "next_element kind=stop distance=20 m"},
        "paper_mean_ms": 47.0,
    }, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
