"""Declarations to the net model: the interface the rules import, a behaviour's params/inputs.

The interface's event and command bindings (message types, topics, QoS, `valid` ranges,
`about`) and its system properties are checked and built once every imported interface is
loaded; `param_of` and `input_type` resolve what one behaviour declares.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from rulecore import netmodel as nm
from rulecore.bindings import topic_problem
from rulecore.diagnostics import Sink, Span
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

_SCALARS: dict[str, FieldType] = {"bool": BOOL, "int": INT, "float": FLOAT, "string": STRING}


def build_interface(decls: list[tuple[ast.Interface, Path]], sink: Sink) -> Interface:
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
            if report_duplicate(("event", ev.name.name), ev.name.span, first, sink):
                continue
            _check_binding(ev.type, ev.topic, iface, sink)
            iface.events[ev.name.name] = nm.EventBinding(
                ev.name.name, ev.topic.name, ev.type.name, None, ev.module, source_ref(ev.span),
                _qos(ev.qos, sink), _ranges(ev, iface, sink), _about(ev, iface, sink))
        for cmd in unit.commands:
            if report_duplicate(("command", cmd.name.name), cmd.name.span, first, sink):
                continue
            _check_binding(cmd.type, cmd.topic, iface, sink)
            role, compared = _motion(cmd, iface, sink)
            iface.commands[cmd.name.name] = nm.CommandBinding(
                cmd.name.name, cmd.topic.name, cmd.type.name, cmd.module, source_ref(cmd.span),
                _qos(cmd.qos, sink), role, compared, _selects(cmd, iface, sink),
                motion_range=_motion_range(cmd, sink) if role else None)
    _declare_kinds_and_monitors([u for u, _ in decls], iface, first, sink)
    _check_topic_qos(iface, sink)
    # `where` filters are lowered once every event is known (they may read other events),
    # once per interface however many files import it (a mistake there is reported once).
    for unit in {id(u): u for u, _ in decls}.values():
        for ev in unit.events:
            binding = iface.events.get(ev.name.name)
            if ev.where is None or binding is None or binding.source != source_ref(ev.span):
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


def _declare_kinds_and_monitors(units: list[ast.Interface], iface: Interface,
                                first: dict[tuple[str, str], Span], sink: Sink) -> None:
    """The element kinds and monitors the interfaces declare; a monitor answers with declared
    events, and the commands that `select` a monitor learn the declared ones."""
    for unit in {id(u): u for u in units}.values():
        for decl in unit.element_kinds:
            for kind in decl.names:
                if not report_duplicate(("element kind", kind.name), kind.span, first, sink):
                    iface.element_kinds[kind.name] = kind.span
        for mon in unit.monitors:
            if report_duplicate(("monitor", mon.name.name), mon.name.span, first, sink):
                continue
            for ev in mon.answers:
                if ev.name not in iface.events:
                    sink.add(make("unknown-event", ev.span, name=ev.name,
                                  hint=hint_for(ev.name, list(iface.events), "events")))
            iface.monitors[mon.name.name] = nm.Monitor(
                mon.name.name, tuple(ev.name for ev in mon.answers if ev.name in iface.events),
                source_ref(mon.span))
    selecting = [c for c in iface.commands.values() if c.selects]
    for name, declared in iface.monitors.items():
        if not selecting and declared.source is not None:
            sink.add(make("monitor-without-command", Span.point(
                declared.source.file, declared.source.line, declared.source.col), name=name))
    for c in selecting:
        iface.commands[c.name] = dataclasses.replace(c, choices=tuple(iface.monitors))


def _selects(cmd: ast.CommandDecl, iface: Interface, sink: Sink) -> tuple[str, ...]:
    """The `selects FIELD` of a command: a string field of its message."""
    if cmd.selects is None:
        return ()
    path = (cmd.selects.name,)
    if not iface.schemas.knows(cmd.type.name):
        return path
    found = iface.schemas.resolve(cmd.type.name, path)
    if isinstance(found, str) or found.kind != "string" or found.array:
        sink.add(make("selects-not-a-field", cmd.selects.span, field=cmd.selects.name,
                      type=cmd.type.name, hint=hint_for(
                          cmd.selects.name, list(iface.schemas.fields(cmd.type.name)),
                          "fields")))
        return ()
    return path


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
                             tuple(e.name for e in p.until), source_ref(p.span))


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


def _motion(cmd: ast.CommandDecl, iface: Interface, sink: Sink
            ) -> tuple[nm.MotionRole, tuple[str, ...]]:
    """A command's `motion ROLE(field)`: a known role; `stop`, `cap` and `go` name the
    numeric field they are compared by (a distance, a speed), `halt` none."""
    m = cmd.motion
    if m is None:
        return "", ()
    role = m.role.name
    if role not in nm.MOTION_ROLES:
        sink.add(make("bad-motion", m.role.span, command=cmd.name.name,
                      problem=f"{role!r} is not a motion role",
                      hint=hint_for(role, list(nm.MOTION_ROLES), "roles")
                      or "roles: " + ", ".join(nm.MOTION_ROLES)))
        return "", ()
    path = tuple(p.name for p in m.field)
    if (role == "halt") != (not path):
        sink.add(make("bad-motion", m.span, command=cmd.name.name,
                      problem="`halt` takes no field" if path else
                      f"`{role}` names the field it is compared by",
                      hint="motion halt" if path else f"motion {role}(data)"))
        return "", ()
    if path and iface.schemas.knows(cmd.type.name):
        t = iface.schemas.resolve(cmd.type.name, path)
        if isinstance(t, str) or t.kind not in ("int", "float") or t.array:
            sink.add(make("bad-motion", m.field[0].span, command=cmd.name.name,
                          problem=f"{'.'.join(path)} is not a numeric field of "
                          f"{cmd.type.name}", hint=None))
            return "", ()
    return role, path


def _motion_range(cmd: ast.CommandDecl, sink: Sink) -> tuple[float, float] | None:
    """The envelope of a motion command's field (`in LOW..HIGH`), checked as a parameter's
    range is: numbers, LOW <= HIGH."""
    m = cmd.motion
    if m is None or m.range is None:
        return None
    probe = ast.ParamDecl(m.field[0] if m.field else m.role, m.range.low, m.span, m.range)
    return param_of(probe, sink).range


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
    param = nm.Param(p.name.name, kind, p.value.value, source_ref(p.span))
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


def report_duplicate(key: tuple[str, str], span: Span, first: dict[tuple[str, str], Span],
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


def source_ref(span: Span | None) -> nm.SourceRef | None:
    return None if span is None else nm.SourceRef(span.file, span.line, span.col)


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
