"""Replaying a dispatcher log through the engine: the determinism check, and the run's timeline.

The node logs, at one clock reading per callback, every input message (as received), every
run/kill request (its own start-up runs included), the bundle it runs (`/rulelang/config`),
every command it published and every status record. A replay builds an engine on the logged
bundle and parameters, feeds it the inputs and requests at their logged times (letting time
pass to each record, so timers expire exactly as they did), and compares what it decides with
what was logged: the same commands (topic and fields, in order) and the same status records.

Pure Python: the log is decoded with the schemas it stores; no rclpy.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from dispatcher.deploy.bundle import LoadedBundle, load_for_dispatch
from dispatcher.engine import records
from dispatcher.engine.executive import Effect, Engine, ParamError, ProgramError, Status
from dispatcher.engine.instance import views
from dispatcher.log.mcaplog import LogError
from dispatcher.log.protocol import (
    INTERNAL_PREFIX,
    LIFECYCLE_OWNER,
    T_CONFIG,
    T_DROPPED,
    T_KILL,
    T_LIFECYCLE,
    T_RUN,
    T_STATUS,
    Config,
    DispatcherLog,
    config_of,
    read_dispatcher_log,
)
from rulecore.car import SPEED_COMMANDS, STOP_COMMANDS, speed_commands
from rulecore.errors import RulelangError

# Status records the node writes about itself (a crash resume), not decisions of the engine.
NODE_EVENTS = frozenset({"resumed", "safe_state"})
MAX_RESUME_CHAIN = 20  # crash resumes followed back through predecessor logs


class ReplayError(RulelangError):
    """A log that cannot be replayed (no bundle record, bundle gone, unreadable)."""


@dataclass(frozen=True, slots=True)
class Row:
    """One line of a timeline."""

    t: float  # seconds since the first record
    kind: str  # event, start, evolve, end, kill, error, command, speed, request, dropped, note
    text: str


@dataclass
class ReplayResult:
    log: Path
    bundle_version: str
    recorded_commands: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    replayed_commands: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    recorded_status: list[tuple[Any, ...]] = field(default_factory=list)
    replayed_status: list[tuple[Any, ...]] = field(default_factory=list)
    timeline: list[Row] = field(default_factory=list)
    inputs: int = 0
    truncated: bool = False
    cut_decisions: int = 0  # decisions of the step a crash cut short, not in the log
    mismatches: list[str] = field(default_factory=list)

    @property
    def same(self) -> bool:
        return not self.mismatches


def _status_key(kind: str, net: str, instance: int, transition: str,
                marking: list[str] | tuple[str, ...]) -> tuple[Any, ...]:
    return (kind, net, instance, transition, tuple(marking))


def _subset(small: Any, big: Any) -> bool:
    """Every field the engine set has the logged value (the log holds full messages)."""
    if isinstance(small, dict):
        return isinstance(big, dict) and all(k in big and _subset(v, big[k])
                                             for k, v in small.items())
    if isinstance(small, (list, tuple)):
        return isinstance(big, (list, tuple)) and len(small) == len(big) and all(
            _subset(a, b) for a, b in zip(small, big, strict=True))
    if isinstance(small, float) or isinstance(big, float):
        return isinstance(big, (int, float)) and float(small) == float(big)
    return bool(small == big)


def _load(config: Config, nets: str | Path | None) -> LoadedBundle:
    where = nets or config.bundle
    if not where:
        raise ReplayError("the log does not say which bundle ran; pass --nets")
    loaded = load_for_dispatch(where, params_given=config.params)
    if loaded.errors:
        raise ReplayError(f"the bundle {str(where)!r} does not load: " + "; ".join(loaded.errors))
    if nets is None and config.version and loaded.version != config.version:
        raise ReplayError(f"the bundle at {str(where)!r} is now version {loaded.version}, the "
                          f"log ran {config.version}; pass --nets with that bundle")
    return loaded


def _read(log_path: str | Path) -> DispatcherLog:
    """A dispatcher log to drive an engine through (replay, crash resume); ReplayError if not."""
    try:
        log = read_dispatcher_log(log_path)
    except LogError as exc:
        raise ReplayError(str(exc)) from None
    if not log.configs:
        raise ReplayError(f"{str(log_path)!r} has no {T_CONFIG} record: not a dispatcher log?")
    return log


def replay(log_path: str | Path, nets: str | Path | None = None) -> ReplayResult:
    """Re-run a log through the engine and compare its decisions with the logged ones."""
    chain = read_chain(log_path)
    log = chain[-1]
    loaded = _load(log.configs[0], nets)
    params = log.configs[0].params
    result = ReplayResult(Path(log_path), loaded.version, truncated=log.truncated)
    clock = [chain_start_ns(chain) / 1e9]  # an engine's clock never goes back
    try:
        engine = Engine(loaded.bundle.programs.values(), clock=lambda: clock[0],
                        on_effect=lambda e: record_effect(result, e),
                        on_status=lambda s: record_status(result, s), params=params)
    except (ParamError, ProgramError) as exc:
        raise ReplayError(f"the logged bundle does not run: {exc}") from None
    drive(chain, engine, loaded, result, lambda t: clock.__setitem__(0, t))
    return result


def read_chain(log_path: str | Path) -> list[DispatcherLog]:
    """The dispatcher log at `log_path` and the predecessors it continues, each read once
    (replay and crash resume read nothing else); ReplayError if they cannot be used."""
    return resume_chain(_read(log_path))


def chain_start_ns(chain: list[DispatcherLog]) -> int:
    """The first log time of a resume chain (`read_chain`): its last log's, or an earlier
    one's that holds records."""
    return min([chain[-1].t0_ns] + [one.t0_ns for one in chain[:-1] if one.records])


