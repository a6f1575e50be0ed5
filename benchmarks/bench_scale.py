"""Cost curves: what a user runs against the number of behaviours, dispatch cost against the
number of running nets, net start time cold and warm, the command line's start-up. JSON on
stdout.

Four parts, each with its baseline measured in the same run:

  cli       `rulelang --help`, `rulelang compile --help`, `rulelang check --help` as whole
            processes (best of 5), against a bare interpreter (`python -c pass`).

  rulebook  rule sets of 7, 70, 700 and 2,000 behaviours and tasks (`write_rule_set`: the
            shipped rules plus renamed variants of the shipped behaviours, each activation
            reachable and disjoint from the others: its own `next_element.kind`, or for an
            activation without a kind its own band of the front car's speed within the
            parameter ranges, so the set checks clean). Whole-process times of `rulelang
            compile`, `rulelang check` (of the compiled folder) and `rulelang deploy`, then
            the bundle loaded as the dispatcher loads it and the dispatcher's start-up (a
            process, until it runs the bundle), and the growth exponent b of t = a * n^b
            from a least-squares fit in log-log space. Baseline: the shipped set (n = 7).
            `write_defective_set` adds planted defects the checker must find
            (tests/test_scale.py).
  dispatch  the engine with 1, 10, 100 and 1,000 running nets: one active net answering a
            ping with a pong, the others instances of the shipped behaviours waiting for
            their events. Events per second and reaction latency (on_message until the
            command is handed to the host), for an event on a topic the idle nets do not
            bind and for one they bind but do not wait for now. Baseline: 1 net.
  start     per shipped net: cold start (read the file, parse, validate against the PNML
            grammar, prepare, start an instance) and warm start (the prepared net is cached,
            as the dispatcher holds every net of its bundle: start an instance only).
            Compared with the paper (section 7.2) where its text gives a figure.

    .venv/bin/python benchmarks/bench_scale.py                     # everything
    .venv/bin/python benchmarks/bench_scale.py --only dispatch --events 20000
    .venv/bin/python benchmarks/bench_scale.py --sizes 7,70        # a quick run
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import re
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dispatcher.deploy.loader import load_bundle
from dispatcher.engine.executive import Effect, Engine
from dispatcher.engine.program import Program, prepare
from rulecore.netmodel import (
    CommandBinding,
    Const,
    EventBinding,
    MessageTrigger,
    Net,
    Place,
    Publish,
    Transition,
)
from rulecore.pnml import read_pnml

RULES = ROOT / "rules"
NETS = ROOT / "generated_nets"
# The paper (section 7.2, Fig. 21) states one number in its text: reaction times of the
# executive layer average 47 ms on an i7-6700 (event in -> command out, including ROS).
# Its start-time curve (request -> initial marking set) is only drawn, not stated.
PAPER_REACTION_MS = 47.0


def percentiles(samples: list[float]) -> dict[str, float]:
    if not samples:
        return {}
    s = sorted(samples)

    def at(q: float) -> float:
        return s[min(len(s) - 1, int(q * len(s)))]
    return {"p50": at(0.50), "p90": at(0.90), "p99": at(0.99), "max": s[-1],
            "mean": statistics.fmean(s)}


def rounded(d: dict[str, float], digits: int = 4) -> dict[str, float]:
    return {k: round(v, digits) for k, v in d.items()}


def loglog_exponent(xs: list[float], ys: list[float]) -> float | None:
    """b of y = a * x^b, fitted by least squares on (log x, log y)."""
    if len(xs) < 2 or min(ys) <= 0:
        return None
    fit = statistics.linear_regression([math.log(x) for x in xs], [math.log(y) for y in ys])
    return round(fit.slope, 3)


# =========================================================================== compile + check

_UNIT = re.compile(r"^(\s*)(behaviour|task)\s+(\w+)", re.MULTILINE)
_KIND = re.compile(r'(\.kind\s*==\s*")(\w+)(")')
_ACTIVATE = re.compile(r"^(\s*activate\s+on\s+(\w+)\s+when\s+)(.+)$", re.MULTILINE)


def behaviour_files() -> dict[str, str]:
    """The shipped rule files that hold a behaviour (name -> text)."""
    out = {}
    for path in sorted(RULES.glob("*.rl")):
        text = path.read_text()
        m = _UNIT.search(text)
        if m and m.group(2) == "behaviour":
            out[m.group(3)] = text
    return out


# The band of front-car speeds a banded activation takes (overtaking starts on a front car
# slower than desired_speed - min_speed_gain; with `desired_speed in 1..40` and
# `min_speed_gain in 0.5..10` that is below 39.5 m/s): the bands split [0, BAND_TOP), so each
# is reachable and none overlaps another.
BAND_TOP = 39.0


def banded(text: str, low: float, high: float) -> str:
    """`text` with its activation narrowed to the front car's speed in [low, high)."""
    return _ACTIVATE.sub(lambda m: f"{m.group(1)}{m.group(2)}.data >= {low!r} and "
                         f"{m.group(2)}.data < {high!r} and ({m.group(3).strip()})", text,
                         count=1)


