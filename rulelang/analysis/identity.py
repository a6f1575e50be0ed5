"""Element identity across behaviours: activations that fire on one report, findings kept once.

The selector starts, for one report of an element, the behaviours whose activation holds on
it; two that both hold on the same report (same topic, one message) are decided by priority,
so the lower one silently never starts there (`activation-shadowed`, with a z3 witness: the
two guards and a report satisfying both). Behaviours activated on different reports (other
elements, other events) run side by side and are not compared.
"""

from __future__ import annotations

from itertools import combinations

from rulecore import messages
from rulecore.diagnostics import Diagnostic, Span
from rulecore.exprtext import expr_text
from rulecore.netmodel import Binary, Call, Const, Expr, Net, Publish, Ref, Unary
from rulelang.analysis.guards import Cond, Context, context_for, solve


def _own(expr: Expr, net: str) -> Expr:
    """`expr` with the net's own names (parameters, globals, inputs) made `net.name`: two
    behaviours' `activation_distance` are two values."""
    if isinstance(expr, Ref):
        return expr if expr.kind in ("event", "state") else Ref(
            expr.kind, f"{net}.{expr.name}", expr.path)
    if isinstance(expr, Unary):
        return Unary(expr.op, _own(expr.operand, net))
    if isinstance(expr, Binary):
        return Binary(expr.op, _own(expr.left, net), _own(expr.right, net))
    if isinstance(expr, Call):
        return Call(expr.fn, tuple(_own(a, net) for a in expr.args))
    return expr


def _prefixed(expr: Expr | None, net: str) -> Expr | None:
    return None if expr is None else _own(expr, net)


def _context(a: Net, b: Net) -> Context:
    """How the two activations read: both nets' events, their parameters kept apart."""
    parts = [(n, context_for(n)) for n in (a, b)]
    merged = Context()
    for net, ctx in parts:
        merged.topics.update(ctx.topics)
        merged.wheres.update(ctx.wheres)
        merged.field_ranges.update(ctx.field_ranges)
        for key, value in ctx.types.items():
            kind, _, name = key.partition(":")
            merged.types[f"{kind}:{net.name}.{name}"] = value
        merged.defaults.update({f"{net.name}.{k}": v for k, v in ctx.defaults.items()})
    ranges = tuple(_own(r, net.name) for net, ctx in parts for r in ctx.param_ranges)
    return Context(merged.topics, merged.wheres, merged.types, merged.defaults,
                   merged.field_ranges, ranges)


def _activation_conds(net: Net) -> list[Cond]:
    act = net.activation
    assert act is not None
    event = net.event(act.trigger.event)
    return [Cond(_prefixed(act.trigger.guard, net.name), act.trigger.event),
            Cond(event.where if event is not None else None, act.trigger.event)]


def _topic(net: Net) -> str | None:
    act = net.activation
    event = net.event(act.trigger.event) if act is not None else None
    return None if event is None else event.topic


def activation_shadowing(nets: list[Net]) -> list[Diagnostic]:
    """`activation-shadowed` for every two behaviours whose activations can hold on one
    report; the lower priority (or, at equal priority, the later name) is the one shadowed."""
    active = sorted((n for n in nets if n.activation is not None and _topic(n) is not None),
                    key=lambda n: (-n.activation.priority, n.name))  # type: ignore[union-attr]
    out: list[Diagnostic] = []
    for high, low in combinations(active, 2):
        if _topic(high) != _topic(low):
            continue
        ctx = _context(high, low)
        both = solve(_activation_conds(high) + _activation_conds(low), ctx)
        if not (both.sat and both.proved):
            continue  # provably exclusive, or undecided: no claim without a witness
        out.append(_finding(high, low, both.witness, ctx))
    return out


def _finding(high: Net, low: Net, witness: tuple[str, ...], ctx: Context) -> Diagnostic:
    h, lo = high.activation, low.activation
    assert h is not None and lo is not None
    # Does `high` hold on every report that starts `low`? Then `low` never starts on one.
    not_high = Unary("not", _prefixed(h.trigger.guard, high.name) or Const(True))
    covered = not solve(_activation_conds(low) + [Cond(not_high, h.trigger.event)], ctx).sat
    why = (f" (priority {h.priority} over {lo.priority})" if h.priority != lo.priority
           else f" (both priority {h.priority}: the order is the selector's, not the rules')")
    if covered:
        why += f": {high.name!r} holds on every report that starts {low.name!r}"
    src = lo.source
    span = None if src is None else Span.point(src.file, src.line, src.col)
    notes = tuple(f"{n.name}: activate on {a.trigger.event} when "
                  f"{expr_text(a.trigger.guard) if a.trigger.guard is not None else 'true'}"
                  for n, a in ((high, h), (low, lo)))
    return messages.make("activation-shadowed", span, net=low.name, element=None,
                         notes=notes + ("a report that starts both: "
                                                         + ", ".join(witness),),
                         low=low.name, high=high.name, event=lo.trigger.event, why=why)


def undeclared_monitors(nets: list[Net]) -> list[Diagnostic]:
    """`unknown-monitor` for a publish that gives a `selects` field a literal naming none of
    the command's declared monitors: the compiler refuses it in a rule, this finds it in a
    net file (written by another tool, or edited)."""
    out = []
    for net in nets:
        bindings = {c.name: c for c in net.commands if c.selects}
        actions = [(a, p.source) for p in net.places for a in p.entry]
        actions += [(a, t.source) for t in net.transitions for a in t.actions]
        for action, src in actions:
            binding = bindings.get(getattr(action, "command", ""))
            if binding is None or not isinstance(action, Publish):
                continue
            for path, value in action.fields:
                if path == binding.selects and isinstance(value, Const) \
                        and value.value not in binding.choices:
                    span = None if src is None else Span.point(src.file, src.line, src.col)
                    out.append(messages.make(
                        "unknown-monitor", span, net=net.name, element=None,
                        name=str(value.value), command=binding.name,
                        hint=messages.hint_for(str(value.value), binding.choices, "monitors")))
    return out


def once_per_file(diagnostics: list[Diagnostic]) -> list[Diagnostic]:
    """A finding about a place in a file several nets share (the interface they import) is
    kept once, not once per net that met it; a net's own findings are all kept."""
    seen: set[tuple[str, Span, str]] = set()
    out = []
    for d in diagnostics:
        if d.span is not None and d.net is not None and not d.element:
            key = (d.code, d.span, d.message)
            if key in seen:
                continue
            seen.add(key)
        out.append(d)
    return out
