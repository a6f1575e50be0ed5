"""The closed loop in-process: the engine and libsumo in lock-step on SUMO's clock (virtual
time), deterministic for a seed; and the two baselines on the same world and seed — SUMO's own
driver in the ego's place, and the car without the executive (follows its path at cruise).

One run per process at a time (libsumo is a single simulation per process; the batch runner
gives each run its own worker process).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

from dispatcher.deploy.bundle import load_for_dispatch
from dispatcher.engine.executive import Effect, Engine, Status
from dispatcher.engine.records import status_fields
from dispatcher.log.mcaplog import LogWriter, MsgDefs, encoder
from dispatcher.log.protocol import T_CONFIG, T_RUN, T_STATUS, TOPIC_TYPES
from dispatcher.sim.sumo.bridge import EGO, REPORT_PERIOD, Bridge, add_ego
from dispatcher.sim.sumo.detectors import STOP_SPEED, Detectors, Violation
from dispatcher.sim.sumo.kinds import handled_kinds, reported_kind
from dispatcher.sim.sumo.mapmanager import MapManager
from dispatcher.sim.sumo.navigator import LANE_CHANGE_MODE_SUMO, SPEED_MODE_SUMO
from dispatcher.sim.sumo.network import read_network
from dispatcher.sim.sumo.world import World, sumo_binary
from rulecore.car import FOLLOW_PATH
from rulecore.diagnostics import Span
from rulecore.errors import DiagnosticError
from rulecore.messages import Code, known, make

Mode = Literal["executive", "sumo", "no_executive"]
MODES: tuple[Mode, ...] = ("executive", "sumo", "no_executive")
STEP = 0.1  # s of simulated time per SUMO step
# m/s the car without the executive drives: the rules' default speed where the map gives no
# limit (the small worlds time their foes for a car at this speed).
CRUISE = 9.0


class RunError(DiagnosticError):
    """The world cannot be run (SUMO rejected it); `diagnostic` says why."""


@dataclass
class Sample:
    t: float
    speed: float
    odometer: float
    behaviours: tuple[str, ...]
    element: str  # the kind of the next element, "" for none


@dataclass
class RunResult:
    world: str
    situation: str
    mode: str
    seed: int
    arrived: bool
    travel_time: float | None  # s from the start button to the destination
    distance: float  # m driven
    violations: list[Violation]
    elements: list[str]  # keys of the elements the route passes
    samples: list[Sample] = field(default_factory=list)
    decisions: list[tuple[float, str, str]] = field(default_factory=list)  # t, command, data
    log: str = ""
    passed: list[tuple[float, float, str]] = field(default_factory=list)  # t, odometer, key
    # Where the time went: per leg of the route (from the start button or the element
    # before, up to an element's line or the destination), its seconds and the seconds of
    # it spent standing (<= 0.1 m/s).
    legs: list[tuple[str, float, float]] = field(default_factory=list)
    told: list[str] = field(default_factory=list)  # keys of the elements the executive heard of
    diagnostics: list[dict[str, str]] = field(default_factory=list)  # world-* notes

    @property
    def collisions(self) -> int:
        return sum(1 for v in self.violations if v.kind == "collision")

    def to_json(self) -> dict[str, Any]:
        return {"world": self.world, "situation": self.situation, "mode": self.mode,
                "seed": self.seed, "arrived": self.arrived, "travel_time": self.travel_time,
                "distance": round(self.distance, 2), "collisions": self.collisions,
                "violations": [v.to_json() for v in self.violations],
                "elements": self.elements, "told": self.told,
                "diagnostics": self.diagnostics, "log": self.log,
                "passed": [list(p) for p in self.passed],
                "legs": [{"to": k, "time": t, "standing": st} for k, t, st in self.legs]}

    def samples_json(self, every: float = 0.5) -> list[list[Any]]:
        """The samples thinned to one per `every` seconds (for figures): t, speed, odometer,
        behaviours running, next element kind."""
        out: list[list[Any]] = []
        next_t = -1.0
        for s in self.samples:
            if s.t + 1e-9 >= next_t:
                out.append([s.t, s.speed, s.odometer, list(s.behaviours), s.element])
                next_t = s.t + every
        return out


def world_notes(world: World, mapman: MapManager,
                handled: frozenset[str] | None) -> list[dict[str, str]]:
    """What the map could not say about the route, as world-* diagnostics with the file and
    SUMO's id: junctions the kinds table does not classify, junctions where the ego must
    give way but the table names no element, and element kinds no behaviour handles (the
    run goes on: they are said, never skipped silently)."""
    from rulecore.diagnostics import render

    out: list[dict[str, str]] = []
    for f in mapman.findings:
        d = make(known(f.code), None, file=str(world.network), junction=f.sumo_id,
                 type=f.values.get("type", ""), state=f.values.get("state", ""))
        out.append({"code": f.code, "sumo_id": f.sumo_id, "file": str(world.network),
                    "message": render(d)})
    if handled is not None:
        fallbacks = world.kinds.fallbacks()
        unhandled: dict[str, list[str]] = {}
        for e in mapman.elements:
            sent = reported_kind(e.kind, handled, fallbacks)
            if sent not in handled:
                unhandled.setdefault(sent, []).append(e.node if not e.crossing else e.crossing)
        for kind, ids in sorted(unhandled.items()):
            d = make("world-kind-unhandled", None, file=str(world.path), kind=kind,
                     count=len(ids), sumo_id=ids[0])
            out.append({"code": "world-kind-unhandled", "sumo_id": ids[0],
                        "file": str(world.path), "message": render(d)})
    return out


LONG_RED = 120.0  # s: a link of the route red longer than this at a stretch is suspicious


def longest_red(phases: list[tuple[float, str]], index: int) -> float:
    """The longest stretch (s) a link is red in a cyclic signal program of (duration,
    state) phases (red: r, or s for a stop at red)."""
    if not phases or all(index >= len(st) or st[index] in "rs" for _, st in phases):
        return sum(d for d, _ in phases)
    best = run_ = 0.0
    for d, st in phases + phases:  # twice round: a red stretch across the cycle's end
        if index < len(st) and st[index] in "rs":
            run_ += d
            best = max(best, run_)
        else:
            run_ = 0.0
    return best


def signal_notes(ts: Any, world: World, mapman: MapManager) -> list[dict[str, str]]:
    """Signals that keep a link of the route red absurdly long (networks made for games
    and tests do: check before blaming the rules), from SUMO's programs
    (trafficlight.getAllProgramLogics), as world-signal-long-red."""
    from rulecore.diagnostics import render

    out: list[dict[str, str]] = []
    for e in mapman.elements:
        if not e.tls or e.link_index < 0:
            continue
        program = str(ts.trafficlight.getProgram(e.tls))
        for logic in ts.trafficlight.getAllProgramLogics(e.tls):
            if str(logic.programID) != program:
                continue
            red = longest_red([(float(p.duration), str(p.state)) for p in logic.phases],
                              e.link_index)
            if red > LONG_RED:
                d = make("world-signal-long-red", None, file=str(world.network), tls=e.tls,
                         link=e.link_index, seconds=f"{red:.0f}", limit=f"{LONG_RED:.0f}")
                out.append({"code": "world-signal-long-red", "sumo_id": e.tls,
                            "file": str(world.network), "message": render(d)})
    return out


def sumo_args(world: World, seed: int) -> list[str]:
    args = [sumo_binary("sumo"), "-n", str(world.network), "--seed", str(seed),
            "--step-length", str(STEP), "--no-step-log", "true", "--no-warnings", "true",
            "--collision.check-junctions", "true", "--collision.action", "warn",
            "--time-to-teleport", "300", "--pedestrian.model", "striping",
            "--default.action-step-length", str(STEP)]
    traffic = world.traffic_files(seed)  # random trips: this seed's
    if traffic:
        args += ["-r", ",".join(str(p) for p in traffic)]
    return args


class _Log:
    """The run's MCAP log, as the dispatcher node writes it (config, run requests, inputs
    heard, commands, status), on SUMO's clock."""

    def __init__(self, path: Path, bundle_dir: str, version: str,
                 params: dict[str, Any]) -> None:
        # A simulated run that crashes is run again: its log needs no flush per record.
        self.writer = LogWriter(path, crash_safe=False)
        self.defs = MsgDefs()
        self._enc: dict[str, Callable[[dict[str, Any]], bytes]] = {}
        for topic, type_ in TOPIC_TYPES.items():
            self.writer.add_topic(topic, type_)
        self.version = version
        self.write(T_CONFIG, TOPIC_TYPES[T_CONFIG], {"data": json.dumps(
            {"bundle": bundle_dir, "version": version, "params": params,
             "node": "rulelang-drive", "restarted_after_crash": ""},
            sort_keys=True, default=str)}, 0.0)

    def write(self, topic: str, type_: str, fields: dict[str, Any], t: float) -> None:
        enc = self._enc.get(type_)
        if enc is None:
            enc = self._enc[type_] = encoder(type_, self.defs)
        self.writer.write(topic, type_, enc(fields), round(t * 1e9))

    def close(self) -> None:
        self.writer.close()


