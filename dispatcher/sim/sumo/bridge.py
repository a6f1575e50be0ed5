"""The bridge: every module of rules/car.rl played from a running SUMO simulation — map
manager and route planner, event monitors, localization, local navigator, and the user (a
destination and the start button from the world file). Commands in and reports out as
(car.rl name, fields) pairs — the executive resolves the topics from the interface the nets
carry, so no car topic is spelt here; the in-process loop and the ROS node both drive it.
"""

from __future__ import annotations

from typing import Any

from dispatcher.sim.sumo.mapmanager import HORIZON_MIN, MapManager, edge_end, stamp_of
from dispatcher.sim.sumo.monitors import Monitors
from dispatcher.sim.sumo.navigator import Navigator
from dispatcher.sim.sumo.network import Network
from dispatcher.sim.sumo.world import World
from rulecore.car import (
    GO_TO_POINT,
    NAVIGATOR_COMMANDS,
    PLAN_ROUTE,
    POSE,
    START_BUTTON,
    USER_ERROR,
    USER_INFO,
    VELOCITY_EVENT,
    WATCH,
)

EGO = "ego"
EGO_TYPE = "ego_type"
REPORT_PERIOD = 0.1  # s between reports of every module (10 Hz, like the car's modules)
START_DELAY = 0.5  # s between the destination and the start button



def add_ego(ts: Any, world: World, route_id: str = "ego_route",
            edges: list[str] | None = None) -> None:
    """The ego, standing at its start: a type with fixed physics (no driver imperfection,
    so a seed changes the traffic, not the ego) and, until a route is planned, a route of
    its start edge only."""
    if EGO_TYPE not in ts.vehicletype.getIDList():
        ts.vehicletype.copy("DEFAULT_VEHTYPE", EGO_TYPE)
        ts.vehicletype.setAccel(EGO_TYPE, 2.6)
        ts.vehicletype.setDecel(EGO_TYPE, 4.5)
        ts.vehicletype.setEmergencyDecel(EGO_TYPE, 9.0)
        ts.vehicletype.setImperfection(EGO_TYPE, 0.0)
        # The speed factor exactly 1 (no per-vehicle draw around it): at the lane's limit
        # means at the limit, for the executive and for SUMO's driver in the ego's place.
        ts.vehicletype.setSpeedFactor(EGO_TYPE, 1.0)
        ts.vehicletype.setSpeedDeviation(EGO_TYPE, 0.0)
        ts.vehicletype.setColor(EGO_TYPE, (255, 0, 0, 255))
    ts.route.add(route_id, edges or [world.ego_from])
    ts.vehicle.add(EGO, route_id, typeID=EGO_TYPE, depart="now", departLane="best",
                   departPos=str(world.depart_pos), departSpeed="0")


class Bridge:
    """The car's modules for the ego; `reports` once per report period, `command` for each
    command the executive sends."""

    def __init__(self, ts: Any, world: World, net: Network,
                 handled: frozenset[str] | None = None) -> None:
        self.ts, self.world, self.net = ts, world, net
        # `handled`: the element kinds the nets' behaviours start for (a kind none handles is
        # sent as its fallback in the kinds table, if it has one)
        self.map = MapManager(net, [world.ego_from], world.kinds, handled,
                              world.horizon if world.horizon is not None else HORIZON_MIN)
        self.monitors = Monitors(self.map)
        self.nav = Navigator(ts, EGO, self.map)
        self.user_errors: list[tuple[float, str]] = []
        self.user_info: list[tuple[float, str]] = []
        self._pending: list[tuple[str, dict[str, Any]]] = []
        self._user_done = 0
        self.t = 0.0

    def begin(self) -> None:
        self.nav.take_control()

    # ---- commands from the executive

    def command(self, name: str, fields: dict[str, Any]) -> None:
        """A command of the executive, by its car.rl name (the executive knows the topics)."""
        if name in NAVIGATOR_COMMANDS:
            self.nav.command(name, fields)
        elif name == WATCH:
            self.monitors.request(fields)
        elif name == PLAN_ROUTE:
            self._plan(fields)
        elif name == USER_ERROR:
            self.user_errors.append((self.t, str(fields.get("data", ""))))
        elif name == USER_INFO:
            self.user_info.append((self.t, str(fields.get("data", ""))))

    def _plan(self, fields: dict[str, Any]) -> None:
        pos = (fields.get("pose") or {}).get("position") or {}
        route = self.map.plan(self.ts, EGO, float(pos.get("x", 0.0)), float(pos.get("y", 0.0)))
        if not route:
            # No car route to there: the route stays as it was and the run ends not arrived
            # (a world's destination is checked to be reachable before it runs).
            return
        self.ts.vehicle.setRoute(EGO, route)
        self.map.set_route(route)

    # ---- reports to the executive

    def user(self, t: float) -> list[tuple[str, dict[str, Any]]]:
        """The user: the destination at the world's start time, the start button after."""
        out: list[tuple[str, dict[str, Any]]] = []
        if self._user_done == 0 and t + 1e-6 >= self.world.start:
            x, y = edge_end(self.net, self.world.ego_to)
            out.append((GO_TO_POINT, pose_fields(x, y, t)))
            self._user_done = 1
        elif self._user_done == 1 and t + 1e-6 >= self.world.start + START_DELAY:
            out.append((START_BUTTON, {}))
            self._user_done = 2
        return out

    def reports(self, t: float) -> list[tuple[str, dict[str, Any]]]:
        """Every module's report for this cycle, in a fixed order (the run is deterministic)."""
        self.t = t
        ts = self.ts
        x, y = ts.vehicle.getPosition(EGO)
        out = [(POSE, pose_fields(float(x), float(y), t)),
               (VELOCITY_EVENT, {"data": float(ts.vehicle.getSpeed(EGO))})]
        out += self.map.update(ts, EGO, t)
        out += self.monitors.update(ts, EGO, t)
        out += self.user(t)
        return out

    def control(self, dt: float) -> list[tuple[str, dict[str, Any]]]:
        """The navigator's control for the next step, and its own reports (lane switched)."""
        return self.nav.step(dt)


def pose_fields(x: float, y: float, t: float) -> dict[str, Any]:
    """geometry_msgs/msg/PoseStamped fields."""
    return {"header": {"stamp": stamp_of(t), "frame_id": "map"},
            "pose": {"position": {"x": x, "y": y, "z": 0.0},
                     "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
