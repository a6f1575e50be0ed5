"""A bounded soak of the dispatcher over ROS 2 (loopback DDS): scenarios looped, a steady event
stream, every event and command accounted for in the log, memory and latency over time.

Not part of the test suite. What it runs:

  - the real `rulelang-dispatcher` process on a bundle compiled into a temporary folder from
    the shipped rules plus one instrument, the `soak` task (it answers every /soak/ping with a
    /soak/pong carrying the same number), started with `start,soak`, on sim time;
  - this process as the car and the clock: it drives /clock at `--rate` times real time and
    plays the shipped scenarios one after another, over and over (each shifted in time, after
    a reset: manual drive off and the stop button, which bring the start net back to waiting
    for a destination), applying their reactions; meanwhile it publishes pings at a steady
    `--ping-hz` of real time.

What it reports (JSON on stdout): events published, heard (the dispatcher was subscribed) and
logged; commands the dispatcher logged as sent and commands received; pings, logged pings,
pongs; lost and duplicated counts for each; per loop whether the scenario's expected commands
arrived in order; the dispatcher's memory (VmRSS) sampled over the run; ping->pong latency
percentiles per time window. The baseline is the run's own first window and first memory
sample. Exit status 1 if anything was lost or duplicated.

    .venv/bin/python benchmarks/soak.py --minutes 10           # the soak (~10 min)
    .venv/bin/python benchmarks/soak.py --minutes 1            # a smoke run
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import platform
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
from conftest import BIN, Proc, start_dispatcher

from dispatcher.deploy.loader import load_bundle
from dispatcher.log.mcaplog import Decoder, read_log
from dispatcher.ros.simcar import command_topics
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


@dataclass
class Sent:
    topic: str
    data: dict[str, Any]
    heard: bool  # the dispatcher's subscription had matched when it was published
    at: float = 0.0  # virtual time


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
        self.command_topics = command_topics(bundle)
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
        self.sent.setdefault(m.topic, []).append(Sent(m.topic, m.data, heard, self.now()))

    # ---- the run

    def run(self, seconds: float, on_sample: Any) -> None:
        self.real0 = time.perf_counter_ns() / 1e9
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
                    self.sent.setdefault(PING, []).append(Sent(PING, {"data": 0.0}, True))
                    next_ping = now_real + 0.05
                self.ros.spin_once(TICK)
                continue
            while next_ping <= now_real:
                number += 1
                self.pings_sent[number] = time.perf_counter_ns()
                self.pubs[PING]({"data": float(number)})
                self.sent.setdefault(PING, []).append(Sent(PING, {"data": float(number)},
                                                           True))
                next_ping += self.ping_period
            self.stream_pings = number
            if now_real >= next_sample:
                on_sample(now_real)
                next_sample += 5.0
            self.ros.spin_once(TICK)
        # Let the last pongs and commands arrive.
        last = time.monotonic() + 3.0
        self.ros.spin_until(lambda: self.stream_pongs >= number
                            and time.monotonic() > last - 2.0, 10.0)


# --------------------------------------------------------------------------- accounting


def account_events(sent: list[Sent], logged: list[dict[str, Any]]) -> dict[str, int]:
    """Walk what was published and what the dispatcher logged as received, in order."""
    i = lost = 0
    for s in sent:
        if i < len(logged) and subset(s.data, logged[i]):
            i += 1
        elif s.heard:
            lost += 1
    return {"published": len(sent), "heard": sum(s.heard for s in sent), "logged": len(logged),
            "lost": lost, "unaccounted_in_log": len(logged) - i}


def account_commands(logged: list[dict[str, Any]],
                     received: list[dict[str, Any]]) -> dict[str, int]:
    same = sum(1 for a, b in zip(logged, received, strict=False) if subset(a, b))
    return {"logged": len(logged), "received": len(received),
            "lost": max(0, len(logged) - len(received)),
            "duplicated": max(0, len(received) - len(logged)), "mismatched": min(
                len(logged), len(received)) - same}


def report(soak: Soak, log: Path, memory: list[tuple[float, float]], window: float,
           disp_rc: int) -> dict[str, Any]:
    contents = read_log(log)
    dec = Decoder(contents.schemas)
    by_topic: dict[str, list[dict[str, Any]]] = {}
    for r in contents.records:
        by_topic.setdefault(r.topic, []).append(dec.decode(r.type, r.data))
    events = {t: account_events(s, by_topic.get(t, [])) for t, s in sorted(soak.sent.items())}
    commands = {t: account_commands(by_topic.get(t, []), soak.received.get(t, []))
                for t in sorted(soak.command_topics) if t in by_topic or t in soak.received}
    pongs = [n for n in soak.pong_numbers if n]  # without the handshake's zeros
    pings = soak.stream_pings
    windows = []
    for k in range(int(max((x for x, _ in soak.latency), default=0) // window) + 1):
        ms = [v for x, v in soak.latency if k * window <= x < (k + 1) * window]
        windows.append({"from_s": k * window, **percentiles(ms)})
    base = windows[0] if windows else {}
    for w in windows:
        if base.get("p50"):
            w["p50_vs_first"] = round(w.get("p50", 0) / base["p50"], 2)
    loops = [{"loop": lp.index, "scenario": Path(lp.scenario.source).stem,
              "missing": in_order([(e.topic, e.data) for e in sorted(lp.scenario.expect,
                                                                     key=lambda e: e.at)],
                                  lp.received),
              "received": len(lp.received),
              # Published before the dispatcher's subscription had matched (not delivered).
              "unheard": [[round(x.at - lp.start, 2), x.topic] for xs in soak.sent.values()
                          for x in xs if not x.heard and lp.start - RESET_SPAN <= x.at
                          <= lp.end]} for lp in soak.loops]
    total = {"events_published": sum(e["published"] for e in events.values()),
             "events_heard": sum(e["heard"] for e in events.values()),
             "events_logged": sum(e["logged"] for e in events.values()),
             "events_lost": sum(e["lost"] for e in events.values()),
             "events_unaccounted_in_log": sum(e["unaccounted_in_log"] for e in events.values()),
             "commands_logged": sum(c["logged"] for c in commands.values()),
             "commands_received": sum(c["received"] for c in commands.values()),
             "commands_lost": sum(c["lost"] for c in commands.values()),
             "commands_duplicated": sum(c["duplicated"] for c in commands.values()),
             "pings": pings, "pongs": len(pongs), "pongs_duplicated": len(pongs) - len(set(pongs)),
             "pongs_missing": len(set(range(1, pings + 1)) - set(pongs))}
    ok = not (total["events_lost"] or total["events_unaccounted_in_log"] or
              total["commands_lost"] or total["commands_duplicated"] or
              total["pongs_missing"] or total["pongs_duplicated"])
    return {"ok": ok, "dispatcher_exit": disp_rc, "log_truncated": contents.truncated,
            "totals": total, "events": events, "commands": commands,
            "loops": {"run": len(loops), "all_expected_commands": sum(not lp["missing"]
                                                                      for lp in loops),
                      "failed": [lp for lp in loops if lp["missing"]]},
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
    log = workdir / "log"
    # DDS prints its own notices on file descriptor 1: send them to stderr while ROS runs,
    # so that stdout holds the JSON report only.
    sys.stdout.flush()
    stdout_fd = os.dup(1)
    os.dup2(2, 1)
    disp: Proc = start_dispatcher(workdir, nets, log, use_sim_time=True, start="start,soak")
    from dispatcher.ros.client import RosSession

    ros = RosSession("rulelang_soak")
    memory: list[tuple[float, float]] = []
    started = time.monotonic()

    def sample(now: float) -> None:
        mb = rss_mb(disp.popen.pid)
        if mb is not None:
            memory.append((now - started, mb))

    try:
        soak = Soak(ros, nets, scenarios, args.rate, args.ping_hz)
        soak.hold_until_ready(60.0)
        print(f"soak: {len(scenarios)} scenarios looped at {args.rate:g}x, pings at "
              f"{args.ping_hz:g} Hz, for {args.minutes:g} min; log {log}", file=sys.stderr)
        soak.run(args.minutes * 60.0, sample)
        sample(time.monotonic())
    finally:
        rc = disp.stop()
        ros.close()
        sys.stdout.flush()
        os.dup2(stdout_fd, 1)
    out = report(soak, log, memory, args.window, rc)
    out = {"benchmark": "rulelang soak", "machine": machine(),
           "command": " ".join(["soak.py", *sys.argv[1:]]), "minutes": args.minutes,
           "rate": args.rate, "ping_hz": args.ping_hz, "workdir": str(workdir),
           "seconds": round(time.monotonic() - started, 1), **out}
    print(json.dumps(out, indent=2))
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