def run(world: World, mode: Mode, seed: int, nets: str | Path | None = None,
        log_dir: Path | None = None, samples: bool = True,
        params: dict[str, dict[str, Any]] | None = None,
        executive: Executive | None = None) -> RunResult:
    """One run of `world` with the ego driven by `mode`; raises RunError if SUMO refuses.
    The executive runs in this process unless `executive` says where else."""
    import libsumo as ts

    net = read_network(world.network)
    args = sumo_args(world, seed)
    try:
        ts.start(args)
    except Exception as exc:  # noqa: BLE001 - libsumo raises its own error types
        traffic = world.traffic_files(seed)
        what: Code = "world-traffic-rejected" if traffic else "world-network-rejected"
        path = traffic[0] if traffic else world.network
        raise RunError(make(what, Span.point(str(path), 1, 1), reason=str(exc).strip() or "SUMO failed",
                            hint="")) from None
    try:
        return _Run(ts, world, net, mode, seed, nets, log_dir, samples, params,
                    executive).go()
    finally:
        ts.close()


class Executive(Protocol):
    """Where the executive runs for a closed-loop run: in this process (`InProcess`) or a
    dispatcher over ROS 2 (dispatcher/car/sumo_bridge.py). The loop hands it the step's time,
    each car message (car.rl event name, fields) and the end of the step; it answers with
    the commands the nets sent
    (car.rl name, fields), in the order they sent them, which the loop gives the bridge."""

    running: dict[int, str]  # instance -> net, of the nets running now (for the samples)
    log: str  # the run's log folder ("" for none)

    def begin(self, bridge: Bridge, t: float) -> list[tuple[str, dict[str, Any]]]: ...

    def tick(self, t: float) -> list[tuple[str, dict[str, Any]]]: ...

    def deliver(self, name: str, fields: dict[str, Any],
                t: float) -> list[tuple[str, dict[str, Any]]]: ...

    def advance(self, t: float) -> list[tuple[str, dict[str, Any]]]: ...

    def close(self) -> None: ...


