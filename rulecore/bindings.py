"""Binding checks of one net: ROS 2 topic and type names (the one topic validator), and
field paths against the message schemas the compiler uses (`rulecore.schemas`).

The topic-name rules are hand-written from the ROS 2 name specification (rcl's
`rcl_validate_topic_name`) because `rclpy.validate_topic_name` would make the checker
depend on ROS, and only the ROS adapter may import rclpy.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from typing import Literal

from rulecore.netmodel import (
    Action,
    Binary,
    Call,
    Const,
    Expr,
    MessageTrigger,
    Net,
    Publish,
    Ref,
    SourceRef,
    Unary,
    action_exprs,
)
from rulecore.schemas import FieldType, Schemas, is_message_type_name

_TOKEN = re.compile(r"^(?:[A-Za-z_][A-Za-z0-9_]*|\{[A-Za-z_][A-Za-z0-9_]*\})+$")

Category = Literal["bool", "int", "float", "string", "message", "other"]


def root_resolved(topic: str) -> str:
    """A topic as it resolves in the root namespace: a relative name gets its leading '/'.
    The executive's one spelling of a topic (engine, log, scenarios, tools); only the ROS
    node makes the endpoint with the relative name, so it resolves in the node's namespace."""
    return topic if topic.startswith(("/", "~")) else "/" + topic


def endpoint_name(topic: str, relative: Collection[str]) -> str:
    """The name a ROS endpoint of a root-resolved car topic is made with: relative again when
    the rule wrote it relative (`relative`: the bundle's set), so it resolves in the node's
    namespace and remaps as written; an absolute one as it is. The dispatcher and the
    simulated car make theirs alike, so a pair in one namespace meets there."""
    return topic.lstrip("/") if topic in relative else topic


def rooted(net: Net) -> tuple[Net, frozenset[str]]:
    """`net` with every binding and publish topic `root_resolved`, and the set of the
    resolved names that were written relative."""
    relative = frozenset(root_resolved(t) for t in
                         [e.topic for e in net.events] + [c.topic for c in net.commands]
                         + [p.topic for p, _, _ in publishes(net)]
                         if root_resolved(t) != t)
    if not relative:
        return net, relative

    def actions(acts: tuple[Action, ...]) -> tuple[Action, ...]:
        return tuple(dataclasses.replace(a, topic=root_resolved(a.topic))
                     if isinstance(a, Publish) else a for a in acts)

    return dataclasses.replace(
        net,
        events=tuple(dataclasses.replace(e, topic=root_resolved(e.topic)) for e in net.events),
        commands=tuple(dataclasses.replace(c, topic=root_resolved(c.topic))
                       for c in net.commands),
        places=tuple(dataclasses.replace(p, entry=actions(p.entry)) for p in net.places),
        transitions=tuple(dataclasses.replace(t, actions=actions(t.actions))
                          for t in net.transitions)), relative


def topic_problem(topic: str, *, absolute: bool = False,
                  interface: bool = False) -> str | None:
    """Why `topic` is not a valid ROS 2 topic name, or None: the one topic validator, for the
    compiler (an `interface` names a car module's topic: absolute, or relative to resolve in
    the dispatcher's namespace; no `~` and no `{substitution}`), the checker and the loader.
    `absolute` demands a fully qualified name. The rules are the ROS 2 name design's
    (design.ros2.org, topic_and_service_names), as rcl and rmw validate them."""
    if not topic:
        return "it is empty"
    bad = sorted(set(re.sub(r"[A-Za-z0-9_/~{}]", "", topic)))
    if bad:
        return f"it contains {''.join(bad)!r}; only letters, digits, _, / and ~ are allowed"
    if absolute and not topic.startswith("/"):
        return "it must be absolute: start with /"
    if (absolute or interface) and ("~" in topic or "{" in topic or "}" in topic):
        return ("a car module's topic is absolute (/a/b) or relative to the dispatcher's "
                "namespace (a/b): no ~ and no {substitution}")
    if topic.endswith("/") and topic != "/":
        return "it ends with '/'"
    if topic == "/":
        return "it names no topic"
    if "//" in topic:
        return "it contains '//'"
    if "__" in topic:
        return "it contains '__'; repeated underscores are not allowed"
    if "~" in topic[1:] or (topic.startswith("~") and topic not in ("~",)
                            and not topic.startswith("~/")):
        return "'~' may only open the name, followed by '/'"
    body = topic.lstrip("~").lstrip("/")
    for token in body.split("/"):
        if token[:1].isdigit():
            return f"the part {token!r} starts with a digit"
        if not _TOKEN.match(token):
            return f"the part {token!r} is not a name (or a {{substitution}})"
    return None


