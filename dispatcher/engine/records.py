"""The executive's records as plain fields: times, status and snapshot fields, run and kill orders.

Pure and ROS-free: the node fills messages from these fields and the replay reads the same
fields back from the log, so both sides agree on one definition.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from rulecore.errors import InputError

if TYPE_CHECKING:
    from dispatcher.engine.instance import InstanceView
    from dispatcher.engine.outputs import Status

MAX_ARGS_JSON = 64 * 1024
MAX_REASON = 300  # characters of a drop reason or a refusal (a 1 MB input is not repeated)
MAX_NAME = 80  # characters of a name echoed from a request


def clip(text: str, limit: int = MAX_REASON) -> str:
    """`text`, cut to `limit` characters with a note of how much was left out."""
    if len(text) <= limit:
        return text
    return f"{text[: limit - 30]}... ({len(text) - limit + 30} more characters)"


def name_of(value: object) -> str:
    """A name from a request, quoted and clipped for a message."""
    return repr(clip(str(value), MAX_NAME))


class ConvertError(InputError, ValueError):
    """A value that does not fit a message type or a request (the text names the field)."""



# --------------------------------------------------------------------------- time


def time_fields(seconds: float) -> dict[str, int]:
    """builtin_interfaces/Time of a clock reading in seconds."""
    if not math.isfinite(seconds) or seconds < 0:
        return {"sec": 0, "nanosec": 0}
    ns = round(seconds * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


# --------------------------------------------------------------------------- status records


def cause_of(trigger: dict[str, Any] | None) -> str:
    """The NetStatus `cause` text of an engine trigger record."""
    if not trigger:
        return ""
    kind = trigger.get("kind", "")
    if kind == "message":
        return f"message:{trigger.get('event', '')}"
    if kind == "timeout":
        return f"timeout:{trigger.get('timer', '')}"
    if kind == "ended":
        return f"ended:{trigger.get('net', '')}"
    return str(kind)


def status_fields(status: Status, bundle_version: str) -> dict[str, Any]:
    """rulelang_msgs/msg/NetStatus fields of an engine status record."""
    return {"stamp": time_fields(status.time), "event": status.kind,
            "instance": status.instance or 0, "net": status.net, "owner": status.owner,
            "parent": status.parent or 0, "marking": list(status.marking),
            "transition": status.transition, "cause": cause_of(status.trigger),
            "detail": status.detail, "bundle_version": bundle_version}


def snapshot_fields(instances: list[InstanceView], versions: dict[int, str],
                    bundle_version: str, now: float,
                    stats: dict[str, int] | None = None) -> dict[str, Any]:
    """rulelang_msgs/msg/Snapshot fields of `Engine.instances()`; `versions` maps an
    instance to the bundle version it started on; `stats` are the engine's counters."""
    stamp = time_fields(now)
    return {"stamp": stamp, "bundle_version": bundle_version,
            "stats_json": json.dumps(stats or {}, sort_keys=True), "instances": [
        {"stamp": stamp, "event": "running", "instance": i.instance, "net": i.net,
         "owner": i.owner, "parent": i.parent or 0,
         "marking": list(i.marking), "transition": "", "cause": "", "detail": "",
         "bundle_version": versions.get(i.instance, bundle_version)}
        for i in instances]}


# --------------------------------------------------------------------------- requests


@dataclass(frozen=True, slots=True)
class RunOrder:
    net: str
    owner: str
    priority: int
    mode: Literal["serial", "parallel"]
    args: dict[str, Any]


@dataclass(frozen=True, slots=True)
class KillOrder:
    target: int | str
    owner: str
    priority: int


def run_order(fields: dict[str, Any]) -> RunOrder:
    """A RunRequest's fields, checked. Raises ConvertError with the reason to drop it."""
    net = fields.get("net", "")
    if not isinstance(net, str) or not net.strip():
        raise ConvertError("run request without a net name")
    mode = fields.get("mode", "") or "parallel"
    if mode not in ("serial", "parallel"):
        raise ConvertError(f"run request for {net!r}: mode {mode!r} is not serial or parallel")
    text = fields.get("args_json", "") or "{}"
    if len(text) > MAX_ARGS_JSON:
        raise ConvertError(f"run request for {net!r}: args_json is over {MAX_ARGS_JSON} bytes")
    try:
        args = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ConvertError(f"run request for {net!r}: args_json is not JSON ({exc})") from None
    if not isinstance(args, dict) or not all(isinstance(k, str) for k in args):
        raise ConvertError(f"run request for {net!r}: args_json must be a JSON object")
    return RunOrder(net, str(fields.get("owner", "") or "host"),
                    int(fields.get("priority", 0)), "serial" if mode == "serial" else "parallel",
                    args)


def kill_order(fields: dict[str, Any]) -> KillOrder:
    net = fields.get("net", "")
    instance = int(fields.get("instance", 0))
    if instance < 0 or (instance == 0 and not (isinstance(net, str) and net.strip())):
        raise ConvertError("kill request names neither an instance nor a net")
    return KillOrder(instance or net, str(fields.get("owner", "") or "host"),
                     int(fields.get("priority", 0)))