class InProcess:
    """The engine in this process, in lock-step with SUMO on its clock, logging as the
    dispatcher node does."""

    def __init__(self, nets: str | Path, params: dict[str, dict[str, Any]] | None,
                 log_dir: Path | None) -> None:
        loaded = load_for_dispatch(nets, params_given=params)
        if loaded.errors:
            raise RunError(make("world-invalid", reason="the nets do not load: "
                                + "; ".join(loaded.errors), hint=""))
        self.loaded = loaded
        self.topics = loaded.bundle.event_topics()  # the interface: event name -> topic
        # The element kinds some behaviour starts for (the bridge's map sends a kind none
        # handles as its fallback, and the report names it).
        self.handled = handled_kinds(loaded.bundle.programs.values())
        self.t = 0.0
        self.effects: list[Effect] = []
        self.running: dict[int, str] = {}
        self.engine = Engine(loaded.bundle.programs.values(), clock=lambda: self.t,
                             on_effect=self.effects.append, on_status=self._status,
                             params=loaded.params)
        self._log: _Log | None = None
        self.log = ""
        if log_dir is not None:
            self._log = _Log(log_dir, str(loaded.directory.resolve()), loaded.version,
                             loaded.params)
            self.log = str(log_dir)

    def _status(self, s: Status) -> None:
        if s.kind == "started" and s.instance is not None:
            self.running[s.instance] = s.net
        elif s.kind in ("ended", "killed", "error") and s.instance is not None:
            self.running.pop(s.instance, None)
        if self._log is not None:
            self._log.write(T_STATUS, TOPIC_TYPES[T_STATUS],
                            status_fields(s, self._log.version), s.time)

    def begin(self, bridge: Bridge, t: float) -> list[tuple[str, dict[str, Any]]]:
        self.t = t
        for name in self.loaded.bundle.start:
            if self._log is not None:
                self._log.write(T_RUN, TOPIC_TYPES[T_RUN], {
                    "net": name, "owner": "dispatcher", "priority": 0, "mode": "parallel",
                    "args_json": "{}"}, t)
            self.engine.request_run(name, owner="dispatcher")
        return self._sent()

    def tick(self, t: float) -> list[tuple[str, dict[str, Any]]]:
        self.t = t
        return []

    def deliver(self, name: str, fields: dict[str, Any],
                t: float) -> list[tuple[str, dict[str, Any]]]:
        """A car message to the engine, if some running net listens to its topic (what a
        host subscribed to `subscriptions()` receives)."""
        topic = self.topics.get(name, "")
        subs = self.engine.subscriptions()
        if topic not in subs:
            return []
        if self._log is not None:
            self._log.write(topic, subs[topic], fields, t)
        self.engine.on_message(topic, fields)
        return self._sent()

    def advance(self, t: float) -> list[tuple[str, dict[str, Any]]]:
        self.engine.advance(t)
        return self._sent()

    def _sent(self) -> list[tuple[str, dict[str, Any]]]:
        out: list[tuple[str, dict[str, Any]]] = []
        for e in self.effects:
            if self._log is not None:
                self._log.write(e.topic, e.type, e.fields, e.time)
            out.append((e.command, e.fields))
        self.effects.clear()  # the engine holds this list's append
        return out

    def close(self) -> None:
        if self._log is not None:
            self._log.close()


