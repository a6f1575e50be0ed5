"""The event monitors from SUMO state, switched on and off by the nets' watch requests:
pedestrians at a crossing, merge (foes with priority at a junction or roundabout entry),
the ego's signal, the left lane, the gap to return right; the front car is always watched.

Each monitor is a perfect sensor of SUMO's state; what it concludes follows the definitions
in docs/drive.md (the time gaps below), the same whatever runs the ego.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from dispatcher.sim.sumo.mapmanager import Element, MapManager, stamp_of
from dispatcher.sim.sumo.network import Network
from rulecore.car import FRONT_CAR, LEFT_LANE, LIGHT_READING, MERGE_READING, PEDESTRIAN_READING

MERGE_GAP = 4.0  # s: a foe with priority arriving sooner makes the merge not safe
MERGE_MARGIN = 1.5  # s the ego must have cleared the conflict area before the foe arrives
CROSS_SPEED = 3.0  # m/s: the speed the rules cross a junction at (stop, yield, roundabout)
EGO_ACCEL = 2.6  # m/s^2: the ego's vehicle type
ALLWAY_WAITING = 15.0  # m: a foe stopped this close to the conflict is waiting at its line
MOVING = 0.5  # m/s: a foe slower than this waits at its own line
FRONT_RANGE = 60.0  # m: the front car is reported within this distance
LANE_LOOKAHEAD = 300.0  # m: free distance reported when the left lane is empty
LEFT_REAR_GAP = 2.0  # s of the left lane's follower behind the ego for the lane to be clear
LEFT_MIN_GAP = 10.0  # m to the left lane's leader and follower at least
RIGHT_GAP = 10.0  # m ahead of the overtaken car before returning right
ONCOMING_MEET = 6.0  # s: an oncoming car meeting the ego sooner closes the opposite lane
SIGNAL = {"r": "red", "u": "red", "y": "amber", "Y": "amber", "g": "green", "G": "green",
          "o": "unknown", "O": "unknown", "s": "red"}

# The readings, by the car.rl events they are heard as (rulecore/car.py).
T_PED, T_MERGE, T_LIGHT = PEDESTRIAN_READING, MERGE_READING, LIGHT_READING
T_LEFT, T_FRONT = LEFT_LANE, FRONT_CAR


@dataclass
class Watch:
    monitor: str
    element_id: int
    passing: str | None = None  # right_gap: the car being passed, once known


def junction_foes(ts: Any, ego: str, e: Element,
                  lookahead: float = 200.0) -> list[Any] | None:
    """SUMO's foes of the ego at the element's junction that the ego must yield to:
    (id, egoDist, foeDist, egoExitDist, foeExitDist, egoLane, foeLane, egoResp, foeResp);
    None where they cannot be asked: only from the element's own approach (or from inside
    the junction just before it, whose exit may be the approach's whole length), and no
    farther than its junction — libsumo 1.28 crashes (SIGSEGV) in getJunctionFoes when the
    look-ahead reaches into some junctions (seen at netgenerate's 35-arm `unregulated`
    spider centre)."""
    prefix = f":{e.node}_"
    road = str(ts.vehicle.getRoadID(ego))
    if road != e.edge and not (e.before and road.startswith(f":{e.before}_")):
        return None
    reach = float(ts.vehicle.getDrivingDistance(ego, e.edge, e.length))
    if reach < 0:
        return None
    lookahead = min(lookahead, reach + e.via_length + 1.0)
    return [f for f in ts.vehicle.getJunctionFoes(ego, lookahead)
            if str(f[5]).startswith(prefix) and f[7]]


def merge_safe(ts: Any, ego: str, e: Element, gap: float = MERGE_GAP) -> bool:
    """No foe with priority is inside the junction, or arrives at the conflict area before
    the ego could have cleared it (crossing at CROSS_SPEED at most) plus a margin, or within
    `gap` seconds at all; foes waiting at their own line do not count. Not safe before the
    ego is on the element's approach (the foes cannot be asked from farther)."""
    v_ego = float(ts.vehicle.getSpeed(ego))
    foes = junction_foes(ts, ego, e)
    if foes is None:
        return False  # not on its approach yet: not known to be safe
    for f in foes:
        foe, foe_dist, foe_exit = f[0], float(f[2]), float(f[4])
        if foe_exit < 0:  # already beyond the conflict
            continue
        speed = float(ts.vehicle.getSpeed(foe))
        inside = str(ts.vehicle.getRoadID(foe)).startswith(f":{e.node}_")
        if e.link_state == "w" and not inside:
            # All-way stop: a foe waiting at its line may have come first; let it go.
            if speed < MOVING and foe_dist < ALLWAY_WAITING:
                return False
            continue
        if inside:
            return False
        if speed >= MOVING:
            arrival = foe_dist / speed
            if arrival < max(gap, clear_time(float(f[3]), v_ego) + MERGE_MARGIN):
                return False
    return True


