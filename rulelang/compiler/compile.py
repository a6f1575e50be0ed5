"""Rule files to nets: load and resolve imports, then lower each behaviour to a `Net`.

The driver (`compile_paths`) reads every rule file, parses it, builds the interface the
rules import, lowers each behaviour and task, and generates the selector from the
behaviours' activations. It collects every diagnostic; nets with errors are not returned.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from rulecore import netmodel as nm
from rulecore.bindings import topic_problem
from rulecore.diagnostics import Diagnostic, Sink, Span, source_name, source_root
from rulecore.messages import hint_for, make
from rulecore.schemas import FieldType, is_message_type_name
from rulelang.compiler.lower import (
    ANY,
    BOOL,
    FLOAT,
    INT,
    STRING,
    Interface,
    Lowerer,
    Scope,
    literal_type,
)
from rulelang.language import ast
from rulelang.language.parser import parse

RULE_SUFFIX = ".rl"
DEFAULT_DEADLINE = 120.0  # s the selector waits for a behaviour's END when it gives none
END = "END"
SELECTOR = "selector"

_SCALARS: dict[str, FieldType] = {"bool": BOOL, "int": INT, "float": FLOAT, "string": STRING}


@dataclass
class CompileResult:
    nets: list[nm.Net] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # display path -> text
    roots: dict[str, Path] = field(default_factory=dict)  # display path -> its rules root
    rule_files: list[str] = field(default_factory=list)  # files that hold a behaviour/task
    interface: Interface = field(default_factory=Interface)

    @property
    def ok(self) -> bool:
        return not any(d.severity == "error" for d in self.diagnostics)


def display_path(path: Path) -> str:
    """Paths in diagnostics and source maps: relative to the rules root (see
    `rulecore.diagnostics.source_name`), so that no output depends on the working folder."""
    return source_name(path)


def collect_rule_files(paths: list[Path], sink: Sink) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob(f"*{RULE_SUFFIX}"))
            if not found:
                sink.add(make("no-rules", None, path=str(p)))
            files += found
        elif p.is_file():
            files.append(p)
        else:
            sink.add(make("io-error", None, path=str(p), message="no such file or folder"))
    return list({f.resolve(): f for f in files}.values())


# =========================================================================== loading


@dataclass
class _Loaded:
    path: Path
    display: str
    tree: ast.RuleFile | None


class _Loader:
    """Reads and parses files once each, following imports."""

    def __init__(self, sink: Sink, result: CompileResult) -> None:
        self.sink = sink
        self.result = result
        self.files: dict[Path, _Loaded] = {}

    def load(self, path: Path) -> _Loaded:
        key = path.resolve()
        if key in self.files:
            return self.files[key]
        display = display_path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            self.sink.add(make("io-error", None, path=display, message=str(exc)))
            self.files[key] = _Loaded(path, display, None)
            return self.files[key]
        self.result.sources[display] = text
        self.result.roots[display] = source_root(path)
        parsed = parse(text, display)
        self.sink.extend(parsed.diagnostics)
        self.files[key] = _Loaded(path, display, parsed.file)
        return self.files[key]

    def interfaces_of(self, loaded: _Loaded, stack: tuple[Path, ...] = ()) -> list[
            tuple[ast.Interface, Path]]:
        """The interfaces a file imports, transitively, in import order."""
        out: list[tuple[ast.Interface, Path]] = []
        if loaded.tree is None:
            return out
        for imp in loaded.tree.imports:
            target = loaded.path.parent / f"{imp.name.name}{RULE_SUFFIX}"
            if target.resolve() in stack:
                self.sink.add(make("import-cycle", imp.name.span, name=imp.name.name))
                continue
            if not target.is_file():
                self.sink.add(make("import-not-found", imp.name.span, name=imp.name.name,
                                   file=display_path(target)))
                continue
            dep = self.load(target)
            out += self.interfaces_of(dep, stack + (loaded.path.resolve(),))
            if dep.tree is not None:
                out += [(u, dep.path) for u in dep.tree.units if isinstance(u, ast.Interface)]
        return out


def _build_interface(decls: list[tuple[ast.Interface, Path]], sink: Sink) -> Interface:
    iface = Interface()
    seen_units: set[int] = set()
    first: dict[tuple[str, str], Span] = {}
    for unit, path in decls:
        if id(unit) in seen_units:
            continue
        seen_units.add(id(unit))
        for src in unit.messages_from:
            seen = len(iface.schemas.problems)
            iface.schemas.add_package_dir(path.parent / src.value)
            for problem in iface.schemas.problems[seen:]:
                sink.add(make("bad-msg-file", src.span, problem=problem))
        for ev in unit.events:
            if _duplicate(("event", ev.name.name), ev.name.span, first, sink):
                continue
            _check_binding(ev.type, ev.topic, iface, sink)
            iface.events[ev.name.name] = nm.EventBinding(
                ev.name.name, ev.topic.name, ev.type.name, None, ev.module, _ref(ev.span),
                _qos(ev.qos, sink), _ranges(ev, iface, sink), _about(ev, iface, sink))
        for cmd in unit.commands:
            if _duplicate(("command", cmd.name.name), cmd.name.span, first, sink):
                continue
            _check_binding(cmd.type, cmd.topic, iface, sink)
            iface.commands[cmd.name.name] = nm.CommandBinding(
                cmd.name.name, cmd.topic.name, cmd.type.name, cmd.module, _ref(cmd.span),
                _qos(cmd.qos, sink))
    _check_topic_qos(iface, sink)
    # `where` filters are lowered once every event is known (they may read other events).
    for unit, _ in decls:
        for ev in unit.events:
            binding = iface.events.get(ev.name.name)
            if ev.where is None or binding is None or binding.source != _ref(ev.span):
                continue
            lowerer = Lowerer(Scope(iface, own_event=ev.name.name), sink)
            iface.events[ev.name.name] = dataclasses.replace(
                binding, where=lowerer.guard(ev.where))
    for unit in {id(u): u for u, _ in decls}.values():  # an interface imported by many files
        for decl in unit.properties:
            prop = _system_property(decl, iface, sink)
            if prop is not None:
                iface.properties.append(prop)
    return iface


def _system_property(p: ast.PropertyDecl, iface: Interface, sink: Sink
                     ) -> nm.NeverSendAfter | None:
    """A property declared in the interface: of the whole executive, so it speaks of events and
    commands (every net's), not of one net's states."""
    if not isinstance(p, ast.NeverSendProp):
        sink.add(make("system-property-kind", p.span, name=p.name.name))
        return None
    ok = True
    if p.command.name not in iface.commands:
        ok = False
        sink.add(make("unknown-command", p.command.span, name=p.command.name,
                      hint=hint_for(p.command.name, list(iface.commands), "commands")))
    for ev in (*p.after, *p.until):
        if ev.name not in iface.events:
            ok = False
            sink.add(make("unknown-event", ev.span, name=ev.name,
                          hint=hint_for(ev.name, list(iface.events), "events")))
    if not ok:
        return None
    return nm.NeverSendAfter(p.name.name, p.command.name, tuple(e.name for e in p.after),
                             tuple(e.name for e in p.until), _ref(p.span))


def _check_topic_qos(iface: Interface, sink: Sink) -> None:
    """The dispatcher has one endpoint per topic: bindings that share a topic (events split
    by `where`) must agree on its QoS."""
    for bindings in (list(iface.events.values()), list(iface.commands.values())):
        first: dict[str, nm.EventBinding | nm.CommandBinding] = {}
        for b in bindings:
            other = first.setdefault(b.topic, b)
            if other is not b and (other.qos or nm.Qos()).resolved() != \
                    (b.qos or nm.Qos()).resolved() and b.source is not None:
                sink.add(make("bad-qos", Span.point(b.source.file, b.source.line,
                                                    b.source.col),
                              what=f"{b.name!r} and {other.name!r} share topic {b.topic} "
                              "with different QoS",
                              hint="the dispatcher has one endpoint per topic: give both the "
                              "same qos"))


def _qos(decl: ast.QosDecl | None, sink: Sink) -> nm.Qos | None:
    """A binding's `qos ...` clause as the net model's Qos; bad parts are reported and left
    at the profile's value."""
    if decl is None:
        return None
    profile = "default"
    if decl.profile is not None:
        if decl.profile.name in nm.QOS_PROFILES:
            profile = decl.profile.name
        else:
            sink.add(make("bad-qos", decl.profile.span,
                          what=f"unknown QoS profile {decl.profile.name!r}",
                          hint="profiles: " + ", ".join(nm.QOS_PROFILES)))
    values: dict[str, str | int] = {}
    for s in decl.settings:
        key, value = s.name.name, s.value.name
        if key not in nm.QOS_SETTINGS:
            sink.add(make("bad-qos", s.name.span, what=f"unknown QoS setting {key!r}",
                          hint="settings: " + ", ".join(nm.QOS_SETTINGS)))
        elif key in values:
            sink.add(make("bad-qos", s.name.span, what=f"QoS setting {key!r} is given twice",
                          hint="give each setting once"))
        elif key == "depth":
            if not value.isdigit() or not 1 <= int(value) <= nm.MAX_QOS_DEPTH:
                sink.add(make("bad-qos", s.value.span,
                              what=f"QoS depth {value!r} is not an integer in "
                              f"1..{nm.MAX_QOS_DEPTH}",
                              hint="the history depth: how many messages are kept, e.g. 10"))
            else:
                values[key] = int(value)
        elif value not in nm.QOS_SETTINGS[key]:
            sink.add(make("bad-qos", s.value.span, what=f"{key} {value!r} is not a QoS {key}",
                          hint=f"{key}: " + " or ".join(nm.QOS_SETTINGS[key])))
        else:
            values[key] = value
    depth = values.get("depth")
    return nm.Qos(profile, values.get("reliability"),  # type: ignore[arg-type]
                  values.get("durability"),  # type: ignore[arg-type]
                  depth if isinstance(depth, int) else None)


def _ranges(ev: ast.EventDecl, iface: Interface, sink: Sink) -> tuple[nm.FieldRange, ...]:
    """The event's `valid` conditions: a numeric field, a bound comparison, a finite number."""
    out: list[nm.FieldRange] = []
    for v in ev.valid:
        path = tuple(p.name for p in v.path)
        shown = repr(v.bound.value) if isinstance(v.bound, ast.String) else str(v.bound.value)
        text = f"{'.'.join(path)} {v.op} {shown}"
        if v.op not in nm.RANGE_OPS:
            sink.add(make("bad-valid-range", v.span, range=text,
                          problem="a range is a bound: use >=, >, <= or <"))
            continue
        bound = v.bound.value if isinstance(v.bound, ast.Number) else None
        if bound is None or not math.isfinite(bound):
            sink.add(make("bad-valid-range", v.bound.span, range=text,
                          problem="the bound must be a finite number"))
            continue
        if iface.schemas.knows(ev.type.name):
            t = iface.schemas.resolve(ev.type.name, path)
            if isinstance(t, str):
                bad = next((p for p in v.path if p.name == t), v.path[-1])
                sink.add(make("unknown-field", bad.span, type=ev.type.name, field=t, hint=None))
                continue
            if t.kind not in ("int", "float", "any") or t.array:
                sink.add(make("bad-valid-range", v.span, range=text,
                              problem=f"{'.'.join(path)} is {t.describe()}, not a number"))
                continue
        out.append(nm.FieldRange(path, v.op, float(bound)))
    return tuple(out)


def param_of(p: ast.ParamDecl, sink: Sink) -> nm.Param:
    """A declared parameter with its range (`in LOW..HIGH`): numbers, LOW <= HIGH, the default
    inside. A wrong range is reported and left out (the parameter then takes any value)."""
    kind = literal_type(p.value.value).kind
    param = nm.Param(p.name.name, kind, p.value.value, _ref(p.span))
    r = p.range
    if r is None:
        return param
    text = f"{_literal_text(r.low)}..{_literal_text(r.high)}"

    def bad(span: Span, problem: str) -> nm.Param:
        sink.add(make("bad-param-range", span, range=text, name=p.name.name, problem=problem))
        return param

    if kind not in ("int", "float"):
        return bad(r.span, f"{p.name.name!r} is a {kind}: only a number has a range")
    bounds = []
    for b in (r.low, r.high):
        if not isinstance(b, ast.Number) or not math.isfinite(b.value):
            return bad(b.span, "a bound must be a finite number")
        bounds.append(float(b.value))
    low, high = bounds
    if low > high:
        return bad(r.span, f"the low bound {_literal_text(r.low)} is above the high one")
    ranged = dataclasses.replace(param, range=(low, high))
    why = ranged.outside(p.value.value)
    if why is not None:
        return bad(p.value.span, f"the default {why}")
    return ranged


def _literal_text(lit: ast.Literal) -> str:
    if isinstance(lit, ast.String):
        return repr(lit.value)
    if isinstance(lit, ast.Bool):
        return str(lit.value).lower()
    return str(lit.value)


def _about(ev: ast.EventDecl, iface: Interface, sink: Sink) -> tuple[str, ...]:
    """The `about FIELD` path of an event, checked against its message type."""
    path = tuple(p.name for p in ev.about)
    if not path or not iface.schemas.knows(ev.type.name):
        return path
    found = iface.schemas.resolve(ev.type.name, path)
    if isinstance(found, str) or found.kind not in ("int", "string"):
        fields = list(iface.schemas.fields(ev.type.name))
        sink.add(make("about-not-a-field", ev.about[0].span, field=".".join(path),
                      type=ev.type.name, hint=hint_for(path[-1], fields, "fields")))
        return ()
    return path


def _duplicate(key: tuple[str, str], span: Span, first: dict[tuple[str, str], Span],
               sink: Sink) -> bool:
    if key in first:
        sink.add(make("duplicate-name", span, what=key[0], name=key[1], first=str(first[key])))
        return True
    first[key] = span
    return False


def _check_binding(type_: ast.Ident, topic: ast.Ident, iface: Interface, sink: Sink) -> None:
    if not is_message_type_name(type_.name):
        sink.add(make("bad-message-type", type_.span, type=type_.name))
    elif not iface.schemas.knows(type_.name):
        sink.add(make("unknown-message-type", type_.span, type=type_.name))
    problem = topic_problem(topic.name, interface=True)
    if problem:
        sink.add(make("bad-topic", topic.span, topic=topic.name, hint=problem))


def _ref(span: Span | None) -> nm.SourceRef | None:
    return None if span is None else nm.SourceRef(span.file, span.line, span.col)


# =========================================================================== behaviours


@dataclass
class NetSignature:
    """What other nets need to know of a behaviour before it is lowered."""

    name: str
    kind: str
    inputs: dict[str, FieldType]
    forever: bool


class _NetBuilder:
    """Lowers one behaviour or task to a net."""

    def __init__(self, b: ast.Behaviour, iface: Interface, nets: dict[str, NetSignature],
                 sink: Sink, source_file: str) -> None:
        self.b = b
        self.iface = iface
        self.nets = nets
        self.sink = sink
        self.source_file = source_file
        self.name = b.name.name
        self.scope = Scope(iface)
        self.lowerer = Lowerer(self.scope, sink)
        self.used_commands: set[str] = set()
        self.started_timers: set[str] = set()
        self.awaited_timers: list[ast.Ident] = []
        # Where each timer is started: in the entry of which states, or by a transition.
        self.entry_timers: dict[str, set[str]] = {}
        self.action_timers: set[str] = set()
        self._entry_of: str | None = None  # the state whose entry is being lowered
        self.timeouts: list[tuple[ast.Ident, tuple[str, ...]]] = []  # timer, source states
        self.transitions: list[nm.Transition] = []
        self.transition_names: set[str] = set()
        # The input that holds the element the behaviour was activated for, and the field
        # naming it: (input, field path), or None (no activation about an element).
        self.element: tuple[str, tuple[str, ...]] | None = None

    # ------------------------------------------------------------------ declarations

    def declare(self) -> None:
        first: dict[tuple[str, str], Span] = {}
        for p in self.b.params:
            if not _duplicate(("parameter", p.name.name), p.name.span, first, self.sink):
                self.scope.params[p.name.name] = literal_type(p.value.value)
        for v in self.b.variables:
            if not _duplicate(("variable", v.name.name), v.name.span, first, self.sink):
                self.scope.globals[v.name.name] = literal_type(v.value.value)
        for i in self.b.inputs:
            if not _duplicate(("input", i.name.name), i.name.span, first, self.sink):
                self.scope.inputs[i.name.name] = input_type(i, self.iface, self.sink)
        for what, names in (("parameter", self.scope.params), ("variable", self.scope.globals),
                            ("input", self.scope.inputs)):
            for n in names:
                if n in self.iface.events:
                    decls: list[ast.ParamDecl | ast.VarDecl | ast.InputDecl] = [
                        *self.b.params, *self.b.variables, *self.b.inputs]
                    span = next(d.name.span for d in decls if d.name.name == n)
                    self.sink.add(make("duplicate-name", span, what=what, name=n,
                                       first=str(self.iface.events[n].source or "the interface")))
        for key, span in self.b.repeated:
            self.sink.add(make("duplicate-name", span, what="declaration", name=key,
                               first=str(self.b.span)))
        self.element = self._own_element()

    def _own_element(self) -> tuple[str, tuple[str, ...]] | None:
        """The input that receives the activating message, when that event names an element
        (`about`): every reading about an element is matched against it, and it follows the
        activating event's reports about that element."""
        act = self.b.activate
        if self.b.kind != "behaviour" or act is None:
            return None
        binding = self.iface.events.get(act.event.name)
        if binding is None or not binding.about:
            return None
        given = {a.name.name for a in act.args}
        for name, t in self.scope.inputs.items():
            if name not in given and t.kind == "message" and t.message == binding.type:
                return name, binding.about
        for a in act.args:  # `with element = next_element`
            if isinstance(a.value, ast.Name) and a.value.dotted == act.event.name \
                    and a.name.name in self.scope.inputs:
                return a.name.name, binding.about
        return None

    # ------------------------------------------------------------------ lowering

    def build(self) -> nm.Net:
        self.declare()
        b = self.b
        states = {s.name.name: s for s in b.states}
        self._check_states(states)
        place_of = {n: nm.place_id(self.name, n) for n in states}
        place_of[END] = nm.place_id(self.name, END)
        # The initial states are marked when the net starts and their entry actions run in
        # that step: no start delay. (The paper opens every net with a 0.3 s `ini` wait for
        # ROS discovery; the dispatcher subscribes at load instead, see docs/dispatcher.md.)
        initial = {s.name.name for s in ([s for s in b.states if s.initial] or b.states[:1])}
        places: list[nm.Place] = []
        for s in b.states:
            self._entry_of = s.name.name
            places.append(nm.Place(place_of[s.name.name], s.name.name,
                                   initial=s.name.name in initial,
                                   entry=self.actions(s.entry), source=_ref(s.name.span)))
        self._entry_of = None
        for s in b.states:
            for clause in s.clauses:
                self.clause((s.name,), clause, place_of)
        for j in b.joins:
            for src in j.sources:
                if src.name not in states:
                    self._unknown_state(src, states)
            self.clause(j.sources, j.clause, place_of)
        uses_end = any(place_of[END] in t.outputs for t in self.transitions)
        if b.forever and uses_end:
            self.sink.add(make("forever-with-end", b.name.span, name=self.name))
        if not b.forever and not uses_end and b.states:
            self.sink.add(make("missing-end", b.name.span, name=self.name))
        if b.forever and b.finally_actions:
            self.sink.add(make("finally-on-forever", b.name.span, name=self.name))
        if uses_end or not b.forever:
            places.append(nm.Place(place_of[END], END, end=True,
                                   entry=self.actions(b.finally_actions),
                                   source=_ref(b.name.span)))
        for timer in self.awaited_timers:
            if timer.name not in self.started_timers:
                self.sink.add(make("unknown-timer", timer.span, name=timer.name,
                                   hint=hint_for(timer.name, self.started_timers,
                                                 "timers")))
        self._check_timers_running(place_of, places)
        activation = self.activation()
        if self.element is not None and b.activate is not None:
            self.scope.used_events.add(b.activate.event.name)  # the element input follows it
        if b.autostart is not None and b.kind == "behaviour":
            self.sink.add(make("autostart-on-behaviour", b.autostart))
        properties = tuple(p for p in (self.prop(p, states, place_of) for p in b.properties)
                           if p is not None)
        events = tuple(self.iface.events[e] for e in sorted(self.scope.used_events))
        commands = tuple(self.iface.commands[c] for c in sorted(self.used_commands))
        return nm.Net(
            name=self.name,
            kind="task" if b.kind == "task" else "behaviour",
            places=tuple(places),
            transitions=tuple(self.transitions),
            forever=b.forever,
            doc=b.doc,
            events=events,
            commands=commands,
            params=tuple(param_of(p, self.sink) for p in b.params),
            variables=tuple(
                [nm.Variable(v.name.name, literal_type(v.value.value).kind, v.value.value,
                             source=_ref(v.span)) for v in b.variables]
                + [nm.Variable(i.name.name, self.scope.inputs[i.name.name].kind, None,
                               self.scope.inputs[i.name.name].message, "input", _ref(i.span),
                               self._follows(i.name.name))
                   for i in b.inputs if i.name.name in self.scope.inputs]),
            activation=activation,
            properties=properties,
            source_file=self.source_file,
            source=_ref(b.span),
            autostart=b.autostart is not None,
        )

    def _follows(self, name: str) -> str:
        if self.element is None or self.element[0] != name or self.b.activate is None:
            return ""
        return self.b.activate.event.name

    def _check_states(self, states: dict[str, ast.State]) -> None:
        b = self.b
        first: dict[tuple[str, str], Span] = {}
        for s in b.states:
            if s.name.name == END:
                self.sink.add(make("end-is-reserved", s.name.span))
            else:
                _duplicate(("state", s.name.name), s.name.span, first, self.sink)
        if not b.states:
            self.sink.add(make("no-states", b.name.span, name=self.name))

    def _unknown_state(self, ident: ast.Ident, states: Iterable[str]) -> None:
        self.sink.add(make("unknown-state", ident.span, name=ident.name,
                           hint=hint_for(ident.name, [*states, END], "states")))

    def clause(self, sources: tuple[ast.Ident, ...], c: ast.OnClause,
               place_of: dict[str, str]) -> None:
        trigger, word = self.trigger(c)
        if isinstance(c.trigger, ast.TimeoutTrig):
            self.timeouts.append((c.trigger.timer, tuple(s.name for s in sources)))
        targets = []
        for t in c.targets:
            if t.name not in place_of:
                self._unknown_state(t, [k for k in place_of if k != END])
            else:
                targets.append(place_of[t.name])
        src_places = tuple(place_of[s.name] for s in sources if s.name in place_of)
        base = c.name.name if c.name else f"{'_'.join(s.name for s in sources)}_{word}"
        name = base
        if c.name is None and name in self.transition_names:
            name = f"{base}_to_{'_'.join(t.name for t in c.targets)}"
        n = 2
        while name in self.transition_names:
            if c.name is not None:
                self.sink.add(make("duplicate-name", c.name.span, what="transition",
                                   name=c.name.name, first="an earlier clause"))
            name, n = f"{base}_{n}", n + 1
        self._add_transition(name, src_places, tuple(targets), trigger, self.actions(c.actions),
                             c.priority or 0, _ref(c.span), c.abort)

    def _add_transition(self, name: str, inputs: tuple[str, ...], outputs: tuple[str, ...],
                        trigger: nm.Trigger, actions: tuple[nm.Action, ...], priority: int,
                        source: nm.SourceRef | None, abort: bool = False) -> None:
        self.transition_names.add(name)
        self.transitions.append(nm.Transition(nm.transition_id(self.name, name), name, inputs,
                                              outputs, trigger, actions, priority, source,
                                              abort))

    def trigger(self, c: ast.OnClause) -> tuple[nm.Trigger, str]:
        guard = self.lowerer.guard(c.guard) if c.guard is not None else None
        t = c.trigger
        if isinstance(t, ast.MessageTrig):
            if t.event.name not in self.iface.events:
                self.sink.add(make("unknown-event", t.event.span, name=t.event.name,
                                   hint=hint_for(t.event.name, list(self.iface.events),
                                                 "events")))
            else:
                self.scope.used_events.add(t.event.name)
            guard = self._own_element_only(guard, t.event.name)
            return nm.MessageTrigger(t.event.name, guard, t.current), t.event.name
        guard = self._own_element_only(guard, None)
        if isinstance(t, ast.TimeoutTrig):
            self.awaited_timers.append(t.timer)
            return nm.TimeoutTrigger(t.timer.name, guard), f"timeout_{t.timer.name}"
        if isinstance(t, ast.EndedTrig):
            self._check_net(t.net)
            return nm.EndedTrigger(t.net.name, guard), f"end_of_{t.net.name}"
        return nm.ImmediateTrigger(guard), "immediately"

    def _own_element_only(self, guard: nm.Expr | None, event: str | None) -> nm.Expr | None:
        """The guard, and-ed first with `E.about == element.id` for the triggering event and
        every event the guard reads that names an element: a reading about another element
        (a green for another light) never decides for this behaviour."""
        if self.element is None:
            return guard
        name, key = self.element
        read = [event] if event is not None else []
        read += [r.name for r in nm.refs_in(guard) if r.kind == "event"]
        matches: list[nm.Expr] = []
        for ev in dict.fromkeys(read):
            binding = self.iface.events.get(ev)
            if binding is not None and binding.about:
                matches.append(nm.Binary("==", nm.Ref("event", ev, binding.about),
                                         nm.Ref("input", name, key)))
        for m in reversed(matches):
            guard = m if guard is None else nm.Binary("and", m, guard)
        return guard

    def _check_net(self, ident: ast.Ident) -> bool:
        if ident.name == self.name:
            self.sink.add(make("self-run", ident.span, name=self.name))
            return False
        if ident.name not in self.nets:
            self.sink.add(make("unknown-net", ident.span, name=ident.name,
                               hint=hint_for(ident.name, list(self.nets), "nets")))
            return False
        return True

    def actions(self, actions: tuple[ast.Action, ...]) -> tuple[nm.Action, ...]:
        out: list[nm.Action] = []
        for a in actions:
            lowered = self.action(a)
            if lowered is not None:
                out.append(lowered)
        return tuple(out)

    def action(self, a: ast.Action) -> nm.Action | None:
        if isinstance(a, ast.Send):
            publish = self.lowerer.send(a)
            if publish is not None:
                self.used_commands.add(publish.command)
            return publish
        if isinstance(a, ast.SetVar):
            return self.lowerer.set_var(a)
        if isinstance(a, ast.StartTimer):
            self.started_timers.add(a.timer.name)
            if self._entry_of is not None:
                self.entry_timers.setdefault(a.timer.name, set()).add(self._entry_of)
            else:
                self.action_timers.add(a.timer.name)
            seconds = self.lowerer.seconds(a.seconds, "a timer")
            self.check_duration(f"timer {a.timer.name!r}", seconds, a.seconds.span)
            return nm.StartTimer(a.timer.name, seconds)
        if isinstance(a, ast.CancelTimer):
            self.awaited_timers.append(a.timer)
            return nm.CancelTimer(a.timer.name)
        if isinstance(a, ast.Run):
            args = self.lowerer.args(a.args)
            if self._check_net(a.net):
                wanted = self.nets[a.net.name].inputs
                for arg in a.args:
                    if arg.name.name not in wanted:
                        self.sink.add(make("unknown-name", arg.name.span, name=arg.name.name,
                                           hint=hint_for(arg.name.name, list(wanted),
                                                         f"inputs of {a.net.name}")))
            return nm.RunNet(a.net.name, args, a.mode)
        self._check_net(a.net)
        return nm.KillNet(a.net.name)

    def check_duration(self, what: str, seconds: nm.Expr, span: Span) -> None:
        """A literal or parameter default that is not a positive number of seconds."""
        decls = {p.name.name: p for p in self.b.params}
        known = nm.static_seconds(seconds, {n: p.value.value for n, p in decls.items()})
        if known is None or nm.positive_duration(known[0]):
            return
        value, param = known
        origin = "the number written here" if not param else \
            f"the default of parameter {param!r}, at {decls[param].span}"
        also = "" if not param else " (a deployment may override the default, never to 0 or less)"
        self.sink.add(make("duration-not-positive", span, what=what, value=value, origin=origin,
                           also=also))

    def _check_timers_running(self, place_of: dict[str, str], places: list[nm.Place]) -> None:
        """`on timeout T` in a state where T cannot be running: T is started only in the
        entry of other states (a timer started in a state's entry is cancelled when that state
        loses its token), none of which can be marked at the same time as this one."""
        together = _marked_together(places, self.transitions)
        for timer, sources in self.timeouts:
            starts = self.entry_timers.get(timer.name, set())
            if timer.name in self.action_timers or not starts or starts & set(sources):
                continue  # started by a transition (it runs on), never started (reported), here
            if together is None or any(
                    frozenset((place_of[p], place_of[src])) in together
                    for p in starts for src in sources if src in place_of):
                continue  # a parallel branch may hold it (or the net is too big to tell)
            where = ", ".join(repr(p) for p in sorted(starts))
            self.sink.add(make(
                "timer-not-running", timer.span, state=", ".join(sources), timer=timer.name,
                why=f"it is started only in the entry of {where}, and cancelled when that "
                    "state loses its token"))

    # ------------------------------------------------------------------ metadata

    def activation(self) -> nm.Activation | None:
        b = self.b
        if b.kind == "task":
            if b.activate is not None:
                self.sink.add(make("activation-on-task", b.activate.span))
            if b.interruptible is not None:
                self.sink.add(make("interrupt-on-task", b.interruptible.span))
            return None
        if b.activate is None:
            self.sink.add(make("no-activation", b.name.span, name=self.name))
            return None
        act = b.activate
        # The activation is evaluated by the selector: it sees events and parameters only.
        scope = Scope(self.iface, params=dict(self.scope.params))
        lowerer = Lowerer(scope, self.sink)
        if act.event.name not in self.iface.events:
            self.sink.add(make("unknown-event", act.event.span, name=act.event.name,
                               hint=hint_for(act.event.name, list(self.iface.events), "events")))
            return None
        guard = lowerer.guard(act.guard) if act.guard is not None else None
        deadline = lowerer.seconds(b.deadline, "a deadline") if b.deadline is not None \
            else nm.Const(DEFAULT_DEADLINE)
        if b.deadline is not None:
            self.check_duration("the deadline", deadline, b.deadline.span)
        args = list(lowerer.args(act.args))
        given = {a.name.name for a in act.args}
        event_type = self.iface.events[act.event.name].type
        for name, t in self.scope.inputs.items():
            if name not in given and t.kind == "message" and t.message == event_type:
                args.append((name, nm.Ref("event", act.event.name)))
        for a in act.args:
            if a.name.name not in self.scope.inputs:
                self.sink.add(make("unknown-name", a.name.span, name=a.name.name,
                                   hint=hint_for(a.name.name, list(self.scope.inputs), "inputs")))
        interruptible: Literal["never", "priority", "listed"] = "never"
        by: tuple[str, ...] = ()
        if b.interruptible is not None:
            interruptible = "priority" if b.interruptible.by_priority else "listed"
            by = tuple(n.name for n in b.interruptible.names)
            for n in b.interruptible.names:
                sig = self.nets.get(n.name)
                if sig is None or sig.kind != "behaviour" or n.name == self.name:
                    self.sink.add(make("interrupt-by-unknown", n.span, name=n.name, hint=hint_for(
                        n.name, [k for k, v in self.nets.items()
                                 if v.kind == "behaviour" and k != self.name], "behaviours")))
        states = {s.name.name for s in b.states}
        for s in b.uninterruptible:
            if s.name not in states:
                self._unknown_state(s, states)
        if b.uninterruptible and b.interruptible is None:
            self.sink.add(make("uninterruptible-without-interrupt", b.uninterruptible[0].span,
                               name=self.name))
        return nm.Activation(nm.MessageTrigger(act.event.name, guard), b.priority or 0,
                             deadline, tuple(args), _ref(act.span), interruptible, by,
                             tuple(s.name for s in b.uninterruptible))

    def prop(self, p: ast.PropertyDecl, states: dict[str, ast.State],
             place_of: dict[str, str]) -> nm.Property | None:
        before = len(self.sink.errors)
        name = p.name.name
        if isinstance(p, ast.NeverProp):
            formula = self.formula(p.formula, states, place_of)
            return nm.Never(name, formula, _ref(p.span)) if len(self.sink.errors) == before \
                else None
        if isinstance(p, ast.NeverSendProp):
            if p.command.name not in self.iface.commands:
                self.sink.add(make("unknown-command", p.command.span, name=p.command.name,
                                   hint=hint_for(p.command.name, list(self.iface.commands),
                                                 "commands")))
            for ev in (*p.after, *p.until):
                if ev.name not in self.iface.events:
                    self.sink.add(make("unknown-event", ev.span, name=ev.name,
                                       hint=hint_for(ev.name, list(self.iface.events),
                                                     "events")))
            if len(self.sink.errors) != before:
                return None
            return nm.NeverSendAfter(name, p.command.name, tuple(e.name for e in p.after),
                                     tuple(e.name for e in p.until), _ref(p.span))
        after_kind = "place" if p.after.name in place_of else "event"
        if after_kind == "event" and p.after.name not in self.iface.events:
            self.sink.add(make("unknown-name", p.after.span, name=p.after.name,
                               hint=hint_for(p.after.name, [*states, *self.iface.events],
                                             "states and events")))
        for ident in (p.reach, p.before):
            if ident.name not in place_of:
                self._unknown_state(ident, states)
        if len(self.sink.errors) != before:
            return None
        return nm.LeadsTo(name, place_of.get(p.after.name, p.after.name),
                          after_kind, place_of[p.reach.name],  # type: ignore[arg-type]
                          place_of[p.before.name], _ref(p.span))

    def formula(self, f: ast.StateFormula, states: dict[str, ast.State],
                place_of: dict[str, str]) -> nm.StateFormula:
        if isinstance(f, ast.SfMarked):
            if f.state.name not in place_of:
                self._unknown_state(f.state, states)
            return nm.Marked(place_of.get(f.state.name, f.state.name))
        if isinstance(f, ast.SfNot):
            return nm.StateNot(self.formula(f.operand, states, place_of))
        left = self.formula(f.left, states, place_of)
        right = self.formula(f.right, states, place_of)
        return nm.StateAnd(left, right) if isinstance(f, ast.SfAnd) else nm.StateOr(left, right)


MAX_TOGETHER_MARKINGS = 10_000  # skeleton markings explored before giving up (then: no error)


def _marked_together(places: list[nm.Place],
                     transitions: list[nm.Transition]) -> set[frozenset[str]] | None:
    """Pairs of places that can hold a token at the same time, over the net's skeleton (every
    transition may fire: guards and triggers ignored, so this over-approximates); None when
    the skeleton has more than MAX_TOGETHER_MARKINGS markings. A net without forks marks one
    place at a time, which is the common case and needs no exploration. (The checker's state
    space is a later stage and cannot be used here; this is its tiny untimed cousin.)"""
    if all(len(t.outputs) <= 1 for t in transitions) and \
            sum(p.initial for p in places) <= 1:
        return set()
    start = frozenset(p.id for p in places if p.initial)
    seen = {start}
    todo = [start]
    pairs: set[frozenset[str]] = set()
    while todo:
        marking = todo.pop()
        pairs |= {frozenset((a, b)) for a in marking for b in marking if a != b}
        for t in transitions:
            if t.inputs and set(t.inputs) <= marking:
                nxt = (marking - set(t.inputs)) | set(t.outputs)
                if nxt not in seen:
                    if len(seen) >= MAX_TOGETHER_MARKINGS:
                        return None
                    seen.add(nxt)
                    todo.append(nxt)
    return pairs


def input_type(decl: ast.InputDecl, iface: Interface, sink: Sink) -> FieldType:
    name = decl.type.name
    if name in _SCALARS:
        return _SCALARS[name]
    if not is_message_type_name(name):
        sink.add(make("bad-message-type", decl.type.span, type=name))
        return ANY
    if not iface.schemas.knows(name):
        sink.add(make("unknown-message-type", decl.type.span, type=name))
    return FieldType("message", name)


# =========================================================================== driver


def compile_paths(paths: list[Path]) -> CompileResult:
    """Compile every rule file under `paths` (files or folders) into nets + the selector."""
    from rulelang.compiler.selector import build_selector  # the selector stage builds on this one

    result = CompileResult()
    sink = Sink()
    loader = _Loader(sink, result)
    units: list[tuple[ast.Behaviour, _Loaded]] = []
    interfaces: list[tuple[ast.Interface, Path]] = []
    for path in collect_rule_files(paths, sink):
        loaded = loader.load(path)
        if loaded.tree is None:
            continue
        interfaces += loader.interfaces_of(loaded)
        behaviours = [u for u in loaded.tree.units if isinstance(u, ast.Behaviour)]
        interfaces += [(u, path) for u in loaded.tree.units if isinstance(u, ast.Interface)]
        for extra in behaviours[1:]:
            sink.add(make("one-behaviour-per-file", extra.name.span, name=extra.name.name))
        if behaviours:
            b = behaviours[0]
            result.rule_files.append(loaded.display)
            if path.stem != b.name.name:
                sink.add(make("file-name-mismatch", b.name.span, name=b.name.name,
                              file=path.name, expected=f"{b.name.name}{RULE_SUFFIX}"))
            units.append((b, loaded))
    iface = _build_interface(interfaces, sink)
    result.interface = iface
    signatures = _signatures(units, iface, sink)
    nets: list[nm.Net] = []
    for b, loaded in units:
        before = len(sink.errors)
        net = _NetBuilder(b, iface, signatures, sink, loaded.display).build()
        if len(sink.errors) == before:
            nets.append(net)
    if not sink.has_errors and nets:
        selector = build_selector([n for n in nets if n.activation is not None], iface, sink)
        if selector is not None:
            nets.append(selector)
    result.nets = sorted(nets, key=lambda n: n.name) if not sink.has_errors else []
    # Reading order within each file, files in the order given; file-less ones last.
    order = {f: i for i, f in enumerate(dict.fromkeys(
        d.span.file for d in sink.items if d.span is not None))}
    result.diagnostics = sorted(sink.items, key=lambda d: (
        (len(order), 0, 0) if d.span is None else (order[d.span.file], d.span.line, d.span.col)))
    return result


def _signatures(units: list[tuple[ast.Behaviour, _Loaded]], iface: Interface,
                sink: Sink) -> dict[str, NetSignature]:
    sigs: dict[str, NetSignature] = {
        SELECTOR: NetSignature(SELECTOR, "selector", {}, True)}
    first: dict[tuple[str, str], Span] = {}
    for b, _ in units:
        if b.name.name == SELECTOR:
            sink.add(make("duplicate-name", b.name.span, what="net", name=SELECTOR,
                          first="the generated selector"))
            continue
        if _duplicate(("behaviour", b.name.name), b.name.span, first, sink):
            continue
        quiet = Sink()  # input types are reported when the behaviour itself is lowered
        sigs[b.name.name] = NetSignature(b.name.name, b.kind,
                                         {i.name.name: input_type(i, iface, quiet)
                                          for i in b.inputs}, b.forever)
    return sigs