def type_problem(type_name: str) -> str | None:
    if is_message_type_name(type_name):
        return None
    return f"{type_name!r} is not a ROS 2 message type name (package/msg/Type)"


def category(leaf: FieldType) -> Category:
    """The value kind of a field (arrays and sequences: "other", paths stop there)."""
    if leaf.array or leaf.kind not in ("bool", "int", "float", "string", "message"):
        return "other"
    return leaf.kind


@dataclass
class MessageTypes:
    """Field tables of message types, from the one schema source (`rulecore.schemas`, which
    the compiler uses too); packages not in the store are read from the installed prefixes,
    and those found nowhere are `unavailable` (their fields go unchecked)."""

    schemas: Schemas = field(default_factory=lambda: Schemas(search_installed=True))
    unavailable: set[str] = field(default_factory=set)  # packages found nowhere

    def resolve(self, type_name: str, path: tuple[str, ...]
                ) -> tuple[FieldType | None, str | None]:
        """(leaf, problem): leaf None when the type is not known (or a problem was found)."""
        current = FieldType("message", type_name)
        for i, name in enumerate(path):
            if current.kind != "message" or current.array:
                return None, (f"{'.'.join(path[:i])} is {current.describe()}, it has no "
                              f"field {name!r}")
            if not self.schemas.knows(current.message):
                package = current.message.partition("/")[0]
                if self.schemas.knows_package(package):
                    return None, f"{package} has no message {current.message!r}"
                self.unavailable.add(package)
                return None, None
            table = self.schemas.fields(current.message)
            if name not in table:
                known = ", ".join(sorted(table)) or "none"
                return None, f"{current.message} has no field {name!r} (fields: {known})"
            current = table[name]
        return current, None


@dataclass(frozen=True)
class Use:
    """One expression of the net, with the element it belongs to."""

    expr: Expr
    element: str
    source: SourceRef | None
    kind: Literal["where", "guard", "action", "activation"]
    trigger_event: str | None = None  # the event that triggers the owning transition


def uses(net: Net) -> Iterator[Use]:
    """Every expression in `net`: guards, where filters, actions, entries, the activation."""
    for e in net.events:
        if e.where is not None:
            yield Use(e.where, e.name, e.source, "where", e.name)
    for p in net.places:
        for a in p.entry:
            for x in action_exprs(a):
                yield Use(x, p.id, p.source, "action")
    for t in net.transitions:
        ev = t.trigger.event if isinstance(t.trigger, MessageTrigger) else None
        if t.trigger.guard is not None:
            yield Use(t.trigger.guard, t.id, t.source, "guard", ev)
        for a in t.actions:
            for x in action_exprs(a):
                yield Use(x, t.id, t.source, "action", ev)
    act = net.activation
    if act is not None:
        ev = act.trigger.event
        if act.trigger.guard is not None:
            yield Use(act.trigger.guard, net.name, act.source, "activation", ev)
        for _, x in act.args:
            yield Use(x, net.name, act.source, "activation", ev)
        yield Use(act.timeout, net.name, act.source, "activation", ev)


def subexprs(expr: Expr) -> Iterator[Expr]:
    yield expr
    if isinstance(expr, Unary):
        yield from subexprs(expr.operand)
    elif isinstance(expr, Binary):
        yield from subexprs(expr.left)
        yield from subexprs(expr.right)
    elif isinstance(expr, Call):
        for a in expr.args:
            yield from subexprs(a)


