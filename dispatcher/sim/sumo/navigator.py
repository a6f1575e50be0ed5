"""The local navigator on the ego in SUMO: executes every command the executive sends (follow
the path at a speed, limit the speed, stop at a line, switch lane, emergency stop, manual mode)
and, as any path planner, keeps the ego on a lane that continues its route; SUMO's speed and
lane-change modes are set so it obeys no traffic rule of its own (it still keeps its distance
to the car in front, as any path follower does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from dispatcher.sim.sumo.mapmanager import MapManager
from rulecore.car import (
    EMERGENCY_STOP,
    FOLLOW_PATH,
    LANE_SWITCHED,
    MANUAL_MODE,
    REDUCE_SPEED,
    STOP_AT_LINE,
    SWITCH_LANE,
)

# SUMO speed-mode bits: 1 safe speed to the leader, 2 max accel, 4 max decel, 32 disregard
# right of way inside junctions; without 8 (right of way) and 16 (red lights) SUMO does not
# stop for any rule on the ego's behalf (SUMO_NOTES: verified to run red lights).
SPEED_MODE_EXECUTIVE = 1 | 2 | 4 | 32
SPEED_MODE_EMERGENCY = 1 | 32  # brake beyond the comfortable deceleration
SPEED_MODE_SUMO = 31  # SUMO's own driver: every check on
LANE_CHANGE_MODE_EXECUTIVE = 0  # only the commanded lane changes
LANE_CHANGE_MODE_SUMO = 1621  # SUMO's default
COMFORT_DECEL = 2.5  # m/s^2 for stopping at a line, as a real planner would brake
EMERGENCY_DECEL = 9.0  # m/s^2
HEADWAY = 1.5  # s to the car in front
STANDSTILL_GAP = 2.5  # m to a stopped car in front
STOP_MARGIN = 0.3  # m before the line the front bumper aims at
LANE_CHANGE_TIME = 3.0  # s a commanded lane change takes at most in SUMO
OPPOSITE_SIDE, OWN_SIDE = -1, -2  # lane targets: onto the opposite lane, back from it
ROUTE_LOOKAHEAD = 300.0  # m: a lane that stops following the route within this is left
ROUTE_SLACK = 1.0  # m: lanes that follow the route as far as the best (within this) will do
ACCEPT_LEAD = 1.0  # s to the leader in the target lane (at the ego's speed) ...
ACCEPT_LAG = 1.5  # s the follower in the target lane needs (at its speed) ...
ACCEPT_MIN = 5.0  # m ... and at least this, both
LANE_CHECK_EVERY = 5  # steps between looks at the route's lanes (getBestLanes)


@dataclass
class StopTarget:
    element_id: int
    offset: float  # odometer reading at the line (used when the element is not known)


class Navigator:
    """Command in, SUMO control out; `step` once per simulation step before stepping."""

    def __init__(self, ts: Any, ego: str, mapman: MapManager, accel: float = 2.6) -> None:
        self.ts, self.ego, self.map = ts, ego, mapman
        self.accel = accel
        self.speed = 0.0  # follow_path target; 0 until the first command
        self.cap: float | None = None  # reduce_speed
        self.stop: StopTarget | None = None
        self.emergency = False
        self.manual = False
        # The heartbeat contract's controlled stop (set by the ROS bridge): brake at the
        # comfortable deceleration and stay stopped, whatever was commanded.
        self.halt = False
        self.lane_target: tuple[str, int] | None = None  # (direction, lane index)
        # A lane the executive commanded (overtaking) holds until it commands the way back:
        # the route's lanes are not followed meanwhile.
        self.hold = False
        self._steps = 0
        self._own_change: int | None = None  # the step the navigator's own change began
        self.events: list[tuple[str, dict[str, Any]]] = []

    def take_control(self) -> None:
        self.ts.vehicle.setSpeedMode(self.ego, SPEED_MODE_EXECUTIVE)
        self.ts.vehicle.setLaneChangeMode(self.ego, LANE_CHANGE_MODE_EXECUTIVE)
        self.ts.vehicle.setSpeed(self.ego, 0.0)

    # ---- commands

    def command(self, name: str, fields: dict[str, Any]) -> None:
        """One command of the local navigator, by its car.rl name (others are not its)."""
        if name == FOLLOW_PATH:
            self.speed, self.cap, self.stop, self.emergency = _speed(fields), None, None, False
        elif name == REDUCE_SPEED:
            self.cap, self.stop, self.emergency = _speed(fields), None, False
        elif name == STOP_AT_LINE:
            odo = float(self.ts.vehicle.getDistance(self.ego))
            self.stop = StopTarget(int(fields.get("element_id", 0) or 0),
                                   odo + _finite(fields.get("distance", 0.0)))
        elif name == EMERGENCY_STOP:
            self.emergency = True
            self.ts.vehicle.setSpeedMode(self.ego, SPEED_MODE_EMERGENCY)
        elif name == SWITCH_LANE:
            self._switch(str(fields.get("direction", "")))
        elif name == MANUAL_MODE:
            self.manual = bool(fields.get("data"))
            # A person drives: SUMO's own driver stands in for them.
            self.ts.vehicle.setSpeedMode(self.ego, SPEED_MODE_SUMO if self.manual
                                         else SPEED_MODE_EXECUTIVE)
            self.ts.vehicle.setSpeed(self.ego, -1.0 if self.manual else 0.0)

    def _switch(self, direction: str) -> None:
        self.hold = direction == "left"
        self._own_change = None  # the executive's change replaces the navigator's
        lane = int(self.ts.vehicle.getLaneIndex(self.ego))
        road = str(self.ts.vehicle.getRoadID(self.ego))
        lanes = [] if road.startswith(":") or not road else self.map.net.car_lanes(road)
        target = lane + 1 if direction == "left" else lane - 1
        opposite = self.map.opposite(self.ts, self.ego)
        if direction == "right" and opposite:
            # Back from the opposite lane: SUMO's relative change, one lane to the right.
            self.lane_target = (direction, OWN_SIDE)
            self.ts.vehicle.changeLaneRelative(self.ego, -1, LANE_CHANGE_TIME)
            return
        if direction == "left" and not opposite and lanes and lane == lanes[-1] \
                and self.map.net.opposite_lane(road):
            # Onto the opposite lane where the network allows passing there (SUMO:
            # opposite-direction driving, the lane left of the leftmost one).
            self.lane_target = (direction, OPPOSITE_SIDE)
            self.ts.vehicle.changeLaneRelative(self.ego, 1, LANE_CHANGE_TIME)
            return
        if direction not in ("left", "right") or target not in lanes or opposite:
            return  # no such lane here: the command cannot be carried out
        self.lane_target = (direction, target)
        self.ts.vehicle.changeLane(self.ego, target, LANE_CHANGE_TIME)

    # ---- control

    def stop_distance(self) -> float | None:
        """Metres from the front bumper to the commanded line, live."""
        if self.stop is None:
            return None
        e = self.map.by_id.get(self.stop.element_id)
        if e is not None:
            # The element's line, live; a line already behind the car means: stop now.
            return 0.0 if e.id in self.map.passed else self.map.distance_to(self.ts, self.ego, e)
        return self.stop.offset - float(self.ts.vehicle.getDistance(self.ego))

    def desired_speed(self, dt: float) -> float:
        v = float(self.ts.vehicle.getSpeed(self.ego))
        if self.emergency:
            return max(0.0, v - EMERGENCY_DECEL * dt)
        if self.halt:
            return max(0.0, v - COMFORT_DECEL * dt)
        target = self.speed if self.cap is None else min(self.speed, self.cap)
        # The path follower keeps the map's legal limit whatever it is told, as a real
        # planner does with the map's speed limits.
        target = min(target, self.map.speed_limit(self.ts, self.ego) or target)
        d = self.stop_distance()
        if d is not None:
            room = max(0.0, d - STOP_MARGIN)
            # The speed from which a comfortable stop ends at the line; no faster than
            # reaching the line within one step.
            target = min(target, math.sqrt(2 * COMFORT_DECEL * room), room / dt)
        leader = self.ts.vehicle.getLeader(self.ego, 100.0)
        if leader and leader[0]:
            gap = float(leader[1]) - STANDSTILL_GAP
            vl = float(self.ts.vehicle.getSpeed(leader[0]))
            # Krauss' safe speed with a comfortable deceleration and a headway.
            b = COMFORT_DECEL
            safe = -b * HEADWAY + math.sqrt(max(0.0, (b * HEADWAY) ** 2 + vl * vl
                                                + 2 * b * max(0.0, gap)))
            target = min(target, safe)
        return max(0.0, min(target, v + self.accel * dt))

    # ---- the route's lanes

    def keep_route_lane(self) -> None:
        """Change toward a lane that follows the route as far as the best one does (SUMO's
        best lanes), one lane at a time, once the ego's lane stops following it within
        ROUTE_LOOKAHEAD and the target lane has the gaps; not while a commanded lane holds."""
        ts, ego = self.ts, self.ego
        road = str(ts.vehicle.getRoadID(ego))
        if self.hold or self.lane_target is not None or road.startswith(":") or not road \
                or self.map.opposite(ts, ego):
            return
        reach: dict[int, float] = {}
        for b in ts.vehicle.getBestLanes(ego):
            edge, _, index = str(b[0]).rpartition("_")
            if edge == road:
                reach[int(index)] = float(b[1]) if b[4] else 0.0
        lane = int(ts.vehicle.getLaneIndex(ego))
        if lane not in reach or not reach:
            return
        top = max(reach.values())
        here = float(ts.vehicle.getLanePosition(ego))
        if reach[lane] >= top - ROUTE_SLACK or reach[lane] - here > ROUTE_LOOKAHEAD:
            return
        good = [i for i, r in reach.items() if r >= top - ROUTE_SLACK]
        goal = min(good, key=lambda i: (abs(i - lane), i))
        target = lane + (1 if goal > lane else -1)
        direction = "left" if target > lane else "right"
        if self._gap_accepted(direction):
            self.lane_target = (direction, target)
            self._own_change = self._steps
            ts.vehicle.changeLane(ego, target, LANE_CHANGE_TIME)

    def _gap_accepted(self, direction: str) -> bool:
        """The target lane has room: its leader at least ACCEPT_LEAD s ahead at the ego's
        speed, its follower ACCEPT_LAG s behind at its own, and ACCEPT_MIN m both."""
        ts, ego = self.ts, self.ego
        v = float(ts.vehicle.getSpeed(ego))
        left = direction == "left"
        leaders = ts.vehicle.getLeftLeaders(ego) if left else ts.vehicle.getRightLeaders(ego)
        followers = ts.vehicle.getLeftFollowers(ego) if left \
            else ts.vehicle.getRightFollowers(ego)
        if any(float(d) < max(ACCEPT_MIN, ACCEPT_LEAD * v) for _, d in leaders):
            return False
        return all(float(d) >= max(ACCEPT_MIN, ACCEPT_LAG * float(ts.vehicle.getSpeed(f)))
                   for f, d in followers)

    def step(self, dt: float) -> list[tuple[str, dict[str, Any]]]:
        """Set the ego's speed for the next step; keep a lane that follows the route;
        report a finished lane change."""
        out: list[tuple[str, dict[str, Any]]] = []
        if self.manual:
            return out
        self.ts.vehicle.setSpeed(self.ego, self.desired_speed(dt))
        self._steps += 1
        if self._steps % LANE_CHECK_EVERY == 0 and not self.halt and not self.emergency:
            self.keep_route_lane()
        if self.lane_target is not None:
            direction, target = self.lane_target
            if target in (OPPOSITE_SIDE, OWN_SIDE):
                road = str(self.ts.vehicle.getRoadID(self.ego))
                done = not road.startswith(":") and self.map.opposite(self.ts, self.ego) == (
                    target == OPPOSITE_SIDE)
            else:
                done = int(self.ts.vehicle.getLaneIndex(self.ego)) == target
            late = self._own_change is not None and (
                self._steps - self._own_change) * dt > LANE_CHANGE_TIME + 1.0
            if not done and late:
                # SUMO did not carry the navigator's own change out: look again later.
                self.lane_target = self._own_change = None
            elif done:
                self.lane_target = self._own_change = None
                if target == OWN_SIDE or (direction == "right" and self.hold):
                    self.hold = False  # back from the commanded lane
                out.append((LANE_SWITCHED, {"data": direction}))
        return out


def _finite(value: Any) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return 0.0
    return f if math.isfinite(f) else 0.0


def _speed(fields: dict[str, Any]) -> float:
    """A commanded speed: a value that is not a finite non-negative number means stop."""
    return max(0.0, _finite(fields.get("data", 0.0)))