def variant(name: str, text: str, copy: int, band: tuple[float, float] | None = None
            ) -> tuple[str, str]:
    """Copy `copy` of behaviour `name`: renamed, with an activation no other copy shares (its
    own `next_element.kind`, or for an activation without a kind the speed band `band`)."""
    new = f"{name}_v{copy}"
    text = _UNIT.sub(lambda m: f"{m.group(1)}{m.group(2)} {new}" if m.group(3) == name
                     else m.group(0), text, count=1)
    if _KIND.search(text):
        text = _KIND.sub(lambda m: f"{m.group(1)}{m.group(2)}_v{copy}{m.group(3)}", text)
    else:
        assert band is not None, f"{name} has no kind: it needs a band"
        text = banded(text, *band)
    return new, text


def _plan(size: int, shipped_units: int) -> list[tuple[str, int]]:
    """(behaviour, copy number) of every variant a set of `size` units adds."""
    shipped = sorted(behaviour_files())
    return [(shipped[i % len(shipped)], i // len(shipped) + 1)
            for i in range(max(0, size - shipped_units))]


def write_rule_set(directory: Path, size: int) -> int:
    """The shipped rules plus variants until `size` behaviours and tasks, a healthy rulebook:
    every activation reachable and disjoint from every other (its own kind, or its own band
    of the front car's speed within the parameter ranges), so it checks clean. Returns how
    many rule files hold a behaviour or task."""
    directory.mkdir(parents=True)
    # car.rl reads the project's own message definitions relative to the rules folder.
    (directory.parent / "interfaces").symlink_to(ROOT / "interfaces")
    for path in RULES.glob("*.rl"):
        shutil.copy(path, directory / path.name)
    units = sum(1 for p in directory.glob("*.rl") if _UNIT.search(p.read_text()))
    texts = behaviour_files()
    plan = _plan(size, units)
    unbanded = [n for n, t in sorted(texts.items()) if not _KIND.search(t)]
    # every unit without a kind (the shipped one too) gets a band of its own
    width = BAND_TOP / max(1, 1 + sum(1 for n, _ in plan if n in unbanded))
    bands = iter((round(i * width, 6), round((i + 1) * width, 6)) for i in range(10 ** 6))
    for name in unbanded:
        (directory / f"{name}.rl").write_text(banded(texts[name], *next(bands)))
    for name, copy in plan:
        new, body = variant(name, texts[name], copy, next(bands) if name in unbanded else None)
        (directory / f"{new}.rl").write_text(body)
    declare_kinds(directory)
    return units + len(plan)


def declare_kinds(directory: Path) -> None:
    """Declare in the set's car.rl every element kind its rules compare with (the variants'
    `crosswalk_v2`, ...): the interface lists the kinds the map reports, and a kind it does
    not declare is an error."""
    car = directory / "car.rl"
    text = car.read_text()
    declared = {k for line in re.findall(r"element kind ([\w, ]+)", text)
                for k in re.split(r"[,\s]+", line) if k}
    used = sorted({m.group(2) for p in directory.glob("*.rl") if p != car
                   for m in _KIND.finditer(p.read_text())} - declared)
    if not used:
        return
    anchor = text.index("    element kind ")
    lines = "".join(f"    element kind {', '.join(used[i:i + 8])}\n"
                    for i in range(0, len(used), 8))
    car.write_text(text[:anchor] + lines + text[anchor:])


# What `write_defective_set` plants: file stem -> the finding `rulelang check` must report.
DEFECTS = {
    "overtaking_overlap": "conflict",  # a band overlapping another's: either may start
    "overtaking_unreachable": "guard-never-true",  # a band above every reachable speed
    "stop_twin": "conflict",  # a second behaviour on kind "stop"
}


def write_defective_set(directory: Path, size: int) -> dict[str, str]:
    """A healthy set of `size` units (`write_rule_set`) plus the defects of `DEFECTS`, each in
    a file of its own; returns `DEFECTS`."""
    write_rule_set(directory, size)
    texts = behaviour_files()
    over = texts["overtaking"]
    plants = {
        "overtaking_overlap": banded(over, 0.0, BAND_TOP),
        "overtaking_unreachable": banded(over, 1000.0, 2000.0),
        "stop_twin": texts["stop"],
    }
    for stem, body in plants.items():
        head = _UNIT.search(body)
        assert head is not None
        body = body[:head.start()] + f"{head.group(1)}{head.group(2)} {stem}" + body[head.end():]
        (directory / f"{stem}.rl").write_text(body)
    return dict(DEFECTS)


BIN = Path(sys.executable).parent
STAGES = ("compile", "check", "deploy", "load", "dispatcher_start")


def _run(argv: list[str], timeout: float) -> tuple[float | None, int | None, str]:
    """Whole-process wall time of `argv` (None past `timeout`), its exit code, its stderr."""
    import subprocess

    started = time.perf_counter()
    try:
        done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout,
                              check=False)
    except subprocess.TimeoutExpired:
        return None, None, f"timed out after {timeout:g} s"
    return time.perf_counter() - started, done.returncode, done.stderr[-2000:]


