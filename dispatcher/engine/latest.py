"""The latest value of every event binding (and per element) and the index of bindings by topic."""

from __future__ import annotations

from typing import Any

from dispatcher.engine.expr import ElementLatest, EvalError, Scope, Value
from dispatcher.engine.payload import FAILED, at_path, element_of
from dispatcher.engine.program import BindingKey, Program


class LatestValues:
    """Which bindings the running nets hold on each topic (reference-counted), their filters
    and the fields they read, and the latest message that matched each of them. `stats` is
    the engine's counter dict (shared, so the counts stay in one place)."""

    def __init__(self, stats: dict[str, int]) -> None:
        self.stats = stats
        self.latest: dict[BindingKey, Value] = {}
        # Events that name an element (`about`): binding -> element -> its latest report, the
        # current state per element that a behaviour activated for that element reads.
        self.latest_about: dict[BindingKey, dict[Any, Value]] = {}
        self.abouts: dict[BindingKey, tuple[str, ...]] = {}
        self.where_scope = Scope(self.latest)
        self.topic_keys: dict[str, dict[BindingKey, int]] = {}  # topic -> binding -> refs
        self.wheres: dict[BindingKey, Any] = {}
        self.reads: dict[BindingKey, dict[tuple[str, ...], int]] = {}  # paths nets read
        self.topic_type: dict[str, str] = {}

    def subscriptions(self) -> dict[str, str]:
        return {t: self.topic_type[t] for t in self.topic_keys}

    def subscribe(self, prog: Program, delta: int) -> bool:
        """Count `prog`'s bindings in (+1) or out (-1); True when a topic came or went."""
        changed = False
        for b in prog.bindings.values():
            keys = self.topic_keys.setdefault(b.topic, {})
            n = keys.get(b.key, 0) + delta
            if not keys:
                changed = True  # a new topic
            reads = self.reads.setdefault(b.key, {})
            for path in b.reads:
                reads[path] = reads.get(path, 0) + delta
                if reads[path] <= 0:
                    del reads[path]
            if not reads:
                del self.reads[b.key]
            if n > 0:
                keys[b.key] = n
                self.wheres[b.key] = b.where
                if b.about:
                    self.abouts[b.key] = b.about
                known = self.topic_type.setdefault(b.topic, b.type)
                if known != b.type and delta > 0:
                    self.stats["topic_type_conflicts"] += 1
            else:
                # Nobody listens any more: its latest value would go stale unseen, so a
                # later run must wait for a fresh message (a left lane "clear" from minutes
                # ago must not start an overtaking).
                keys.pop(b.key, None)
                self.wheres.pop(b.key, None)
                self.latest.pop(b.key, None)
                self.latest_about.pop(b.key, None)
                self.abouts.pop(b.key, None)
            if not keys:
                changed = True
                del self.topic_keys[b.topic]
                self.topic_type.pop(b.topic, None)
        return changed

    def complete(self, key: BindingKey, data: dict[str, Any]) -> bool:
        for path in self.reads.get(key, {}):
            node: Any = data
            for part in path:
                if not isinstance(node, dict) or part not in node:
                    return False
                node = node[part]
        return True

    def matches(self, key: BindingKey, data: dict[str, Any]) -> bool | None:
        """Whether `data` is a message of that event; None when its filter cannot be
        decided on it (a wrongly typed field): such a message says nothing either way."""
        where = self.wheres.get(key)
        if where is None:
            return True
        s = self.where_scope
        s.override_key, s.override_value = key, data
        try:
            value = where(s)
        except EvalError as exc:
            self.stats[exc.reason] += 1
            return None
        finally:
            s.override_key, s.override_value = None, None
        return value if isinstance(value, bool) else None

    def keep(self, key: BindingKey, data: dict[str, Any]) -> None:
        """`data` matched `key`: it is now its latest value (and its element's)."""
        self.latest[key] = data
        if key in self.abouts:
            self.latest_about.setdefault(key, {})[element_of(data, self.abouts[key])] = data

    def forget(self, key: BindingKey, data: dict[str, Any]) -> None:
        """The monitor's state is now another one: this event is no longer current (a
        `safe_merge` followed by a `not_safe_merge` leaves no current safe one) — for the
        element the report is about, and as the latest about any element."""
        self.latest.pop(key, None)
        if key in self.abouts:
            self.latest_about.get(key, {}).pop(element_of(data, self.abouts[key]), None)

    def own_latest(self, prog: Program, args: dict[str, Any]) -> dict[BindingKey, Value] | \
            ElementLatest:
        """What an instance's guards read as latest values: an instance whose input follows
        its element reads, for every event about an element, the reports about its own."""
        if not prog.follows:
            return self.latest
        name, _, about = prog.follows[0]
        element = at_path(args.get(name), about)
        if element is FAILED or not isinstance(element, (int, str)):
            return self.latest
        keys = frozenset(b.key for b in prog.bindings.values() if b.about)
        return ElementLatest(self.latest, self.latest_about, keys, element)
