"""A bounded soak of the dispatcher over ROS 2 (loopback DDS): scenarios looped, a steady event
stream, every event and command accounted for in the log, memory and latency over time — and,
with `--kill-every`, the dispatcher SIGKILLed and restarted over and over, every restart
resuming to the state the dead one had, every input still accounted for.

Not part of the test suite. What it runs:

  - the real `rulelang-dispatcher` process on a bundle compiled into a temporary folder from
    the shipped rules plus one instrument, the `soak` task (it answers every /soak/ping with a
    /soak/pong carrying the same number), started with `start,soak`, on sim time;
  - this process as the car and the clock: it drives /clock at `--rate` times real time and
    plays the shipped scenarios one after another, over and over (each shifted in time, after
    a reset: manual drive off and the stop button, which bring the start net back to waiting
    for a destination), applying their reactions; meanwhile it publishes pings at a steady
    `--ping-hz` of real time.

  - with `--kill-every S`: every S seconds of real time (±30 %, seeded) the dispatcher is
    SIGKILLed and a new one started beside the dead one's log at once (no pause: the car,
    the clock and the pings go on), which must resume from that log.

What it reports (JSON on stdout): events published, heard (the dispatcher was subscribed) and
logged; commands the dispatcher logged as sent and commands received; pings, logged pings,
pongs; lost and duplicated counts for each; per loop whether the scenario's expected commands
arrived in order; the dispatcher's memory (VmRSS) sampled over the run; ping->pong latency
percentiles per time window. The baseline is the run's own first window and first memory
sample. Exit status 1 if anything was lost or duplicated, or a restart did not resume right.

With kills, every input published is exactly one of: in a dispatcher's log (it reached an
engine), in the drop records, not heard (no dispatcher subscribed, as without kills), or
published in a kill window — from KILL_INFLIGHT_S before the SIGKILL (in flight, or received
but not yet logged; or up to KILL_TAIL_S before it when the dead dispatcher logged nothing of
that topic published later: it lagged behind) until our publisher matched the new
dispatcher's subscription; anything else is lost. The same for commands: logged and received, or received but not logged
(sent in the kill's last step before its log write), or logged just before the kill and never
received. Per kill: the instances the new dispatcher's config record says it resumed must be
those the dead one's status records leave running, and `rulelang replay` of the last log
(which follows the chain of resumes) must make every decision again. Loops that overlapped a
kill window are reported apart (their scenario lost inputs to the kill).

    .venv/bin/python benchmarks/soak.py --minutes 10                  # the soak (~10 min)
    .venv/bin/python benchmarks/soak.py --minutes 1                   # a smoke run
    .venv/bin/python benchmarks/soak.py --minutes 10 --kill-every 20  # with ~30 kills
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import os
import platform
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))

# The test suite's process helpers: importing them claims a free ROS_DOMAIN_ID on this machine
# and keeps DDS on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) before any node exists.
from conftest import BIN, Proc, dispatcher_argv, start_dispatcher

from dispatcher.deploy.loader import load_bundle
from dispatcher.log.mcaplog import Decoder, read_log
from dispatcher.sim.scenario import Message, Scenario, load_scenario, subset

PING, PONG = "/soak/ping", "/soak/pong"
F64 = "std_msgs/msg/Float64"
SOAK_INTERFACE = """\
# The soak benchmark's own topics (benchmarks/soak.py): a ping the dispatcher answers.
interface soakif {
  module soak {
    event ping : std_msgs/msg/Float64 on /soak/ping
    command pong : std_msgs/msg/Float64 on /soak/pong
  }
}
"""
SOAK_TASK = """\
# The soak benchmark's echo: every ping is answered with a pong carrying its number.
import soakif

