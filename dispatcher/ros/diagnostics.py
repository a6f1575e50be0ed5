"""The dispatcher's health as standard ROS diagnostics: diagnostic_msgs/DiagnosticArray on
/diagnostics (what `rqt_robot_monitor` and the diagnostic aggregator read).

`status_fields` is a side-effect-free builder from plain facts; the node publishes its result
every `diagnostics_period` seconds (steady clock, off the reaction path).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

TOPIC = "/diagnostics"  # absolute by ROS convention: one aggregator per robot
TYPE = "diagnostic_msgs/msg/DiagnosticArray"
OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels (bytes)


@dataclass(slots=True)
class Health:
    """What the node knows about itself when it reports."""

    node: str  # fully qualified node name
    state: str  # lifecycle state label (plain mode: "active")
    bundle_version: str
    bundle_dir: str
    running: list[str] = field(default_factory=list)  # net names of running instances
    drops: int = 0
    qos_incompatible: int = 0
    log_dir: str = ""  # "" : no log requested
    log_failed: bool = False
    stats: dict[str, int] = field(default_factory=dict)


def status_fields(h: Health, drops_before: int, stamp: dict[str, int]) -> dict[str, Any]:
    """DiagnosticArray fields for `h`; `drops_before` is the drop count of the previous
    report, so a level says what happened since then, not since start."""
    problems: list[tuple[int, str]] = []
    if h.log_failed:
        problems.append((ERROR, "log write failed: logging stopped"))
    if h.state != "active":
        problems.append((WARN, f"{h.state}: not reacting"))
    if h.qos_incompatible:
        problems.append((WARN, f"{h.qos_incompatible} incompatible-QoS report(s)"))
    if h.drops > drops_before:
        problems.append((WARN, f"{h.drops - drops_before} message(s) dropped"))
    level = max((lv for lv, _ in problems), default=OK)
    message = "; ".join(text for _, text in problems) or \
        f"running {len(h.running)} net instance(s)"
    values = {"bundle_version": h.bundle_version, "bundle": h.bundle_dir,
              "lifecycle_state": h.state, "running_nets": ", ".join(sorted(h.running)),
              "running_instances": str(len(h.running)), "drops": str(h.drops),
              "qos_incompatible": str(h.qos_incompatible),
              "log": h.log_dir or "none",
              "log_health": "failed" if h.log_failed else "ok" if h.log_dir else "off"}
    values.update({f"engine.{k}": str(v) for k, v in sorted(h.stats.items())})
    return {"header": {"stamp": stamp}, "status": [{
        "level": level, "name": f"{h.node.lstrip('/')}: executive",
        "message": message, "hardware_id": "",
        "values": [{"key": k, "value": v} for k, v in values.items()]}]}
