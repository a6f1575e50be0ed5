"""Engine throughput and start-up time; prints one JSON document.

    .venv/bin/python benchmarks/bench_engine.py [--events 20000] [--starts 300]

Measured in one run, so the figures compare with each other on the same machine:
  - events/second with 1, 10 and 100 running nets, in three workloads:
      * `one_busy_rest_idle`: one net reacts to every event; the others bind the same topic
        but no enabled transition listens to it (the receptivity index must skip them, so the
        rate should stay near the 1-net baseline);
      * `all_react`: every net reacts to every event (the work grows with the nets that fire);
      * `crosswalk_flicker`: instances of the compiled crosswalk (generated_nets/) in `stop`
        / `reduce_speed`, all flickering on pedestrian / no-pedestrian reports;
      * `waiting_other_elements`: one crosswalk flickering on its own element's readings, the
        other instances (one per element, 1 to 1,000 in all) waiting on the same topic for
        theirs: the per-element index must keep the rate flat (`ratio_to_1` >= 1/1.2);
  - the reaction time of one event to its command (median/p95, microseconds), the figure the
    paper reports as 47 ms on average for RoboGraph;
  - the time from a run request to the initial marking, for a prepared net and including
    parsing and preparing the PNML (the paper's "load the XML file and classes").
`ratio_to_1` is each rate divided by the 1-net rate of the same workload.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dispatcher.deploy.loader import load_bundle, load_net_bytes
from dispatcher.engine.executive import Effect, Engine, Status
from dispatcher.engine.program import Program, prepare
from rulecore.netmodel import (
    Binary,
    CommandBinding,
    Const,
    EventBinding,
    MessageTrigger,
    Net,
    Place,
    Publish,
    Ref,
    Transition,
)

VELOCITY = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64")
INFO = CommandBinding("user_info", "/user_gui/info", "std_msgs/msg/String")
GUARD = Binary(">=", Ref("event", "velocity", ("data",)), Const(0.0))


def toggle_net(name: str) -> Net:
    """a <-> b on every velocity message with a guard, publishing a command each time."""
    pub = Publish("user_info", INFO.topic, INFO.type, ((("data",), Const(name)),))
    a, b = f"{name}.p.a", f"{name}.p.b"
    return Net(name=name, kind="task", forever=True,
               places=(Place(a, "a", initial=True, entry=(pub,)), Place(b, "b", entry=(pub,))),
               transitions=(Transition(f"{name}.t.ab", "ab", (a,), (b,),
                                       MessageTrigger("velocity", GUARD)),
                            Transition(f"{name}.t.ba", "ba", (b,), (a,),
                                       MessageTrigger("velocity", GUARD))),
               events=(VELOCITY,), commands=(INFO,))


def idle_net(name: str) -> Net:
    """Binds velocity, but the transition listening to it is never enabled."""
    a, b, c = f"{name}.p.a", f"{name}.p.b", f"{name}.p.c"
    return Net(name=name, kind="task", forever=True,
               places=(Place(a, "a", initial=True), Place(b, "b"), Place(c, "c")),
               transitions=(Transition(f"{name}.t.bc", "bc", (b,), (c,),
                                       MessageTrigger("velocity", GUARD)),),
               events=(VELOCITY,), commands=(INFO,))


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def rate(engine: Engine, clock: Clock, topic: str, payloads: list[dict[str, Any]],
         events: int) -> float:
    n = len(payloads)
    start = time.perf_counter()
    for k in range(events):
        clock.t += 0.001
        engine.on_message(topic, payloads[k % n])
    return events / (time.perf_counter() - start)


def synthetic(workload: str, nets: int, events: int) -> float:
    clock = Clock()
    progs = [prepare(toggle_net("busy"))]
    if workload == "all_react":
        progs += [prepare(toggle_net(f"busy{i}")) for i in range(1, nets)]
    else:
        progs.append(prepare(idle_net("idle")))
    engine = Engine(progs, clock=clock)
    engine.request_run("busy")
    for i in range(1, nets):
        engine.request_run(f"busy{i}" if workload == "all_react" else "idle")
    return rate(engine, clock, VELOCITY.topic, [{"data": 1.0}], events)


def crosswalks(nets: int, events: int) -> float:
    bundle = load_bundle(ROOT / "generated_nets")
    clock = Clock()
    engine = Engine([bundle.programs["crosswalk"]], clock=clock)
    element = {"kind": "crosswalk", "id": 1, "distance": 20.0,
               "position": {"x": 0.0, "y": 0.0, "z": 0.0}}
    for _ in range(nets):
        engine.request_run("crosswalk", args={"element": element})
    clock.t = 1.0
    engine.advance()
    engine.on_message("/event_monitor/pedestrian", {"element_id": 1, "present": True})
    assert all(m == ("stop",) for m in engine.marking("crosswalk")), engine.marking("crosswalk")
    return rate(engine, clock, "/event_monitor/pedestrian",
                [{"element_id": 1, "present": False}, {"element_id": 1, "present": True}],
                events)


def waiting(nets: int, events: int) -> float:
    """One crosswalk instance flickers on its element's readings; `nets - 1` others, each for
    another element, wait on the same topic in `stop` for a reading about theirs."""
    bundle = load_bundle(ROOT / "generated_nets")
    clock = Clock()
    engine = Engine([bundle.programs["crosswalk"]], clock=clock)
    for i in range(nets):
        element = {"kind": "crosswalk", "id": i, "distance": 20.0,
                   "position": {"x": 0.0, "y": 0.0, "z": 0.0}}
        engine.request_run("crosswalk", args={"element": element})
        engine.on_message("/event_monitor/pedestrian", {"element_id": i, "present": True})
    assert all(m == ("stop",) for m in engine.marking("crosswalk")), engine.marking("crosswalk")
    return rate(engine, clock, "/event_monitor/pedestrian",
                [{"element_id": 0, "present": False}, {"element_id": 0, "present": True}],
                events)


def reaction_us(samples: int) -> dict[str, float]:
    """Event in -> first command out, one net, microseconds."""
    clock = Clock()
    out: list[float] = []
    stamp = [0.0]

    def on_effect(e: Effect) -> None:
        if stamp[0]:
            out.append((time.perf_counter() - stamp[0]) * 1e6)
            stamp[0] = 0.0

    engine = Engine([prepare(toggle_net("busy"))], clock=clock, on_effect=on_effect)
    engine.request_run("busy")
    for _ in range(samples):
        clock.t += 0.001
        stamp[0] = time.perf_counter()
        engine.on_message(VELOCITY.topic, {"data": 1.0})
    return summary(out)


def start_us(runs: int) -> dict[str, dict[str, float]]:
    data = (ROOT / "generated_nets" / "crosswalk.pnml").read_bytes()
    prog = load_net_bytes(data)
    element = {"kind": "crosswalk", "id": 1, "distance": 20.0,
               "position": {"x": 0.0, "y": 0.0, "z": 0.0}}
    prepared: list[float] = []
    with_load: list[float] = []
    t0 = [0.0]
    sink: list[float] = []

    def on_status(s: Status) -> None:
        if s.kind == "started":
            sink.append((time.perf_counter() - t0[0]) * 1e6)

    clock = Clock()
    engine = Engine([prog], clock=clock, on_status=on_status)
    for _ in range(runs):
        t0[0] = time.perf_counter()
        engine.request_run("crosswalk", args={"element": element})
    prepared = list(sink)
    for _ in range(runs):
        sink.clear()
        t0[0] = time.perf_counter()
        fresh: Program = load_net_bytes(data)
        engine.swap([fresh])
        engine.request_run("crosswalk", args={"element": element})
        with_load.append(sink[0])
    return {"prepared_net": summary(prepared), "parse_prepare_and_start": summary(with_load)}


def summary(values: list[float]) -> dict[str, float]:
    values = sorted(values)
    return {"median": round(statistics.median(values), 2),
            "p95": round(values[int(0.95 * (len(values) - 1))], 2),
            "max": round(values[-1], 2), "samples": len(values)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=20000)
    ap.add_argument("--starts", type=int, default=300)
    args = ap.parse_args()
    sizes = (1, 10, 100)
    results: dict[str, Any] = {}
    for workload in ("one_busy_rest_idle", "all_react", "crosswalk_flicker",
                     "waiting_other_elements"):
        rows = {}
        for n in (*sizes, 1000) if workload == "waiting_other_elements" else sizes:
            # where every net fires, fewer events give the same precision in bounded time
            flat = workload in ("one_busy_rest_idle", "waiting_other_elements")
            count = args.events if flat else max(500, args.events // n)
            fn = (lambda n=n, c=count: crosswalks(n, c)) if workload == "crosswalk_flicker" \
                else (lambda n=n, c=count: waiting(n, c)) \
                if workload == "waiting_other_elements" \
                else (lambda n=n, c=count, w=workload: synthetic(w, n, c))
            fn()  # warm-up
            rows[n] = max(fn() for _ in range(5))  # best of five: least disturbed by others
        base = rows[1]
        results[workload] = {str(n): {"events_per_s": round(r), "ratio_to_1": round(r / base, 3),
                                      "firings_per_s": round(r * (1 if workload in (
                                          "one_busy_rest_idle", "waiting_other_elements")
                                          else n))}
                             for n, r in rows.items()}
    report = {
        "benchmark": "engine",
        "python": platform.python_version(),
        "machine": platform.machine(),
        "events_per_run": args.events,
        "throughput": results,
        "reaction_us": reaction_us(args.events),
        "start_us": start_us(args.starts),
    }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
