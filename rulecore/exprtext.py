"""Net-model expressions, actions and triggers rendered back to readable one-line text.

Used wherever a person reads a net: diagrams, the review site, the monitor, and (the lead may
reuse it) compiler messages. The output reads like a guard in a rule (`distance < 30 and
kind == "stop"`), with only the parentheses the precedence needs; it is for people, never
parsed back.
"""

from __future__ import annotations

import json
import math

from rulecore.netmodel import (
    Action,
    Binary,
    Call,
    CancelTimer,
    Const,
    EndedTrigger,
    Expr,
    ImmediateTrigger,
    KillNet,
    MessageTrigger,
    Publish,
    Ref,
    RunNet,
    Scalar,
    SetGlobal,
    StartTimer,
    TimeoutTrigger,
    Trigger,
    Unary,
)

# Binding strength, loosest first (the usual one: `not` looser than comparisons, as in
# Python and in the rule language's guards).
_PREC: dict[str, int] = {
    "or": 1,
    "and": 2,
    # 3: unary not
    "==": 4, "!=": 4, "<": 4, "<=": 4, ">": 4, ">=": 4,
    "+": 5, "-": 5,
    "*": 6, "/": 6, "%": 6,
    # 7: unary minus; 8: atoms
}
_NOT = 3
_NEG = 7
_ATOM = 8
_COMPARISONS = frozenset({"==", "!=", "<", "<=", ">", ">="})


def scalar_text(value: Scalar) -> str:
    """A literal as a rule would write it: `true`, `3.0`, `"stop"`."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value) or math.isinf(value):
            return str(value)
        return repr(value)
    if isinstance(value, int):
        return str(value)
    return json.dumps(value, ensure_ascii=False)


def ref_text(ref: Ref) -> str:
    """`event.field.sub` for event fields; parameters, globals and inputs by their name; a
    sub-net's state as `net in place`."""
    if ref.kind == "state" and ref.path:
        return f"{ref.name} in {ref.path[0]}"
    return ".".join((ref.name, *ref.path))


def _prec(expr: Expr) -> int:
    if isinstance(expr, Binary):
        return _PREC.get(expr.op, _ATOM)
    if isinstance(expr, Unary):
        return _NOT if expr.op == "not" else _NEG
    return _ATOM


def _wrap(expr: Expr, paren: bool) -> str:
    text = expr_text(expr)
    return f"({text})" if paren else text


def expr_text(expr: Expr) -> str:
    """One expression as text, parenthesised only where precedence requires it."""
    if isinstance(expr, Const):
        return scalar_text(expr.value)
    if isinstance(expr, Ref):
        return ref_text(expr)
    if isinstance(expr, Call):
        return f"{expr.fn}({', '.join(expr_text(a) for a in expr.args)})"
    if isinstance(expr, Unary):
        own = _prec(expr)
        inner = _wrap(expr.operand, _prec(expr.operand) < own)
        return f"not {inner}" if expr.op == "not" else f"-{inner}"
    own = _prec(expr)
    left_p, right_p = _prec(expr.left), _prec(expr.right)
    # Left-associative: an equal-strength operator on the right needs parentheses
    # (a - (b - c)); comparisons do not chain, so they need them on both sides.
    left_paren = left_p < own or (left_p == own and expr.op in _COMPARISONS)
    right_paren = right_p <= own
    return f"{_wrap(expr.left, left_paren)} {expr.op} {_wrap(expr.right, right_paren)}"


def seconds_text(expr: Expr) -> str:
    """A timer duration: `0.3 s` for a constant, the expression otherwise (`stop_time s`)."""
    if isinstance(expr, Const) and not isinstance(expr.value, (bool, str)):
        return f"{expr.value:g} s"
    return f"{expr_text(expr)} s"


def _assignments(pairs: tuple[tuple[str, Expr], ...]) -> str:
    return ", ".join(f"{name}={expr_text(value)}" for name, value in pairs)


def action_text(action: Action) -> str:
    """One action as a compact line: `follow_path(data=9.0)`, `run stop(element=...)`."""
    if isinstance(action, Publish):
        fields = tuple((".".join(path), value) for path, value in action.fields)
        return f"{action.command}({_assignments(fields)})"
    if isinstance(action, SetGlobal):
        return f"{action.name} := {expr_text(action.value)}"
    if isinstance(action, StartTimer):
        return f"start timer {action.timer} ({seconds_text(action.seconds)})"
    if isinstance(action, CancelTimer):
        return f"cancel timer {action.timer}"
    if isinstance(action, RunNet):
        serial = " (serial)" if action.mode == "serial" else ""
        key = "" if action.key is None else f" for {expr_text(action.key)}"
        deadline = "" if action.deadline is None else \
            f" within {seconds_text(action.deadline)}"
        return f"run {action.net}({_assignments(action.args)}){key}{deadline}{serial}"
    if isinstance(action, KillNet):
        unless = "" if action.unless is None else f" unless {expr_text(action.unless)}"
        return f"kill {action.net}{unless}"
    raise TypeError(f"not an action: {action!r}")


def trigger_event_text(trigger: Trigger) -> str:
    """What a transition waits for, without its guard."""
    if isinstance(trigger, MessageTrigger):
        return trigger.event
    if isinstance(trigger, TimeoutTrigger):
        return f"timeout {trigger.timer}"
    if isinstance(trigger, EndedTrigger):
        return f"deadline of {trigger.net}" if trigger.deadline else f"ended {trigger.net}"
    if isinstance(trigger, ImmediateTrigger):
        return "immediately"
    raise TypeError(f"not a trigger: {trigger!r}")


def trigger_text(trigger: Trigger) -> str:
    """The event and its guard: `next_element [distance < 30]` (`current safe_merge`: the
    monitor's latest report counts too)."""
    head = trigger_event_text(trigger)
    if isinstance(trigger, MessageTrigger) and trigger.current:
        head = f"current {head}"
    if trigger.guard is None:
        return head
    return f"{head} [{expr_text(trigger.guard)}]"
