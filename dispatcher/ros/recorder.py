"""The dispatcher node's log: every record at the step's time, and a failing log that stops logging instead of the node."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message

from dispatcher.log.mcaplog import LogError, LogWriter
from dispatcher.log.protocol import TOPIC_TYPES
from dispatcher.ros import convert


def log_qos(qos: Any) -> tuple[str, str, int] | None:
    """A binding's declared QoS (rulecore.netmodel.Qos) as the log records it."""
    if qos is None:
        return None
    reliability, durability, depth = qos.resolved()
    return str(reliability), str(durability), int(depth)


class Recorder:
    """Owns the LogWriter (None: `log:=none`, or logging stopped after a failed write)."""

    def __init__(self, log: LogWriter | None, logger: Any, now_ns: Callable[[], int]) -> None:
        self.log = log
        self.logger = logger
        self.now_ns = now_ns  # the step's time (the stepper's clock)
        self.failed = False

    def attach(self, log: LogWriter | None) -> None:
        """The log opened at configure (last of what can fail, so no half-made log)."""
        self.log = log

    @property
    def dir(self) -> Path | None:
        return self.log.dir if self.log is not None else None

    def write(self, topic: str, type_: str, data: bytes) -> None:
        if self.log is None:
            return
        try:
            self.log.write(topic, type_, data, self.now_ns())
        except (LogError, OSError) as exc:
            self.logger.error(f"log write failed, logging stops: {exc}")
            self.log = None
            self.failed = True

    def write_message(self, topic: str, fields: dict[str, Any]) -> None:
        """A protocol record (control and report topics) from its fields."""
        msg = convert.dict_to_msg(TOPIC_TYPES[topic], fields)
        self.write(topic, TOPIC_TYPES[topic], serialize_message(msg))

    def add_topic(self, topic: str, type_: str, qos: Any) -> None:
        """A car topic the node subscribed to, with its binding's QoS."""
        if self.log is None:
            return
        try:
            self.log.add_topic(topic, type_, log_qos(qos))
        except LogError as exc:
            self.logger.warning(str(exc))

    def refresh_metadata(self) -> None:
        if self.log is not None:  # metadata.yaml at most one period stale after a crash
            self.log.refresh_metadata()

    def close(self) -> None:
        if self.log is not None:
            self.log.close()
            self.log = None
