"""The executive: runs prepared nets deterministically on an injected clock (no ROS, no I/O).

Host API (what the ROS node and the simulator build on)::

    engine = Engine(nets, clock=lambda: t, on_effect=publish, on_status=report,
                    on_receptivity=resubscribe, on_drop=report_drop,
                    params={"crosswalk": {"activation_distance": 25}})
    engine.start_default(["start"])           # the manifest's start nets, owner "dispatcher"
    ticket = engine.request_run("stop", owner="gui", priority=5, mode="serial", args={...})
    engine.request_kill(ticket.instance or "stop", owner="gui", priority=5)
    engine.on_message("/event_monitor/merge", {"element_id": 7, "safe": True})  # a plain dict
    engine.advance()                          # expire due timers (clock() or an explicit time)
    engine.next_deadline()                    # when to call advance() next, or None
    engine.subscriptions()                    # {topic: type} the host must subscribe to
    engine.receptive_topics()                 # topics some enabled transition waits on now
    engine.monitors()                         # event monitors that must be watching now
    engine.swap(new_nets)                     # new runs use these; running ones keep theirs
    engine.instances(); engine.stats

Ports: the callbacks get the records of dispatcher/engine/outputs.py. Callbacks must not
call back into the engine (they run in the middle of a step); a host queues instead.

Semantics: docs/contracts.md, "Execution semantics". Choices the contract leaves open:
  - Latest values are engine-wide, per event binding (name, topic, type, filter): a net started
    after a pose arrived can read that pose. Messages on topics no running net binds are
    ignored (counted), exactly as a host that subscribes only to `subscriptions()` sees them;
    when the last net binding an event ends, its latest value is forgotten (never stale).
  - Instances fire in (instance priority desc, start order), transitions in (priority desc,
    declaration order).
  - An END notification that the parent cannot take yet (no enabled `Ended(net)` transition)
    is kept until one becomes enabled, or until the parent runs that net again.
  - `serial` waits until the same owner's previous run of the same net has ended or been killed.
  - A kill request succeeds when the requester is the instance's owner or has a strictly higher
    priority (paper, section 4.2); children of a killed or ended instance are killed. A sub-net
    run is owned by its parent (owner `net#id`) and inherits the parent's priority.
  - A killed instance runs its `finally` (the publishes and assignments of its END place),
    children first; a kill its parent did not ask for (a host's kill request) counts as an
    END for the parent, so the selector falls back to its default command at once.
Impossible values never reach a guard or a command: a message on a bound topic that holds a
NaN or an infinity anywhere is refused whole; one whose field breaks a `valid` range its event
declares is refused for that event. A refused message never becomes a latest value and fires
nothing; it is counted (`invalid_values`) and reported through `on_drop`. A command field that
computes to a non-finite number is left out and reported like any field that cannot be computed.
Cost per message: one dict lookup by topic, the filters of the bindings on that topic, and the
enabled transitions listening to them; idle instances are never visited.
"""

from __future__ import annotations

import copy
import heapq
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Literal

from dispatcher.engine.arbiter import Arbiter, Request
from dispatcher.engine.expr import EvalError, Scope, Value
from dispatcher.engine.instance import (
    Instance,
    Run,
    TimerEntry,
    TimerQueue,
    child_marked,
    child_running,
)
from dispatcher.engine.latest import LatestValues
from dispatcher.engine.outputs import Drop, Effect, Mode, Receptivity, RunTicket, Status, StatusKind
from dispatcher.engine.payload import FAILED, at_path, data_at, in_range, non_finite, path_text
from dispatcher.engine.program import (
    BindingKey,
    ParamError,
    Program,
    ProgramError,
    XAction,
    XCancelTimer,
    XKill,
    XPublish,
    XRun,
    XSet,
    XStartTimer,
    XTransition,
    prepare,
    resolve_params,
)
from rulecore.car import monitor_topics
from rulecore.netmodel import Net

MAX_FOLLOWUPS = 1000  # immediate firings of one instance in one step before it is a livelock
MAX_DEPTH = 16  # nesting of sub-net runs (a hostile net could otherwise recurse forever)
# The engine's own timer of a run with a deadline (`RunNet.deadline`); not a rule identifier.
DEADLINE_TIMER = "<deadline>"