def _dispatcher_start(target: Path, timeout: float) -> float | None:
    """Seconds from spawning `rulelang-dispatcher` on the bundle to its 'running bundle'
    line (the node configured and active); it is stopped with SIGINT after."""
    import signal
    import subprocess

    argv = [str(BIN / "rulelang-dispatcher"), "--ros-args", "-p", f"nets:={target}",
            "-p", "log:=none", "-p", "insecure_dev_mode:=true",
            "-r", f"__node:=bench_scale_{os.getpid()}"]
    started = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:  # the process ends its output when it exits
            if "running bundle" in line:
                return time.perf_counter() - started
            if time.perf_counter() - started > timeout:
                break
        return None
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def measure_rulebook(sizes: list[int], timeout: float) -> dict[str, Any]:
    """What a user runs, as whole processes, for rule sets of each size: `rulelang compile`,
    `rulelang check` of the compiled folder, `rulelang deploy`, then loading the bundle as the
    dispatcher does (in this process) and the dispatcher's start-up (a process, until it runs
    the bundle). A stage past `timeout` is recorded as null and the later ones skipped."""
    from dispatcher.deploy.bundle import load_for_dispatch

    rows = []
    rulelang = str(BIN / "rulelang")
    with tempfile.TemporaryDirectory() as tmp:
        for size in sizes:
            rules = Path(tmp) / f"set{size}" / "rules"
            nets, target = rules.parent / "nets", rules.parent / "deployed"
            units = write_rule_set(rules, size)
            row: dict[str, Any] = {"behaviours_and_tasks": units}
            steps = [("compile", [rulelang, "compile", str(rules), "-o", str(nets), "-q"]),
                     ("check", [rulelang, "check", str(nets)]),
                     ("deploy", [rulelang, "deploy", str(nets), str(target)])]
            failed = False
            for stage, argv in steps:
                seconds, code, err = _run(argv, timeout)
                row[f"{stage}_s"] = None if seconds is None else round(seconds, 3)
                row[f"{stage}_exit"] = code
                if code not in (0,):
                    row[f"{stage}_error"] = err.strip().splitlines()[-3:]
                    failed = stage != "check"  # a check with findings still deploys
                if failed or seconds is None:
                    break
            if not failed and row.get("deploy_s") is not None:
                gc.collect()
                t = time.perf_counter()
                loaded = load_for_dispatch(target)
                row["load_s"] = round(time.perf_counter() - t, 3)
                row["load_errors"] = len(loaded.errors)
                start = _dispatcher_start(target, timeout)
                row["dispatcher_start_s"] = None if start is None else round(start, 3)
            if (nets / "selector.pnml").is_file():
                sel = (nets / "selector.pnml").read_bytes()
                row["selector_transitions"] = sel.count(b"<transition ")
                row["selector_bytes"] = len(sel)
            done = [row.get(f"{k}_s") for k in ("compile", "check", "deploy")]
            row["compile_check_deploy_s"] = round(sum(x for x in done if x is not None), 3) \
                if None not in done else None
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
    n = [float(r["behaviours_and_tasks"]) for r in rows]

    def exponent(key: str, lo: int = 0) -> float | None:
        pts = [(x, r[key]) for x, r in zip(n, rows) if r.get(key)][lo:]
        return loglog_exponent([x for x, _ in pts], [y for _, y in pts]) if len(pts) > 1 else None

    keys = [f"{k}_s" for k in STAGES] + ["compile_check_deploy_s"]
    return {"baseline": f"the shipped rules ({rows[0]['behaviours_and_tasks']} behaviours and "
                        "tasks)", "timeout_s": timeout, "rows": rows,
            "growth_exponent": {k: exponent(k) for k in keys},
            # from the second size on: the fixed cost of a process (imports) flattens the rest
            "growth_exponent_from_second_size": {k: exponent(k, 1) for k in keys},
            "goals": {"compile_check_deploy_s_at_700": 15.0,
                      "growth_exponent_70_to_2000": 1.2,
                      "selector_transitions_per_behaviour": 3}}