def resume_chain(log: DispatcherLog) -> list[DispatcherLog]:
    """`log` and the predecessors its crash resumes continue (`resumed_from` in a log's first
    config), the oldest first: the one walk back replay, resume and their clock share.
    ReplayError when a predecessor is unreadable or the chain is longer than
    MAX_RESUME_CHAIN."""
    chain = [log]
    for _ in range(MAX_RESUME_CHAIN + 1):
        prior = str(chain[0].configs[0].raw.get("resumed_from") or "") if chain[0].configs \
            else ""
        if not prior:
            break
        if len(chain) > MAX_RESUME_CHAIN:
            # Fed from the middle, the engine would not be in the state the chain left:
            # refuse (a resume then declares its safe state) instead of comparing wrongly.
            raise ReplayError(f"the log continues a chain of more than {MAX_RESUME_CHAIN} "
                              "crash resumes; it is not followed further back than "
                              f"{str(chain[0].path)!r}")
        try:
            chain.insert(0, read_dispatcher_log(prior))
        except LogError as exc:
            raise ReplayError(f"the log continues {prior!r} after a crash, which is "
                              f"unreadable: {exc}") from None
    return chain


def record_effect(result: ReplayResult, e: Effect) -> None:
    """What an engine driven by `drive` decided: a command (the host's on_effect)."""
    result.replayed_commands.append((e.topic, e.fields))


def record_status(result: ReplayResult, s: Status) -> None:
    """What an engine driven by `drive` decided: a status record (the host's on_status)."""
    result.replayed_status.append(_status_key(s.kind, s.net, s.instance or 0, s.transition,
                                              s.marking))


def restore(chain: list[DispatcherLog], engine: Engine, loaded: LoadedBundle,
            set_clock: Callable[[float], None], result: ReplayResult) -> ReplayResult:
    """Crash resume: drive a host's fresh `engine` (built on `loaded`, the bundle the dead
    dispatcher ran) through its predecessor's log (`chain`, from `read_chain`: that log last,
    after the ones it continues), exactly as a replay does, so it ends in the
    same markings with its timers at the recorded times. The host's engine callbacks must
    hand the decisions to `record_effect` / `record_status` with `result` (and publish
    nothing); `result.same` says whether every logged decision was made again — only then is
    the state trusted. Raises ReplayError for a log that cannot be used."""
    log = chain[-1]
    versions = {c.version for c in log.configs}
    if versions != {loaded.version}:
        raise ReplayError(f"the log ran bundle(s) {', '.join(sorted(versions))}, this "
                          f"dispatcher runs {loaded.version}")
    result.truncated = log.truncated
    drive(chain, engine, loaded, result, set_clock)
    return result


def drive(chain: list[DispatcherLog], engine: Engine, loaded: LoadedBundle,
          result: ReplayResult, set_clock: Callable[[float], None]) -> None:
    """Feed `engine` the logs' inputs, requests and bundle changes at their logged times and
    collect the logged decisions beside the replayed ones, then compare them (the one
    definition replay and crash resume share). A log that begins with a crash resume
    (`resumed_from` in its first config) continues its predecessor (`read_chain`): that one
    is fed first, into the same engine and the same result, so the chain is compared as one
    run."""
    for one in chain:
        _feed(one, engine, loaded, result, set_clock)
    result.truncated = chain[-1].truncated
    _compare(result)