def events_used(net: Net) -> set[str]:
    used = {t.trigger.event for t in net.transitions if isinstance(t.trigger, MessageTrigger)}
    if net.activation is not None:
        used.add(net.activation.trigger.event)
    for u in uses(net):
        if u.kind == "where":
            continue  # an event's own filter does not make it used
        used |= {x.name for x in subexprs(u.expr) if isinstance(x, Ref) and x.kind == "event"}
    return used


def publishes(net: Net) -> Iterator[tuple[Publish, str, SourceRef | None]]:
    for p in net.places:
        for a in p.entry:
            if isinstance(a, Publish):
                yield a, p.id, p.source
    for t in net.transitions:
        for a in t.actions:
            if isinstance(a, Publish):
                yield a, t.id, t.source


def expr_category(expr: Expr, net: Net, types: MessageTypes) -> Category | None:
    """The value kind of `expr` where it is plain to see, else None."""
    if isinstance(expr, Const):
        v = expr.value
        return "bool" if isinstance(v, bool) else "int" if isinstance(v, int) else \
            "float" if isinstance(v, float) else "string"
    if isinstance(expr, Ref):
        if expr.kind == "param" and not expr.path:
            p = next((p for p in net.params if p.name == expr.name), None)
            return _value_category(p.type) if p else None
        if expr.kind == "event":
            ev = net.event(expr.name)
            if ev is None:
                return None
            leaf, _ = types.resolve(ev.type, expr.path)
            return category(leaf) if leaf is not None else None
    if isinstance(expr, Binary) and expr.op in ("and", "or", "==", "!=", "<", "<=", ">", ">="):
        return "bool"
    if isinstance(expr, Unary) and expr.op == "not":
        return "bool"
    return None


def _value_category(value_type: str) -> Category | None:
    return {"bool": "bool", "int": "int", "float": "float", "string": "string",
            "message": "message"}.get(value_type)  # type: ignore[return-value]


def compatible(target: Category, value: Category) -> bool:
    """Can a value of kind `value` go where `target` is wanted (field assignment)?"""
    return target == value or (target == "float" and value == "int") or "other" in (target,
                                                                                   value)


def comparable(a: Category, b: Category) -> bool:
    numeric = {"int", "float"}
    return a == b or (a in numeric and b in numeric) or "other" in (a, b)



# --------------------------------------------------------------------------- problems


@dataclass(frozen=True)
class Problem:
    """A finding before it becomes a diagnostic: the checker adds location and text."""

    code: str
    element: str
    source: SourceRef | None
    values: tuple[tuple[str, str], ...]


def describe(expr: Expr) -> str:
    """A short human name of an expression, for messages."""
    if isinstance(expr, Const):
        return repr(expr.value) if not isinstance(expr.value, bool) else str(expr.value).lower()
    if isinstance(expr, Ref):
        name = ".".join((expr.name, *expr.path))
        return name if expr.kind in ("event", "input") else f"{expr.kind} {name}"
    return "an expression"


def _problem(code: str, element: str, source: SourceRef | None, **values: str) -> Problem:
    return Problem(code, element, source, tuple(sorted(values.items())))


def binding_problems(net: Net, types: MessageTypes) -> list[Problem]:
    """Every binding problem of `net`, each once, in a stable order."""
    out: list[Problem] = []
    out += _declaration_problems(net)
    out += _usage_problems(net)
    out += _field_problems(net, types)
    return list(dict.fromkeys(out))


def _declaration_problems(net: Net) -> Iterator[Problem]:
    decls = [("event", d.name, d.topic, d.type, d.source) for d in net.events]
    decls += [("command", d.name, d.topic, d.type, d.source) for d in net.commands]
    for what, name, topic, type_name, source in decls:
        why = topic_problem(topic)
        if why:
            yield _problem("binding", name, source, what=f"{what} {name!r}: topic {topic!r} "
                           f"is not a valid ROS 2 topic name ({why})")
        why = type_problem(type_name)
        if why:
            yield _problem("binding", name, source, what=f"{what} {name!r}: {why}")


