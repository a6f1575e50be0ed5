"""What rclpy's QoS event callbacks cost on this rmw, and which events it delivers at all.

Not part of the test suite. Two parts, JSON on stdout:

  cost (the default): the dispatcher's endpoint shape (21 event subscriptions, 10 command
    publishers, a ping subscription answered with a pong) in relay processes that differ only
    in their event handlers:
      none      no handler (use_default_callbacks=False): the baseline, measured in the same run;
      polled    incompatible-QoS on every endpoint and message-lost on every subscription, taken
                by polling once a second, outside the executor (what the dispatcher runs now,
                dispatcher/ros/qos.PolledEvents);
      qos       incompatible-QoS callbacks on every endpoint (what the dispatcher ran before);
      qos+lost  plus message-lost callbacks on every subscription;
      default   rclpy's defaults (what a node gets without asking).
    All relays run at once; this process pings them in turn (so each sees the same load) and
    times ping -> pong over DDS on loopback, and reads each relay's CPU time. In-process, it
    also times one idle `executor.spin_once(0)` of a node of that shape (the price of every
    executor wait, which grows with the number of waitables: each handler is one).
  --experiment: whether the events fire here: a publisher of another type (incompatible-type
    event), and a flood at a slow best-effort and a slow reliable subscriber (message-lost).

    .venv/bin/python benchmarks/bench_qos_events.py --pings 2000
    .venv/bin/python benchmarks/bench_qos_events.py --experiment
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))

EVENTS, COMMANDS = 21, 10  # the shipped bundle's bound topics (generated_nets/manifest.json)
MODES = ("none", "polled", "qos", "qos+lost", "default")
POLL_PERIOD = 1.0  # s, as the dispatcher polls (dispatcher/ros/reports.py WIRE_CHECK_PERIOD)


def callbacks(mode: str) -> tuple[Any, Any]:
    """(subscription, publisher) event callbacks of a mode."""
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

    def ignore(_: Any) -> None:
        return None

    if mode == "default":
        return SubscriptionEventCallbacks(), PublisherEventCallbacks()
    if mode in ("none", "polled"):
        return (SubscriptionEventCallbacks(use_default_callbacks=False),
                PublisherEventCallbacks(use_default_callbacks=False))
    sub = SubscriptionEventCallbacks(incompatible_qos=ignore, use_default_callbacks=False,
                                     message_lost=ignore if mode == "qos+lost" else None)
    return sub, PublisherEventCallbacks(incompatible_qos=ignore, use_default_callbacks=False)


def shaped_node(name: str, mode: str, prefix: str) -> tuple[Any, Any]:
    """A node with the dispatcher's endpoint shape; returns (node, pong publisher)."""
    from rclpy.node import Node
    from std_msgs.msg import Bool, Float64

    from dispatcher.ros.qos import PUBLISHER, SUBSCRIBER, PolledEvents

    sub_cb, pub_cb = callbacks(mode)
    node = Node(name)
    polled = PolledEvents()
    for i in range(EVENTS):
        sub = node.create_subscription(Bool, f"{prefix}/event_{i}", lambda m: None, 50,
                                       event_callbacks=sub_cb)
        if mode == "polled":
            polled.watch(f"event_{i}", SUBSCRIBER, sub)
    for i in range(COMMANDS):
        pub = node.create_publisher(Bool, f"{prefix}/command_{i}", 50, event_callbacks=pub_cb)
        if mode == "polled":
            polled.watch(f"command_{i}", PUBLISHER, pub)
    pong = node.create_publisher(Float64, f"{prefix}/pong", 50, event_callbacks=pub_cb)
    ping = node.create_subscription(Float64, f"{prefix}/ping", lambda m: pong.publish(m), 50,
                                    event_callbacks=sub_cb)
    if mode == "polled":
        polled.watch("pong", PUBLISHER, pong)
        polled.watch("ping", SUBSCRIBER, ping)
        node.create_timer(POLL_PERIOD, polled.poll)
        node.polled = polled  # type: ignore[attr-defined]  # kept alive with the node
    return node, pong