def _feed(log: DispatcherLog, engine: Engine, loaded: LoadedBundle, result: ReplayResult,
          set_clock: Callable[[float], None]) -> None:
    t0 = log.t0_ns

    def rel(t: float) -> float:
        return t - t0 / 1e9

    commands = set(loaded.bundle.command_topics())
    speeds = speed_commands(loaded.bundle.nets.values())  # topic -> command (rules/car.rl)
    first = True
    # Replayed counts before the latest engine call that decided anything: a log cut by a
    # crash may end inside that step (its inputs are written first, its outputs after).
    last_step = [(len(result.replayed_commands), len(result.replayed_status))]

    def decide(call: Any, *args: Any) -> None:
        before = (len(result.replayed_commands), len(result.replayed_status))
        call(*args)
        if (len(result.replayed_commands), len(result.replayed_status)) != before:
            last_step[0] = before

    for rec in log.entries():
        now = rec.log_time_ns / 1e9
        set_clock(now)
        decide(engine.advance, now)
        data = rec.data
        if data is None:
            if rec.topic not in commands and not rec.topic.startswith(INTERNAL_PREFIX):
                result.timeline.append(Row(rel(now), "dropped",
                                           f"{rec.topic}: malformed message"))
            continue
        if rec.topic == T_CONFIG:
            cfg = config_of(rec)
            if not first and cfg is not None:
                loaded = _load(cfg, None)
                engine.swap(loaded.bundle.programs.values(), cfg.params)
                commands |= set(loaded.bundle.command_topics())
                speeds.update(speed_commands(loaded.bundle.nets.values()))
                result.timeline.append(Row(rel(now), "note",
                                           f"bundle {loaded.version} active for new runs"))
            first = False
        elif rec.topic == T_RUN:
            decide(_replay_run, engine, data, result, rel(now))
        elif rec.topic == T_KILL:
            decide(_replay_kill, engine, data)
        elif rec.topic == T_STATUS and data["event"] in NODE_EVENTS:
            result.timeline.append(_status_row(rel(now), data))
        elif rec.topic == T_STATUS:
            result.recorded_status.append(_status_key(data["event"], data["net"],
                                                      data["instance"], data["transition"],
                                                      data["marking"]))
            result.timeline.append(_status_row(rel(now), data))
        elif rec.topic == T_DROPPED:
            result.timeline.append(Row(rel(now), "dropped",
                                       f"{data['topic']}: {data['reason']}"))
        elif rec.topic == T_LIFECYCLE:
            _replay_lifecycle(data, result, rel(now))
        elif rec.topic.startswith(INTERNAL_PREFIX):
            continue
        elif rec.topic in commands:
            result.recorded_commands.append((rec.topic, data))
            result.timeline.extend(_command_rows(rel(now), rec.topic, data,
                                                 speeds.get(rec.topic, "")))
        else:
            result.inputs += 1
            result.timeline.append(Row(rel(now), "event", f"{rec.topic}  {brief(data)}"))
            decide(engine.on_message, rec.topic, data)
    if log.truncated:
        _trim_cut_step(result, last_step[0])


class Decisions(NamedTuple):
    """What the executive decided in a run, each list in its order, each item first with the
    time it was taken: `status` (event, net, instance, transition, marking) for every status
    record of the engine, `commands` (topic, fields as JSON) for every command of the nets."""

    status: list[tuple[Any, ...]]
    commands: list[tuple[Any, ...]]


def logged_decisions(log_path: str | Path, step: float | None = None) -> Decisions:
    """The decisions a dispatcher log records, with times rounded up to the next `step` of a
    simulation clock when given (an engine fires a timer at its deadline, a node in the
    callback that saw the deadline pass). Ends where the node ends the run (its
    deactivation's kills and safe command are not decisions of the nets)."""
    log = _read(log_path)
    commands = set(_load(log.configs[0], None).bundle.command_topics())
    out = Decisions([], [])

    def when(ns: int) -> float:
        t = ns / 1e9
        return t if step is None else round(math.ceil(t / step - 1e-6) * step, 6)

    for rec in log.entries():
        data = rec.data
        if data is None:
            continue
        if rec.topic == T_LIFECYCLE or (rec.topic == T_KILL
                                        and data.get("owner") == LIFECYCLE_OWNER):
            if '"activate"' not in str(data.get("data", "")):
                break
        elif rec.topic == T_STATUS and data["event"] not in NODE_EVENTS:
            out.status.append((when(rec.log_time_ns), data["event"], data["net"],
                               data["instance"], data["transition"], tuple(data["marking"])))
        elif rec.topic in commands:
            out.commands.append((when(rec.log_time_ns), rec.topic,
                                 json.dumps(data, sort_keys=True)))
    return out


def _trim_cut_step(result: ReplayResult, step_start: tuple[int, int]) -> None:
    """A crash may have cut the log inside the last step: decisions of that step that have
    no logged record yet are not compared (all earlier steps must match in full)."""
    rc, rs = len(result.recorded_commands), len(result.recorded_status)
    if step_start[0] <= rc < len(result.replayed_commands):
        result.cut_decisions += len(result.replayed_commands) - rc
        del result.replayed_commands[rc:]
    if step_start[1] <= rs < len(result.replayed_status):
        result.cut_decisions += len(result.replayed_status) - rs
        del result.replayed_status[rs:]


