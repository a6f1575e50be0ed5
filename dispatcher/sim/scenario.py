"""Scenarios: the YAML format (timed car messages, reactions, expectations) and the simulator
that plays one against the engine on virtual time, producing a trace (docs/trace-format.md).

A scenario speaks only of the car modules' messages, so a separate simulated-car process can
play the same file over ROS: it publishes the `steps` that carry a `topic` and applies the
`reactions`; the expectations are for the simulator (and tests) only. The format is the JSON
Schema beside this module (scenario.schema.json), documented in docs/scenarios.md; every file
is validated against it before it is read.

Message types come from the nets' bindings (give `type:` for a topic no net declares).
At one instant the order is: engine timers due, then messages in file order (reaction
messages after the steps of that instant), then marking expectations.
"""

from __future__ import annotations

import functools
import heapq
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from dispatcher.deploy.loader import Bundle
from dispatcher.engine.executive import Drop, Effect, Engine, Receptivity, Status
from dispatcher.log.protocol import strict_json
from rulecore.errors import InputError

MAX_SCENARIO_BYTES = 1024 * 1024
MAX_REPEATS = 100_000  # messages one `every` step may expand to
EPS = 1e-6


class ScenarioError(InputError, ValueError):
    """A scenario file that cannot be played; the message names the item."""


@dataclass(frozen=True)
class Message:
    at: float
    topic: str
    data: dict[str, Any]
    type: str = ""


@dataclass(frozen=True)
class Reaction:
    topic: str
    data: dict[str, Any] | None
    after: float
    publish: tuple[Message, ...]  # `at` is unused here

    def matches(self, topic: str, data: dict[str, Any]) -> bool:
        return topic == self.topic and (self.data is None or subset(self.data, data))


@dataclass(frozen=True)
class ExpectCommand:
    at: float
    topic: str
    data: dict[str, Any] | None
    within: float
    line: str


@dataclass(frozen=True)
class ExpectNone:
    start: float
    end: float
    topic: str
    data: dict[str, Any] | None
    line: str


@dataclass(frozen=True)
class ExpectMarking:
    at: float
    net: str
    marked: tuple[str, ...]
    not_marked: tuple[str, ...]
    exact: tuple[str, ...] | None
    running: bool | None
    line: str


@dataclass(frozen=True)
class ExpectOrder:
    at: float
    first: str
    then: str
    line: str


@dataclass
class Scenario:
    name: str
    messages: list[Message]
    reactions: list[Reaction] = field(default_factory=list)
    expect: list[ExpectCommand] = field(default_factory=list)
    expect_none: list[ExpectNone] = field(default_factory=list)
    expect_marking: list[ExpectMarking] = field(default_factory=list)
    expect_order: list[ExpectOrder] = field(default_factory=list)
    nets: list[str] | None = None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    until: float | None = None
    source: str = ""

    @property
    def end(self) -> float:
        if self.until is not None:
            return self.until
        times = [m.at for m in self.messages] + [e.at + e.within for e in self.expect]
        times += [e.at for e in self.expect_marking] + [e.end for e in self.expect_none]
        times += [e.at for e in self.expect_order]
        return max(times, default=0.0) + 5.0


def subset(want: Any, got: Any) -> bool:
    """`want` is contained in `got`: dict keys recursively, numbers within EPS."""
    if isinstance(want, dict):
        return isinstance(got, dict) and all(k in got and subset(v, got[k])
                                             for k, v in want.items())
    if isinstance(want, bool) or isinstance(got, bool):
        return want is got
    if isinstance(want, (int, float)) and isinstance(got, (int, float)):
        return math.isclose(want, got, abs_tol=EPS)
    if isinstance(want, list):
        return isinstance(got, list) and len(want) == len(got) and all(
            subset(a, b) for a, b in zip(want, got))
    return bool(want == got)


# =========================================================================== parsing


