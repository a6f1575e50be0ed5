"""Looking into incoming messages (plain nested dicts): non-finite numbers, paths, ranges."""

from __future__ import annotations

import math
from typing import Any

from rulecore.netmodel import FieldRange

FAILED: Any = object()


def non_finite(value: Any, path: tuple[str, ...] = ()) -> tuple[str, ...] | None:
    """The path of the first NaN or infinity in a message (plain nested dicts and lists), or
    None. Every number is looked at, not only those a net reads: a whole sub-message may flow
    into a command (`position = element.position`)."""
    if isinstance(value, float):
        return None if math.isfinite(value) else path
    if isinstance(value, dict):
        for k, v in value.items():
            found = non_finite(v, (*path, str(k)))
            if found is not None:
                return found
    elif isinstance(value, list):
        for i, v in enumerate(value):
            found = non_finite(v, (*path, str(i)))
            if found is not None:
                return found
    return None


def data_at(data: Any, path: tuple[str, ...]) -> Any:
    """The value at `path` of a message (list items by index), or None when it is missing."""
    node = data
    for part in path:
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    return node


def in_range(r: FieldRange, data: dict[str, Any]) -> bool:
    """A missing field is not checked here (a decision that reads it is refused as
    incomplete); a value that is not a number cannot be in a numeric range."""
    value = data_at(data, r.path)
    if value is None:
        return True
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return r.holds(float(value))


def path_text(path: tuple[str, ...]) -> str:
    return ".".join(path) or "the message"


def element_of(data: Any, about: tuple[str, ...]) -> Any:
    """The element a report is about (its `about` field), hashable; None when it has none."""
    value = at_path(data, about)
    return value if isinstance(value, (int, str)) else None


def at_path(data: Any, path: tuple[str, ...]) -> Any:
    for part in path:
        if not isinstance(data, dict) or part not in data:
            return FAILED
        data = data[part]
    return data