task soak {
  doc "Answer every ping with a pong of the same number (benchmarks/soak.py)."
  forever

  initial state wait {
    on ping -> wait as echo { send pong(data = ping.data) }
  }
}
"""
# Brings the start net back to waiting for a destination from wherever a scenario left it:
# manual drive off (manual -> wait), then the stop button (driving -> stopped).
RESET = [Message(0.0, "/user_gui/manual_drive", {"data": False}),
         Message(0.3, "/user_gui/stop", {})]
RESET_SPAN = 1.0  # virtual seconds from the reset to the scenario's time 0
TICK = 0.002  # s of real time between clock steps
KILL_INFLIGHT_S = 0.5  # s of real time before a SIGKILL whose inputs may be lost with it
KILL_TAIL_S = 2.0  # s: at most this far behind its inputs a killed dispatcher is believed to be
# How long after its publication (virtual seconds) a logged record can be the input: the
# dispatcher's clock follows /clock, a reaction takes ms; generous for a loaded machine.
MATCH_LAG_S = 8.0


@dataclass
class Sent:
    topic: str
    data: dict[str, Any]
    heard: bool  # the dispatcher's subscription had matched when it was published
    at: float = 0.0  # virtual time
    real: float = 0.0  # time.monotonic() when published


@dataclass
class Kill:
    """One SIGKILL and the restart after it."""

    index: int
    real: float  # time.monotonic() of the SIGKILL
    at: float  # virtual time of the SIGKILL
    dead_log: Path
    new_log: Path
    node: str  # the new dispatcher's node name
    expected: list[str]  # the soak's topics the dead one was subscribed to
    # topic -> the fewest subscriptions our publisher had matched since the kill (the dead
    # one's stay matched until DDS gives up on it)
    fewest: dict[str, int] = field(default_factory=dict)
    ready: dict[str, float] = field(default_factory=dict)  # topic -> when the new one matched
    running_at: float | None = None  # when the new one said "running bundle"
    watch_end: float | None = None  # when the restart was watched to its end
    delivering: float = 0.0  # when the first ping the new one logged was published

    def window_end(self, topic: str) -> float:
        """The end of the kill window for `topic`: when our publisher matched the new
        dispatcher's subscription (one never matched: the end of the watch, so later losses
        are losses) and the new one had received its first ping. Both, because DDS matches
        each side on its own: our writer's count rose up to 40 ms before the new reader
        took what we published (seen: two pings lost in between)."""
        return max(self.ready.get(topic, self.watch_end or float("inf")), self.delivering)


class Chain:
    """The dispatchers of a run: the first, and one started beside the dead one's log after
    every kill (without waiting: the soak's loop goes on and watches it come up)."""

    def __init__(self, workdir: Path, nets: Path, kill_every: float, seed: int) -> None:
        self.workdir, self.nets, self.kill_every = workdir, nets, kill_every
        self.rng = random.Random(seed)
        self.logs = workdir / "logs"
        self.kills: list[Kill] = []
        self.disp: Proc = start_dispatcher(workdir, nets, self.logs / "000", name="d000",
                                           use_sim_time=True, start="start,soak")
        self.next_kill = float("inf")

    def arm(self, now: float) -> None:
        if self.kill_every > 0:
            self.next_kill = now + self.kill_every * self.rng.uniform(0.7, 1.3)

    @property
    def restarting(self) -> bool:
        return bool(self.kills) and self.kills[-1].watch_end is None

    def kill_and_restart(self, ros: Any, now: float, at: float, topics: list[str]) -> None:
        k = len(self.kills) + 1
        dead = self.logs / f"{k - 1:03d}"
        subscribed = ros.node_subscriptions(self.disp.node_name)
        self.disp.kill9()
        node = f"rulelang_soak_dispatcher_{os.getpid()}_{k}"
        new = self.logs / f"{k:03d}"
        expected = [t for t in topics if t in subscribed]
        self.kills.append(Kill(k, now, at, dead, new, node, expected,
                               {t: ros.subscriber_count(t) for t in expected}))
        self.disp = Proc(f"d{k:03d}", [*dispatcher_argv(self.nets, new, use_sim_time=True,
                                                        start="start,soak"),
                                       "-r", f"__node:={node}"], self.workdir)
        self.disp.node_name = node
        self.next_kill = float("inf")  # armed again once this one runs

    def watch(self, ros: Any, now: float) -> None:
        """While a restart is under way: note when our publisher of each topic matched the
        new dispatcher's subscription — its matched count rises above the fewest seen since
        the kill. (Not when the ROS graph lists the subscription: that came up to 0.4 s
        before the match here, and what was published in between was lost.)"""
        kill = self.kills[-1]
        for t in kill.expected:
            count = ros.subscriber_count(t)
            if t not in kill.ready:
                if count > kill.fewest[t]:
                    kill.ready[t] = now
                kill.fewest[t] = min(kill.fewest[t], count)
        if kill.running_at is None and "running bundle" in self.disp.out:
            kill.running_at = now
        if kill.running_at is not None and (all(t in kill.ready for t in kill.expected)
                                            or now > kill.running_at + 10.0):
            kill.watch_end = now
            self.arm(now)
        elif not self.disp.alive():
            raise SystemExit(f"soak: the restarted dispatcher exited:\n{self.disp.err}")

    def finish(self, now: float) -> None:
        for k in self.kills:
            if k.watch_end is None:
                k.watch_end = now


@dataclass
class Loop:
    index: int
    scenario: Scenario
    start: float  # virtual time of the scenario's 0
    end: float
    received: list[tuple[str, dict[str, Any]]] = field(default_factory=list)


def compile_bundle(workdir: Path) -> Path:
    rules = workdir / "rules"
    rules.mkdir(parents=True)
    for path in (ROOT / "rules").glob("*.rl"):
        (rules / path.name).write_text(path.read_text())
    (rules / "soakif.rl").write_text(SOAK_INTERFACE)
    (rules / "soak.rl").write_text(SOAK_TASK)
    (workdir / "interfaces").symlink_to(ROOT / "interfaces")
    out = workdir / "nets"
    proc = subprocess.run([str(BIN / "rulelang"), "compile", str(rules), "-o", str(out)],
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"soak: the rules do not compile:\n{proc.stdout}{proc.stderr}")
    return out


def rss_mb(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def percentiles(samples: list[float]) -> dict[str, float]:
    if not samples:
        return {}
    s = sorted(samples)

    def at(q: float) -> float:
        return round(s[min(len(s) - 1, int(q * len(s)))], 3)
    return {"n": len(s), "p50": at(0.5), "p90": at(0.9), "p99": at(0.99),
            "max": round(s[-1], 3), "mean": round(statistics.fmean(s), 3)}


def in_order(expected: list[tuple[str, dict[str, Any] | None]],
             got: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """Per topic, the expected commands as an ordered subsequence of what arrived; what is
    missing. (Per topic: DDS keeps the order of one writer, not across topics.)"""
    missing = []
    for topic in dict.fromkeys(t for t, _ in expected):
        want = [d for t, d in expected if t == topic]
        i = 0
        for t, data in got:
            if i < len(want) and t == topic and (want[i] is None or subset(want[i], data)):
                i += 1
        missing += [f"{topic} {d}" for d in want[i:]]
    return missing


class Soak:
    """The car, the clock and the ping source: one process, one node."""

    def __init__(self, ros: Any, nets: Path, scenarios: list[Scenario], rate: float,
                 ping_hz: float) -> None:
        self.ros, self.rate, self.ping_period = ros, rate, 1.0 / ping_hz
        self.scenarios = scenarios
        bundle = load_bundle(nets)
        self.types = bundle.topic_types()
        self.queue: list[tuple[float, int, Message]] = []
        self.seq = 0
        self.t0: float | None = None
        self.sent: dict[str, list[Sent]] = {}
        self.received: dict[str, list[dict[str, Any]]] = {}
        self.received_at: dict[str, list[float]] = {}  # time.monotonic() of each
        self.loops: list[Loop] = []
        self.pings_sent: dict[int, int] = {}  # number -> perf_counter_ns when published
        self.latency: list[tuple[float, float]] = []  # (real s since start, ms)
        self.pong_numbers: list[int] = []
        self.pubs: dict[str, Any] = {}
        topics = {m.topic for sc in scenarios for m in sc.messages} | {m.topic for m in RESET}
        topics |= {p.topic for sc in scenarios for r in sc.reactions for p in r.publish}
        for topic in sorted(topics | {PING}):
            self.pubs[topic] = ros.publisher(topic, self.types[topic])
        self.real0 = time.perf_counter_ns() / 1e9
        self.echoing = False
        self.stream_pings = 0
        self.stream_pongs = 0
        self.command_topics = bundle.command_topics()
        for topic, type_ in sorted(self.command_topics.items()):
            ros.subscribe(topic, type_, lambda d, t=topic: self.on_command(t, d))

    # ---- time

    def now(self) -> float:
        return 0.0 if self.t0 is None else (time.monotonic() - self.t0) * self.rate

    def push(self, at: float, m: Message) -> None:
        self.seq += 1
        heapq.heappush(self.queue, (at, self.seq, m))

    def hold_until_ready(self, timeout: float) -> None:
        """/clock at 0 until the dispatcher listens to the destination and the pings."""
        def ready() -> bool:
            self.ros.publish_clock(0.0)
            return all(self.ros.subscriber_count(t) > 0 for t in ("/user_gui/go_to_point", PING))
        if not self.ros.spin_until(ready, timeout):
            raise SystemExit("soak: the dispatcher never subscribed to its inputs")
        settle = time.monotonic() + 0.5
        self.ros.spin_until(lambda: ready() and time.monotonic() > settle, 2.0)
        self.t0 = time.monotonic()

    # ---- scenarios

    def schedule_loop(self, start: float) -> Loop:
        sc = self.scenarios[len(self.loops) % len(self.scenarios)]
        for m in RESET:
            self.push(start + m.at, m)
        zero = start + RESET_SPAN
        for m in sc.messages:
            self.push(zero + m.at, m)
        loop = Loop(len(self.loops), sc, zero, zero + sc.end)
        self.loops.append(loop)
        return loop

    def on_command(self, topic: str, data: dict[str, Any]) -> None:
        self.received.setdefault(topic, []).append(data)
        self.received_at.setdefault(topic, []).append(time.monotonic())
        if topic == PONG:
            number = int(data["data"])
            self.pong_numbers.append(number)
            if number == 0:  # the handshake
                self.echoing = True
                return
            self.stream_pongs += 1
            sent = self.pings_sent.get(number)
            if sent is not None:
                self.latency.append(((sent / 1e9) - self.real0,
                                     (time.perf_counter_ns() - sent) / 1e6))
            return
        t = self.now()
        loop = self.loops[-1] if self.loops else None
        if loop is None:
            return
        loop.received.append((topic, data))
        for r in loop.scenario.reactions:
            if r.matches(topic, data):
                for p in r.publish:
                    self.push(t + r.after, p)

    def publish(self, m: Message) -> None:
        heard = self.ros.subscriber_count(m.topic) > 0
        self.pubs[m.topic](m.data)
        self.sent.setdefault(m.topic, []).append(Sent(m.topic, m.data, heard, self.now(),
                                                      time.monotonic()))

    # ---- the run

    def run(self, seconds: float, on_sample: Any, chain: Chain | None = None) -> None:
        self.real0 = time.perf_counter_ns() / 1e9
        if chain is not None:
            chain.arm(time.monotonic())
        watched = sorted(self.pubs)
        next_watch = 0.0
        deadline = time.monotonic() + seconds
        loop = self.schedule_loop(1.0)
        next_ping = time.monotonic()
        next_sample = time.monotonic()
        number = 0
        while True:
            now_real = time.monotonic()
            t = self.now()
            self.ros.publish_clock(t)
            while self.queue and self.queue[0][0] <= t:
                self.publish(heapq.heappop(self.queue)[2])
            if t >= loop.end:
                if now_real >= deadline:
                    break
                loop = self.schedule_loop(loop.end + 0.5)
            if not self.echoing:
                # The soak task ignores pings during its `ini` start sequence (on the
                # dispatcher's clock): a handshake ping 0 until the first pong, then the stream.
                if now_real >= next_ping:
                    self.pubs[PING]({"data": 0.0})
                    self.sent.setdefault(PING, []).append(Sent(PING, {"data": 0.0}, True,
                                                               self.now(), now_real))
                    next_ping = now_real + 0.05
                self.ros.spin_once(TICK)
                continue
            while next_ping <= now_real:
                number += 1
                self.pings_sent[number] = time.perf_counter_ns()
                self.pubs[PING]({"data": float(number)})
                self.sent.setdefault(PING, []).append(Sent(PING, {"data": float(number)},
                                                           True, self.now(), time.monotonic()))
                next_ping += self.ping_period
            self.stream_pings = number
            if now_real >= next_sample:
                on_sample(now_real)
                next_sample += 5.0
            if chain is not None:
                if chain.restarting:
                    if now_real >= next_watch:
                        chain.watch(self.ros, now_real)
                        next_watch = now_real + 0.02
                elif now_real >= chain.next_kill and now_real < deadline - 5.0:
                    chain.kill_and_restart(self.ros, now_real, t, watched)
            self.ros.spin_once(TICK)
        # Let the last pongs and commands arrive.
        last = time.monotonic() + 3.0
        self.ros.spin_until(lambda: self.stream_pongs >= number
                            and time.monotonic() > last - 2.0, 10.0)
        if chain is not None:
            chain.finish(time.monotonic())


# --------------------------------------------------------------------------- accounting


# A decoded record, its log time (virtual s) and which log of the chain holds it.
Logged = tuple[dict[str, Any], float, int]


def _nan_safe(value: Any) -> Any:
    """NaN as a marker, so that a NaN the car sent matches the NaN the log holds (the
    impossible-values scenario sends them on purpose; NaN != NaN would lose the walk)."""
    if isinstance(value, float) and math.isnan(value):
        return "NaN"
    if isinstance(value, dict):
        return {k: _nan_safe(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_nan_safe(v) for v in value]
    return value


def same(expected: dict[str, Any], got: dict[str, Any]) -> bool:
    return subset(_nan_safe(expected), _nan_safe(got))


def in_kill_window(kills: list[Kill], topic: str, real: float) -> Kill | None:
    for k in kills:
        if k.real - KILL_INFLIGHT_S <= real < k.window_end(topic):
            return k
    return None


def account_events(sent: list[Sent], logged: list[Logged],
                   kills: list[Kill] = ()) -> dict[str, int]:  # type: ignore[assignment]
    """Walk what was published and what the dispatchers logged as received (the chain's logs
    one after another), in order: each input is logged, in a kill window, unheard, or lost."""
    def pairs(s: Sent, rec: Logged) -> bool:
        return same(s.data, rec[0]) and s.at - 1.0 <= rec[1] <= s.at + MATCH_LAG_S

    i = lost = window = inflight = 0
    for n, s in enumerate(sent):
        # A message in a kill window leaves the record to the next message when that one is
        # identical and closer in time (a repeated reading whose first copy the kill lost).
        if (i < len(logged) and pairs(s, logged[i]) and not (
                n + 1 < len(sent) and pairs(sent[n + 1], logged[i])
                and abs(logged[i][1] - sent[n + 1].at) < abs(logged[i][1] - s.at)
                and in_kill_window(kills, s.topic, s.real) is not None)):
            i += 1
        elif (k := in_kill_window(kills, s.topic, s.real)) is not None:
            window += 1
            inflight += s.real < k.real
        elif (k := next((k for k in kills if k.real > s.real), None)) is not None and (
                k.real - s.real <= KILL_TAIL_S
                and (i >= len(logged) or logged[i][2] >= k.index)):
            # In the dead dispatcher's tail: it logged nothing of this topic published
            # after this one (it lagged more than KILL_INFLIGHT_S behind when it was killed).
            window += 1
            inflight += 1
        elif s.heard:
            lost += 1
    return {"published": len(sent), "heard": sum(s.heard for s in sent), "logged": i,
            "in_kill_windows": window, "of_which_in_flight_at_the_kill": inflight,
            "lost": lost, "unaccounted_in_log": len(logged) - i}


def account_commands(logged: list[Logged], received: list[tuple[dict[str, Any], float]],
                     kills: list[Kill] = (),  # type: ignore[assignment]
                     virtual: Any = None) -> dict[str, int]:
    """Per topic, in order: every command logged as sent arrives once. With kills, a command
    received but not logged (the kill came between its publication and its log record) and
    one logged in the last KILL_INFLIGHT_S before a kill but never received are the kill's."""
    def near_kill_real(t: float) -> bool:
        return any(abs(t - k.real) <= KILL_INFLIGHT_S for k in kills)

    def near_kill_virtual(at: float) -> bool:  # `at`: a log time, virtual seconds
        return virtual is not None and any(
            0 <= virtual(k.real) - at <= virtual(k.real) - virtual(k.real - KILL_INFLIGHT_S)
            for k in kills)

    j = lost = dup = unlogged = killed = 0
    for data, t in received:
        if j < len(logged) and same(logged[j][0], data):
            j += 1
        elif (j + 1 < len(logged) and same(logged[j + 1][0], data)
              and near_kill_virtual(logged[j][1])):
            killed += 1  # logged[j] was sent just before a kill and never arrived
            j += 2
        elif near_kill_real(t):
            unlogged += 1
        else:
            dup += 1
    for data, at, _ in logged[j:]:
        if near_kill_virtual(at):
            killed += 1
        else:
            lost += 1
    return {"logged": len(logged), "received": len(received), "lost": lost,
            "duplicated": dup, "received_not_logged_at_a_kill": unlogged,
            "logged_not_received_at_a_kill": killed}


def running_from_status(log: Any) -> list[tuple[str, int, list[str]]]:
    """The instances a dispatcher's status records leave running (a cut log: at the cut)."""
    running: dict[int, tuple[str, int, list[str]]] = {}
    for e in log.entries(only=("/rulelang/status",)):
        d = e.data
        if d is None or not d["instance"]:
            continue
        if d["event"] in ("started", "evolved", "resumed"):
            running[d["instance"]] = (d["net"], d["instance"], list(d["marking"]))
        elif d["event"] in ("ended", "killed"):
            running.pop(d["instance"], None)
    return sorted(running.values())


def check_resumes(kills: list[Kill]) -> list[dict[str, Any]]:
    """Per kill: the new dispatcher resumed, to the instances the dead one left running."""
    from dispatcher.log.protocol import read_dispatcher_log

    out = []
    for k in kills:
        new = read_dispatcher_log(k.new_log)
        config = new.configs[0].raw if new.configs else {}
        resume = config.get("resume") or {}
        got = sorted((i["net"], i["instance"], list(i["marking"]))
                     for i in resume.get("instances", []))
        expected = running_from_status(read_dispatcher_log(k.dead_log))
        out.append({"kill": k.index, "outcome": resume.get("outcome", "none"),
                    "right": resume.get("outcome") == "resumed" and got == expected,
                    "instances": len(got), "expected": expected if got != expected else None,
                    "got": got if got != expected else None, "reason": resume.get("reason", ""),
                    "restart_s": round(k.running_at - k.real, 2) if k.running_at else None,
                    "window_s": round(max(k.ready.values(), default=k.real) - k.real, 2)})
    return out


def report(soak: Soak, logs: list[Path], memory: list[tuple[float, float]], window: float,
           disp_rc: int, kills: list[Kill] = ()) -> dict[str, Any]:  # type: ignore[assignment]
    by_topic: dict[str, list[Logged]] = {}
    drops: dict[str, int] = {}
    dds_lost: dict[str, int] = {}
    truncated = []
    for index, log in enumerate(logs):
        contents = read_log(log)
        truncated.append(contents.truncated)
        dec = Decoder(contents.schemas)
        for r in contents.records:
            data = dec.decode(r.type, r.data)
            by_topic.setdefault(r.topic, []).append((data, r.log_time_ns / 1e9, index))
            if r.topic == "/rulelang/dropped":
                drops[data["topic"]] = drops.get(data["topic"], 0) + 1
                lost_by_dds = re.match(r"DDS lost (\d+) message", data["reason"])
                if lost_by_dds:  # the dispatcher's message-lost report (qos.PolledEvents)
                    dds_lost[data["topic"]] = dds_lost.get(data["topic"], 0) + int(
                        lost_by_dds.group(1))

    def virtual(real: float) -> float:
        return (real - (soak.t0 or 0.0)) * soak.rate

    ping_real = {x.data["data"]: x.real for x in soak.sent.get(PING, [])}
    for k in kills:  # the first ping each new dispatcher logged: its delivery had begun
        firsts = [ping_real.get(d["data"], 0.0) for d, _, index in by_topic.get(PING, [])
                  if index == k.index]
        k.delivering = min(firsts, default=0.0)

    events = {t: account_events(s, by_topic.get(t, []), kills)
              for t, s in sorted(soak.sent.items())}
    commands = {t: account_commands(by_topic.get(t, []), list(zip(
        soak.received.get(t, []), soak.received_at.get(t, []), strict=True)), kills, virtual)
        for t in sorted(soak.command_topics) if t in by_topic or t in soak.received}
    pongs = [n for n in soak.pong_numbers if n]  # without the handshake's zeros
    pings = soak.stream_pings
    ping_sent = {int(x.data["data"]): x for x in soak.sent.get(PING, [])}
    excused = {n for n, x in ping_sent.items() if in_kill_window(kills, PING, x.real)}
    windows = []
    for n in range(int(max((x for x, _ in soak.latency), default=0) // window) + 1):
        ms = [v for x, v in soak.latency if n * window <= x < (n + 1) * window]
        windows.append({"from_s": n * window, **percentiles(ms)})
    base = windows[0] if windows else {}
    for w in windows:
        if base.get("p50"):
            w["p50_vs_first"] = round(w.get("p50", 0) / base["p50"], 2)
    kill_spans = [(virtual(k.real - KILL_INFLIGHT_S),
                   virtual(max(k.ready.values(), default=k.real + 60))) for k in kills]
    loops = [{"loop": lp.index, "scenario": Path(lp.scenario.source).stem,
              "missing": in_order([(e.topic, e.data) for e in sorted(lp.scenario.expect,
                                                                     key=lambda e: e.at)],
                                  lp.received),
              "received": len(lp.received),
              "overlaps_a_kill": any(a <= lp.end and lp.start - RESET_SPAN <= b
                                     for a, b in kill_spans),
              # Published before the dispatcher's subscription had matched (not delivered).
              "unheard": [[round(x.at - lp.start, 2), x.topic] for xs in soak.sent.values()
                          for x in xs if not x.heard and lp.start - RESET_SPAN <= x.at
                          <= lp.end]} for lp in soak.loops]
    resumes = check_resumes(kills)

    def tot(d: dict[str, dict[str, int]], key: str) -> int:
        return sum(e[key] for e in d.values())

    total = {"events_published": tot(events, "published"), "events_heard": tot(events, "heard"),
             "events_logged": tot(events, "logged"),
             "events_in_kill_windows": tot(events, "in_kill_windows"),
             "events_in_flight_at_a_kill": tot(events, "of_which_in_flight_at_the_kill"),
             "events_lost": tot(events, "lost"),
             # of those, what the dispatchers reported as lost by DDS (keep-last histories
             # overflowing while a process stalled, say): lost, but not silently
             "events_lost_reported_by_dds": sum(min(e["lost"], dds_lost.get(t, 0))
                                                for t, e in events.items()),
             "events_unaccounted_in_log": tot(events, "unaccounted_in_log"),
             "drops_reported": sum(drops.values()),
             "commands_logged": tot(commands, "logged"),
             "commands_received": tot(commands, "received"),
             "commands_lost": tot(commands, "lost"),
             "commands_duplicated": tot(commands, "duplicated"),
             "commands_received_not_logged_at_a_kill": tot(commands,
                                                           "received_not_logged_at_a_kill"),
             "commands_logged_not_received_at_a_kill": tot(commands,
                                                           "logged_not_received_at_a_kill"),
             "pings": pings, "pongs": len(pongs), "pongs_duplicated": len(pongs) - len(set(pongs)),
             "pings_in_kill_windows": len(excused & set(range(1, pings + 1))),
             "pongs_missing": len(set(range(1, pings + 1)) - set(pongs) - excused),
             "kills": len(kills), "resumed_right": sum(r["right"] for r in resumes)}
    clean = [lp for lp in loops if not lp["overlaps_a_kill"]]
    ok = not (total["events_lost"] > total["events_lost_reported_by_dds"]
              or total["events_unaccounted_in_log"] or
              total["commands_lost"] or total["commands_duplicated"] or
              total["pongs_missing"] or total["pongs_duplicated"]
              or total["resumed_right"] != len(kills)
              or any(lp["missing"] for lp in clean))
    return {"ok": ok, "dispatcher_exit": disp_rc, "logs_truncated": truncated,
            "totals": total, "events": events, "commands": commands, "drops": drops,
            "dds_lost_reported": dds_lost,
            "resumes": resumes,
            "loops": {"run": len(loops), "overlapping_a_kill": len(loops) - len(clean),
                      "all_expected_commands": sum(not lp["missing"] for lp in clean),
                      "failed": [lp for lp in clean if lp["missing"]],
                      "disturbed_by_a_kill_and_incomplete": [
                          lp["loop"] for lp in loops if lp["overlaps_a_kill"] and lp["missing"]]},
            "memory_mb": {"first": memory[0][1] if memory else None,
                          "last": memory[-1][1] if memory else None,
                          "max": max((m for _, m in memory), default=None),
                          "samples": [[round(t), round(m, 1)] for t, m in memory]},
            "latency_ms_windows": windows, "latency_ms_all": percentiles(
                [v for _, v in soak.latency])}


def machine() -> dict[str, Any]:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), "")
    mem = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines()
               if line.startswith("MemTotal"))
    return {"cpus": os.cpu_count(), "cpu_model": model, "memory_gb": round(mem / 2**20, 1),
            "python": platform.python_version()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=4.0, help="virtual seconds per real second")
    ap.add_argument("--ping-hz", type=float, default=50.0, help="pings per real second")
    ap.add_argument("--window", type=float, default=60.0,
                    help="seconds of real time per latency window")
    ap.add_argument("--scenarios", default="",
                    help="comma-separated scenario names to loop (default: all without params)")
    ap.add_argument("--kill-every", type=float, default=0.0,
                    help="SIGKILL and restart the dispatcher every ~S s of real time (0: never)")
    ap.add_argument("--seed", type=int, default=12, help="of the kill times")
    ap.add_argument("--workdir", type=Path, default=None,
                    help="keep the bundle and the log here (default: a temporary folder)")
    args = ap.parse_args()
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix="rulelang-soak-"))
    workdir.mkdir(parents=True, exist_ok=True)
    nets = compile_bundle(workdir)
    # Scenarios with their own deployment parameters (the 5 s deadline one) need another
    # bundle configuration; the soak runs one dispatcher, so it loops the others.
    scenarios = [sc for sc in (load_scenario(p) for p in sorted((ROOT / "scenarios")
                                                                .glob("*.yaml")))
                 if not sc.params]
    if args.scenarios:
        wanted = {s.strip() for s in args.scenarios.split(",")}
        scenarios = [sc for sc in scenarios if Path(sc.source).stem in wanted]
    # DDS prints its own notices on file descriptor 1: send them to stderr while ROS runs,
    # so that stdout holds the JSON report only.
    sys.stdout.flush()
    stdout_fd = os.dup(1)
    os.dup2(2, 1)
    chain = Chain(workdir, nets, args.kill_every, args.seed)
    from dispatcher.ros.client import RosSession

    ros = RosSession("rulelang_soak")
    memory: list[tuple[float, float]] = []
    started = time.monotonic()

    def sample(now: float) -> None:
        mb = rss_mb(chain.disp.popen.pid)
        if mb is not None:
            memory.append((now - started, mb))

    try:
        soak = Soak(ros, nets, scenarios, args.rate, args.ping_hz)
        soak.hold_until_ready(60.0)
        print(f"soak: {len(scenarios)} scenarios looped at {args.rate:g}x, pings at "
              f"{args.ping_hz:g} Hz, for {args.minutes:g} min"
              + (f", a kill every ~{args.kill_every:g} s" if args.kill_every else "")
              + f"; logs {chain.logs}", file=sys.stderr)
        soak.run(args.minutes * 60.0, sample, chain if args.kill_every else None)
        sample(time.monotonic())
    finally:
        # Spin while the last dispatcher shuts down: its kills' `finally` commands and the
        # safe command go out then, and are accounted for like every other command.
        chain.disp.popen.send_signal(signal.SIGINT)
        ros.spin_until(lambda: not chain.disp.alive(), 20.0)
        rc = chain.disp.stop()
        ros.close()
        sys.stdout.flush()
        os.dup2(stdout_fd, 1)
    logs = sorted(d for d in chain.logs.iterdir() if d.is_dir())
    # Everything this process published and received, for a look at what the report counts.
    (workdir / "trace.json").write_text(json.dumps({
        "t0": soak.t0, "rate": soak.rate,
        "sent": {t: [[x.at, x.real, x.heard, x.data] for x in xs] for t, xs in soak.sent.items()},
        "received": {t: list(zip(soak.received[t], soak.received_at.get(t, []), strict=True))
                     for t in soak.received},
        "kills": [{"index": k.index, "real": k.real, "at": k.at, "ready": k.ready,
                   "watch_end": k.watch_end, "expected": k.expected} for k in chain.kills]}))
    out = report(soak, logs, memory, args.window, rc, chain.kills)
    if chain.kills:  # the last log follows the whole chain of resumes
        from dispatcher.log.replay import ReplayError, replay

        try:
            again = replay(logs[-1])
            out["replay_of_the_chain"] = {"same": again.same,
                                          "mismatches": again.mismatches[:3]}
        except ReplayError as exc:
            out["replay_of_the_chain"] = {"same": False, "error": str(exc)}
        out["ok"] = out["ok"] and out["replay_of_the_chain"]["same"]
    out = {"benchmark": "rulelang soak" + (" with kills" if chain.kills else ""),
           "machine": machine(), "command": " ".join(["soak.py", *sys.argv[1:]]),
           "minutes": args.minutes, "rate": args.rate, "ping_hz": args.ping_hz,
           "kill_every_s": args.kill_every, "seed": args.seed, "workdir": str(workdir),
           "seconds": round(time.monotonic() - started, 1), **out}
    print(json.dumps(out, indent=2))
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