# =========================================================================== dispatch

PING, PONG = "/bench/ping", "/bench/pong"
ROUNDS = 5
PASSED = "/map_manager/element_passed"
ELEMENT = {"kind": "stop", "id": 1, "distance": 20.0, "position": {"x": 50.0, "y": 0.0, "z": 0.0}}


def pingpong(topic: str, event: EventBinding) -> Net:
    """The active net: every event on `topic` answers with a pong (two states, forever)."""
    pong = CommandBinding("pong", PONG, "std_msgs/msg/Float64")
    send = Publish("pong", PONG, "std_msgs/msg/Float64", ((("data",), Const(1.0)),))
    places = (Place("a", "a", initial=True), Place("b", "b"))
    ts = (Transition("ab", "ab", ("a",), ("b",), MessageTrigger(event.name), (send,)),
          Transition("ba", "ba", ("b",), ("a",), MessageTrigger(event.name), (send,)))
    return Net(f"pingpong_{topic.strip('/').replace('/', '_')}", "task", places, ts,
               forever=True, events=(event,), commands=(pong,))


class Host:
    """An engine host that times each reaction. The engine's clock is virtual and stands
    still while events are measured, so no timer fires and every idle net stays where it
    waits; the latency is wall time (perf_counter)."""

    def __init__(self, programs: list[Program]) -> None:
        self.t = 0.0
        self.sent_at = 0
        self.latencies: list[float] = []
        self.engine = Engine(programs, clock=lambda: self.t, on_effect=self.on_effect)

    def on_effect(self, e: Effect) -> None:
        if e.topic == PONG:
            self.latencies.append((time.perf_counter_ns() - self.sent_at) / 1e3)  # µs


def idle_programs() -> list[Program]:
    bundle = load_bundle(NETS)
    return [p for n, p in sorted(bundle.programs.items()) if p.net.kind == "behaviour"]


def start_idle(host: Host, running: int, idle: list[Program]) -> None:
    for i in range(running - 1):
        prog = idle[i % len(idle)]
        host.engine.request_run(prog.name, owner=f"idle{i}", args={"element": dict(ELEMENT)})
    host.t = 0.35  # past every start sequence (the 0.3 s `ini` timers)
    host.engine.advance()


