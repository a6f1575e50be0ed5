"""The managed (lifecycle) dispatcher: `rulelang-dispatcher --managed` is an rclpy.lifecycle
node that a lifecycle manager (or `ros2 lifecycle set`) drives.

  unconfigured --configure--> inactive    load and verify the bundle, make the publishers and
                                          the engine, open the log; /diagnostics starts
  inactive     --activate-->  active      subscribe the control plane, start the start nets
  active       --deactivate-> inactive    kill every instance, send the safe command, stop
                                          reacting (inputs and requests are ignored)
  inactive     --cleanup-->   unconfigured  close the log, destroy every endpoint
  any          --shutdown-->  finalized   as deactivate (if active), then cleanup

A configure that fails (no nets, bad parameters, a used log folder) returns FAILURE: the node
stays unconfigured and says why in its log. Parameters are declared at construction (so
`ros2 param list` shows them before configure), except `start`, whose default is the bundle's.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from dispatcher.ros import params as ros_params
from dispatcher.ros.startup import StartupError

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class Managed(Protocol):
    """What the lifecycle node drives (dispatcher/ros/node.py `Dispatcher`)."""

    active: bool

    def activate(self) -> None: ...

    def deactivate(self) -> None: ...

    def close(self) -> None: ...

    def destroy(self) -> None: ...


class ManagedDispatcher(LifecycleNode):  # type: ignore[misc]  # rclpy has no type hints
    """A lifecycle node owning at most one dispatcher (between configure and cleanup), made
    at configure by `factory` (the node module passes its `Dispatcher`: this module never
    imports the node)."""

    def __init__(self, name: str, factory: Callable[[Any], Managed], **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        ros_params.declare(self)
        self.factory = factory
        self.dispatcher: Managed | None = None

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.dispatcher = self.factory(self)
        except StartupError as exc:
            self.get_logger().error(f"configure failed: {exc}")
            return FAILURE
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.dispatcher is None:  # the lifecycle state machine configures first
            return FAILURE
        self.dispatcher.activate()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.dispatcher is None:
            return FAILURE
        self.dispatcher.deactivate()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.dispatcher is not None and self.dispatcher.active:
            self.dispatcher.deactivate()
        self._release()
        return SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        # An exception in a transition: leave nothing half-open; the node goes back to
        # unconfigured and can be configured again.
        self._release()
        return SUCCESS

    def _release(self) -> None:
        if self.dispatcher is not None:
            self.dispatcher.close()
            self.dispatcher.destroy()
            self.dispatcher = None