def relay(mode: str) -> None:
    import rclpy
    import rclpy.executors

    rclpy.init()
    node, _ = shaped_node("qos_bench_" + mode.replace("+", "_"), mode, "/qb/" + mode.replace(
        "+", "_"))
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    print("ready", flush=True)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.25)
    except KeyboardInterrupt:
        pass


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(xs: list[float]) -> dict[str, float]:
    s = sorted(xs)
    if not s:
        return {}
    return {"n": len(s), "p50": round(s[len(s) // 2], 4), "p90": round(s[int(0.9 * len(s))], 4),
            "p99": round(s[min(len(s) - 1, int(0.99 * len(s)))], 4),
            "mean": round(statistics.fmean(s), 4)}


def idle_wait_us(mode: str, waits: int) -> float:
    """µs of one idle spin_once(0) of a node of the dispatcher's shape (best of 3)."""
    import rclpy.executors

    node, _ = shaped_node("qos_bench_local_" + mode.replace("+", "_"), mode,
                          "/qb_local/" + mode.replace("+", "_"))
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    for _ in range(200):
        executor.spin_once(timeout_sec=0)
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(waits):
            executor.spin_once(timeout_sec=0)
        best = min(best, (time.perf_counter() - t) / waits * 1e6)
    executor.remove_node(node)
    node.destroy_node()
    return round(best, 2)


def cost(args: argparse.Namespace) -> dict[str, Any]:
    from conftest import Proc, wait_for

    from dispatcher.ros.client import RosSession

    work = Path(args.workdir)
    work.mkdir(parents=True, exist_ok=True)
    relays = {m: Proc("relay_" + m.replace("+", "_"), [sys.executable, __file__, "--relay", m],
                      work) for m in MODES}
    ros = RosSession("qos_bench_driver")
    rtt: dict[str, list[float]] = {m: [] for m in MODES}
    lost: dict[str, int] = dict.fromkeys(MODES, 0)
    try:
        assert wait_for(lambda: all("ready" in p.out for p in relays.values()), 60)
        got: dict[str, float] = {}
        pings = {}
        for m in MODES:
            tag = m.replace("+", "_")
            pings[m] = ros.publisher(f"/qb/{tag}/ping", "std_msgs/msg/Float64")
            ros.subscribe(f"/qb/{tag}/pong", "std_msgs/msg/Float64",
                          lambda d, m=m: got.__setitem__(m, float(d["data"])))
        for m in MODES:
            assert ros.wait_matched(f"/qb/{m.replace('+', '_')}/ping", 60)
        ros.spin_until(lambda: False, 1.0)
        cpu0 = {m: cpu_s(p.popen.pid) for m, p in relays.items()}
        for k in range(1, args.pings + 1):
            order = MODES[k % len(MODES):] + MODES[:k % len(MODES)]  # rotate who goes first
            for m in order:
                got.pop(m, None)
                t = time.perf_counter()
                pings[m]({"data": float(k)})
                if ros.spin_until(lambda m=m, k=k: got.get(m) == k, 2.0):
                    rtt[m].append((time.perf_counter() - t) * 1e3)
                else:
                    lost[m] += 1
            time.sleep(1.0 / args.hz)
        cpu = {m: cpu_s(p.popen.pid) - cpu0[m] for m, p in relays.items()}
    finally:
        for p in relays.values():
            p.stop()
        ros.close()
    import rclpy

    if not rclpy.ok():
        rclpy.init()
    waits = {m: idle_wait_us(m, args.waits) for m in MODES}
    base = pct(rtt["none"])
    out: dict[str, Any] = {}
    for m in MODES:
        p = pct(rtt[m])
        out[m] = {"rtt_ms": p, "lost": lost[m],
                  "relay_cpu_ms_per_ping": round(cpu[m] / max(1, len(rtt[m])) * 1e3, 4),
                  "idle_spin_once_us": waits[m],
                  "p50_vs_none": round(p["p50"] / base["p50"], 3) if p and base else None,
                  "idle_spin_once_vs_none": round(waits[m] / waits["none"], 3)}
    return out


def experiment() -> dict[str, Any]:
    """Do the incompatible-type and message-lost events fire on this rmw?"""
    import rclpy
    from conftest import Proc, wait_for
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool, String

    work = Path(tempfile_dir())
    if not rclpy.ok():
        rclpy.init()
    results: dict[str, Any] = {}
    cases = {"another_type": ("reliable", Bool, "string", 200, 10),
             "flood_best_effort": ("best_effort", String, "string", 20000, 60000),
             "flood_reliable": ("reliable", String, "string", 20000, 60000)}
    for name, (rel, cls, kind, n, size) in cases.items():
        counts = {"incompatible_type_events": 0, "message_lost_events": 0,
                  "message_lost_total": 0, "received": 0, "published": n}

        def on_type(_: Any, c: dict[str, Any] = counts) -> None:
            c["incompatible_type_events"] += 1

        def on_lost(info: Any, c: dict[str, Any] = counts) -> None:
            c["message_lost_events"] += 1
            c["message_lost_total"] = int(info.total_count)

        def on_msg(_: Any, c: dict[str, Any] = counts, slow: bool = cls is String) -> None:
            c["received"] += 1
            if slow:
                time.sleep(0.002)  # a consumer slower than the sender

        node = Node("qos_experiment_" + name)
        topic = "/qe/" + name
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE if rel == "reliable"
                         else ReliabilityPolicy.BEST_EFFORT)
        node.create_subscription(cls, topic, on_msg, qos, event_callbacks=SubscriptionEventCallbacks(
            incompatible_type=on_type, message_lost=on_lost, use_default_callbacks=False))
        sender = Proc("sender_" + name, [sys.executable, __file__, "--send", topic, kind, str(n),
                                         str(size), rel], work)
        seen: set[str] = set()
        end = time.monotonic() + 60
        while sender.alive() and time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
            seen |= {i.topic_type for i in node.get_publishers_info_by_topic(topic)}
        t = time.monotonic() + 2
        while time.monotonic() < t:
            rclpy.spin_once(node, timeout_sec=0.05)
        sender.stop()
        counts["graph_lists_publisher_types"] = sorted(seen)
        results[name] = counts
        node.destroy_node()
        wait_for(lambda: True, 0)
    return results


def tempfile_dir() -> str:
    import tempfile

    return tempfile.mkdtemp(prefix="rulelang-qos-bench-")


def send(topic: str, kind: str, n: int, size: int, rel: str) -> None:
    """The experiment's sender: waits for the subscriber in the graph, then floods."""
    import rclpy
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    rclpy.init()
    node = Node("qos_experiment_sender")
    pub = node.create_publisher(String, topic, QoSProfile(
        depth=1, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if rel == "reliable"
        else ReliabilityPolicy.BEST_EFFORT))
    end = time.monotonic() + 20
    while not node.get_subscriptions_info_by_topic(topic) and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.05)
    time.sleep(1.5)  # discovery of the endpoints (a matching type matches now)
    msg = String(data="x" * size)
    for _ in range(n):
        pub.publish(msg)
    time.sleep(2.0)