def clear_time(dist: float, v0: float, accel: float = EGO_ACCEL,
               v_max: float = CROSS_SPEED) -> float:
    """Seconds for the ego to cover `dist` from speed v0, accelerating up to v_max (or
    keeping v0 if it is faster)."""
    d = max(dist, 0.0)
    top = max(v0, v_max)
    if v0 >= top:
        return d / top
    ramp = (top * top - v0 * v0) / (2 * accel)
    if d <= ramp:
        return (-v0 + math.sqrt(v0 * v0 + 2 * accel * d)) / accel
    return (top - v0) / accel + (d - ramp) / top


def pedestrians_have_priority(ts: Any, net: Network, crossing: str) -> bool:
    """Pedestrians have the right of way on the crossing now: the map gives it to them (a
    zebra crossing, SUMO priority="true", or a crossing at a signal) and, where a pedestrian
    signal controls it, it shows them green (a link of the junction's signal program)."""
    if not net.crossing_priority.get(crossing, False):
        return False
    links = net.crossing_signal.get(crossing, ())
    if not links:
        return True
    for tls, index in links:
        state = str(ts.trafficlight.getRedYellowGreenState(tls))
        if index < len(state) and state[index] in "gG":
            return True
    return False


def pedestrian_at(ts: Any, net: Network, crossing: str, near: float | None = None,
                  on_crossing: bool = True) -> bool:
    """Someone on the crossing (unless `on_crossing` is false), or, where pedestrians have
    the right of way now (`pedestrians_have_priority`), on its walking area heading onto it
    — anywhere on it (the monitor), or within `near` metres of the crossing (the
    detector's "stepping onto"). Someone waiting at the curb of a crossing where they must
    give way, or at a red pedestrian signal, is not crossing."""
    if not crossing:
        return False
    if on_crossing and ts.edge.getLastStepPersonIDs(crossing):
        return True
    shape: list[tuple[float, float]] | None = None
    priority: bool | None = None
    # Only the walking areas leading onto the crossing (not every person of the town).
    for area in net.crossing_approaches.get(crossing, ()):
        for p in ts.edge.getLastStepPersonIDs(area):
            if str(ts.person.getNextEdge(p)) != crossing:
                continue
            if priority is None:
                priority = pedestrians_have_priority(ts, net, crossing)
            if not priority:
                return False
            if near is None:
                return True
            if shape is None:
                shape = [tuple(pt) for pt in ts.lane.getShape(f"{crossing}_0")]
            from sumolib.geomhelper import distancePointToPolygon

            width = float(ts.lane.getWidth(f"{crossing}_0"))
            gap = float(distancePointToPolygon(ts.person.getPosition(p), shape)) - width / 2
            if gap <= near:
                return True
    return False


def signal(ts: Any, ego: str, e: Element) -> tuple[str, float] | None:
    """The colour of the ego's link at the element's signal and the distance to its line."""
    for tls, _link, dist, state in ts.vehicle.getNextTLS(ego):
        if tls == e.tls:
            return SIGNAL.get(str(state), "unknown"), float(dist)
    return None


def left_lane(ts: Any, ego: str, net_lanes: list[int]) -> tuple[bool, float]:
    """(clear to be in it now, free distance ahead in it) for the passing lane: the car lane
    left of the rightmost one, whether the ego is still to its right or already in it."""
    lane = int(ts.vehicle.getLaneIndex(ego))
    if len(net_lanes) < 2:
        return False, 0.0
    passing = net_lanes[1]
    if lane == passing:
        lead = ts.vehicle.getLeader(ego, LANE_LOOKAHEAD)
        leaders = [lead] if lead and lead[0] else []
        back = ts.vehicle.getFollower(ego, LANE_LOOKAHEAD)
        followers = [back] if back and back[0] else []
    elif lane + 1 == passing:
        leaders = list(ts.vehicle.getLeftLeaders(ego))
        followers = list(ts.vehicle.getLeftFollowers(ego))
    else:
        return False, 0.0
    free = min((float(d) for _, d in leaders), default=LANE_LOOKAHEAD)
    clear = free >= LEFT_MIN_GAP
    for fid, d in followers:
        need = max(LEFT_MIN_GAP, LEFT_REAR_GAP * float(ts.vehicle.getSpeed(fid)))
        if float(d) < need:
            clear = False
    return clear, max(0.0, free)