def bound_not_waited(idle: list[Program]) -> EventBinding:
    """An event binding of the idle nets whose topic none of them waits on once started."""
    host = Host(idle)
    start_idle(host, 1 + len(idle), idle)
    quiet = set(host.engine.subscriptions()) - host.engine.receptive_topics()
    for prefer in (PASSED, *sorted(quiet)):
        if prefer in quiet:
            return next(e for p in idle for e in p.net.events if e.topic == prefer)
    raise SystemExit("every topic of the idle nets is waited on; no case (b)")


def dispatch_case(running: int, events: int, event: EventBinding,
                  idle: list[Program]) -> dict[str, Any]:
    active = pingpong(event.topic, event)
    host = Host([prepare(active), *idle])
    engine = host.engine
    start_idle(host, running, idle)
    idle_bound = event.topic in engine.subscriptions()
    idle_waiting = event.topic in engine.receptive_topics()
    engine.request_run(active.name, owner="bench")
    alive = len(engine.instances())
    data = {"data": 1.0} if event.topic == PING else {**ELEMENT, "id": 999_999}
    for _ in range(min(1000, events // 10)):  # warm-up
        engine.on_message(event.topic, data)
    host.latencies.clear()
    fired = engine.stats["fired"]
    # The machine is shared: throughput is the best of a few rounds (the rounds a neighbour
    # did not disturb); the latency percentiles are over every event of every round.
    rounds = []
    gc.collect()
    gc.disable()  # a collection in the middle would be charged to one event
    try:
        for _ in range(ROUNDS):
            t = time.perf_counter()
            for _ in range(events // ROUNDS):
                host.sent_at = time.perf_counter_ns()
                engine.on_message(event.topic, data)
            rounds.append((time.perf_counter() - t) / (events // ROUNDS))
    finally:
        gc.enable()
    events = ROUNDS * (events // ROUNDS)
    assert len(host.latencies) == events, (len(host.latencies), events)
    assert engine.stats["fired"] - fired == events, "an idle net reacted"
    elapsed = min(rounds) * events
    assert len(engine.instances()) == alive
    return {"running_nets": alive, "topic": event.topic, "events": events,
            "idle_nets_bind_it": idle_bound, "idle_nets_wait_on_it": idle_waiting,
            "events_per_second": round(events / elapsed),
            "us_per_event": round(1e6 * elapsed / events, 3),
            "reaction_latency_us": rounded(percentiles(host.latencies), 2)}


def measure_dispatch(counts: list[int], events: int) -> dict[str, Any]:
    idle = idle_programs()
    out: dict[str, Any] = {"baseline": f"{counts[0]} running net", "rows": [],
                           "growth_exponent_us_per_event": {}}
    for event in (EventBinding("ping", PING, "std_msgs/msg/Float64"), bound_not_waited(idle)):
        rows = []
        for n in counts:
            row = dispatch_case(n, events, event, idle)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
        base = rows[0]["us_per_event"]
        for r in rows:
            r["cost_vs_baseline"] = round(r["us_per_event"] / base, 3)
        out["rows"] += rows
        out["growth_exponent_us_per_event"][event.topic] = loglog_exponent(
            [float(r["running_nets"]) for r in rows], [r["us_per_event"] for r in rows])
    return out


# =========================================================================== start

def measure_start(repeat: int) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    names = [p.stem for p in sorted(NETS.glob("*.pnml"))]
    read_pnml((NETS / f"{names[0]}.pnml").read_bytes())  # the grammar is loaded once
    for name in names:
        path = NETS / f"{name}.pnml"
        args = {"element": dict(ELEMENT)}
        cold, warm = [], []
        cached = prepare(read_pnml(path.read_bytes())[0])
        for _ in range(repeat):
            t = time.perf_counter()
            prog = prepare(read_pnml(path.read_bytes())[0])
            engine = Engine([prog], clock=time.monotonic)
            engine.request_run(name, args=args)
            cold.append((time.perf_counter() - t) * 1000)
            engine = Engine([cached], clock=time.monotonic)
            t = time.perf_counter()
            engine.request_run(name, args=args)
            warm.append((time.perf_counter() - t) * 1000)
            assert engine.instances(), name
        rows.append({"net": name, "bytes": path.stat().st_size,
                     "cold_ms": rounded(percentiles(cold), 3),
                     "warm_ms": rounded(percentiles(warm), 3)})
        rows[-1]["cold_over_warm"] = round(rows[-1]["cold_ms"]["p50"]
                                           / rows[-1]["warm_ms"]["p50"], 1)
    worst_cold = max(r["cold_ms"]["p50"] for r in rows)
    return {"baseline": "warm start of the same net in the same run", "repeat": repeat,
            "rows": rows, "paper": {
                "reaction_ms_mean": PAPER_REACTION_MS,
                "start_ms": None,
                "note": "the paper's text gives no number for its start-time curve (Fig. 21, "
                        "dotted line: request -> initial marking, XML and Java classes "
                        "loaded per run); its one stated figure is the 47 ms mean reaction",
                "worst_cold_start_ms_p50": worst_cold,
                "worst_cold_start_vs_paper_reaction": round(worst_cold / PAPER_REACTION_MS, 4)}}


# =========================================================================== cli

CLI_RUNS = (["--help"], ["compile", "--help"], ["check", "--help"])


def _process_seconds(argv: list[str], repeat: int) -> float:
    """Best whole-process wall time of `argv` (the interpreter's start-up included)."""
    import subprocess

    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(argv, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - t)
    return best


def measure_cli(repeat: int) -> dict[str, Any]:
    """`rulelang --help` and friends as a user starts them, against a bare interpreter."""
    bare = _process_seconds([sys.executable, "-c", "pass"], repeat)
    entry = [sys.executable, "-m", "rulelang.cli.main"]
    rows = []
    for argv in CLI_RUNS:
        s = _process_seconds(entry + argv, repeat)
        rows.append({"command": "rulelang " + " ".join(argv), "seconds": round(s, 4),
                     "vs_bare_interpreter": round(s / bare, 2), "goal_s": 0.3,
                     "goal_met": s <= 0.3})
    return {"baseline": "python -c pass", "bare_interpreter_s": round(bare, 4),
            "repeat": repeat, "rows": rows}


# =========================================================================== main

def machine() -> dict[str, Any]:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
        mem_kb = next(int(line.split()[1]) for line in
                      Path("/proc/meminfo").read_text().splitlines()
                      if line.startswith("MemTotal"))
    except (OSError, StopIteration):
        mem_kb = 0
    return {"cpus": os.cpu_count(), "cpu_model": model, "memory_gb": round(mem_kb / 2**20, 1),
            "python": platform.python_version(), "platform": platform.platform()}


def _ints(text: str) -> list[int]:
    return [int(x) for x in text.split(",") if x.strip()]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("cli", "rulebook", "dispatch", "start"), action="append",
                    help="run only these parts (repeatable); default: all")
    ap.add_argument("--sizes", type=_ints, default=[7, 70, 700, 2000],
                    help="behaviours and tasks per rule set (the first is the baseline)")
    ap.add_argument("--stage-timeout", type=float, default=900.0,
                    help="seconds a stage of the rulebook part may take (then null)")
    ap.add_argument("--nets", type=_ints, default=[1, 10, 100, 1000],
                    help="running nets in the dispatch part (the first is the baseline)")
    ap.add_argument("--events", type=int, default=20_000, help="events per dispatch case")
    ap.add_argument("--start-repeat", type=int, default=200)
    args = ap.parse_args()
    parts = args.only or ["cli", "rulebook", "dispatch", "start"]
    runners: dict[str, Callable[[], dict[str, Any]]] = {
        "cli": lambda: measure_cli(5),
        "rulebook": lambda: measure_rulebook(args.sizes, args.stage_timeout),
        "dispatch": lambda: measure_dispatch(args.nets, args.events),
        "start": lambda: measure_start(args.start_repeat)}
    report: dict[str, Any] = {"benchmark": "rulelang scale", "machine": machine(),
                              "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])}
    for part in parts:
        started = time.perf_counter()
        report[part] = runners[part]()
        report[part]["seconds"] = round(time.perf_counter() - started, 1)
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
