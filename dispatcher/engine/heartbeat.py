"""The heartbeat contract between the dispatcher and the car: topic, period, timeout, and the car-side watch (pure).

The dispatcher publishes `T_HEARTBEAT` (std_msgs/msg/Header: the stamp is its clock, frame_id
its state: `running`, `resumed`, `safe_state`) every `HEARTBEAT_PERIOD` seconds of steady
time from its executor thread, so a heartbeat is proof that it is alive *and* reacting. The
car's local navigator arms the watch at the first heartbeat; when `HEARTBEAT_TIMEOUT` seconds
of its own steady time pass without one, it brings the car to a controlled stop and keeps it
stopped until the heartbeat is back and the dispatcher commands motion again. A heartbeat whose
state is `safe_state` is treated like no heartbeat: the dispatcher itself asks for the stop.
"""

from __future__ import annotations

from dataclasses import dataclass

T_HEARTBEAT = "/rulelang/heartbeat"
HEARTBEAT_TYPE = "std_msgs/msg/Header"
HEARTBEAT_PERIOD = 0.1  # s, steady time, between two heartbeats
HEARTBEAT_TIMEOUT = 0.5  # s without one -> controlled stop
RUNNING, RESUMED, SAFE_STATE = "running", "resumed", "safe_state"
# Where the car's local navigator says that (and why) it made a controlled stop.
SAFE_STOP_TOPIC, SAFE_STOP_TYPE = "/local_nav/safe_stop", "std_msgs/msg/String"

__all__ = [
    "HEARTBEAT_PERIOD",
    "HEARTBEAT_TIMEOUT",
    "HEARTBEAT_TYPE",
    "SAFE_STOP_TOPIC",
    "SAFE_STOP_TYPE",
    "T_HEARTBEAT",
    "HeartbeatWatch",
]


@dataclass
class HeartbeatWatch:
    """The contract's state on the car side, on the car's own (injected) steady clock."""

    timeout: float = HEARTBEAT_TIMEOUT
    last: float | None = None  # steady time of the last heartbeat; None: not armed yet
    stopped: bool = False  # a controlled stop is in force
    stops: int = 0

    def beat(self, now: float, state: str = "running") -> None:
        if state == SAFE_STATE:
            self._stop()
            return
        self.last = now

    def motion_commanded(self) -> None:
        """A motion command while the heartbeat is alive ends the stop."""
        if self.stopped and self.last is not None:
            self.stopped = False

    def check(self, now: float) -> bool:
        """True exactly when the stop begins (the caller then stops the car)."""
        if self.last is None or self.stopped:
            return False
        if now - self.last > self.timeout:
            self._stop()
            return True
        return False

    def _stop(self) -> None:
        if not self.stopped:
            self.stopped = True
            self.stops += 1
