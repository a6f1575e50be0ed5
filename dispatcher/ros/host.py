"""What the dispatcher node offers the parts it is composed of: the public surface they are typed against, so none of them imports the node.

The node (dispatcher/ros/node.py `Dispatcher`) satisfies `Host` structurally; mypy checks it
where the node hands itself to a part. Like rclpy's executors, which see a node only through
its public methods, the parts never touch the node's private state: what they own (the log,
the endpoints, the clock, the reports, the reload worker) lives in them, and what they need
of the node is here.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from dispatcher.deploy.bundle import LoadedBundle
from dispatcher.deploy.policy import Gatekeeper
from dispatcher.engine.executive import Engine
from dispatcher.engine.instance import InstanceView


class Host(Protocol):
    """The dispatcher node, as its parts see it."""

    node: Any  # the rclpy node (rclpy has no type hints)
    logger: Any  # the node's rclpy logger
    gate: Gatekeeper  # trust, policy, replay guard
    bundle: LoadedBundle  # the bundle new runs start on
    version: str  # its version
    engine: Engine
    active: bool  # lifecycle: reacting to inputs
    heartbeat_state: str  # what the heartbeat says (dispatcher.engine.heartbeat)
    instance_versions: dict[int, str]  # instance -> bundle version it started on

    def running(self) -> list[InstanceView]:
        """The running instances, in start order."""

    def tick(self) -> None:
        """Read the node clock (once per callback)."""

    def seconds(self) -> float:
        """The time of the running callback, as the engine and the log see it."""

    def step(self, action: Callable[[], None]) -> None:
        """One engine interaction, then what it asked for (status, log, subscriptions)."""

    def drop(self, topic: str, reason: str) -> None:
        """A message or request refused: logged, counted, on rulelang/dropped."""

    def log_message(self, topic: str, fields: dict[str, Any]) -> None:
        """A protocol record in the log."""

    def publish(self, topic: str, fields: dict[str, Any]) -> None:
        """A report of the node's own (status, snapshot, reload result, drop): logged, sent."""