def machine() -> dict[str, Any]:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), "")
    return {"cpus": os.cpu_count(), "cpu_model": model, "load_avg": os.getloadavg()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pings", type=int, default=2000, help="pings per relay")
    ap.add_argument("--hz", type=float, default=100.0, help="rounds of pings per second")
    ap.add_argument("--waits", type=int, default=20000, help="idle spin_once calls per mode")
    ap.add_argument("--experiment", action="store_true")
    ap.add_argument("--relay", help=argparse.SUPPRESS)
    ap.add_argument("--send", nargs=5, help=argparse.SUPPRESS)
    ap.add_argument("--workdir", default="")
    args = ap.parse_args()
    if args.relay:
        relay(args.relay)
        return 0
    if args.send:
        topic, kind, n, size, rel = args.send
        send(topic, kind, int(n), int(size), rel)
        return 0
    import conftest  # noqa: F401 - claims a ROS domain, keeps DDS on loopback

    # DDS notices go to fd 1: keep stdout for the JSON.
    sys.stdout.flush()
    stdout_fd = os.dup(1)
    os.dup2(2, 1)
    args.workdir = args.workdir or tempfile_dir()
    started = time.monotonic()
    try:
        body = experiment() if args.experiment else cost(args)
    finally:
        sys.stdout.flush()
        os.dup2(stdout_fd, 1)
    out = {"benchmark": "rulelang qos events" + (" experiment" if args.experiment else ""),
           "machine": machine(), "command": " ".join(["bench_qos_events.py", *sys.argv[1:]]),
           "endpoints": {"event_subscriptions": EVENTS + 1, "command_publishers": COMMANDS + 1},
           "seconds": round(time.monotonic() - started, 1), "results": body}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
