"""Guards decided without the solver: the interval and equality bounds their conjuncts put on
each value, with the declared parameter ranges.

A guard's top-level conjuncts that compare one value with a constant (`kind == "stop"`,
`x >= 10`) bound that value exactly; one that compares it with arithmetic over parameters
that declare ranges (`front.data < desired_speed - gain`, `desired_speed in 1..40`) bounds it
by that arithmetic's interval, a weaker but sound bound; anything else bounds nothing. So:

- when the bounds of one value exclude each other, the conditions cannot hold together (a
  proof, as the solver's "unsatisfiable" is);
- when every condition the solver would be given is an exact bound (`Summary.exact`), the
  values are independent of one another and the conditions hold together exactly when no
  value's bounds are empty (a proof of "satisfiable", without a witness).

Hand-written (not the solver) because a query to z3 costs about a millisecond and a rulebook of
hundreds of behaviours has thousands of guards and pairs of guards, most of which such bounds
decide; what they leave undecided goes to z3 (`rulelang.analysis.guards`), which gives the same
answer on every query they do decide. The keys of values are the solver's: the triggering
message by topic and path, other events' latest values, parameters, globals and inputs.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

from rulecore.netmodel import Binary, Const, Expr, Ref, Scalar, Unary, ValueType

Key = tuple[object, ...]
Interval = tuple[float, float]
_FLIP = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
_CMP = frozenset(_FLIP)
_KIND_OF_TYPE: dict[ValueType, str] = {"bool": "bool", "int": "num", "float": "num",
                                       "string": "str"}


def kind_of(v: Scalar) -> str:
    if isinstance(v, bool):
        return "bool"
    return "num" if isinstance(v, (int, float)) else "str"


@dataclass
class Bound:
    """What the conjuncts say about one value: an interval (numbers), values it equals and
    values it differs from, and the kinds of constant it was compared with."""

    lo: float = -math.inf
    lo_open: bool = False
    hi: float = math.inf
    hi_open: bool = False
    eq: set[tuple[str, Scalar]] = field(default_factory=set)
    ne: set[tuple[str, Scalar]] = field(default_factory=set)
    kinds: set[str] = field(default_factory=set)

    def add(self, op: str, value: Scalar) -> None:
        kind = kind_of(value)
        self.kinds.add(kind)
        if op == "==":
            self.eq.add((kind, value))
        elif op == "!=":
            self.ne.add((kind, value))
        elif kind == "num":
            self.tighten(op, float(value))

    def tighten(self, op: str, v: float) -> None:
        lower, upper = op in (">", ">="), op in ("<", "<=")
        if lower and (v > self.lo or (v == self.lo and op == ">")):
            self.lo, self.lo_open = v, op == ">"
        if upper and (v < self.hi or (v == self.hi and op == "<")):
            self.hi, self.hi_open = v, op == "<"

    def merged(self, other: Bound) -> Bound:
        out = Bound(self.lo, self.lo_open, self.hi, self.hi_open, self.eq | other.eq,
                    self.ne | other.ne, self.kinds | other.kinds)
        out.tighten(">" if other.lo_open else ">=", other.lo)
        out.tighten("<" if other.hi_open else "<=", other.hi)
        return out

    def empty(self) -> bool:
        """No value satisfies these bounds (False when compared with constants of two kinds:
        the solver does not express that, so nothing is decided on it)."""
        if len(self.kinds) > 1:
            return False
        if len(self.eq) > 1 or self.eq & self.ne:
            return True
        interval_empty = self.lo > self.hi or (self.lo == self.hi and (self.lo_open
                                                                       or self.hi_open))
        if self.kinds == {"num"} or not self.kinds:
            if interval_empty:
                return True
            for _, v in self.eq:
                x = float(v)
                if x < self.lo or x > self.hi or (x == self.lo and self.lo_open) or (
                        x == self.hi and self.hi_open):
                    return True
            excluded = {float(v) for _, v in self.ne}
            return self.lo == self.hi and self.lo in excluded
        if self.kinds == {"bool"}:
            return len({v for _, v in self.ne}) > 1 and not self.eq  # true != x != false
        return False


@dataclass
class Summary:
    """The bounds of a conjunction, per value key; `exact`: every condition was an exact
    bound of one value (nothing weakened, nothing left out)."""

    bounds: dict[Key, Bound] = field(default_factory=dict)
    exact: bool = True
    # `value op parameter` atoms (value key, op, parameter): exact while the parameter is
    # read nowhere else, for then it can take any value its bounds allow (`decide`).
    links: list[tuple[Key, str, str]] = field(default_factory=list)

    def bound(self, key: Key) -> Bound:
        return self.bounds.setdefault(key, Bound())

    def empty(self) -> bool:
        return any(b.empty() for b in self.bounds.values())

    def decide(self) -> bool | None:
        """True/False when the bounds decide whether the conjunction can hold, else None."""
        if self.empty():
            return False
        if not self.exact:
            return None
        uses: dict[str, int] = {}
        for _, _, name in self.links:
            uses[name] = uses.get(name, 0) + 1
        projected: dict[Key, Bound] = {}
        for key, op, name in self.links:
            p = self.bounds.get(("param", name, ()), Bound())
            if uses[name] > 1 or p.eq or p.ne or not p.kinds <= {"num"}:
                return None
            b = projected.get(key) or self.bounds.get(key, Bound()).merged(Bound())
            # value op p, p in its bounds: the value is bounded by the bound of p it can meet
            if op in ("<", "<=", "=="):
                b.tighten("<" if op == "<" or p.hi_open else "<=", p.hi)
            if op in (">", ">=", "=="):
                b.tighten(">" if op == ">" or p.lo_open else ">=", p.lo)
            projected[key] = b
        return not any(b.empty() for b in projected.values())

    def excludes(self, other: Summary) -> bool:
        """The two conjunctions cannot hold together (some value's merged bounds are empty)."""
        small, big = sorted((self.bounds, other.bounds), key=len)
        return any(big[k].merged(b).empty() for k, b in small.items() if k in big)


def value_key(ref: Ref, trigger: str | None, topics: dict[str, str]) -> Key:
    """The key of the value `ref` reads (the solver's variables: `guards._Translation._key`)."""
    if ref.kind == "event":
        if ref.name == trigger:
            return ("msg", topics.get(ref.name, ref.name), ref.path)
        return ("latest", ref.name, ref.path)
    return (ref.kind, ref.name, ref.path)


def param_intervals(ranges: Iterable[Expr]) -> dict[str, Interval]:
    """Parameter -> its declared range, from `guards.param_ranges`' conditions."""
    out: dict[str, list[float]] = {}
    for r in ranges:
        if (isinstance(r, Binary) and isinstance(r.left, Ref) and r.left.kind == "param"
                and isinstance(r.right, Const) and kind_of(r.right.value) == "num"):
            box = out.setdefault(r.left.name, [-math.inf, math.inf])
            v = float(r.right.value)
            if r.op == ">=":
                box[0] = max(box[0], v)
            elif r.op == "<=":
                box[1] = min(box[1], v)
    return {k: (lo, hi) for k, (lo, hi) in out.items()}


def interval(e: Expr, params: dict[str, Interval]) -> Interval | None:
    """The values arithmetic over constants and ranged parameters can take (None: other)."""
    if isinstance(e, Const):
        return (float(e.value), float(e.value)) if kind_of(e.value) == "num" else None
    if isinstance(e, Ref):
        return params.get(e.name) if e.kind == "param" and not e.path else None
    if isinstance(e, Unary) and e.op == "-":
        inner = interval(e.operand, params)
        return None if inner is None else (-inner[1], -inner[0])
    if isinstance(e, Binary) and e.op in ("+", "-", "*"):
        a, b = interval(e.left, params), interval(e.right, params)
        if a is None or b is None:
            return None
        if e.op == "+":
            return (a[0] + b[0], a[1] + b[1])
        if e.op == "-":
            return (a[0] - b[1], a[1] - b[0])
        products = [x * y for x in a for y in b if not (math.isinf(x) or math.isinf(y))]
        if len(products) < 4:
            return None
        return (min(products), max(products))
    return None


def add_condition(summary: Summary, e: Expr, trigger: str | None, topics: dict[str, str],
                  params: dict[str, Interval], types: dict[str, ValueType]) -> None:
    """The bounds of `e`'s top-level conjuncts into `summary` (`exact` cleared for anything
    that is not an exact bound)."""
    if isinstance(e, Binary) and e.op == "and":
        add_condition(summary, e.left, trigger, topics, params, types)
        add_condition(summary, e.right, trigger, topics, params, types)
        return
    if isinstance(e, Ref):  # a boolean value read as the condition
        _exact(summary, e, "==", True, trigger, topics, types)
        return
    if isinstance(e, Unary) and e.op == "not" and isinstance(e.operand, Ref):
        _exact(summary, e.operand, "==", False, trigger, topics, types)
        return
    if not (isinstance(e, Binary) and e.op in _CMP):
        summary.exact = False
        return
    left, right, op = e.left, e.right, str(e.op)
    if isinstance(left, Const) and isinstance(right, Ref):
        left, right, op = right, left, _FLIP[op]
    if isinstance(left, Ref) and isinstance(right, Const):
        _exact(summary, left, op, right.value, trigger, topics, types)
        return
    if not isinstance(left, Ref) or _is_param(left):
        left, right, op = right, left, _FLIP[op]
    if not isinstance(left, Ref) or _is_param(left):
        summary.exact = False
        return
    key = value_key(left, trigger, topics)
    summary.bound(key)  # read: its event's filter and ranges join the closure
    if (isinstance(right, Ref) and _is_param(right) and op != "!="
            and _KIND_OF_TYPE.get(types.get(f"param:{right.name}", "any")) == "num"):
        summary.links.append((key, op, right.name))
        summary.bound(("param", right.name, ()))  # read: its declared range joins too
    else:
        summary.exact = False
    box = interval(right, params)
    if box is None:
        return
    b = summary.bound(value_key(left, trigger, topics))
    b.kinds.add("num")
    lo, hi = box
    if op in ("<", "<="):
        b.tighten(op, hi)
    elif op in (">", ">="):
        b.tighten(op, lo)
    elif op == "==":
        b.tighten(">=", lo)
        b.tighten("<=", hi)


def _is_param(ref: Ref) -> bool:
    return ref.kind == "param" and not ref.path


def _exact(summary: Summary, ref: Ref, op: str, value: Scalar, trigger: str | None,
           topics: dict[str, str], types: dict[str, ValueType]) -> None:
    b = summary.bound(value_key(ref, trigger, topics))
    declared = types.get(f"{ref.kind}:{ref.name}") if not ref.path else None
    if declared in _KIND_OF_TYPE:
        b.kinds.add(_KIND_OF_TYPE[declared])
    if op in ("<", "<=", ">", ">=") and kind_of(value) != "num":
        summary.exact = False  # ordering of strings or booleans: not expressed
        return
    b.add(op, value)
    if len(b.kinds) > 1:
        summary.exact = False  # a comparison the solver leaves unconstrained
