"""A ROS process's set-up: SIGINT/SIGTERM as a stop request (the node and the car-side programs), and the node's own flags."""

from __future__ import annotations

import signal
from typing import Any


class StopRequest:
    """SIGINT and SIGTERM as a request that the spin loop honours between two callbacks.

    Not an exception raised from the handler (KeyboardInterrupt): Python runs a handler
    between any two bytecodes, so the exception would end whatever callback runs at that
    moment — a step whose commands went out but whose queued log writes (`Stepper.step`) did
    not, an engine firing between a state's entry and its command, a half-written log record.
    The log of such a run lacks a command the car got, and its replay differs (seen as an
    entry command missing right before a stop). A callback always finishes; the loop wakes at
    least every SPIN_TIMEOUT (dispatcher/ros/node.py; the SUMO bridge between two steps), so
    the shutdown is still prompt."""

    def __init__(self) -> None:
        self.signal: int | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None

    def install(self) -> None:
        signal.signal(signal.SIGTERM, self)
        signal.signal(signal.SIGINT, self)  # also where a shell started us with it ignored


FLAGS = ("--managed", "--no-parameter-services")


def split_flags(args: list[str]) -> tuple[set[str], list[str]]:
    """Our flags (before `--ros-args`) and the arguments left for rclpy."""
    end = args.index("--ros-args") if "--ros-args" in args else len(args)
    ours = {a for a in args[1:end] if a in FLAGS}
    return ours, [a for k, a in enumerate(args) if not (a in FLAGS and 0 < k < end)]