def _replay_run(engine: Engine, data: dict[str, Any], result: ReplayResult, t: float) -> None:
    try:
        order = records.run_order(data)
    except records.ConvertError:
        return
    if order.net in engine.nets:  # the node drops runs of unknown nets before the engine
        if order.owner != "dispatcher":
            result.timeline.append(Row(t, "request", f"run {order.net} (owner {order.owner})"))
        engine.request_run(order.net, owner=order.owner, priority=order.priority,
                           mode=order.mode, args=order.args)


def _replay_lifecycle(data: dict[str, Any], result: ReplayResult, t: float) -> None:
    """A deactivation's safe command is the node's, not a net's: expected as logged."""
    try:
        info = json.loads(str(data.get("data", "")))
    except ValueError:
        return
    safe = info.get("safe_command") if isinstance(info, dict) else None
    if isinstance(safe, dict) and isinstance(safe.get("topic"), str):
        result.replayed_commands.append((safe["topic"], safe.get("fields") or {}))
    if isinstance(info, dict):
        result.timeline.append(Row(t, "note", f"lifecycle: {info.get('lifecycle', '?')}"))


def _replay_kill(engine: Engine, data: dict[str, Any]) -> None:
    try:
        order = records.kill_order(data)
    except records.ConvertError:
        return
    running = {i.instance for i in views(engine.instances())}
    if (isinstance(order.target, str) and order.target in engine.nets) or order.target in running:
        engine.request_kill(order.target, owner=order.owner, priority=order.priority)


def _compare(result: ReplayResult) -> None:
    rec, rep = result.recorded_commands, result.replayed_commands
    for i, (a, b) in enumerate(zip(rec, rep, strict=False)):
        if a[0] != b[0] or not _subset(b[1], a[1]):
            result.mismatches.append(f"command {i + 1}: logged {a[0]} {brief(a[1])}, "
                                     f"replayed {b[0]} {brief(b[1])}")
            break
    if len(rec) != len(rep):
        result.mismatches.append(f"{len(rec)} commands logged, {len(rep)} replayed")
    rs, ps = result.recorded_status, result.replayed_status
    for i, (a, b) in enumerate(zip(rs, ps, strict=False)):
        if a != b:
            result.mismatches.append(f"status {i + 1}: logged {a}, replayed {b}")
            break
    if len(rs) != len(ps):
        result.mismatches.append(f"{len(rs)} status records logged, {len(ps)} replayed")


# --------------------------------------------------------------------------- timeline text

_STATUS_KIND = {"started": "start", "evolved": "evolve", "ended": "end", "killed": "kill",
                "queued": "queued", "refused": "refused", "error": "error"}


def _status_row(t: float, s: dict[str, Any]) -> Row:
    who = f"{s['net']}#{s['instance']}" if s["instance"] else s["net"]
    marking = ", ".join(s["marking"]) or "-"
    kind = _STATUS_KIND.get(s["event"], s["event"])
    if s["event"] == "evolved":
        text = f"{who:<18} {s['transition']} ({s['cause']}) -> {marking}"
    elif s["event"] == "started":
        text = f"{who:<18} started -> {marking}"
    else:
        text = f"{who:<18} {s['event']}" + (f": {s['detail']}" if s["detail"] else "")
    return Row(t, kind, text)


def _command_rows(t: float, topic: str, data: dict[str, Any], command: str) -> list[Row]:
    """A command's row, and a speed row when `command` sets or stops the speed."""
    rows = [Row(t, "command", f"{topic}  {brief(data)}")]
    what = command.replace("_", " ")
    if command in SPEED_COMMANDS and isinstance(data.get("data"), (int, float)):
        rows.append(Row(t, "speed", f"{float(data['data']):.1f} m/s ({what})"))
    elif command in STOP_COMMANDS:
        rows.append(Row(t, "speed", f"0.0 m/s ({what})"))
    return rows


def brief(data: Any, limit: int = 72) -> str:
    """A short text of a message: its non-default leaf fields, headers left out."""
    parts: list[str] = []

    def walk(prefix: str, v: Any) -> None:
        if isinstance(v, dict):
            for k, sub in v.items():
                if k in ("header", "stamp"):
                    continue
                walk(f"{prefix}.{k}" if prefix else k, sub)
        elif v not in (0, 0.0, "", [], False) or prefix == "data":
            text = f"{v:g}" if isinstance(v, float) else json.dumps(v)
            parts.append(f"{prefix}={text}")

    walk("", data)
    text = " ".join(parts) or "{}"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def render_timeline(rows: list[Row]) -> str:
    lines = ["    t (s)  what      detail"]
    for r in rows:
        lines.append(f"{r.t:9.3f}  {r.kind:<8}  {r.text}")
    return "\n".join(lines)
