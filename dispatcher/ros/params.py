"""The dispatcher's ROS parameters: one table (name, type, default, description, read-only),
declared with descriptors so `ros2 param list/describe/get` show them, and read back typed.

`docs/ros2.md` prints this table (a test keeps them equal); the launch files name only
parameters of it (tested too).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node
from rclpy.parameter import Parameter

from dispatcher.engine.heartbeat import HEARTBEAT_PERIOD


@dataclass(frozen=True, slots=True)
class Spec:
    name: str
    type: int  # rcl_interfaces ParameterType
    default: Any  # None: no default (string arrays: the bundle's start list)
    description: str
    read_only: bool
    constraints: str = ""


DEFAULT_SAFE_COMMAND = "emergency_stop"  # the shipped interface's; a bundle without it warns
_STR, _DBL = ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_DOUBLE
_ARR = ParameterType.PARAMETER_STRING_ARRAY
_BOOL = ParameterType.PARAMETER_BOOL

SPECS: tuple[Spec, ...] = (
    Spec("nets", _STR, "generated_nets",
         "bundle to run: a `rulelang deploy` target (follows current), a bundle folder, a "
         "compiled nets folder or its manifest.json", True,
         "changed at run time by a reload request, not by setting the parameter"),
    Spec("start", _ARR, None,
         "nets started on activation; unset: the bundle's start list; `[]`: none", True),
    Spec("log", _STR, "",
         "folder of the MCAP log (rosbag2 layout); empty: rulelang_logs/<time>-<pid>; "
         "none: no log", True),
    Spec("params", _STR, "",
         "parameter-overrides YAML {net: {param: value}}; empty: the bundle's params.yaml",
         True),
    Spec("safe_command", _STR, DEFAULT_SAFE_COMMAND,
         "command of the bundle sent (with default fields) when the node is deactivated or "
         "shut down while active; empty: none", True),
    Spec("snapshot_period", _DBL, 5.0,
         "seconds between periodic snapshots (steady clock)", True, "0.1 to 3600"),
    Spec("trusted_keys", _STR, "",
         "comma-separated public key files (or folders of *.pub) whose signature a bundle "
         "must carry (docs/security.md); required unless insecure_dev_mode", True),
    Spec("bundle_root", _STR, "",
         "the folder bundles may be loaded from, at start and on reload; empty: nets", True),
    Spec("policy", _STR, "",
         "YAML: which key may run, kill or reload which nets, as which owner and priority; "
         "empty: no requests are taken", True),
    Spec("insecure_dev_mode", _BOOL, False,
         "unsigned bundles from anywhere and unsigned requests as they claim; loud, never "
         "the default", True),
    Spec("heartbeat_period", _DBL, HEARTBEAT_PERIOD,
         "seconds (steady clock) between heartbeats on rulelang/heartbeat; the car stops when "
         "they stop", True, "0.01 to 3600"),
    Spec("resume", _BOOL, True,
         "after a crash (the newest log beside ours unclosed): rebuild the state from that "
         "log, or go to the declared safe state", True),
    Spec("diagnostics_period", _DBL, 1.0,
         "seconds between diagnostic_msgs/DiagnosticArray messages on /diagnostics", True,
         "0.1 to 3600"),
)
TYPE_NAMES = {_STR: "string", _DBL: "double", _ARR: "string array", _BOOL: "bool"}


def descriptor(spec: Spec) -> ParameterDescriptor:
    d = ParameterDescriptor(name=spec.name, type=spec.type, description=spec.description,
                            read_only=spec.read_only, additional_constraints=spec.constraints)
    if spec.type == _DBL:
        low = 0.01 if spec.name == "heartbeat_period" else 0.1
        d.floating_point_range = [FloatingPointRange(from_value=low, to_value=3600.0, step=0.0)]
    return d


def declare(node: Node) -> dict[str, Any]:
    """Declare every parameter but `start` on `node` (idempotent) and return the values."""
    values: dict[str, Any] = {}
    for spec in SPECS:
        if spec.name == "start":
            continue
        if not node.has_parameter(spec.name):
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        values[spec.name] = node.get_parameter(spec.name).value
    return values


def declare_start(node: Node, default: Sequence[str]) -> list[str]:
    """Declare `start` once the bundle is known (its default is the bundle's start list) and
    return the nets to start. A legacy comma-separated string (`start:=a,b`,
    `start:=none`) is still read, with a warning."""
    spec = next(s for s in SPECS if s.name == "start")
    if node.has_parameter(spec.name):
        value = node.get_parameter(spec.name).value
    else:
        try:
            value = node.declare_parameter(
                spec.name, list(default) if default else Parameter.Type.STRING_ARRAY,
                descriptor(spec)).value
        except InvalidParameterTypeException:
            d = descriptor(spec)
            d.dynamic_typing = True
            value = node.declare_parameter(spec.name, None, d).value
    if isinstance(value, str):
        text = value.strip()
        node.get_logger().warning(
            f"start:={text} is the old comma-separated form; write start:=[a,b] "
            "(a string array), or start:=[] for none")
        return [] if text == "none" else [s.strip() for s in text.split(",") if s.strip()]
    # `start:=[]` arrives as "not set": the user asked for no net.
    return [] if value is None else [str(v) for v in value]


def table() -> str:
    """The parameter table of docs/ros2.md (markdown)."""
    rows = ["| parameter | type | default | read-only | description |",
            "|---|---|---|---|---|"]
    for s in SPECS:
        shown = str(s.default).lower() if isinstance(s.default, bool) else s.default
        default = "the bundle's start list" if s.name == "start" else f"`{shown}`" \
            if s.default != "" else "empty"
        note = f" ({s.constraints})" if s.constraints else ""
        rows.append(f"| `{s.name}` | {TYPE_NAMES[s.type]} | {default} | "
                    f"{'yes' if s.read_only else 'no'} | {s.description}{note} |")
    rows.append("| `use_sim_time` | bool | `false` | no | the standard ROS parameter: the "
                "engine's timers then run on /clock |")
    return "\n".join(rows)