def _num(item: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = item.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {key!r} must be a number of seconds")
    if value < 0:
        raise ScenarioError(f"{where}: {key!r} must not be negative")
    return float(value)


def _topic(item: dict[str, Any], where: str) -> str:
    topic = item.get("topic")
    if not isinstance(topic, str) or not topic.startswith("/"):
        raise ScenarioError(f"{where}: 'topic' must be an absolute topic name like /a/b")
    return topic


def _data(item: dict[str, Any], where: str, required: bool = False) -> dict[str, Any] | None:
    if "data" not in item:
        if required:
            return {}
        return None
    data = item["data"]
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ScenarioError(f"{where}: 'data' must be a mapping of message fields")
    return data


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ScenarioError(f"{where} must be a mapping")
    return value


def _message(item: dict[str, Any], where: str, at: float) -> Message:
    type_ = item.get("type", "")
    if not isinstance(type_, str):
        raise ScenarioError(f"{where}: 'type' must be a message type name")
    return Message(at, _topic(item, where), _data(item, where, required=True) or {}, type_)


def _messages(item: dict[str, Any], where: str) -> list[Message]:
    at = _num(item, "at", where)
    if "every" not in item:
        return [_message(item, where, at)]
    every = _num(item, "every", where)
    until = _num(item, "until", where)
    if every <= 0 or until < at:
        raise ScenarioError(f"{where}: 'every' must be > 0 and 'until' not before 'at'")
    count = int((until - at) / every + EPS) + 1
    if count > MAX_REPEATS:
        raise ScenarioError(f"{where}: expands to {count} messages, the limit is {MAX_REPEATS}")
    return [_message(item, where, round(at + k * every, 9)) for k in range(count)]


def _names(item: dict[str, Any], key: str, where: str) -> tuple[str, ...]:
    value = item.get(key, [])
    if isinstance(value, str):
        value = [value]
    if not (isinstance(value, list) and all(isinstance(v, str) for v in value)):
        raise ScenarioError(f"{where}: {key!r} must be a list of place names")
    return tuple(value)


def _step(sc: Scenario, raw: Any, where: str) -> None:
    item = _mapping(raw, where)
    if "expect" in item:
        e = _mapping(item["expect"], f"{where}.expect")
        sc.expect.append(ExpectCommand(_num(e, "at", where), _topic(e, where), _data(e, where),
                                       _num(e, "within", where, 0.0), where))
    elif "expect_none" in item:
        e = _mapping(item["expect_none"], f"{where}.expect_none")
        sc.expect_none.append(ExpectNone(_num(e, "from", where), _num(e, "to", where),
                                         _topic(e, where), _data(e, where), where))
    elif "expect_marking" in item:
        e = _mapping(item["expect_marking"], f"{where}.expect_marking")
        if not isinstance(e.get("net"), str):
            raise ScenarioError(f"{where}: expect_marking needs 'net'")
        running = e.get("running")
        if running is not None and not isinstance(running, bool):
            raise ScenarioError(f"{where}: 'running' must be true or false")
        sc.expect_marking.append(ExpectMarking(
            _num(e, "at", where), e["net"], _names(e, "marked", where),
            _names(e, "not_marked", where),
            _names(e, "marking", where) if "marking" in e else None, running, where))
    elif "expect_order" in item:
        e = _mapping(item["expect_order"], f"{where}.expect_order")
        if not (isinstance(e.get("first"), str) and isinstance(e.get("then"), str)):
            raise ScenarioError(f"{where}: expect_order needs 'first' and 'then' (net names)")
        sc.expect_order.append(ExpectOrder(_num(e, "at", where), e["first"], e["then"], where))
    elif "topic" in item:
        sc.messages.extend(_messages(item, where))
    else:
        raise ScenarioError(f"{where}: a step is a message (at, topic, data) or one of "
                            "expect, expect_none, expect_marking, expect_order")


def _reaction(raw: Any, where: str) -> Reaction:
    item = _mapping(raw, where)  # an `on:` key is already `when` (_yaml11_keys)
    on = _mapping(item.get("when"), f"{where}.when")
    pubs = item.get("publish")
    pubs = pubs if isinstance(pubs, list) else [pubs]
    return Reaction(_topic(on, f"{where}.when"), _data(on, f"{where}.when"),
                    _num(item, "after", where, 0.0),
                    tuple(_message(_mapping(p, f"{where}.publish"), f"{where}.publish", 0.0)
                          for p in pubs))


SCHEMA_FILE = "scenario.schema.json"  # beside this module; docs/scenarios.md documents it


@functools.cache
def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of the scenario format (the one file the docs and the loader share)."""
    text = (resources.files("dispatcher.sim") / SCHEMA_FILE).read_text(encoding="utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


def _yaml11_keys(doc: Any) -> Any:
    """A YAML 1.1 reader turns an `on:` key into True: a reaction's `on` is its `when`."""
    if isinstance(doc, dict) and isinstance(doc.get("reactions"), list):
        doc = dict(doc, reactions=[
            {("when" if k is True else k): v for k, v in r.items()} if isinstance(r, dict)
            else r for r in doc["reactions"]])
    return doc


def _where(path: Iterable[Any]) -> str:
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "the scenario"


def validate_document(doc: Any) -> None:
    """Raise `ScenarioError` naming the first item of `doc` the JSON Schema refuses.

    Uses the `jsonschema` package; without it (an environment that lacks it) only the
    loader's own checks below run, which refuse the same documents less precisely."""
    try:
        import jsonschema
    except ImportError:
        return
    validator = jsonschema.Draft202012Validator(scenario_schema())
    error = jsonschema.exceptions.best_match(validator.iter_errors(doc))
    # A step matches one of several shapes: name the branch that came closest.
    while error is not None and error.context:
        error = jsonschema.exceptions.best_match(error.context)
    if error is None:
        return
    what = error.schema.get("description", "") if isinstance(error.schema, dict) else ""
    shown = f" ({what[0].lower()}{what[1:].rstrip('.')})" if what else ""
    raise ScenarioError(f"{_where(error.absolute_path)}: {error.message}{shown}")


def parse_scenario(doc: Any, source: str = "") -> Scenario:
    """A scenario from a parsed YAML document, checked against the JSON Schema first;
    raises `ScenarioError`."""
    doc = _yaml11_keys(doc)
    validate_document(doc)
    top = _mapping(doc, "the scenario")
    unknown = set(top) - {"name", "description", "nets", "params", "until", "reactions", "steps"}
    if unknown:
        raise ScenarioError(f"unknown top-level key(s): {', '.join(sorted(map(str, unknown)))}")
    sc = Scenario(name=str(top.get("name", source)), messages=[], source=source)
    nets = top.get("nets")
    if nets is not None:
        if not (isinstance(nets, list) and all(isinstance(n, str) for n in nets)):
            raise ScenarioError("'nets' must be a list of net names")
        sc.nets = list(nets)
    params = top.get("params") or {}
    sc.params = {str(k): _mapping(v, f"params.{k}") for k, v in _mapping(params, "params").items()}
    if top.get("until") is not None:
        sc.until = _num(top, "until", "the scenario")
    steps = top.get("steps") or []
    if not isinstance(steps, list):
        raise ScenarioError("'steps' must be a list")
    for i, raw in enumerate(steps):
        _step(sc, raw, f"steps[{i}]")
    reactions = top.get("reactions") or []
    if not isinstance(reactions, list):
        raise ScenarioError("'reactions' must be a list")
    sc.reactions = [_reaction(r, f"reactions[{i}]") for i, r in enumerate(reactions)]
    sc.messages.sort(key=lambda m: m.at)  # stable: file order within an instant
    return sc


def load_scenario(path: Path | str) -> Scenario:
    """Read and parse a scenario file (safe YAML, size-limited); raises `ScenarioError`."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_SCENARIO_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(exc.strerror or str(exc)) from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"larger than {MAX_SCENARIO_BYTES} bytes")
    try:
        doc = yaml.safe_load(data.decode("utf-8"))
    except (UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ScenarioError(f"not valid YAML: {exc}") from None
    return parse_scenario(doc, str(path))


# =========================================================================== simulation

def trace_line(rec: dict[str, Any]) -> str:
    """One record of the JSON-lines trace (docs/trace-format.md): strict JSON, keys sorted."""
    return json.dumps(strict_json(rec), sort_keys=True, allow_nan=False)



@dataclass
class Result:
    records: list[dict[str, Any]]
    failures: list[str]
    stats: dict[str, int]

    @property
    def passed(self) -> bool:
        return not self.failures


class Simulation:
    """Plays a scenario against the engine on virtual time."""

    def __init__(self, bundle: Bundle, scenario: Scenario,
                 params: dict[str, dict[str, Any]] | None = None,
                 on_record: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.bundle, self.sc = bundle, scenario
        self.t = 0.0
        self.records: list[dict[str, Any]] = []
        self.effects: list[Effect] = []
        self._on_record = on_record
        self._queue: list[tuple[float, int, int, Any]] = []
        self._late: list[ExpectCommand] = []
        self._seq = 0
        self._types = bundle.topic_types()
        merged = {k: dict(v) for k, v in (params or {}).items()}
        for net, values in scenario.params.items():
            merged.setdefault(net, {}).update(values)
        self.engine = Engine(bundle.programs.values(), clock=lambda: self.t,
                             on_effect=self._effect, on_status=self._status,
                             on_receptivity=self._receptivity, params=merged,
                             on_drop=self._drop)
        for m in scenario.messages:
            self._push(m.at, 0, m)
        # Expectations are checked as soon as they can be decided, so the trace stays in time
        # order: a marking at its time, a command at the end of its window.
        for e in scenario.expect_marking:
            self._push(e.at, 1, e)
        for c in scenario.expect:
            self._push(c.at + c.within, 1, c)
        for n in scenario.expect_none:
            self._push(n.end, 1, n)
        for o in scenario.expect_order:
            self._push(o.at, 1, o)

    # ---- ports

    def _record(self, rec: dict[str, Any]) -> None:
        self.records.append(rec)
        if self._on_record is not None:
            self._on_record(rec)

    def _effect(self, e: Effect) -> None:
        self.effects.append(e)
        self._record({"kind": "command", "t": e.time, "net": e.net, "instance": e.instance,
                      "command": e.command, "topic": e.topic, "type": e.type, "data": e.fields})
        for r in self.sc.reactions:
            if r.matches(e.topic, e.fields):
                for m in r.publish:
                    self._push(e.time + r.after, 0, Message(e.time + r.after, m.topic, m.data,
                                                            m.type), "reaction")

    def _status(self, s: Status) -> None:
        rec = s.to_json()
        if s.kind == "evolved":
            rec.pop("status")
            rec = {"kind": "fire", **rec}
        else:
            rec = {"kind": "status", **rec}
        self._record(rec)

    def _drop(self, d: Drop) -> None:
        self._record({"kind": "dropped", **d.to_json()})

    def _receptivity(self, r: Receptivity) -> None:
        self._record({"kind": "receptivity", "t": self.t, "subscribe": r.subscribe,
                      "unsubscribe": list(r.unsubscribe), "listen_on": list(r.listen_on),
                      "listen_off": list(r.listen_off), "monitors_on": list(r.monitors_on),
                      "monitors_off": list(r.monitors_off)})

    def _push(self, at: float, prio: int, item: Any, origin: str = "scenario") -> None:
        self._seq += 1
        heapq.heappush(self._queue, (at, prio, self._seq, (origin, item)))

    # ---- running

    def run(self) -> Result:
        nets = self.sc.nets if self.sc.nets is not None else self.bundle.start
        end = self.sc.end
        self._record({"kind": "scenario", "t": 0.0, "name": self.sc.name,
                      "source": self.sc.source, "nets_dir": str(self.bundle.directory),
                      "start": nets, "until": end, "loaded": sorted(self.bundle.programs)})
        failures: list[str] = []
        for name in nets:
            ticket = self.engine.request_run(name, owner="scenario")
            if ticket.error:
                failures.append(f"cannot start {name!r}: {ticket.error}")
        while True:
            deadline = self.engine.next_deadline()
            head = self._queue[0][0] if self._queue else None
            nxt = min((x for x in (deadline, head) if x is not None), default=None)
            if nxt is None or nxt > end + EPS:
                break
            self.t = max(self.t, nxt)
            if deadline is not None and (head is None or deadline <= head):
                self.engine.advance(self.t)
                continue
            _, _, _, (origin, item) = heapq.heappop(self._queue)
            if isinstance(item, Message):
                self._deliver(item, origin)
            else:
                failures += self._check(item)
        self.t = end
        self.engine.advance(end)
        while self._queue:  # expectations beyond the end of the run
            item = heapq.heappop(self._queue)[3][1]
            if not isinstance(item, Message):
                failures += self._check(item)
        failures += [f"{e.line} at {e.at:g} s: {_nearest(e, self.effects)}" for e in self._late]
        failures.sort(key=_step_number)  # in the order of the file
        result = Result(self.records, failures, dict(self.engine.stats))
        self._record({"kind": "result", "t": end, "passed": result.passed,
                      "failures": failures, "stats": result.stats})
        return result

    def _deliver(self, m: Message, origin: str) -> None:
        type_ = m.type or self._types.get(m.topic, "")
        heard = m.topic in self.engine.subscriptions()
        self._record({"kind": "message", "t": self.t, "topic": m.topic, "type": type_,
                      "data": m.data, "origin": origin, "heard": heard})
        self.engine.on_message(m.topic, m.data)

    def _check_marking(self, e: ExpectMarking) -> list[str]:
        markings = self.engine.marking(e.net)
        problem = _marking_problem(e, markings)
        self._record({"kind": "expect", "t": self.t, "ok": problem is None, "what": "marking",
                      "net": e.net, "step": e.line, "detail": problem or ""})
        return [] if problem is None else [f"{e.line} at {e.at:g} s: {problem}"]

    def _check(self, e: ExpectMarking | ExpectCommand | ExpectNone | ExpectOrder) -> list[str]:
        if isinstance(e, ExpectMarking):
            return self._check_marking(e)
        if isinstance(e, ExpectOrder):
            return self._check_order(e)
        if isinstance(e, ExpectCommand):
            return self._check_command(e)
        return self._check_none(e)

    def _check_command(self, e: ExpectCommand) -> list[str]:
        hits = [f for f in self.effects if f.topic == e.topic
                and e.at - EPS <= f.time <= e.at + e.within + EPS
                and (e.data is None or subset(e.data, f.fields))]
        problem = None if hits else _nearest(e, self.effects)
        self._record({"kind": "expect", "t": self.t, "ok": problem is None, "what": "command",
                      "topic": e.topic, "step": e.line, "detail": problem or ""})
        if problem:
            self._late.append(e)  # reported at the end, when later commands are known too
        return []

    def _check_order(self, e: ExpectOrder) -> list[str]:
        # The records of that instant, in the engine's order: `first`'s END or kill status
        # (after its finally's commands) must come before `then`'s first command.
        now = [r for r in self.records if abs(float(r.get("t", -1.0)) - e.at) <= EPS]
        gone = next((i for i, r in enumerate(now) if r["kind"] == "status"
                     and r.get("net") == e.first and r.get("status") in ("ended", "killed")),
                    None)
        cmd = next((i for i, r in enumerate(now) if r["kind"] == "command"
                    and r.get("net") == e.then), None)
        problem = None
        if cmd is not None and gone is not None and cmd < gone:
            problem = (f"{e.then} commanded {now[cmd]['command']} at {e.at:g} s before "
                       f"{e.first} ended")
        elif cmd is not None and gone is None and self.engine.marking(e.first):
            problem = f"{e.then} commanded at {e.at:g} s while {e.first} still runs"
        self._record({"kind": "expect", "t": self.t, "ok": problem is None, "what": "order",
                      "step": e.line, "detail": problem or ""})
        return [f"{e.line}: {problem}"] if problem else []

    def _check_none(self, n: ExpectNone) -> list[str]:
        bad = [f for f in self.effects if f.topic == n.topic
               and n.start - EPS <= f.time <= n.end + EPS
               and (n.data is None or subset(n.data, f.fields))]
        problem = (f"{n.topic} was published at {bad[0].time:g} s with {bad[0].fields} "
                   f"by {bad[0].net}, expected nothing from {n.start:g} to {n.end:g} s"
                   if bad else None)
        self._record({"kind": "expect", "t": self.t, "ok": not bad, "what": "no command",
                      "topic": n.topic, "step": n.line, "detail": problem or ""})
        return [f"{n.line}: {problem}"] if problem else []


def _step_number(failure: str) -> int:
    if failure.startswith("steps["):
        return int(failure[6:failure.index("]")])
    return -1


def _marking_problem(e: ExpectMarking, markings: list[tuple[str, ...]]) -> str | None:
    if e.running is False:
        return None if not markings else f"{e.net} should not run; it runs with marking " \
            f"{_show(markings)}"
    if not markings:
        return f"{e.net} is not running"
    for m in markings:
        if (all(p in m for p in e.marked) and not any(p in m for p in e.not_marked)
                and (e.exact is None or sorted(m) == sorted(e.exact))):
            return None
    want = [f"marked {list(e.marked)}"] if e.marked else []
    want += [f"not marked {list(e.not_marked)}"] if e.not_marked else []
    want += [f"exactly {list(e.exact)}"] if e.exact is not None else []
    return f"{e.net} should have {' and '.join(want) or 'a marking'}; it has {_show(markings)}"


def _show(markings: Iterable[tuple[str, ...]]) -> str:
    return " | ".join("[" + ", ".join(m) + "]" for m in markings)


def _nearest(e: ExpectCommand, effects: list[Effect]) -> str:
    window = f"at {e.at:g} s" if e.within == 0 else f"between {e.at:g} and {e.at + e.within:g} s"
    what = f"{e.topic}" + (f" with {e.data}" if e.data is not None else "")
    same = [f for f in effects if f.topic == e.topic]
    if not same:
        return f"expected {what} {window}; it was never published"
    near = min(same, key=lambda f: abs(f.time - e.at))
    return (f"expected {what} {window}; nearest on that topic: {near.fields} at "
            f"{near.time:g} s by {near.net}")
