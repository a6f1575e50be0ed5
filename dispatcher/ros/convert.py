"""Conversions between ROS 2 messages and the engine's plain dicts, and request/status records.

Side-effect free: no node, no rclpy import (message classes are imported lazily by name, and
only for types an ament index lists as installed interfaces, so a net cannot make us import
an arbitrary module). The ROS node calls these; serialization stays in the node and its
parts (rclpy.serialization).
"""

from __future__ import annotations

import importlib
import re
from typing import Any

from dispatcher.engine.records import ConvertError

TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/msg/([A-Z][A-Za-z0-9_]*)$")
_FLOATS = {"float", "double", "long double", "float32", "float64"}
# Integer ranges by IDL type name. Checked here because Jazzy's generated setters skip their
# own checks unless the message was made with check_fields.
_INTS: dict[str, tuple[int, int]] = {
    "octet": (0, 255), "char": (0, 255), "byte": (0, 255), "uint8": (0, 255),
    "int8": (-128, 127), "uint16": (0, 2**16 - 1), "int16": (-(2**15), 2**15 - 1),
    "uint32": (0, 2**32 - 1), "int32": (-(2**31), 2**31 - 1), "uint64": (0, 2**64 - 1),
    "int64": (-(2**63), 2**63 - 1), "short": (-(2**15), 2**15 - 1),
    "unsigned short": (0, 2**16 - 1), "long": (-(2**31), 2**31 - 1),
    "unsigned long": (0, 2**32 - 1), "long long": (-(2**63), 2**63 - 1),
    "unsigned long long": (0, 2**64 - 1)}




# --------------------------------------------------------------------------- message classes

_classes: dict[str, type] = {}


def installed_interfaces(package: str) -> set[str] | None:
    """`{"msg/Bool", ...}` of an installed interface package per the ament index, or None."""
    try:
        from ament_index_python import get_resource
    except ImportError:  # pragma: no cover - ament_index_python comes with rclpy
        return None
    try:
        content, _ = get_resource("rosidl_interfaces", package)
    except LookupError:
        return None
    return {line.rsplit(".", 1)[0] for line in content.splitlines() if line.strip()}


def message_class(type_name: str) -> type:
    """The Python class of `pkg/msg/Type` (any installed type). Raises ConvertError."""
    cls = _classes.get(type_name)
    if cls is not None:
        return cls
    m = TYPE_RE.match(type_name)
    if m is None:
        raise ConvertError(f"{type_name!r} is not a ROS 2 message type name (pkg/msg/Type)")
    package, name = m.groups()
    listed = installed_interfaces(package)
    if listed is None:
        raise ConvertError(f"message package {package!r} is not installed (no ament index "
                           "entry); install it or fix the type name")
    if f"msg/{name}" not in listed:
        raise ConvertError(f"{package} has no message {name!r}")
    try:
        module = importlib.import_module(f"{package}.msg")
        cls = getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise ConvertError(f"cannot import {type_name}: {exc}") from None
    if not isinstance(cls, type):
        raise ConvertError(f"{type_name} is not a message class")
    _classes[type_name] = cls
    return cls


# --------------------------------------------------------------------------- msg -> dict


def msg_to_dict(msg: Any) -> dict[str, Any]:
    """A message as the engine sees it: nested dicts, lists and scalars."""
    return {name: _plain(getattr(msg, name)) for name in msg.get_fields_and_field_types()}


def _plain(value: Any) -> Any:
    if hasattr(value, "get_fields_and_field_types"):
        return msg_to_dict(value)
    if isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, bytes) and len(value) == 1:
        return value[0]  # a `byte` field (rclpy's 1-byte bytes): the number, as decoders give
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and array.array of numbers
        return value.tolist()
    return value


# --------------------------------------------------------------------------- dict -> msg


def dict_to_msg(type_name: str, data: dict[str, Any]) -> Any:
    """Build a message of `type_name` from a (partial) dict; unset fields keep defaults."""
    return _fill(message_class(type_name)(), data, type_name)


def fill(msg: Any, data: dict[str, Any], where: str) -> Any:
    """Set the fields of an existing message object (a service request, say) from a dict."""
    return _fill(msg, data, where)


def _fill(msg: Any, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConvertError(f"{where}: expected a message (a mapping), got {_show(data)}")
    slots = dict(zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES, strict=True))
    for name, value in data.items():
        slot = slots.get(name)
        if slot is None:
            known = ", ".join(slots) or "none"
            raise ConvertError(f"{where}: {type(msg).__name__} has no field {name!r} "
                               f"(fields: {known})")
        path = f"{where}.{name}"
        converted = _value(slot, value, path, getattr(msg, name))
        try:
            setattr(msg, name, converted)
        except (AssertionError, TypeError, ValueError, OverflowError) as exc:
            raise ConvertError(f"{path}: {_show(value)} does not fit ({exc or 'out of range'})"
                               ) from None
    return msg


def _value(slot: Any, value: Any, path: str, current: Any) -> Any:
    from rosidl_parser.definition import (
        AbstractNestedType,
        AbstractString,
        AbstractWString,
        BasicType,
        NamespacedType,
    )

    if isinstance(slot, NamespacedType):
        return _fill(_nested_class(slot)(), value, path)
    if isinstance(slot, AbstractNestedType):
        if not isinstance(value, (list, tuple)):
            raise ConvertError(f"{path}: expected a list, got {_show(value)}")
        return [_value(slot.value_type, v, f"{path}[{i}]", None) for i, v in enumerate(value)]
    if isinstance(slot, (AbstractString, AbstractWString)):
        if not isinstance(value, str):
            raise ConvertError(f"{path}: expected a string, got {_show(value)}")
        return value
    if isinstance(slot, BasicType):
        return _basic(slot.typename, value, path)
    return value


def _basic(typename: str, value: Any, path: str) -> Any:
    if typename == "boolean":
        if not isinstance(value, bool):
            raise ConvertError(f"{path}: expected true/false, got {_show(value)}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConvertError(f"{path}: expected a number, got {_show(value)}")
    if typename in _FLOATS:
        return float(value)
    if typename in _INTS:
        if isinstance(value, float):
            if not value.is_integer():
                raise ConvertError(f"{path}: expected an integer, got {value!r}")
            value = int(value)
        low, high = _INTS[typename]
        if not low <= value <= high:
            raise ConvertError(f"{path}: {value} is out of range for {typename} "
                               f"({low}..{high})")
        # rclpy holds `byte`/`octet` as a 1-byte bytes object; an int there serializes
        # as garbage instead of failing.
        return bytes([value]) if typename in ("byte", "octet") else value
    if typename in _FLOATS:
        return float(value)
    return value


def _nested_class(slot: Any) -> type:
    return message_class("/".join(slot.namespaces) + "/" + slot.name)


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
