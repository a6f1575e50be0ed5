"""Guards decided by the SMT solver z3: can a guard be true, can two guards be true together, and
for which values (a witness assignment).

The net model's expression trees (`rulecore.netmodel`) are translated into z3 terms — never
text, nothing is evaluated. What the translation cannot express exactly (a call of
`distance`, `%`, ordering on strings, a comparison of two values of different kinds) becomes a
fresh unconstrained term — the same one for the same expression — so "unsatisfiable" and
"disjoint" are always proofs and "may hold" is the conservative answer. Numbers are reals (an
integer field can then take a value between two integers: more overlaps, never fewer). A
solver answer of "unknown" (non-linear arithmetic, the time limit) counts as "may hold".

What the values range over:
- the message that triggers a transition is one message: every event on its topic reads it
  (`pedestrian` and `no_pedestrian` read the same `Bool`, so their filters are disjoint);
- any other event's latest value satisfies that event's own `where` filter;
- globals, inputs and latest values are the same at one instant for both guards;
- parameters range over every value of their type (a deployment may override a default),
  narrowed by the ranges the net declares for them; message fields by the ranges the
  interface declares (`Context.field_ranges`, `Context.param_ranges`).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable
from dataclasses import dataclass, field
from fractions import Fraction

import z3

from rulecore.netmodel import (
    Binary,
    Call,
    Const,
    Expr,
    MessageTrigger,
    Net,
    Ref,
    Scalar,
    Transition,
    Unary,
    ValueType,
    refs_in,
)
from rulelang.analysis.bounds import Interval, Summary, add_condition, param_intervals

SOLVER_TIMEOUT_MS = 2000  # per query; past it the answer is "may hold"

Sort = str  # "bool" | "real" | "string"
_SORT_OF_TYPE: dict[ValueType, Sort] = {"bool": "bool", "int": "real", "float": "real",
                                        "string": "string"}
_CMP = ("==", "!=", "<", "<=", ">", ">=")


@dataclass(frozen=True)
class Cond:
    """A condition and the event whose message triggers it (None: no triggering message, e.g.
    a timeout's guard, or a declared fact)."""

    expr: Expr | None
    trigger: str | None = None


@dataclass(frozen=True)
class Context:
    """What the refs of a net's guards mean.

    `topics`: event -> topic (events on one topic read one triggering message); `wheres`: the
    events' filters; `types`: declared types of params/globals/inputs (`kind:name`);
    `defaults`: parameter defaults (shown beside a witness); `field_ranges`: per event, the
    conditions its messages always satisfy (the interface's declared valid ranges, written
    over the event's own name); `param_ranges`: declared ranges of parameters."""

    topics: dict[str, str] = field(default_factory=dict)
    wheres: dict[str, Expr] = field(default_factory=dict)
    types: dict[str, ValueType] = field(default_factory=dict)
    defaults: dict[str, Scalar] = field(default_factory=dict)
    field_ranges: dict[str, tuple[Expr, ...]] = field(default_factory=dict)
    param_ranges: tuple[Expr, ...] = ()
    # param_ranges indexed by the parameters each reads (a selector of hundreds of
    # behaviours has hundreds of ranges; a query takes only those of the parameters it reads)
    _ranges_of: dict[str, tuple[tuple[frozenset[str], Expr], ...]] = field(
        default_factory=dict, init=False, repr=False, compare=False)
    # parameter -> its declared interval (`bounds.param_intervals`)
    intervals: dict[str, Interval] = field(default_factory=dict, init=False, repr=False,
                                           compare=False)

    # Equal contexts (every field but the defaults, which only show beside a witness) share
    # one number: the key of the verdicts `GuardSolver` caches across nets.
    ident: int = field(default=0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "intervals", param_intervals(self.param_ranges))
        meaning = (tuple(self.topics.items()), tuple(self.wheres.items()),
                   tuple(self.types.items()), tuple(self.field_ranges.items()),
                   self.param_ranges)
        object.__setattr__(self, "ident", _intern(meaning))
        index: dict[str, list[tuple[frozenset[str], Expr]]] = {}
        for r in self.param_ranges:
            names = frozenset(x.name for x in refs_in(r) if x.kind == "param")
            for n in names:
                index.setdefault(n, []).append((names, r))
        object.__setattr__(self, "_ranges_of", {k: tuple(v) for k, v in index.items()})

    def ranges_for(self, read: set[str]) -> list[Expr]:
        """The declared ranges over parameters all of which are in `read`, in order."""
        seen: dict[int, Expr] = {}
        for n in sorted(read):
            for names, r in self._ranges_of.get(n, ()):
                if names <= read:
                    seen.setdefault(id(r), r)
        return list(seen.values())


_CONTEXTS: dict[object, int] = {}
_VERDICTS: dict[tuple[int, str], bool] = {}  # (context, conditions) -> may hold
_CACHE_LIMIT = 200_000
_next_ident = itertools.count(1)


def _intern(meaning: object) -> int:
    if len(_CONTEXTS) > _CACHE_LIMIT // 10 or len(_VERDICTS) > _CACHE_LIMIT:
        _CONTEXTS.clear()  # fresh numbers from here on: no stale verdict can match them
        _VERDICTS.clear()
    ident = _CONTEXTS.get(meaning)
    if ident is None:
        ident = _CONTEXTS[meaning] = next(_next_ident)
    return ident


@dataclass(frozen=True)
class Answer:
    """`sat`: the conditions can hold together (True also when undecided); `proved`: the
    solver decided it; `witness`: values that make them hold (`name = value`)."""

    sat: bool
    proved: bool
    witness: tuple[str, ...] = ()
    # The same values by variable: (("msg", topic, path) | ("param", name, ()) | ..., value).
    values: tuple[tuple[tuple[object, ...], Scalar], ...] = ()

    def witness_text(self) -> str:
        return ", ".join(self.witness)


class _Unknown(Exception):
    """A sub-expression the translation does not express; its atom becomes a fresh term."""


class _Translation:
    def __init__(self, ctx: Context, z3ctx: z3.Context | None = None) -> None:
        self.ctx = ctx
        self.z = z3ctx
        self.vars: dict[tuple[object, ...], tuple[z3.ExprRef, Sort, str]] = {}
        self.opaque: dict[tuple[object, ...], z3.ExprRef] = {}
        self.side_of: dict[tuple[object, ...], z3.BoolRef] = {}  # a fresh term's definition
        self.latest: set[str] = set()  # events read at their latest value (their filter holds)
        self.shown: dict[str, str] = {}  # z3 name -> name in the witness
        # What the formulas translated since `record()` read: variable keys and the fresh
        # terms with a definition (a query must include the definitions of what it reads).
        self.used: set[tuple[object, ...]] = set()
        self.used_sides: set[tuple[object, ...]] = set()

    @property
    def side(self) -> list[z3.BoolRef]:
        return list(self.side_of.values())

    def record(self) -> None:
        self.used, self.used_sides, self.latest = set(), set(), set()

    # ---- variables

    def _key(self, ref: Ref, trigger: str | None) -> tuple[tuple[object, ...], str]:
        if ref.kind == "event":
            if ref.name == trigger:
                topic = self.ctx.topics.get(ref.name, ref.name)
                return ("msg", topic, ref.path), f"{ref.name}{_path(ref.path)}"
            self.latest.add(ref.name)
            return ("latest", ref.name, ref.path), f"{ref.name}{_path(ref.path)} (latest)"
        return (ref.kind, ref.name, ref.path), f"{ref.name}{_path(ref.path)}"

    def var(self, ref: Ref, trigger: str | None, sort: Sort | None) -> tuple[z3.ExprRef, Sort]:
        key, shown = self._key(ref, trigger)
        self.used.add(key)
        if key in self.vars:
            v, s, _ = self.vars[key]
            return v, s
        declared = self.ctx.types.get(f"{ref.kind}:{ref.name}") if not ref.path else None
        sort = _SORT_OF_TYPE.get(declared, sort) if declared else sort
        if sort is None:
            raise _Unknown
        name = f"v{len(self.vars)}"
        v = z3.Bool(name, self.z) if sort == "bool" else z3.Real(name, self.z) \
            if sort == "real" else z3.String(name, self.z)
        self.vars[key] = (v, sort, shown)
        self.shown[name] = shown
        return v, sort

    def fresh(self, expr: Expr, trigger: str | None, sort: Sort) -> z3.ExprRef:
        key = (repr(expr), trigger, sort)
        if key not in self.opaque:
            name = f"o{len(self.opaque)}"
            self.opaque[key] = z3.Bool(name, self.z) if sort == "bool" \
                else z3.Real(name, self.z)
        return self.opaque[key]

    # ---- terms

    def boolean(self, e: Expr, trig: str | None) -> z3.BoolRef:
        """`e` as a z3 formula; what is not expressible is a fresh proposition."""
        try:
            t, s = self.term(e, trig, "bool")
        except _Unknown:
            return self.fresh(e, trig, "bool")
        if s != "bool":
            return self.fresh(e, trig, "bool")
        return t

    def term(self, e: Expr, trig: str | None, want: Sort | None) -> tuple[z3.ExprRef, Sort]:
        if isinstance(e, Const):
            return _const(e.value, self.z)
        if isinstance(e, Ref):
            return self.var(e, trig, want)
        if isinstance(e, Unary):
            if e.op == "not":
                return z3.Not(self.boolean(e.operand, trig)), "bool"
            t, s = self.term(e.operand, trig, "real")
            if s != "real":
                raise _Unknown
            return -t, "real"
        if isinstance(e, Binary):
            return self.binary(e, trig)
        return self.call(e, trig)

    def binary(self, e: Binary, trig: str | None) -> tuple[z3.ExprRef, Sort]:
        if e.op in ("and", "or"):
            a, b = self.boolean(e.left, trig), self.boolean(e.right, trig)
            return (z3.And(a, b) if e.op == "and" else z3.Or(a, b)), "bool"
        if e.op in _CMP:
            try:
                a, b = self.pair(e.left, e.right, trig)
            except _Unknown:
                return self.fresh(e, trig, "bool"), "bool"
            (ta, sa), (tb, _) = a, b
            if e.op in ("==", "!="):
                return (ta == tb if e.op == "==" else ta != tb), "bool"
            if sa != "real":  # ordering on strings or booleans: not expressed
                return self.fresh(e, trig, "bool"), "bool"
            return _compare(e.op, ta, tb), "bool"
        if e.op == "%":
            raise _Unknown
        ta, sa = self.term(e.left, trig, "real")
        tb, sb = self.term(e.right, trig, "real")
        if sa != "real" or sb != "real":
            raise _Unknown
        ops = {"+": lambda x, y: x + y, "-": lambda x, y: x - y, "*": lambda x, y: x * y,
               "/": lambda x, y: x / y}
        return ops[e.op](ta, tb), "real"

    def pair(self, left: Expr, right: Expr, trig: str | None
             ) -> tuple[tuple[z3.ExprRef, Sort], tuple[z3.ExprRef, Sort]]:
        """Two compared operands, the sort of one telling the other's (`x == "red"`)."""
        try:
            a = self.term(left, trig, None)
        except _Unknown:
            b = self.term(right, trig, None)
            a = self.term(left, trig, b[1])
            return _same_sort(a, b)
        b = self.term(right, trig, a[1])
        return _same_sort(a, b)

    def _define(self, key: tuple[object, ...], definition: z3.BoolRef) -> None:
        self.side_of.setdefault(key, definition)
        self.used_sides.add(key)

    def call(self, e: Call, trig: str | None) -> tuple[z3.ExprRef, Sort]:
        if e.fn in ("abs", "sqrt", "min", "max"):
            args = [self.term(a, trig, "real") for a in e.args]
            if any(s != "real" for _, s in args):
                raise _Unknown
            x = [t for t, _ in args]
            if e.fn == "abs":
                return z3.If(x[0] >= 0, x[0], -x[0]), "real"
            if e.fn == "min":
                return z3.If(x[0] <= x[1], x[0], x[1]), "real"
            if e.fn == "max":
                return z3.If(x[0] >= x[1], x[0], x[1]), "real"
            root = self.fresh(e, trig, "real")
            # The engine's sqrt of a negative number fails the guard; a root is >= 0.
            self._define((repr(e), trig), z3.And(root >= 0, root * root == x[0]))
            return root, "real"
        if e.fn in ("running", "running_for"):
            # Which sub-nets run is the executive's state, not the message's: a free atom
            # (the composed model in system.py decides it from the instances it follows).
            return self.fresh(e, None, "bool"), "bool"
        if e.fn == "distance":
            d = self.fresh(e, trig, "real")
            self._define((repr(e), trig), d >= 0)
            return d, "real"
        raise _Unknown


def _path(path: tuple[str, ...]) -> str:
    return "".join(f".{p}" for p in path)


def _const(v: Scalar, z: z3.Context | None = None) -> tuple[z3.ExprRef, Sort]:
    if isinstance(v, bool):
        return z3.BoolVal(v, z), "bool"
    if isinstance(v, (int, float)):
        return z3.RealVal(Fraction(v), z), "real"
    return z3.StringVal(v, z), "string"


def _same_sort(a: tuple[z3.ExprRef, Sort], b: tuple[z3.ExprRef, Sort]
               ) -> tuple[tuple[z3.ExprRef, Sort], tuple[z3.ExprRef, Sort]]:
    if a[1] != b[1]:
        raise _Unknown  # a type error the compiler reports; nothing is decided on it
    return a, b


def _compare(op: str, a: z3.ExprRef, b: z3.ExprRef) -> z3.BoolRef:
    if op == "<":
        return a < b
    if op == "<=":
        return a <= b
    if op == ">":
        return a > b
    return a >= b


def _show(v: z3.ExprRef) -> str:
    if z3.is_true(v):
        return "true"
    if z3.is_false(v):
        return "false"
    if isinstance(v, z3.RatNumRef):
        f = v.as_fraction()
        return str(int(f)) if f.denominator == 1 else repr(float(f))
    if isinstance(v, z3.AlgebraicNumRef):
        return repr(float(v.approx(6).as_fraction()))
    if z3.is_string_value(v):
        return repr(v.as_string())
    return str(v)


def _python(v: z3.ExprRef) -> Scalar | None:
    if z3.is_true(v) or z3.is_false(v):
        return bool(z3.is_true(v))
    if isinstance(v, z3.RatNumRef):
        return float(v.as_fraction())
    if isinstance(v, z3.AlgebraicNumRef):
        return float(v.approx(9).as_fraction())
    if z3.is_string_value(v):
        return str(v.as_string())
    return None


def _trivial(conds: Iterable[Cond]) -> bool:
    return all(c.expr is None for c in conds)


# --------------------------------------------------------------------------- without the solver


def summary_of(conds: Iterable[Cond], ctx: Context, *, closure: bool = True) -> Summary:
    """The bounds (`rulelang.analysis.bounds`) of `conds`; with `closure`, of everything the
    solver is given with them: the triggering events' valid ranges, the filters and ranges of
    the latest values read, the ranges of the parameters read."""
    out = Summary()
    conds = list(conds)

    def add(e: Expr, trigger: str | None) -> None:
        add_condition(out, e, trigger, ctx.topics, ctx.intervals, ctx.types)

    for c in conds:
        if c.expr is not None:
            add(c.expr, c.trigger)
    if not closure:
        return out
    for ev in sorted({c.trigger for c in conds if c.trigger is not None}):
        for r in ctx.field_ranges.get(ev, ()):
            add(r, ev)
    done: set[str] = set()
    while True:
        latest = {str(k[1]) for k in out.bounds if k[0] == "latest"} - done
        if not latest:
            break
        for ev in sorted(latest):
            done.add(ev)
            where = ctx.wheres.get(ev)
            for x in ((where,) if where is not None else ()) + ctx.field_ranges.get(ev, ()):
                add(x, None)
    read = {str(k[1]) for k in out.bounds if k[0] == "param"}
    for r in ctx.ranges_for(read):
        add(r, None)
    return out


def quick_decide(conds: list[Cond], ctx: Context) -> bool | None:
    """False when the bounds of `conds` prove them unsatisfiable, True when they prove them
    satisfiable (every condition an exact bound), None when the solver must say."""
    return summary_of(conds, ctx).decide()


def quick_disjoint(conds: list[Cond], ctx: Context) -> bool:
    """True when the top-level conjuncts of `conds` bound one value with constants (or
    ranged parameters) that exclude each other (`kind == "stop"` and `kind == "yield"`;
    `x < 10` and `x >= 20`)."""
    return summary_of(conds, ctx, closure=False).empty()


def solve(conds: list[Cond], ctx: Context, *, fast: bool = True,
          isolated: bool = False) -> Answer:
    """Can every condition of `conds` hold at one instant? With a witness when it can.
    `fast=False` asks the solver even where the bounds already know. `isolated`: in a z3
    context of its own, so the witness does not depend on the queries asked before (z3's
    model of the same formulas varies with the terms its context already holds)."""
    if _trivial(conds):
        return Answer(True, True)
    if fast and quick_decide(conds, ctx) is False:
        return Answer(False, True)
    z = z3.Context() if isolated else None
    tr = _Translation(ctx, z)
    formulas = [tr.boolean(c.expr, c.trigger) for c in conds if c.expr is not None]
    for ev in sorted({c.trigger for c in conds if c.trigger is not None}):
        formulas += [tr.boolean(r, ev) for r in ctx.field_ranges.get(ev, ())]
    done: set[str] = set()
    while tr.latest - done:  # each latest value read satisfies its event's filter and ranges
        ev = min(tr.latest - done)
        done.add(ev)
        where = ctx.wheres.get(ev)
        extra = ((where,) if where is not None else ()) + ctx.field_ranges.get(ev, ())
        formulas += [tr.boolean(x, None) for x in extra]
    read = {str(k[1]) for k in tr.vars if k[0] == "param"}
    formulas += [tr.boolean(r, None) for r in ctx.ranges_for(read)]
    solver = z3.Solver(ctx=z)
    solver.set("timeout", SOLVER_TIMEOUT_MS)
    solver.add(*formulas, *tr.side)
    verdict = solver.check()
    if verdict == z3.unsat:
        return Answer(False, True)
    if verdict == z3.unknown:
        return Answer(True, False)
    model = solver.model()
    shown = []
    values: list[tuple[tuple[object, ...], Scalar]] = []
    for key, (v, _, _) in tr.vars.items():
        py = _python(model.eval(v, model_completion=True))
        if py is not None:
            values.append((key, py))
    for v, _, name in sorted(tr.vars.values(), key=lambda x: x[2]):
        value = _show(model.eval(v, model_completion=True))
        if name in ctx.defaults:
            default = ctx.defaults[name]
            value += f" (default {str(default).lower() if isinstance(default, bool) else default!r})"
        shown.append(f"{name} = {value}")
    return Answer(True, True, tuple(shown), tuple(values))


_Part = tuple[list[z3.BoolRef], frozenset[tuple[object, ...]], frozenset[tuple[object, ...]],
              frozenset[str]]  # formulas, variables read, definitions used, latest values read


class GuardSolver:
    """"Can these conditions hold together?" for many queries over one net's conditions: one
    z3 solver and one translation, each condition translated once (cached by the caller's
    key), each query a push/pop. Answers what `solve(...).sat` answers (the same formulas:
    the conditions, the triggering events' ranges, the latest values' filters and ranges,
    the parameters' ranges), without a witness: ask `solve` for one."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.tr = _Translation(ctx)
        self.solver = z3.Solver()
        self.solver.set("timeout", SOLVER_TIMEOUT_MS)
        self._parts: dict[object, _Part] = {}
        self.queries = 0  # how many went to z3 (for the statistics)

    def _part(self, key: object, exprs: list[tuple[Expr, str | None]]) -> _Part:
        part = self._parts.get(key)
        if part is None:
            self.tr.record()
            formulas = [self.tr.boolean(e, trig) for e, trig in exprs]
            part = (formulas, frozenset(self.tr.used), frozenset(self.tr.used_sides),
                    frozenset(self.tr.latest))
            self._parts[key] = part
        return part

    def sat(self, conds: list[tuple[object, list[Cond]]]) -> bool:
        """False only when the conditions (each list cached under its key) cannot hold
        together; an undecided query ("unknown") counts as may hold. Verdicts are cached
        across nets by context and conditions (copies of a behaviour ask the same)."""
        # By repr, not by value: Const(True) == Const(1) as dataclasses, not to the solver.
        verdict_key = (self.ctx.ident, repr([c for _, cs in conds for c in cs]))
        verdict = _VERDICTS.get(verdict_key)
        if verdict is None:
            verdict = _VERDICTS[verdict_key] = self._solve(conds)
        return verdict

    def _solve(self, conds: list[tuple[object, list[Cond]]]) -> bool:
        parts = [self._part(key, [(c.expr, c.trigger) for c in cs if c.expr is not None])
                 for key, cs in conds]
        for ev in sorted({c.trigger for _, cs in conds for c in cs if c.trigger is not None}):
            parts.append(self._part(("ranges", ev), [(r, ev) for r in
                                                     self.ctx.field_ranges.get(ev, ())]))
        done: set[str] = set()
        while True:
            latest = set().union(*(p[3] for p in parts)) - done
            if not latest:
                break
            ev = min(latest)
            done.add(ev)
            where = self.ctx.wheres.get(ev)
            extra = ((where,) if where is not None else ()) + self.ctx.field_ranges.get(ev, ())
            parts.append(self._part(("latest", ev), [(x, None) for x in extra]))
        read = {str(k[1]) for p in parts for k in p[1] if k[0] == "param"}
        parts += [self._part(("range", id(r)), [(r, None)]) for r in self.ctx.ranges_for(read)]
        sides = set().union(*(p[2] for p in parts))
        self.queries += 1
        self.solver.push()
        try:
            self.solver.add(*[f for p in parts for f in p[0]],
                            *[self.tr.side_of[k] for k in sorted(sides, key=repr)])
            return bool(self.solver.check() != z3.unsat)
        finally:
            self.solver.pop()


def may_both_hold(conds: list[Cond], ctx: Context) -> bool:
    """False only when the conjunction of `conds` is provably unsatisfiable."""
    return solve(conds, ctx).sat


# --------------------------------------------------------------------------- nets


def context_for(net: Net) -> Context:
    """How the guards of `net` read: its events' topics and filters, declared types, defaults."""
    types: dict[str, ValueType] = {f"param:{p.name}": p.type for p in net.params}
    types.update({f"{v.kind}:{v.name}": v.type for v in net.variables})
    ranges: dict[str, tuple[Expr, ...]] = {e.name: tuple(Binary(r.op, Ref("event", e.name, r.path), Const(r.bound))
                            for r in e.ranges) for e in net.events if e.ranges}
    return Context(topics={e.name: e.topic for e in net.events},
                   wheres={e.name: e.where for e in net.events if e.where is not None},
                   types=types, defaults={p.name: p.default for p in net.params},
                   field_ranges=ranges, param_ranges=param_ranges(net))


def param_ranges(net: Net) -> tuple[Expr, ...]:
    """The declared ranges of the net's parameters as conditions (`low <= p <= high`): a
    deployment can set a parameter only inside its range (the dispatcher refuses others)."""
    out: list[Expr] = []
    for p in net.params:
        if p.range is not None:
            out += [Binary(">=", Ref("param", p.name), Const(p.range[0])),
                    Binary("<=", Ref("param", p.name), Const(p.range[1]))]
    return tuple(out)


def conditions(net: Net, t: Transition) -> list[Cond]:
    """What must hold for `t` to fire: its guard, and for a message trigger its event's filter,
    both over the triggering message."""
    trig = t.trigger
    if isinstance(trig, MessageTrigger):
        ev = net.event(trig.event)
        where = ev.where if ev is not None else None
        return [Cond(trig.guard, trig.event), Cond(where, trig.event)]
    return [Cond(trig.guard)]