class Engine:
    """The dispatcher's executive. See the module docstring for the host API."""

    def __init__(self, nets: Iterable[Net | Program], clock: Callable[[], float],
                 on_effect: Callable[[Effect], None] | None = None,
                 on_status: Callable[[Status], None] | None = None,
                 on_receptivity: Callable[[Receptivity], None] | None = None,
                 params: Mapping[str, Mapping[str, Any]] | None = None,
                 on_drop: Callable[[Drop], None] | None = None) -> None:
        self.clock = clock
        self.now = float(clock())
        self._emit_effect = on_effect or (lambda e: None)
        self._emit_status = on_status or (lambda s: None)
        self._emit_recept = on_receptivity or (lambda r: None)
        self._emit_drop = on_drop or (lambda d: None)
        self.stats: dict[str, int] = dict.fromkeys((
            "messages", "ignored_messages", "malformed_messages", "matched_messages",
            "fired", "effects", "timer_expiries", "dropped_expiries", "no_value",
            "missing_field", "type_error", "field_errors", "unsafe_markings", "livelocks",
            "run_errors", "topic_type_conflicts", "guards_evaluated", "invalid_values",
            "envelope"), 0)
        self._values = LatestValues(self.stats)
        self._instances: dict[int, Instance] = {}
        self._next_id = 1
        self._timers = TimerQueue()
        self._listen: dict[BindingKey, set[tuple[int, int]]] = {}
        # Listeners that hear only the messages about their own element (`own_element`):
        # binding -> element -> (instance, transition), so a reading about one crosswalk never
        # visits the instances waiting for the others.
        self._listen_about: dict[BindingKey, dict[Any, set[tuple[int, int]]]] = {}
        self._about_slot: dict[tuple[int, int], Any] = {}
        self._imm_watch: dict[BindingKey, dict[int, int]] = {}
        self._imm: dict[int, set[int]] = {}  # instance -> enabled immediate transitions
        # binding -> (instance, input, element field): inputs that follow their element
        self._follow: dict[BindingKey, set[tuple[int, str, tuple[str, ...]]]] = {}
        self._names: dict[BindingKey, str] = {}
        self._receptive: dict[str, int] = {}
        self._announced_subs: dict[str, str] = {}
        self._announced_listen: set[str] = set()
        self._dirty: list[int] = []
        self._dirty_set: set[int] = set()
        self._pending: deque[tuple[Run, bool]] = deque()  # (run, already past its queue)
        self._recept_changed = False
        self._serial: dict[tuple[str, str], deque[Run]] = {}
        self._running: dict[tuple[str, str], int] = {}  # (owner, net) -> alive count
        self._progs: dict[str, Program] = {}
        self._params: dict[str, dict[str, Value]] = {}
        # Event-monitor topics -> monitor names, of every bundle this engine ran (instances
        # of an older one may still listen): from the nets' bindings (rules/car.rl).
        self._monitors: dict[str, str] = {}
        # Selector instance -> the arbitration of the motion requests under it (arbiter.py).
        self._arbiters: dict[int, Arbiter] = {}
        self._requested: dict[int, XPublish] = {}  # instance -> its motion request's command
        self.swap(nets, params)

    # ------------------------------------------------------------------ host API

    def swap(self, nets: Iterable[Net | Program],
             params: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        """Use `nets` for every run from now on; running instances finish on their version.
        Raises `ProgramError` / `ParamError` (nothing changes then)."""
        progs = {p.name: p for p in (n if isinstance(n, Program) else prepare(n) for n in nets)}
        values = resolve_params(progs, params)
        self._progs, self._params = progs, values
        self._monitors.update(monitor_topics(p.net for p in progs.values()))

    @property
    def nets(self) -> dict[str, Program]:
        return dict(self._progs)

    def start_default(self, names: Iterable[str], owner: str = "dispatcher") -> list[RunTicket]:
        return [self.request_run(n, owner=owner) for n in names]

    def request_run(self, net: str, *, owner: str = "host", priority: int = 0,
                    mode: Mode = "parallel", args: Mapping[str, Value] | None = None) -> RunTicket:
        """Start `net` now (parallel) or after the owner's previous run of it (serial)."""
        self._advance_to(self.clock())
        ticket = self._request(Run(net, owner, priority, dict(args or {}), None, mode))
        self._settle()
        self._flush()
        return ticket

    def request_kill(self, target: int | str, *, owner: str = "host",
                     priority: int = 0) -> list[int]:
        """Kill an instance (by id) or every instance of a net (by name) that `owner` may
        kill; returns the killed ids. Refusals are reported as `refused` statuses."""
        self._advance_to(self.clock())
        victims = [i for i in list(self._instances.values())
                   if (i.id == target if isinstance(target, int) else i.prog.name == target)]
        if not isinstance(target, int):
            for key in [k for k in self._serial if k[0] == owner and k[1] == target]:
                del self._serial[key]
        killed: list[int] = []
        for inst in victims:
            if not inst.alive:
                continue
            if inst.owner == owner or priority > inst.priority:
                # Killed from outside: its parent (the selector) must learn it is over, or it
                # would wait for the deadline with no behaviour commanding the car.
                self._retire(inst, "killed", f"killed by {owner}", notify_parent=True)
                killed.append(inst.id)
            else:
                self._status("refused", inst, detail=f"{owner} (priority {priority}) may not "
                             f"kill it (owner {inst.owner}, priority {inst.priority})")
        self._settle()
        self._flush()
        return killed

    def on_message(self, topic: str, data: Any) -> None:
        """Deliver one message (a plain nested dict) received on `topic`."""
        self._advance_to(self.clock())
        self.stats["messages"] += 1
        self._deliver(topic, data)
        self._settle()
        self._flush()  # also after timers that expired just before the message

    def _deliver(self, topic: str, data: Any) -> None:
        keys = self._values.topic_keys.get(topic)
        if not keys:
            self.stats["ignored_messages"] += 1
            return
        if not isinstance(data, dict):
            self.stats["malformed_messages"] += 1
            return
        bad = non_finite(data)
        if bad is not None:
            self._refuse(topic, f"{path_text(bad)} is {data_at(data, bad)!r}, not a finite "
                         "number", list(keys))
            return
        # A message missing a field the nets decide on is refused for that event: it never
        # becomes its latest value (counted like any missing field).
        complete = [k for k in keys if self._values.complete(k, data)]
        self.stats["missing_field"] += len(keys) - len(complete)
        broken = [(k, r) for k in complete if k[4] for r in k[4] if not in_range(r, data)]
        if broken:
            self._refuse(topic, "; ".join(dict.fromkeys(
                f"{path_text(r.path)} = {data_at(data, r.path)!r} is outside `valid {r}` of "
                f"{k[0]}" for k, r in broken)), [k for k, _ in broken])
            complete = [k for k in complete if k not in {k for k, _ in broken}]
        verdicts = {k: self._values.matches(k, data) for k in complete}
        matched = [k for k, ok in verdicts.items() if ok]
        for key, ok in verdicts.items():
            if ok is False:
                self._values.forget(key, data)
        if not matched:
            return
        self.stats["matched_messages"] += 1
        candidates: set[tuple[int, int]] = set()
        for key in matched:
            self._values.keep(key, data)
            for iid, name, about in self._follow.get(key, ()):
                self._follow_element(iid, name, about, data)
            candidates.update(self._listen.get(key, ()))
            by_element = self._listen_about.get(key)
            if by_element:
                about = self._values.abouts.get(key, ())
                element = at_path(data, about) if about else FAILED
                if element is not FAILED and _hashable(element):
                    candidates.update(by_element.get(element, ()))
            for iid in self._imm_watch.get(key, {}):
                self._mark_dirty(iid)
        for iid, ti in self._ordered(candidates):
            inst = self._instances.get(iid)
            if inst is None or not inst.alive or ti not in inst.enabled:
                continue
            t = inst.prog.transitions[ti]
            # The trigger reads the message itself (an instance activated for an element
            # otherwise reads its own element's latest report: the guard's match must see
            # the element this message is about).
            inst.scope.override_key, inst.scope.override_value = t.key, data
            try:
                if self._guard(inst, t):
                    self._fire(inst, t, {"kind": "message", "event": t.event, "topic": topic,
                                         "data": data})
            finally:
                inst.scope.override_key, inst.scope.override_value = None, None

    def _refuse(self, topic: str, reason: str, keys: list[BindingKey]) -> None:
        self.stats["invalid_values"] += 1
        self._emit_drop(Drop(topic, reason, tuple(sorted({k[0] for k in keys})), self.now))

    def _follow_element(self, iid: int, name: str, about: tuple[str, ...],
                        data: dict[str, Any]) -> None:
        """A report about the element an input follows replaces it (live distance)."""
        inst = self._instances.get(iid)
        if inst is None:
            return
        old = inst.scope.inputs.get(name)
        if isinstance(old, dict) and at_path(old, about) == at_path(data, about) \
                and at_path(data, about) is not FAILED:
            inst.scope.inputs[name] = data
            self._mark_dirty(iid)

    def advance(self, now: float | None = None) -> None:
        """Let time pass up to `now` (default: the clock), expiring due timers in order."""
        self._advance_to(self.clock() if now is None else now)
        self._flush()

    def next_deadline(self) -> float | None:
        return self._timers.next_deadline(self._instances)

    def subscriptions(self) -> dict[str, str]:
        return self._values.subscriptions()

    def receptive_topics(self) -> set[str]:
        return {t for t, n in self._receptive.items() if n > 0}

    def monitors(self) -> set[str]:
        return {self._monitors[t] for t in self.receptive_topics() if t in self._monitors}

    def instances(self) -> list[dict[str, Any]]:
        """A snapshot of every running instance, in start order."""
        return [i.snapshot() for i in self._instances.values()]

    def marking(self, net: str) -> list[tuple[str, ...]]:
        """The markings of the running instances of `net` (place names)."""
        return [i.prog.marking_names(i.marking) for i in self._instances.values()
                if i.prog.name == net]

    # ------------------------------------------------------------------ runs

    def _request(self, run: Run) -> RunTicket:
        key = (run.owner, run.net)
        if run.parent is not None and not run.keyed:
            # A new run: an old END is stale (a keyed run is one of several at once).
            run.parent.ended_pending = [e for e in run.parent.ended_pending if e[0] != run.net]
        if run.mode == "serial" and (self._running.get(key) or self._serial.get(key)):
            self._serial.setdefault(key, deque()).append(run)
            self._status_net("queued", run.net, run.owner, detail="waits for the previous run")
            return RunTicket(None, queued=True)
        return self._start(run)

    def _start(self, run: Run) -> RunTicket:
        prog = self._progs.get(run.net)
        error = ""
        if prog is None:
            error = f"no net {run.net!r} is loaded"
        elif run.parent is not None and (run.parent.depth + 1 > MAX_DEPTH):
            error = f"sub-nets nested deeper than {MAX_DEPTH}"
        elif run.parent is not None and not run.parent.alive:
            error = "its parent is no longer running"
        elif run.keyed and run.parent is not None and \
                child_running(run.parent)(run.net, run.key):
            error = f"it is already running for {run.key!r}"
        if prog is None or error:
            self.stats["run_errors"] += 1
            self._status_net("error", run.net, run.owner, detail=f"cannot run: {error}",
                             parent=run.parent)
            if run.parent is not None and run.parent.alive:
                # A run that cannot start counts as over at once: the selector goes back to
                # `select` (the default behaviour) instead of waiting out the deadline.
                run.parent.ended_pending.append((run.net, False))
                self._mark_dirty(run.parent.id)
            return RunTicket(None, error=error)
        iid = self._next_id
        self._next_id += 1
        scope = Scope(self._values.own_latest(prog, run.args),
                      self._params.get(prog.name, dict(prog.defaults)), dict(prog.globals),
                      run.args)
        inst = Instance(iid, prog, run.owner, run.parent, run.priority,
                         0 if run.parent is None else run.parent.depth + 1, scope)
        scope.child_marked = child_marked(inst)
        scope.child_running = child_running(inst)
        inst.key, inst.keyed = run.key, run.keyed
        inst.group = iid if prog.net.kind == "selector" else (
            run.parent.group if run.parent is not None else None)
        if prog.net.kind == "selector":
            self._arbiters[iid] = Arbiter()
        self._instances[iid] = inst
        for name, key, about in prog.follows:
            self._follow.setdefault(key, set()).add((iid, name, about))
        self._running[(run.owner, run.net)] = self._running.get((run.owner, run.net), 0) + 1
        if run.parent is not None:
            run.parent.children.append(inst)
        if self._values.subscribe(prog, +1):
            self._recept_changed = True
        inst.marking.update(prog.initial)
        for ti in range(len(prog.transitions)):
            self._update(inst, ti)
        self._status("started", inst)
        if run.deadline is not None:
            self._timers.start(inst, DEADLINE_TIMER, self.now + max(0.0, run.deadline))
        for p in prog.initial:
            self._entry(inst, p)
        if inst.alive and inst.marking & prog.end_places:
            self._retire(inst, "ended", "started in an END place")
        self._mark_dirty(iid)
        return RunTicket(iid)

    def _retire(self, inst: Instance, kind: Literal["ended", "killed"], detail: str = "",
                notify_parent: bool = False, deadline: bool = False) -> None:
        """End or kill `inst`. A kill runs the net's `finally` (its END place's entry
        actions) after its children's, so however a behaviour ends its monitors are switched
        off; `notify_parent` (a kill the parent did not ask for) tells the parent it is over."""
        if not inst.alive:
            return
        if kind == "killed":
            for child in list(inst.children):
                self._retire(child, "killed", f"its parent {inst.label} was killed")
            inst.dying = True
            self._run_finally(inst)
        inst.alive = False
        arbiter = self._arbiters.get(inst.group) if inst.group is not None else None
        if arbiter is not None:
            arbiter.withdraw(inst.id)
        self._requested.pop(inst.id, None)
        if inst.group == inst.id:
            del self._arbiters[inst.id]  # the selector is gone: nothing left to arbitrate
        for child in list(inst.children):
            self._retire(child, "killed", f"its parent {inst.label} {kind}")
        for ti in list(inst.enabled):
            self._disable(inst, inst.prog.transitions[ti])
        inst.timers.clear()
        inst.timer_place.clear()
        inst.fresh.clear()
        for name, followed, about in inst.prog.follows:
            followers = self._follow.get(followed)
            if followers is not None:
                followers.discard((inst.id, name, about))
                if not followers:
                    del self._follow[followed]
        if self._values.subscribe(inst.prog, -1):
            self._recept_changed = True
        del self._instances[inst.id]
        key = (inst.owner, inst.prog.name)
        self._running[key] -= 1
        if not self._running[key]:
            del self._running[key]
        for k in [k for k in self._serial if k[0] == inst.label]:
            del self._serial[k]  # queued runs of a finished owner never start
        self._status(kind, inst, detail=detail)
        parent = inst.parent
        if parent is not None:
            if inst in parent.children:
                parent.children.remove(inst)
            if (kind == "ended" or notify_parent) and parent.alive:
                parent.ended_pending.append((inst.prog.name, deadline))
                self._mark_dirty(parent.id)
        queue = self._serial.get(key)
        if queue:
            self._pending.append((queue.popleft(), True))
            if not queue:
                del self._serial[key]

    def _run_finally(self, inst: Instance) -> None:
        """The `finally` of a killed instance: the publishes and assignments of its END
        place(s). Runs, timers and kills are skipped: a dying instance owns none of them."""
        for p in sorted(inst.prog.end_places):
            if p in inst.marking:
                continue  # END is already marked: its entry actions ran when it was
            for a in inst.prog.places[p].entry:
                if isinstance(a, (XPublish, XSet)):
                    self._act(inst, a, None)

    # ------------------------------------------------------------------ firing

    def _fire(self, inst: Instance, t: XTransition, trigger: dict[str, Any]) -> None:
        self.stats["fired"] += 1
        before = set(inst.marking)
        for p in t.inputs:
            inst.marking.discard(p)
            # An internal transition (`stay`) does not leave its state: its timers run on.
            for timer in [k for k, v in inst.timer_place.items() if v == p and not t.internal]:
                inst.cancel(timer)
        for p in t.outputs:
            if p in inst.marking:
                self.stats["unsafe_markings"] += 1
            inst.marking.add(p)
        for p in set(t.inputs) | set(t.outputs):
            for ti in inst.prog.consumers[p]:
                self._update(inst, ti)
        self._status("evolved", inst, transition=t.name, trigger=trigger)
        for a in t.actions:
            self._act(inst, a, None)
        for p in t.outputs:
            if inst.alive and not t.internal and (p not in before or p in t.inputs):
                self._entry(inst, p)
        if inst.alive and inst.marking & inst.prog.end_places:
            self._retire(inst, "ended")
        elif inst.alive:
            self._mark_dirty(inst.id)

    def _entry(self, inst: Instance, p: int) -> None:
        for a in inst.prog.places[p].entry:
            if inst.alive:
                self._act(inst, a, p)

    def _act(self, inst: Instance, a: XAction, place: int | None) -> None:
        if isinstance(a, XPublish):
            self._publish(inst, a)
        elif isinstance(a, XSet):
            value = self._eval(inst, a.value)
            if value is not FAILED:
                inst.scope.globals[a.name] = value
                self._mark_dirty(inst.id)
        elif isinstance(a, XStartTimer):
            seconds = self._eval(inst, a.seconds)
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
                self._status("error", inst, detail=f"timer {a.timer!r}: duration is not a number")
                seconds = 0.0
            elif not (math.isfinite(seconds) and seconds > 0):
                # Computed at run time (literals and parameters are refused before): the
                # timer expires at once, and the rule's author learns of it.
                self._status("error", inst, detail=f"timer {a.timer!r}: {seconds!r} s is not a "
                             "positive duration; it expires at once")
                seconds = 0.0
            self._timers.start(inst, a.timer, self.now + max(0.0, float(seconds)))
            if place is None:
                inst.timer_place.pop(a.timer, None)
            else:
                inst.timer_place[a.timer] = place
        elif isinstance(a, XCancelTimer):
            inst.cancel(a.timer)
        elif isinstance(a, XRun):
            self._run_action(inst, a)
        elif isinstance(a, XKill):
            self._kill_action(inst, a)

    def _run_action(self, inst: Instance, a: XRun) -> None:
        args = {}
        for name, fn in a.args:
            value = self._eval(inst, fn)
            if value is not FAILED:
                args[name] = value
        run = Run(a.net, inst.label, inst.priority, args, inst, a.mode)
        if a.key is not None:
            key = self._eval(inst, a.key)
            if key is FAILED:
                self._status("error", inst, detail=f"run {a.net!r}: its key cannot be "
                             "computed; not started")
                return
            run.key, run.keyed = key, True
        if a.deadline is not None:
            seconds = self._eval(inst, a.deadline)
            if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) \
                    or not math.isfinite(seconds):
                self._status("error", inst, detail=f"run {a.net!r}: its deadline is not a "
                             "number; it runs under a deadline of 0 s")
                seconds = 0.0
            run.deadline = float(seconds)
        self._pending.append((run, False))

    def _kill_action(self, inst: Instance, a: XKill) -> None:
        targets = [c for c in inst.children if c.prog.name == a.net]
        if a.unless is not None:
            spared = []
            for child in targets:
                # `unless` reads the marking of the instance it may spare.
                inst.scope.child_marked = child_marked(inst, child)
                try:
                    value = self._eval(inst, a.unless)
                finally:
                    inst.scope.child_marked = child_marked(inst)
                if value is True:
                    spared.append(child)
            targets = [c for c in targets if c not in spared]
            if not targets:
                return
        else:
            self._serial.pop((inst.label, a.net), None)
            inst.ended_pending = [n for n in inst.ended_pending if n[0] != a.net]
            self._pending = deque(r for r in self._pending
                                  if not (r[0].parent is inst and r[0].net == a.net))
        for child in targets:
            self._retire(child, "killed", f"killed by {inst.label}")

    def _publish(self, inst: Instance, a: XPublish) -> None:
        fields = self._fields(inst, a)
        motion = inst.prog.motion.get(a.command)
        if motion is not None:
            self._envelope(inst, a.command, motion, fields)
        arbiter = self._arbiters.get(inst.group) if inst.group is not None else None
        if motion is not None and arbiter is not None:
            if inst.dying:
                self._status("error", inst, detail=f"command {a.command!r} from its finally "
                             "is not sent: a behaviour's motion request ends with it")
                return
            role, path, _ = motion
            value = at_path(fields, path) if path else 0.0
            if value is FAILED or isinstance(value, bool) or \
                    not isinstance(value, (int, float)):
                self._status("error", inst, detail=f"command {a.command!r} has no "
                             f"{'.'.join(path)}: not a motion request")
                return
            arbiter.request(inst.id, role, a.command, a.topic, a.type, fields, float(value))
            self._requested[inst.id] = a
            return
        self.stats["effects"] += 1
        self._emit_effect(Effect(a.topic, a.type, fields, a.command, inst.prog.name, inst.id,
                                 self.now))

    def _envelope(self, inst: Instance, command: str,
                  motion: tuple[str, tuple[str, ...], tuple[float, float] | None],
                  fields: dict[str, Any], quiet: bool = False) -> None:
        """Bring a motion command's field into its declared envelope (car.rl `motion
        go(data in 0..40)`): a speed above the vehicle's maximum or below 0, a stop line
        beyond the map's horizon, as Autoware's vehicle_cmd_gate limits what it passes on."""
        _, path, bounds = motion
        if bounds is None or not path:
            return
        value = at_path(fields, path)
        if value is FAILED or isinstance(value, bool) or not isinstance(value, (int, float)):
            return
        inside = min(max(float(value), bounds[0]), bounds[1])
        if inside == value:
            return
        box = fields
        for part in path[:-1]:
            box = box[part]
        box[path[-1]] = inside
        if not quiet:
            self.stats["envelope"] += 1
            self._status("error", inst, detail=f"command {command!r}: {'.'.join(path)} = "
                         f"{value!r} is outside its envelope {bounds[0]:g}..{bounds[1]:g}; "
                         f"{inside!r} is sent")

    def _arbitrate(self) -> None:
        """Send what the arbitration of each selector's requests decided in this step."""
        for arbiter in list(self._arbiters.values()):
            for d in arbiter.decide(self._live):
                r = d.request
                owner = self._instances.get(r.instance)
                self.stats["effects"] += 1
                self._emit_effect(Effect(r.topic, r.type, d.fields, r.command,
                                         owner.prog.name if owner else "", r.instance,
                                         self.now))

    def _live(self, r: Request) -> tuple[float, dict[str, Any]]:
        """A stop request's distance and fields now: its fields recomputed in its instance
        (`element.distance` follows the element's reports)."""
        inst = self._instances.get(r.instance)
        cmd = self._requested.get(r.instance)
        motion = None if inst is None else inst.prog.motion.get(r.command)
        if inst is None or cmd is None or motion is None:
            return r.value, r.fields
        fields = self._fields(inst, cmd, quiet=True)
        self._envelope(inst, r.command, motion, fields, quiet=True)
        value = at_path(fields, motion[1])
        if value is FAILED or isinstance(value, bool) or not isinstance(value, (int, float)):
            return r.value, r.fields
        return float(value), fields

    def _fields(self, inst: Instance, a: XPublish, quiet: bool = False) -> dict[str, Any]:
        fields: dict[str, Any] = {}
        for path, fn in a.fields:
            value = self._eval(inst, fn)
            if value is not FAILED and non_finite(value) is not None:
                value = FAILED  # an overflow or a bad parameter: never sent to the car
            if value is FAILED:
                if quiet:
                    continue
                self.stats["field_errors"] += 1
                self._status("error", inst, detail=f"command {a.command!r}: field "
                             f"{'.'.join(path)!r} could not be computed and is left out")
                continue
            if isinstance(value, (dict, list)):
                value = copy.deepcopy(value)  # a host may convert it in place: keep ours intact
            box = fields
            for part in path[:-1]:
                nxt = box.setdefault(part, {})
                box = nxt if isinstance(nxt, dict) else {}
            box[path[-1]] = value
        return fields

    def _eval(self, inst: Instance, fn: Callable[[Scope], Value]) -> Value:
        try:
            return fn(inst.scope)
        except EvalError as exc:
            self.stats[exc.reason] += 1
            return FAILED

    def _guard(self, inst: Instance, t: XTransition) -> bool:
        if t.guard is None:
            return True
        self.stats["guards_evaluated"] += 1
        value = self._eval(inst, t.guard)
        if value is FAILED:
            return False
        if not isinstance(value, bool):
            self.stats["type_error"] += 1
            return False
        return value

    def _ordered(self, cands: Iterable[tuple[int, int]]) -> list[tuple[int, int]]:
        def key(c: tuple[int, int]) -> tuple[int, int, int, int]:
            inst = self._instances.get(c[0])
            if inst is None:
                return (0, c[0], 0, c[1])
            order = inst.prog.transitions[c[1]].order
            return (-inst.priority, c[0], order[0], order[1])
        return sorted(cands, key=key)

    # ------------------------------------------------------------------ enabled index

    def _update(self, inst: Instance, ti: int) -> None:
        t = inst.prog.transitions[ti]
        now = all(p in inst.marking for p in t.inputs)
        if now and ti not in inst.enabled:
            inst.enabled.add(ti)
            if t.kind == "message" and t.key is not None:
                element = self._own_element(inst, t)
                if element is FAILED:
                    self._listen.setdefault(t.key, set()).add((inst.id, ti))
                else:
                    self._about_slot[(inst.id, ti)] = element
                    self._listen_about.setdefault(t.key, {}).setdefault(element, set()).add(
                        (inst.id, ti))
                self._receptive_count(t.key[1], +1)
                if t.current:
                    inst.fresh.add(ti)
                    self._mark_dirty(inst.id)
            elif t.kind == "immediate":
                self._imm.setdefault(inst.id, set()).add(ti)
                for k in t.reads:
                    w = self._imm_watch.setdefault(k, {})
                    w[inst.id] = w.get(inst.id, 0) + 1
        elif not now and ti in inst.enabled:
            self._disable(inst, t)

    def _disable(self, inst: Instance, t: XTransition) -> None:
        inst.enabled.discard(t.index)
        inst.fresh.discard(t.index)
        if t.kind == "message" and t.key is not None:
            slot = (inst.id, t.index)
            if slot in self._about_slot:
                element = self._about_slot.pop(slot)
                by_element = self._listen_about[t.key]
                by_element[element].discard(slot)
                if not by_element[element]:
                    del by_element[element]
                if not by_element:
                    del self._listen_about[t.key]
            else:
                listeners = self._listen[t.key]
                listeners.discard(slot)
                if not listeners:
                    del self._listen[t.key]
            self._receptive_count(t.key[1], -1)
        elif t.kind == "immediate":
            imm = self._imm[inst.id]
            imm.discard(t.index)
            if not imm:
                del self._imm[inst.id]
            for k in t.reads:
                w = self._imm_watch[k]
                w[inst.id] -= 1
                if not w[inst.id]:
                    del w[inst.id]
                if not w:
                    del self._imm_watch[k]

    def _own_element(self, inst: Instance, t: XTransition) -> Any:
        """The element a transition of `inst` hears messages about, or FAILED (any)."""
        if t.own_element is None or t.key is None or t.key not in self._values.abouts:
            return FAILED
        name, path = t.own_element
        element = at_path(inst.scope.inputs.get(name), path)
        return element if element is not FAILED and _hashable(element) else FAILED

    def _receptive_count(self, topic: str, delta: int) -> None:
        n = self._receptive.get(topic, 0) + delta
        if n in (0, 1):
            self._recept_changed = True
        if n:
            self._receptive[topic] = n
        else:
            self._receptive.pop(topic, None)

    # ------------------------------------------------------------------ time and follow-ups

    def _advance_to(self, now: float) -> None:
        while True:
            deadline = self.next_deadline()
            if deadline is None or deadline > now:
                break
            self.now = max(self.now, deadline)
            self._expire(self._timers.pop())
            self._settle()
        self.now = max(self.now, float(now))

    def _expire(self, entry: TimerEntry) -> None:
        inst = self._instances[entry[2]]
        timer = entry[3]
        inst.cancel(timer)
        self.stats["timer_expiries"] += 1
        if timer == DEADLINE_TIMER:
            runner = inst.parent.label if inst.parent is not None else inst.owner
            self._retire(inst, "killed", f"killed by {runner}: the deadline of its run "
                         "passed", notify_parent=True, deadline=True)
            return
        ready = [ti for ti in inst.prog.timeouts.get(timer, ()) if ti in inst.enabled]
        if not ready:
            self.stats["dropped_expiries"] += 1
        for ti in ready:
            t = inst.prog.transitions[ti]
            if inst.alive and ti in inst.enabled and self._guard(inst, t):
                self._fire(inst, t, {"kind": "timeout", "timer": timer})

    def _mark_dirty(self, iid: int) -> None:
        if iid not in self._dirty_set:
            self._dirty_set.add(iid)
            heapq.heappush(self._dirty, iid)

    def _settle(self) -> None:
        """Immediate follow-ups: pending runs, END notifications, immediate transitions and
        timers due now, until nothing more can happen at this instant."""
        fired: dict[int, int] = {}
        while True:
            if self._pending:
                run, dequeued = self._pending.popleft()
                if dequeued:
                    self._start(run)
                else:
                    self._request(run)
                continue
            if self._dirty:
                iid = heapq.heappop(self._dirty)
                self._dirty_set.discard(iid)
                inst = self._instances.get(iid)
                if inst is not None and self._follow_up(inst, fired):
                    self._mark_dirty(iid)
                continue
            deadline = self.next_deadline()
            if deadline is not None and deadline <= self.now:
                self._expire(self._timers.pop())
                continue
            self._arbitrate()
            return

    def _follow_up(self, inst: Instance, fired: dict[int, int]) -> bool:
        """Fire one ready immediate or END transition of `inst`; True when one fired."""
        if fired.get(inst.id, 0) >= MAX_FOLLOWUPS:
            return False
        for child, deadline in list(inst.ended_pending):
            # A run killed at its deadline goes to a deadline transition, else to its END's.
            taking = inst.prog.ended.get((child, deadline)) or inst.prog.ended.get(
                (child, False), ())
            for ti in taking:
                t = inst.prog.transitions[ti]
                if ti in inst.enabled and self._guard(inst, t):
                    inst.ended_pending.remove((child, deadline))
                    self._fire(inst, t, {"kind": "ended", "net": child,
                                         **({"deadline": True} if deadline else {})})
                    return True
        for ti in sorted(inst.fresh, key=lambda i: inst.prog.transitions[i].order):
            # A `current` transition just enabled: the monitor's latest report counts as if
            # it arrived now (a "safe" reported before the behaviour started waiting).
            inst.fresh.discard(ti)
            t = inst.prog.transitions[ti]
            value = inst.scope.latest.get(t.key) if t.key is not None else None
            if ti in inst.enabled and value is not None and self._guard(inst, t):
                self._fire(inst, t, {"kind": "message", "event": t.event, "topic": t.key[1]
                                     if t.key else "", "data": value, "current": True})
                return True
        for ti in sorted(self._imm.get(inst.id, ()),
                         key=lambda i: inst.prog.transitions[i].order):
            t = inst.prog.transitions[ti]
            if self._guard(inst, t):
                fired[inst.id] = fired.get(inst.id, 0) + 1
                if fired[inst.id] >= MAX_FOLLOWUPS:
                    self.stats["livelocks"] += 1
                    self._status("error", inst, detail=f"livelock: {MAX_FOLLOWUPS} immediate "
                                 "firings without waiting; stopped until the next event")
                    return False
                self._fire(inst, t, {"kind": "immediate"})
                return True
        return False

    # ------------------------------------------------------------------ reporting

    def _status(self, kind: StatusKind, inst: Instance, transition: str = "",
                trigger: dict[str, Any] | None = None, detail: str = "") -> None:
        self._emit_status(Status(kind, self.now, inst.prog.name, inst.id, inst.owner,
                                 inst.parent.id if inst.parent else None, transition, trigger,
                                 inst.prog.marking_names(inst.marking), detail))

    def _status_net(self, kind: StatusKind, net: str, owner: str, detail: str,
                    parent: Instance | None = None) -> None:
        self._emit_status(Status(kind, self.now, net, None, owner,
                                 parent.id if parent else None, detail=detail))

    def _flush(self) -> None:
        if not self._recept_changed:
            return
        self._recept_changed = False
        subs = self.subscriptions()
        listen = self.receptive_topics()
        if subs == self._announced_subs and listen == self._announced_listen:
            return
        old_subs, old_listen = self._announced_subs, self._announced_listen
        self._announced_subs, self._announced_listen = subs, listen
        self._emit_recept(Receptivity.between(old_subs, subs, old_listen, listen, self._monitors))


def _hashable(value: Any) -> bool:
    return isinstance(value, (bool, int, float, str)) and not (
        isinstance(value, float) and math.isnan(value))


__all__ = ["Drop", "Effect", "Engine", "ParamError", "ProgramError", "Receptivity", "RunTicket",
           "Status", "resolve_params"]
