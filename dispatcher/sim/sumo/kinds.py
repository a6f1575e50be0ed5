"""The table that names regulatory elements from network features: the shipped default
(`kinds.yaml` beside this module) and a world's own `kinds:` rules before it, as data, so a
user adds a kind without Python; `classify` picks the first rule whose conditions hold."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from rulecore.errors import InputError

NONE = "none"  # a rule's kind meaning: no element at this junction
UNKNOWN = "unknown"  # ... meaning: the map cannot classify the junction (said in the report)
DEFAULT_TABLE = Path(__file__).with_name("kinds.yaml")
SECTIONS = ("junctions", "crossings")
# condition -> the type its value has (a list of names, or a flag)
CONDITIONS: dict[str, dict[str, type]] = {
    "junctions": {"junction_type": list, "link_state": list, "signal": bool,
                  "roundabout_entry": bool, "car_foe": bool},
    "crossings": {"priority": bool, "signal": bool, "side": list},
}
RULE_KEYS = {"kind", "fallback"}


@dataclass(frozen=True)
class KindRule:
    kind: str
    conditions: tuple[tuple[str, Any], ...]  # (name, frozenset of names | bool)
    fallback: str = ""
    origin: str = ""  # where the rule was written (file), for messages

    def matches(self, features: dict[str, Any]) -> bool:
        for name, want in self.conditions:
            have = features.get(name)
            if isinstance(want, frozenset):
                if str(have) not in want:
                    return False
            elif bool(have) != want:
                return False
        return True


@dataclass(frozen=True)
class KindTable:
    junctions: tuple[KindRule, ...]
    crossings: tuple[KindRule, ...]

    def before(self, other: KindTable) -> KindTable:
        """This table's rules first, then `other`'s (a world's rules before the default)."""
        return KindTable(self.junctions + other.junctions, self.crossings + other.crossings)

    def signature(self) -> str:
        """A text that is the same for the same rules in every process (for cache keys)."""
        return ";".join(f"{r.kind}/{r.fallback}/" + ",".join(
            f"{k}={sorted(v) if isinstance(v, frozenset) else v}" for k, v in r.conditions)
            for r in self.junctions + self.crossings)

    def kinds(self) -> set[str]:
        return {r.kind for r in self.junctions + self.crossings if r.kind not in (NONE, UNKNOWN)}

    def fallbacks(self) -> dict[str, str]:
        return {r.kind: r.fallback for r in self.junctions + self.crossings if r.fallback}


class KindTableError(InputError):
    """A rule of a kinds table that cannot be read; `where` is (section, index) or ()."""

    def __init__(self, text: str, where: tuple[str, int] | tuple[()] = ()) -> None:
        super().__init__(text)
        self.where = where


def parse_table(data: Any, origin: str = "") -> KindTable:
    """A kinds table from its YAML data ({junctions: [rule...], crossings: [rule...]})."""
    if not isinstance(data, dict):
        raise KindTableError("a kinds table is a mapping with junctions: and crossings:")
    for key in data:
        if key not in SECTIONS:
            raise KindTableError(f"unknown section {key!r} (expected junctions or crossings)")
    out: dict[str, tuple[KindRule, ...]] = {}
    for section in SECTIONS:
        rules = data.get(section) or []
        if not isinstance(rules, list):
            raise KindTableError(f"{section}: a list of rules")
        out[section] = tuple(_rule(section, i, r, origin) for i, r in enumerate(rules))
    return KindTable(out["junctions"], out["crossings"])


def _rule(section: str, index: int, raw: Any, origin: str) -> KindRule:
    where = (section, index)
    if not isinstance(raw, dict) or not isinstance(raw.get("kind"), str) or not raw["kind"]:
        raise KindTableError(f"{section} rule {index + 1}: a mapping with a kind", where)
    known = CONDITIONS[section]
    conditions: list[tuple[str, Any]] = []
    for key, value in raw.items():
        if key in RULE_KEYS:
            continue
        if key not in known:
            raise KindTableError(f"{section} rule {index + 1}: unknown condition {key!r} "
                                 f"(one of {', '.join(sorted(known))})", where)
        if known[key] is bool:
            if not isinstance(value, bool):
                raise KindTableError(f"{section} rule {index + 1}: {key} is true or false",
                                     where)
            conditions.append((key, value))
        else:
            names = value if isinstance(value, list) else [value]
            conditions.append((key, frozenset(str(v) for v in names)))
    fallback = raw.get("fallback", "")
    if not isinstance(fallback, str):
        raise KindTableError(f"{section} rule {index + 1}: fallback is a kind", where)
    return KindRule(str(raw["kind"]), tuple(conditions), fallback, origin)


@functools.lru_cache(maxsize=1)
def default_table() -> KindTable:
    return parse_table(yaml.safe_load(DEFAULT_TABLE.read_text(encoding="utf-8")),
                       str(DEFAULT_TABLE))


def classify(rules: tuple[KindRule, ...], features: dict[str, Any]) -> KindRule | None:
    """The first rule that holds for these features (None: the table has no rule)."""
    return next((r for r in rules if r.matches(features)), None)


def reported_kind(kind: str, handled: frozenset[str] | None, fallbacks: dict[str, str]) -> str:
    """The kind sent to the executive: `kind` itself, or, while no behaviour handles it,
    its fallback (followed while that too is unhandled). `handled` None: no nets known."""
    seen = {kind}
    while handled is not None and kind not in handled and fallbacks.get(kind, "") not in seen \
            and fallbacks.get(kind):
        kind = fallbacks[kind]
        seen.add(kind)
    return kind


def handled_kinds(programs: Any) -> frozenset[str]:
    """The element kinds some behaviour of the nets starts for: the string constants its
    activation guard compares `<event>.kind` with (read from the nets, not hard-coded)."""
    from rulecore.netmodel import Binary, Const, Ref

    found: set[str] = set()

    def walk(expr: Any) -> None:
        if isinstance(expr, Binary):
            if expr.op == "==":
                for a, b in ((expr.left, expr.right), (expr.right, expr.left)):
                    if isinstance(a, Ref) and a.path[-1:] == ("kind",) \
                            and isinstance(b, Const) and isinstance(b.value, str):
                        found.add(b.value)
            walk(expr.left)
            walk(expr.right)
        elif hasattr(expr, "operand"):
            walk(expr.operand)
        elif hasattr(expr, "args") and isinstance(expr.args, tuple):
            for a in expr.args:
                walk(a)

    for prog in programs:
        net = getattr(prog, "net", prog)
        act = getattr(net, "activation", None)
        if act is not None and act.trigger.guard is not None:
            walk(act.trigger.guard)
    return frozenset(found)
