"""Guard satisfiability for the checker: can two guards be true at the same instant?

Hand-written (a constraint solver such as z3 would be a heavy dependency for what is needed
here): a guard becomes a disjunction of conjunctions of atoms ``variable op constant``, and a
conjunction is satisfiable unless, for one variable, its interval (numbers) or its equalities
(booleans, strings) are contradictory. Everything it cannot read — arithmetic, function calls,
comparisons of two variables, ordering on strings — counts as "may be true", so the answer
"disjoint" is always a proof and "may overlap" is the conservative default.

All guards are evaluated at one instant on the same globals and latest values, so one
variable means one value in both guards. Parameters are read at their defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from rulecore.netmodel import Binary, Call, Const, Expr, Ref, Scalar, Unary

MAX_CLAUSES = 64  # a bound on the disjunctive normal form; beyond it: "may overlap"

# A variable: a ref (kind, name, path), or two expressions compared with each other, read as
# the sign of their difference (so `a >= e` and `a < e` are disjoint whatever `e` is).
Var = tuple[object, ...]


@dataclass(frozen=True, slots=True)
class Atom:
    var: Var
    op: str  # == != < <= > >=
    value: Scalar


Clause = tuple[Atom, ...]  # a conjunction; the empty clause is "true"

_FLIP = {"<": ">", "<=": ">=", ">": "<", ">=": "<=", "==": "==", "!=": "!="}
_NEGATE = {"<": ">=", "<=": ">", ">": "<=", ">=": "<", "==": "!=", "!=": "=="}


class _TooBig(Exception):
    pass


@dataclass(frozen=True)
class Context:
    """How to read refs: parameter defaults, and event names that denote one message (two
    events on one topic, e.g. ``pedestrian`` and ``no_pedestrian``, read the same message)."""

    params: dict[str, Scalar]
    same_message: dict[str, str]

    def var(self, ref: Ref) -> Var:
        name = self.same_message.get(ref.name, ref.name) if ref.kind == "event" else ref.name
        return (ref.kind, name, ref.path)

    def canon(self, expr: Expr) -> Expr:
        """`expr` with event names read through `same_message`, for structural equality."""
        if isinstance(expr, Ref) and expr.kind == "event":
            return Ref("event", self.same_message.get(expr.name, expr.name), expr.path)
        if isinstance(expr, Unary):
            return Unary(expr.op, self.canon(expr.operand))
        if isinstance(expr, Binary):
            return Binary(expr.op, self.canon(expr.left), self.canon(expr.right))
        if isinstance(expr, Call):
            return Call(expr.fn, tuple(self.canon(a) for a in expr.args))
        return expr


def _value(expr: Expr, ctx: Context) -> Scalar | None:
    if isinstance(expr, Const):
        return expr.value
    if isinstance(expr, Ref) and expr.kind == "param" and not expr.path:
        return ctx.params.get(expr.name)
    if isinstance(expr, Unary) and expr.op == "-":
        inner = _value(expr.operand, ctx)
        if isinstance(inner, (int, float)) and not isinstance(inner, bool):
            return -inner
    return None


def _atom(expr: Binary, ctx: Context, negate: bool) -> list[Clause]:
    op = _NEGATE[expr.op] if negate else expr.op
    left, right = expr.left, expr.right
    if isinstance(right, Ref) and right.kind != "param":
        left, right, op = right, left, _FLIP[op]
    value = _value(right, ctx)
    if isinstance(left, Ref) and left.kind != "param" and value is not None:
        return [(Atom(ctx.var(left), op, value),)]
    if value is None and _value(left, ctx) is None:
        a, b = ctx.canon(left), ctx.canon(right)
        if repr(a) > repr(b):  # one orientation per pair of expressions
            a, b, op = b, a, _FLIP[op]
        return [(Atom(("diff", a, b), op, 0.0),)]
    return [()]  # unreadable: may be true


def _and(a: list[Clause], b: list[Clause]) -> list[Clause]:
    out = [x + y for x in a for y in b]
    if len(out) > MAX_CLAUSES:
        raise _TooBig
    return out


def _or(a: list[Clause], b: list[Clause]) -> list[Clause]:
    out = a + b
    if len(out) > MAX_CLAUSES:
        raise _TooBig
    return out


def dnf(expr: Expr | None, ctx: Context, negate: bool = False) -> list[Clause]:
    """`expr` (or its negation) as a list of conjunctions; ``[()]`` means "true"."""
    if expr is None:
        return [()] if not negate else []
    if isinstance(expr, Unary) and expr.op == "not":
        return dnf(expr.operand, ctx, not negate)
    if isinstance(expr, Binary) and expr.op in ("and", "or"):
        left, right = dnf(expr.left, ctx, negate), dnf(expr.right, ctx, negate)
        conj = (expr.op == "and") != negate
        return _and(left, right) if conj else _or(left, right)
    if isinstance(expr, Binary) and expr.op in _FLIP:
        return _atom(expr, ctx, negate)
    if isinstance(expr, Ref) and expr.kind != "param":  # a boolean field on its own
        return [(Atom(ctx.var(expr), "==", not negate),)]
    if isinstance(expr, Const) and isinstance(expr.value, bool):
        return [()] if expr.value != negate else []
    return [()]


def _number(v: Scalar) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numeric_sat(atoms: list[Atom]) -> bool:
    lo, lo_open, hi, hi_open = float("-inf"), True, float("inf"), True
    eqs: set[float] = set()
    nes: set[float] = set()
    for a in atoms:
        v = float(a.value)
        if a.op == "==":
            eqs.add(v)
        elif a.op == "!=":
            nes.add(v)
        elif a.op in (">", ">="):
            if v > lo or (v == lo and a.op == ">"):
                lo, lo_open = v, a.op == ">"
        elif v < hi or (v == hi and a.op == "<"):
            hi, hi_open = v, a.op == "<"
    if len(eqs) > 1:
        return False
    if eqs:
        (v,) = eqs
        return v not in nes and (lo < v or (lo == v and not lo_open)) and \
            (v < hi or (v == hi and not hi_open))
    if lo > hi or (lo == hi and (lo_open or hi_open)):
        return False
    return not (lo == hi and lo in nes)  # a point interval excluded by a !=


def _discrete_sat(atoms: list[Atom]) -> bool:
    eqs = {a.value for a in atoms if a.op == "=="}
    nes = {a.value for a in atoms if a.op == "!="}
    if len(eqs) > 1:
        return False
    if eqs and next(iter(eqs)) in nes:
        return False
    # A boolean that must differ from both true and false.
    return not (not eqs and nes >= {True, False} and all(isinstance(v, bool) for v in nes))


def clause_sat(clause: Clause) -> bool:
    by_var: dict[Var, list[Atom]] = {}
    for a in clause:
        by_var.setdefault(a.var, []).append(a)
    for atoms in by_var.values():
        numeric = [a for a in atoms if _number(a.value)]
        discrete = [a for a in atoms if not _number(a.value) and a.op in ("==", "!=")]
        # Mixed kinds on one variable are a type error the compiler reports; be conservative.
        if numeric and discrete:
            continue
        if numeric and not _numeric_sat(numeric):
            return False
        if discrete and not _discrete_sat(discrete):
            return False
    return True


def may_both_hold(guards: list[Expr | None], ctx: Context) -> bool:
    """False only when the conjunction of `guards` is provably unsatisfiable."""
    try:
        clauses: list[Clause] = [()]
        for g in guards:
            clauses = _and(clauses, dnf(g, ctx))
    except _TooBig:
        return True
    return any(clause_sat(c) for c in clauses)