def _own_edge(ts: Any, ego: str, mapman: MapManager) -> tuple[str, float]:
    """The ego's route edge and its front's position along it, also while it passes on
    the opposite lane (whose lane positions run the other way)."""
    edge = mapman.route[int(ts.vehicle.getRouteIndex(ego))]
    pos = float(ts.vehicle.getLanePosition(ego))
    if mapman.opposite(ts, ego):
        pos = float(ts.lane.getLength(ts.vehicle.getLaneID(ego))) - pos
    return edge, pos


def oncoming_lane(ts: Any, ego: str, mapman: MapManager) -> tuple[bool, float]:
    """(clear to be in it now, free distance ahead in it) for passing on the opposite lane.
    Each oncoming car on it (or on the road feeding it) counts with the distance the ego
    covers before they meet, both at their speeds (the ego at the road's limit, at least):
    the road the pass has. Clear while the nearest meets the ego no sooner than
    ONCOMING_MEET seconds from now. Computed from the positions, not from SUMO's neighbour
    calls, whose frame turns round on the opposite lane."""
    edge, here = _own_edge(ts, ego, mapman)
    net = mapman.net
    opp = net.opposite.get(edge, "")
    if not opp:
        return False, 0.0
    length = float(net.sumo.getEdge(edge).getLength())
    cars: list[tuple[str, float]] = []  # oncoming car, gap front to front (<= 0: beside)
    back = here - float(ts.vehicle.getLength(ego))
    for v in ts.edge.getLastStepVehicleIDs(opp):
        front = length - float(ts.vehicle.getLanePosition(v))  # along the ego's edge
        if v != ego and front + float(ts.vehicle.getLength(v)) > back:  # not yet past us
            cars.append((v, front - here))
    for inc in net.sumo.getEdge(opp).getIncoming():
        for v in ts.edge.getLastStepVehicleIDs(inc.getID()):
            cars.append((v, length - here + float(inc.getLength())
                         - float(ts.vehicle.getLanePosition(v))))
    v_ego = max(float(ts.vehicle.getSpeed(ego)), mapman.speed_limit(ts, ego))
    free, meet = LANE_LOOKAHEAD, math.inf
    for v, gap in cars:
        closing = v_ego + max(0.0, float(ts.vehicle.getSpeed(v)))
        if gap <= 0:
            free, meet = 0.0, 0.0
        elif closing > 0:
            free = min(free, gap * v_ego / closing)
            meet = min(meet, gap / closing)
    return meet >= ONCOMING_MEET and free >= LEFT_MIN_GAP, max(0.0, free)


def right_gap_from_opposite(ts: Any, ego: str, mapman: MapManager, passing: str) -> bool:
    """Room to come back from the opposite lane: the car being passed is behind, and every
    car in the ego's own lane is clear of it by the same gaps as `right_gap`."""
    edge, here = _own_edge(ts, ego, mapman)
    back = here - float(ts.vehicle.getLength(ego))
    for v in ts.edge.getLastStepVehicleIDs(edge):
        front = float(ts.vehicle.getLanePosition(v))
        if v == passing and front > back:
            return False
        if front > here and front - float(ts.vehicle.getLength(v)) - here < RIGHT_GAP:
            return False
        need = max(RIGHT_GAP, LEFT_REAR_GAP * float(ts.vehicle.getSpeed(v)))
        if back - need < front <= here:
            return False
    return True


def passed_car(ts: Any, ego: str, mapman: MapManager) -> str:
    """The car being passed: the nearest ahead in the lane to the right (the ego's own
    lane when it passes on the opposite lane)."""
    if not mapman.opposite(ts, ego):
        ahead = sorted(ts.vehicle.getRightLeaders(ego), key=lambda x: x[1])
        return str(ahead[0][0]) if ahead else ""
    edge, here = _own_edge(ts, ego, mapman)
    back = here - float(ts.vehicle.getLength(ego))
    ahead = sorted((float(ts.vehicle.getLanePosition(v)), str(v))
                   for v in ts.edge.getLastStepVehicleIDs(edge) if v != ego)
    ahead = [c for c in ahead if c[0] > back]  # not yet passed: its front beyond our back
    return ahead[0][1] if ahead else ""