def _usage_problems(net: Net) -> Iterator[Problem]:
    declared = {e.name for e in net.events}
    for t in net.transitions:
        if isinstance(t.trigger, MessageTrigger) and t.trigger.event not in declared:
            yield _problem("unbound-event", t.id, t.source, what=f"transition {t.name!r}",
                           event=t.trigger.event)
    for u in uses(net):
        if u.kind == "activation":
            continue  # the selector listens for the activation, with its own bindings
        for x in subexprs(u.expr):
            if isinstance(x, Ref) and x.kind == "event" and x.name not in declared:
                yield _problem("unbound-event", u.element, u.source,
                               what=f"{u.kind} of {u.element!r}", event=x.name)
    used = events_used(net)
    for e in net.events:
        if e.name not in used:
            yield _problem("unused-event", e.name, e.source, name=e.name)
    commands = {c.name: c for c in net.commands}
    published = set()
    for pub, element, source in publishes(net):
        published.add(pub.command)
        c = commands.get(pub.command)
        if c is None:
            yield _problem("unbound-command", element, source, what=repr(element),
                           command=pub.command)
        elif (c.topic, c.type) != (pub.topic, pub.type):
            yield _problem("binding", element, source,
                           what=f"{element!r} publishes {pub.command!r} as {pub.type} on "
                           f"{pub.topic}, but it is declared as {c.type} on {c.topic}")
    for c in net.commands:
        if c.name not in published:
            yield _problem("unused-command", c.name, c.source, name=c.name)


def _field_problems(net: Net, types: MessageTypes) -> Iterator[Problem]:
    inputs = {v.name: v.message_type for v in net.variables
              if v.kind == "input" and v.message_type}
    for u in uses(net):
        for x in subexprs(u.expr):
            if not isinstance(x, Ref) or not x.path:
                continue
            type_name = _ref_type(x, net, inputs)
            if type_name and not type_problem(type_name):
                _, why = types.resolve(type_name, x.path)
                if why:
                    yield _problem("binding", u.element, u.source,
                                   what=f"{describe(x)} in the {u.kind} of {u.element!r}: {why}")
        if u.kind != "action":
            yield from _comparison_problems(u, net, types)
    for pub, element, source in publishes(net):
        if type_problem(pub.type):
            continue
        for path, value in pub.fields:
            leaf, why = types.resolve(pub.type, path)
            target = ".".join(path)
            if why:
                yield _problem("binding", element, source,
                               what=f"command {pub.command!r} field {target}: {why}")
            elif leaf is not None:
                have = expr_category(value, net, types)
                want = category(leaf)
                if have is not None and not compatible(want, have):
                    yield _problem("binding", element, source,
                                   what=f"command {pub.command!r} field {target} is "
                                   f"{leaf.describe()}, but gets {describe(value)} (a {have})")


def _ref_type(ref: Ref, net: Net, inputs: dict[str, str]) -> str | None:
    """The message type a ref with a field path reads, where the net declares it."""
    if ref.kind == "event":
        ev = net.event(ref.name)
        return ev.type if ev else None
    return inputs.get(ref.name) if ref.kind == "input" else None


def _comparison_problems(u: Use, net: Net, types: MessageTypes) -> Iterator[Problem]:
    for x in subexprs(u.expr):
        if isinstance(x, Binary) and x.op in ("==", "!=", "<", "<=", ">", ">="):
            a, b = expr_category(x.left, net, types), expr_category(x.right, net, types)
            ordered = x.op not in ("==", "!=")
            if a is None or b is None:
                continue
            if not comparable(a, b) or (ordered and ({a, b} & {"bool", "string", "message"})):
                yield _problem("binding", u.element, u.source,
                               what=f"the {u.kind} of {u.element!r} compares "
                               f"{describe(x.left)} (a {a}) {x.op} {describe(x.right)} (a {b})")
