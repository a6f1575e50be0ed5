"""The dispatcher node's time and its engine steps: the clock read once per callback, the work a step leaves behind, the deadline timer.

Like py_trees_ros' SnapshotStream it gets the rclpy node in its constructor and uses only the
node's public surface (its clock, create_timer/destroy_timer); what a step does to the engine
and what the engine's next deadline is come in as callables, so it never imports the node.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

MIN_DELAY = 0.0005  # s: a deadline already passed still fires through the executor


class Stepper:
    """The engine's clock (`seconds`), one step at a time (`step`), and the deadline timer."""

    def __init__(self, node: Any, record_input: Callable[[str, str, bytes], None],
                 next_deadline: Callable[[], float | None],
                 on_deadline: Callable[[], None]) -> None:
        self.node = node
        self.record_input = record_input  # (topic, type, data) -> the log
        self.next_deadline = next_deadline
        self.on_deadline = on_deadline
        self.t_ns = self.clock_ns()
        self._queue: list[Callable[[], None]] = []
        self._unlogged: tuple[str, str, bytes] | None = None
        self._timer: Any = None
        self._deadline: float | None = None

    # ------------------------------------------------------------------ time

    def clock_ns(self) -> int:
        """The node clock now (ROS time: /clock under use_sim_time)."""
        return int(self.node.get_clock().now().nanoseconds)

    def seconds(self) -> float:
        """The engine's clock: the time of the callback that runs."""
        return self.t_ns / 1e9

    def tick(self) -> None:
        """Read the clock: once per callback, so the engine and the log see the same time
        (a replay feeds the logged time to the engine and must take the same decisions)."""
        self.t_ns = max(self.t_ns, self.clock_ns())

    def set_time(self, seconds: float) -> None:
        """The engine's clock during a resume: the logged times of the dead dispatcher."""
        self.t_ns = round(seconds * 1e9)

    # ------------------------------------------------------------------ steps

    def hold_input(self, topic: str, type_: str, data: bytes) -> None:
        """The input being handled: logged right after the step's commands went out (not
        before: that is on the reaction path), before anything else the step wrote."""
        self._unlogged = (topic, type_, data)

    def flush_input(self) -> None:
        if self._unlogged is not None:
            topic, type_, data = self._unlogged
            self._unlogged = None
            self.record_input(topic, type_, data)

    def defer(self, work: Callable[[], None]) -> None:
        """Done right after the step that asked for it (callbacks must not re-enter it)."""
        self._queue.append(work)

    def discard(self) -> None:
        """Forget the deferred work (a resume that failed leaves nothing of its state)."""
        self._queue.clear()

    def step(self, action: Callable[[], None]) -> None:
        """Run one engine interaction at this callback's time, then do what it asked for:
        the input's log record, then status records, command log writes and subscription
        changes, in the order the engine produced them (commands are already out)."""
        try:
            action()
        finally:
            self.flush_input()
            queued, self._queue = self._queue, []
            for work in queued:
                work()
            self.reschedule()

    # ------------------------------------------------------------------ deadline timer

    def reschedule(self) -> None:
        deadline = self.next_deadline()
        if deadline == self._deadline:
            return
        self.cancel()
        self._deadline = deadline
        if deadline is None:
            return
        delay = max(MIN_DELAY, deadline - self.clock_ns() / 1e9)
        self._timer = self.node.create_timer(delay, self._fire, clock=self.node.get_clock())

    def cancel(self) -> None:
        """No deadline timer (deactivation: no timer reaches the engine)."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
        self._timer, self._deadline = None, None

    def _fire(self) -> None:
        self.cancel()
        self.on_deadline()