def right_gap(ts: Any, ego: str, passing: str) -> bool:
    """Room to return to the right lane: the car being passed (`passing`) is no longer
    ahead in it, and the right lane is clear of its leader and follower."""
    if int(ts.vehicle.getLaneIndex(ego)) == 0:
        return True
    leaders = list(ts.vehicle.getRightLeaders(ego))
    if passing and any(lid == passing for lid, _ in leaders):
        return False
    for fid, d in ts.vehicle.getRightFollowers(ego):
        if float(d) < max(RIGHT_GAP, LEFT_REAR_GAP * float(ts.vehicle.getSpeed(fid))):
            return False
    return all(float(d) >= RIGHT_GAP for _, d in leaders)


class Monitors:
    """The monitors the nets asked for, and their reports each cycle."""

    def __init__(self, mapman: MapManager) -> None:
        self.map = mapman
        # (monitor, element) -> watch: a monitor watches each element it is asked for, and
        # switching one element off leaves another's watch alone (its readings name it).
        self.watching: dict[tuple[str, int], Watch] = {}

    def request(self, fields: dict[str, Any]) -> None:
        """A rulelang_msgs/msg/MonitorRequest."""
        name = str(fields.get("monitor", ""))
        key = (name, int(fields.get("element_id", 0) or 0))
        if fields.get("enable"):
            self.watching.setdefault(key, Watch(*key))
        else:
            self.watching.pop(key, None)

    def update(self, ts: Any, ego: str, t: float) -> list[tuple[str, dict[str, Any]]]:
        out: list[tuple[str, dict[str, Any]]] = []
        stamp = stamp_of(t)
        for w in list(self.watching.values()):
            e = self.map.by_id.get(w.element_id)
            # Each reading names the element it is about (rulelang_msgs PedestrianReading,
            # MergeReading): the behaviour hears only its own crossing's and junction's.
            if w.monitor == "pedestrians" and e is not None:
                out.append((T_PED, {"header": {"stamp": stamp, "frame_id": "map"},
                                    "element_id": e.id,
                                    "present": pedestrian_at(ts, self.map.net,
                                                           e.crossing)}))
            elif w.monitor in ("merge", "roundabout") and e is not None:
                if e.id not in self.map.passed:
                    out.append((T_MERGE, {"header": {"stamp": stamp, "frame_id": "map"},
                                          "element_id": e.id,
                                          "safe": merge_safe(ts, ego, e)}))
            elif w.monitor == "traffic_light" and e is not None:
                reading = signal(ts, ego, e)
                if reading is not None:
                    out.append((T_LIGHT, {"header": {"stamp": stamp, "frame_id": "map"},
                                          "element_id": e.id, "color": reading[0],
                                          "distance": reading[1]}))
            elif w.monitor == "left_lane":
                road = str(ts.vehicle.getRoadID(ego))
                inside = road.startswith(":") or not road  # "" while SUMO teleports it
                lanes = [] if inside else self.map.net.car_lanes(road)
                if inside:
                    clear, free = False, 0.0
                elif self.map.opposite(ts, ego) or (
                        len(lanes) == 1 and self.map.net.opposite_lane(road)):
                    clear, free = oncoming_lane(ts, ego, self.map)
                else:
                    clear, free = left_lane(ts, ego, lanes)
                out.append((T_LEFT, {"header": {"stamp": stamp, "frame_id": "map"},
                                     "clear": clear, "free_distance": free}))
            elif w.monitor == "right_gap":
                if w.passing is None:
                    w.passing = passed_car(ts, ego, self.map)
                safe = (right_gap_from_opposite(ts, ego, self.map, w.passing)
                        if self.map.opposite(ts, ego) else right_gap(ts, ego, w.passing))
                # The right-lane gap belongs to no regulatory element (element_id 0).
                out.append((T_MERGE, {"header": {"stamp": stamp, "frame_id": "map"},
                                      "element_id": 0, "safe": safe}))
        # getLeader's distance is a minimum look-ahead: farther leaders come back too.
        leader = ts.vehicle.getLeader(ego, FRONT_RANGE)
        if leader and leader[0] and float(leader[1]) <= FRONT_RANGE:
            out.append((T_FRONT, {"data": float(ts.vehicle.getSpeed(leader[0]))}))
        return out