class _Run:
    def __init__(self, ts: Any, world: World, net: Any, mode: Mode, seed: int,
                 nets: str | Path | None, log_dir: Path | None, samples: bool,
                 params: dict[str, dict[str, Any]] | None,
                 executive: Executive | None = None) -> None:
        self.ts, self.world, self.net, self.mode, self.seed = ts, world, net, mode, seed
        self.t = 0.0
        self.keep_samples = samples
        self.result = RunResult(world.name, world.situation, mode, seed, False, None, 0.0,
                                [], [])
        self.exe: Executive | None = None
        self._leg_start: float | None = None
        self._standing = 0.0
        self._passed_seen = 0
        if mode == "executive":
            if executive is None and nets is None:
                raise ValueError("the executive needs compiled nets")
            self.exe = executive if executive is not None else InProcess(
                nets, params, log_dir)  # type: ignore[arg-type]
            self.result.log = self.exe.log

    @property
    def running(self) -> dict[int, str]:
        return self.exe.running if self.exe is not None else {}

    # ---- the loop

    def go(self) -> RunResult:
        ts, world = self.ts, self.world
        add_ego(ts, world)
        ts.simulationStep()  # the ego is inserted
        if EGO not in ts.vehicle.getIDList():
            raise RunError(make("world-invalid", world.spans.get("ego.from"),
                                reason=f"SUMO could not put the ego on {world.ego_from!r}",
                                hint="check ego.depart_pos and the edge's lanes"))
        route = self.net.route(world.ego_from, world.ego_to)
        bridge = Bridge(ts, world, self.net, getattr(self.exe, "handled", None))
        self.bridge = bridge
        if self.exe is not None:
            bridge.begin()
            self._apply(self.exe.begin(bridge, self.t))
        else:
            ts.vehicle.setRoute(EGO, route)
            if self.mode == "no_executive":
                bridge.map.set_route(route)
                bridge.begin()
            else:
                ts.vehicle.setSpeed(EGO, 0.0)
        # The detectors' own view of the route, independent of the bridge's map manager.
        self.detectors = Detectors(EGO, MapManager(self.net, route, world.kinds))
        self.result.elements = [e.key for e in self.detectors.map.elements]
        started = False
        next_report = ts.simulation.getTime()
        while True:
            # To the nanosecond, as /clock carries it: both modes see the same times.
            self.t = round(float(ts.simulation.getTime()), 9)
            if self.t > world.until:
                self.detectors.violations.append(Violation(
                    "not_arrived", round(self.t, 3), world.ego_to,
                    f"not at the destination after {world.until:g} s",
                    round(self.detectors.odometer, 2)))
                break
            if not started and self.t + 1e-6 >= world.start + 0.5:
                started = True
                self._go_baseline()
            if self.exe is not None:
                self._apply(self.exe.tick(self.t))
                if self.t + 1e-9 >= next_report:
                    next_report += REPORT_PERIOD
                    for name, fields in bridge.reports(self.t):
                        self._deliver(name, fields)
                self._apply(self.exe.advance(self.t))
            elif self.mode == "no_executive":
                bridge.reports(self.t)  # keeps the map's passed elements current
            for name, fields in bridge.control(STEP) if self.mode != "sumo" else ():
                self._deliver(name, fields)
            self._sample()
            ts.simulationStep()
            arrived = EGO in ts.simulation.getArrivedIDList()
            if EGO in ts.simulation.getStartingTeleportIDList():
                self.detectors.teleported(self.t)
            if arrived:
                self._leg(float(ts.simulation.getTime()), "destination")
                self.result.arrived = True
                self.result.travel_time = round(float(ts.simulation.getTime())
                                                - (world.start + 0.5), 3)
                break
            self.detectors.step(ts, float(ts.simulation.getTime()))
            if started:
                self._leg(float(ts.simulation.getTime()))
        self.result.distance = self.detectors.odometer
        self.result.violations = list(self.detectors.violations)
        self.result.passed = list(self.detectors.passed)
        for t, text in bridge.user_errors:
            self.result.violations.append(Violation("user_error", round(t, 3), "", text,
                                                    round(self.detectors.odometer, 2)))
        if self.exe is not None:
            self._missed(bridge)
        self.result.diagnostics = world_notes(world, self.detectors.map,
                                              getattr(self.exe, "handled", None))
        self.result.diagnostics += signal_notes(ts, world, self.detectors.map)
        if self.exe is not None:
            self.exe.close()
        return self.result

    def _missed(self, bridge: Bridge) -> None:
        """Every element the ego passed must have been reported to the executive before
        (`next_element`): one that was not is a failure of its own (`element_missed`)."""
        told = {e.key for e in bridge.map.elements if e.id in bridge.map.told}
        self.result.told = sorted(told)
        for t, odometer, key in self.detectors.passed:
            if key not in told:
                self.result.violations.append(Violation(
                    "element_missed", t, key, "passed without the executive having been "
                    "told about it (next_element)", odometer))

    def _leg(self, t: float, end: str = "") -> None:
        """Account the step just simulated to the current leg; close it at an element's
        line (or at the destination)."""
        if self._leg_start is None:
            self._leg_start, self._standing, self._passed_seen = t - STEP, 0.0, 0
        if not end and float(self.ts.vehicle.getSpeed(EGO)) <= STOP_SPEED:
            self._standing += STEP
        passed = self.detectors.passed
        keys = [p[2] for p in passed[self._passed_seen:]] + ([end] if end else [])
        for key in keys:
            self.result.legs.append((key, round(t - self._leg_start, 2),
                                     round(min(self._standing, t - self._leg_start), 2)))
            self._leg_start, self._standing = t, 0.0
        self._passed_seen = len(passed)

    def _go_baseline(self) -> None:
        if self.mode == "sumo":
            self.ts.vehicle.setSpeedMode(EGO, SPEED_MODE_SUMO)
            self.ts.vehicle.setLaneChangeMode(EGO, LANE_CHANGE_MODE_SUMO)
            self.ts.vehicle.setSpeed(EGO, -1.0)  # SUMO's driver from now on
        elif self.mode == "no_executive":
            self.bridge.command(FOLLOW_PATH, {"data": CRUISE})

    def _deliver(self, name: str, fields: dict[str, Any]) -> None:
        if self.exe is not None:
            self._apply(self.exe.deliver(name, fields, self.t))

    def _apply(self, commands: list[tuple[str, dict[str, Any]]]) -> None:
        """The nets' commands (car.rl name, fields) to the car's modules, in the order the
        nets sent them."""
        for name, fields in commands:
            self.result.decisions.append((round(self.t, 3), name,
                                          json.dumps(fields, sort_keys=True)))
            self.bridge.command(name, fields)

    def _sample(self) -> None:
        if not self.keep_samples:
            return
        ts = self.ts
        ahead = self.bridge.map.upcoming(ts, EGO) if self.mode == "executive" else []
        self.result.samples.append(Sample(
            round(self.t, 3), round(float(ts.vehicle.getSpeed(EGO)), 3),
            round(float(ts.vehicle.getDistance(EGO)), 2),
            tuple(sorted(set(self.running.values()))),
            ahead[0][0].kind if ahead else ""))

