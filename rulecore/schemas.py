"""ROS 2 message schemas for type-checking rules, without ROS installed.

Standard Jazzy types come from the `rosbags` type store (pure Python, the same definitions
the ROS packages are generated from); a project's own packages are read from their `.msg`
files (`messages from "DIR"` in an interface). Reading `.msg` text is rosbags' job too.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from rulecore.netmodel import ValueType

# A message type name: a package (lower case, REP 144), /msg/, a CamelCase name.
_TYPE_RE = re.compile(r"^[a-z][a-z0-9_]*/msg/[A-Z][A-Za-z0-9]*$")
_INT = {"int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "byte",
        "char", "octet"}
_FLOAT = {"float32", "float64"}

# Types that stand for a point in the plane, accepted by distance().
POINT_TYPES = {"geometry_msgs/msg/Point", "geometry_msgs/msg/Pose",
               "geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/Point32",
               "geometry_msgs/msg/PointStamped"}


def is_message_type_name(name: str) -> bool:
    """Whether `name` is a ROS 2 message type name: the one pattern, for compiler and checker."""
    return bool(_TYPE_RE.match(name))


@dataclass(frozen=True, slots=True)
class FieldType:
    """What a field path resolves to: a scalar type, or a message (with its type name)."""

    kind: ValueType
    message: str = ""
    array: bool = False

    def describe(self) -> str:
        if self.kind == "message":
            return f"a {self.message} message"
        return {"bool": "a bool", "int": "an int", "float": "a float",
                "string": "a string"}.get(self.kind, "a value") + (" array" if self.array else "")


def installed_share_dirs() -> list[Path]:
    """The share/ folders of the installed ament prefixes (AMENT_PREFIX_PATH), where each
    package keeps its .msg files (share/PKG/msg/Name.msg)."""
    return [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
            if p]


@dataclass
class Schemas:
    """Field definitions of every known message type: the one schema source of the compiler
    and the checker. With `search_installed`, a package the store does not know is read from
    the installed prefixes (the checker of compiled nets has no interface to name folders)."""

    store: Any = field(default_factory=lambda: get_typestore(Stores.ROS2_JAZZY))
    loaded_dirs: set[Path] = field(default_factory=set)
    problems: list[str] = field(default_factory=list)
    search_installed: bool = False
    searched: set[str] = field(default_factory=set)  # packages looked for in the prefixes

    def add_package_dir(self, root: Path) -> None:
        """Register every `PKG/msg/*.msg` under `root` (an interfaces folder)."""
        root = root.resolve()
        if root in self.loaded_dirs:
            return
        self.loaded_dirs.add(root)
        self._register(sorted(root.glob("*/msg/*.msg")))

    def _register(self, msg_files: list[Path]) -> None:
        """Register `.../PKG/msg/Name.msg` files in one batch (they may nest each other)."""
        types: dict[str, Any] = {}
        for msg in msg_files:
            name = f"{msg.parent.parent.name}/msg/{msg.stem}"
            try:
                types.update(get_types_from_msg(msg.read_text(encoding="utf-8"), name))
            except (TypesysError, OSError, UnicodeDecodeError) as exc:
                self.problems.append(f"{msg}: {exc}")
        if types:
            self.store.register(types)

    def knows(self, type_name: str) -> bool:
        if type_name in self.store.fielddefs:
            return True
        package = type_name.partition("/")[0]
        if not self.search_installed or package in self.searched:
            return False
        self.searched.add(package)
        for share in installed_share_dirs():
            if (share / package / "msg").is_dir():
                self._register(sorted((share / package / "msg").glob("*.msg")))
                break
        return type_name in self.store.fielddefs

    def knows_package(self, package: str) -> bool:
        """Whether any message of `package` is known (then a missing type is a mistake)."""
        return any(t.startswith(package + "/") for t in self.store.fielddefs)

    def fields(self, type_name: str) -> dict[str, FieldType]:
        _, defs = self.store.fielddefs[type_name]
        return {name: self._field_type(spec) for name, spec in defs
                if name != "structure_needs_at_least_one_member"}

    def _field_type(self, spec: tuple[Any, Any]) -> FieldType:
        nodetype, details = spec
        kind = getattr(nodetype, "name", str(nodetype))
        if kind == "BASE":
            base = details[0]
            if base in _INT:
                return FieldType("int")
            if base in _FLOAT:
                return FieldType("float")
            if base == "bool":
                return FieldType("bool")
            return FieldType("string")
        if kind == "NAME":
            return FieldType("message", str(details))
        # arrays and sequences: elements are not addressable from a guard
        return FieldType("any", array=True)

    def resolve(self, type_name: str, path: tuple[str, ...]) -> FieldType | str:
        """The type at `path` inside `type_name`, or the name of the first missing field."""
        current = FieldType("message", type_name)
        for part in path:
            if current.kind != "message":
                return part
            if not self.knows(current.message):
                return FieldType("any")
            fields = self.fields(current.message)
            if part not in fields:
                return part
            current = fields[part]
        return current
