"""Outcomes measured from SUMO's state only (never from the nets' statuses): collisions,
red/amber-light, stop-sign, yield, crosswalk and overtaking violations, hard braking, the car
stuck, arrival and travel time. Each definition is in docs/drive.md; the same detectors judge
the executive and both baselines.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from dispatcher.sim.sumo.mapmanager import Element, MapManager, conflicts_with
from dispatcher.sim.sumo.monitors import (
    MOVING,
    junction_foes,
    pedestrian_at,
    pedestrians_have_priority,
    signal,
)

AMBER_DECEL = 3.0  # m/s^2: on amber the car could have stopped if v^2/(2a) fit before the line
STOP_SPEED = 0.1  # m/s: a full stop
STOP_NEAR = 3.0  # m before the line the full stop must be made
YIELD_GAP = 1.0  # s: a post-encroachment time with a foe that has priority below this is a
#                 failure to yield (SUMO's own minimum accepted gap, jmTimegapMinor)
CONFLICT_WATCH = 60.0  # s a conflict is followed at most
EGO_ACCEL = 2.6  # m/s^2: the ego's acceleration entering the junction (its vehicle type)
STEPPING_ONTO = 1.5  # m from the crossing: a person walking onto it within about a second
PATH_MARGIN = 1.0  # m beside the ego's lane a person on the crossing is still in its way
HARD_BRAKE = 4.5  # m/s^2: braking beyond the car's comfortable maximum (SUMO's `decel`)
BRAKE_TOLERANCE = 0.01  # m/s^2
HARD_BRAKE_LOSS = 2.0  # m/s a hard-braking episode takes off at least
STEPPED_OUT = 2.0  # s: a person this recently on a give-way crossing stepped out in front
STUCK_TIME = 60.0  # s without moving, with nothing in front, is stuck
FRONT_FREE = 30.0  # m: nothing in front within this
OPPOSITE_LANE = -1  # the ego's lane while it passes on the opposite lane
VIOLATIONS = ("collision", "red_light", "amber_light", "stop_sign", "failure_to_yield",
              "crosswalk", "illegal_overtaking", "hard_braking", "stuck", "not_arrived",
              "user_error", "element_missed")
STOP_STATES = frozenset("sw")  # SUMO link states of a stop sign and an all-way stop
GIVE_WAY_STATES = frozenset("swm=")  # ... and of a minor road, right before left


def judged_as(e: Element) -> str:
    """Which rule the detectors judge an element by, from the network's features rather
    than its kind (a kind a user adds to the kinds table is judged too): a crossing, a
    signal (traffic lights, level crossings), a stop line, or a give-way."""
    if e.crossing:
        return "crossing"
    if e.tls:
        return "signal"
    if e.link_state in STOP_STATES:
        return "stop"
    if e.link_state in GIVE_WAY_STATES or e.kind == "roundabout":
        return "give_way"
    return ""


@dataclass(frozen=True)
class Violation:
    kind: str
    t: float
    where: str  # element key, other vehicle, or edge
    detail: str
    odometer: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class _Foe:
    """A foe with priority at the last look before the line: its distance to the conflict
    area and to leaving it, its speed, whether it is in the junction, and where the conflict
    area is along both odometers."""

    id: str
    dist: float
    exit: float
    speed: float
    inside: bool
    foe_in: float  # the foe's odometer at the conflict area's start ...
    foe_out: float  # ... and end
    ego_in: float  # the same along the ego's odometer
    ego_out: float


@dataclass
class _Conflict:
    """The ego and a foe at their conflict area after the ego crossed the line: when each
    entered and left it (s), until the post-encroachment time is known."""

    key: str  # the element
    foe: _Foe
    since: float
    ego_in: float | None = None
    ego_out: float | None = None
    foe_in: float | None = None
    foe_out: float | None = None
    forced: bool = False  # the foe had to brake beyond its comfortable maximum for the ego


@dataclass
class _Approach:
    """What the detectors remember of the ego approaching one element."""

    stopped_near: bool = False
    amber_room: bool | None = None  # at the onset of amber: could it have stopped?
    last_colour: str = ""
    foes: list[_Foe] = field(default_factory=list)
    pedestrian: bool = False
    minor_green: bool = False  # the ego's link shows a green without priority (SUMO `g`)


class Detectors:
    """Call `step` after every simulation step while the ego is in the network."""

    def __init__(self, ego: str, mapman: MapManager) -> None:
        self.ego, self.map = ego, mapman
        self.violations: list[Violation] = []
        self._approach: dict[int, _Approach] = {}
        self._judged: set[int] = set()
        self._colliders: set[str] = set()
        self._conflicts: list[_Conflict] = []
        # element -> the links with priority over the ego's at its signal (from the network)
        self._signal_conflicts: dict[int, list[tuple[str, str, float, float]]] = {}
        self._failed_to_yield: set[str] = set()  # elements already judged so
        self._line_odometer: dict[int, float] = {}
        self.passed: list[tuple[float, float, str]] = []  # t, odometer, element key
        self._person_gap: dict[str, float] = {}  # person on a crossing -> distance to the path
        self._still_since: float | None = None
        self._stuck = False
        self._braking = False
        self._brake_from = self._brake_t = self._brake_hardest = self._prev_speed = 0.0
        self._brake_forced = self._brake_flagged = False
        self._on_crossing: dict[str, tuple[float, str]] = {}  # person -> since, crossing
        self._opposite_end = False  # reported being on the opposite lane at the zone's end
        self._route_index = 0
        self._lane = 0
        self._lane_needed = True  # the lane the ego is in continues the route on a lane of
        #                           its own (getBestLanes), last seen on its edge
        self._edge = ""
        self.odometer = 0.0

    def _add(self, kind: str, t: float, where: str, detail: str) -> None:
        self.violations.append(Violation(kind, round(t, 3), where, detail,
                                         round(self.odometer, 2)))

    def collisions(self, ts: Any, t: float) -> None:
        for c in ts.simulation.getCollisions():
            if self.ego not in (c.collider, c.victim):
                continue
            other = c.victim if c.collider == self.ego else c.collider
            if other not in self._colliders:
                self._colliders.add(other)
                self._add("collision", t, other, f"{c.type} with {other} on {c.lane}")

    def step(self, ts: Any, t: float) -> None:
        ego = self.ego
        self.collisions(ts, t)
        opposite = self.map.opposite(ts, ego)
        if not opposite:  # SUMO counts the opposite lane's positions (backwards) there
            self.odometer = float(ts.vehicle.getDistance(ego))
        speed = float(ts.vehicle.getSpeed(ego))
        road = str(ts.vehicle.getRoadID(ego))
        idx = int(ts.vehicle.getRouteIndex(ego))
        self._braking_check(ts, t)
        self._stuck_check(ts, t, speed)
        if self._conflicts:
            self._conflict_check(ts, t)
        if idx != self._route_index and not road.startswith(":") or (
                road.startswith(":") and self._edge and not self._edge.startswith(":")):
            self._left_edge(t)
        for e in self.map.elements:
            if e.id in self._judged:
                continue
            if self.map.is_passed(e, idx, road):
                if e.crossing and e.beyond > 0:
                    # Judged where the ego's front reaches the crossing, past the line.
                    line = self._line_odometer.setdefault(e.id, self.odometer)
                    if self.odometer < line + e.beyond:
                        self._approach.setdefault(e.id, _Approach()).pedestrian = \
                            self._in_the_way(ts, e)
                        continue
                self._judged.add(e.id)
                self.passed.append((round(t, 3), round(self.odometer, 2), e.key))
                self._judge(ts, e, t)
            elif idx == e.route_index or idx + 1 == e.route_index:
                self._observe(ts, e, speed)
        self._route_index = idx
        self._edge = road
        if road and not road.startswith(":"):  # "" while SUMO teleports it
            self._lane = OPPOSITE_LANE if opposite else int(ts.vehicle.getLaneIndex(ego))
            lanes = self.map.net.car_lanes(road) if not opposite else []
            self._lane_needed = not opposite and (not lanes or self._lane == lanes[0]
                                                  or lane_needed(ts, ego, self._lane))
        if opposite and not self._opposite_end and self.map.zone_remaining(ts, ego) < 1.0:
            # At the end of the zone on the opposite lane (SUMO does not let it on past a
            # junction there): not back in time.
            self._opposite_end = True
            self._add("illegal_overtaking", t, self.map.route[idx],
                      "still on the opposite lane where the overtaking zone ends")
        elif not opposite:
            self._opposite_end = False

    # ---- per element

    def _observe(self, ts: Any, e: Element, speed: float) -> None:
        a = self._approach.setdefault(e.id, _Approach())
        d = self.map.distance_to(ts, self.ego, e)
        rule = judged_as(e)
        if rule == "stop" and 0 <= d <= STOP_NEAR and speed <= STOP_SPEED:
            a.stopped_near = True
        elif rule == "signal":
            reading = signal(ts, self.ego, e)
            if reading is not None:
                colour, dist = reading
                if colour == "amber" and a.last_colour != "amber":
                    a.amber_room = dist >= speed * speed / (2 * AMBER_DECEL)
                a.last_colour = colour
                a.minor_green = minor_green(ts, self.ego, e)
        if a.minor_green and str(ts.vehicle.getRoadID(self.ego)) == e.edge:
            a.foes = self._signal_foes(ts, e)
        elif rule in ("stop", "give_way") and str(ts.vehicle.getRoadID(self.ego)) == e.edge:
            foes = []
            for f in junction_foes(ts, self.ego, e) or []:
                odo = float(ts.vehicle.getDistance(f[0]))
                foes.append(_Foe(str(f[0]), float(f[2]), float(f[4]),
                                 float(ts.vehicle.getSpeed(f[0])),
                                 str(ts.vehicle.getRoadID(f[0])).startswith(f":{e.node}_"),
                                 odo + float(f[2]), odo + float(f[4]),
                                 self.odometer + float(f[1]), self.odometer + float(f[3])))
            a.foes = foes
        if rule == "crossing":
            a.pedestrian = self._in_the_way(ts, e)

    def _signal_foes(self, ts: Any, e: Element) -> list[_Foe]:
        """At a green without priority: the cars coming on a green of their own on a link
        with priority over the ego's (SUMO's getJunctionFoes lists none at signals), with
        their conflict areas where the paths cross (a car length either side)."""
        line = self.odometer + max(0.0, self.map.distance_to(ts, self.ego, e))
        if e.id not in self._signal_conflicts:
            self._signal_conflicts[e.id] = conflicts_with(self.map.net, e)
        foes = []
        for lane, to, ego_s, foe_s in self._signal_conflicts[e.id]:
            for v in ts.lane.getLastStepVehicleIDs(lane):
                route, here = ts.vehicle.getRoute(v), int(ts.vehicle.getRouteIndex(v))
                signal_now = ts.vehicle.getNextTLS(v)
                if here + 1 >= len(route) or route[here + 1] != to or not signal_now \
                        or str(signal_now[0][3]) != "G":
                    continue  # it goes elsewhere, or it has no green with priority
                to_line = float(ts.lane.getLength(lane)) - float(ts.vehicle.getLanePosition(v))
                odo = float(ts.vehicle.getDistance(v))
                half = float(ts.vehicle.getLength(v))
                foes.append(_Foe(str(v), to_line + foe_s - half, to_line + foe_s + half,
                                 float(ts.vehicle.getSpeed(v)), False,
                                 odo + to_line + foe_s - half, odo + to_line + foe_s + half,
                                 line + ego_s - half, line + ego_s + half
                                 + float(ts.vehicle.getLength(self.ego))))
        return foes

    def _judge(self, ts: Any, e: Element, t: float) -> None:
        a = self._approach.get(e.id, _Approach())
        rule = judged_as(e)
        if rule == "signal":
            if a.last_colour in ("red", "unknown") and a.last_colour:
                self._add("red_light", t, e.key, f"entered on {a.last_colour}")
            elif a.last_colour == "amber" and a.amber_room:
                self._add("amber_light", t, e.key,
                          "entered on amber although it could have stopped comfortably")
        if rule == "stop" and not a.stopped_near:
            self._add("stop_sign", t, e.key, f"no full stop within {STOP_NEAR:g} m of the line")
        # A green that gives no priority (SUMO `g`: a left turn against oncoming traffic,
        # StVO §9(3)/(4)) is judged as a give-way too.
        if rule in ("stop", "give_way") or (rule == "signal" and a.minor_green
                                            and a.last_colour == "green"):
            for foe in a.foes:
                if e.link_state == "w" and not foe.inside:
                    continue  # all-way stop: first come, first served; a foe still
                    #           approaching its own stop line comes after the ego
                if foe.exit < 0 or (foe.speed < MOVING and foe.dist > 0):
                    continue  # it has left the conflict area, or it waits at its own line
                # Judged by what happens: when each of them is in the conflict area (a car
                # that crosses the line and waits inside the junction before the conflict,
                # as SUMO's driver does, has not failed to yield).
                self._conflicts.append(_Conflict(e.key, foe, t))
        if rule == "crossing" and (a.pedestrian or self._in_the_way(ts, e)):
            self._add("crosswalk", t, e.key, "entered while a person was on or stepping onto "
                      "the crossing")

    def _in_the_way(self, ts: Any, e: Element) -> bool:
        """A person stepping onto the crossing, or on it and not yet past the ego's lane:
        within the lane (plus a margin) or walking toward it. Someone who has crossed the
        ego's half and walks away is not hindered by the car passing behind them."""
        if pedestrian_at(ts, self.map.net, e.crossing, STEPPING_ONTO, on_crossing=False):
            return True
        people = ts.edge.getLastStepPersonIDs(e.crossing) if e.crossing else []
        if not people:
            return False
        if not e.path:
            return True
        from sumolib.geomhelper import distancePointToPolygon

        half = float(ts.vehicle.getWidth(self.ego)) / 2
        seen = {}
        in_way = False
        for p in people:
            d = float(distancePointToPolygon(ts.person.getPosition(p), list(e.path)))
            seen[p] = d
            before = self._person_gap.get(p)
            if d <= half + PATH_MARGIN or (before is not None and d < before - 1e-3) \
                    or before is None:
                in_way = True
        self._person_gap = seen
        return in_way

    def _conflict_check(self, ts: Any, t: float) -> None:
        """Follow each conflict until the post-encroachment time is known: under YIELD_GAP
        (or both in the conflict area at once) is a failure to yield."""
        present = set(ts.vehicle.getIDList())
        for c in list(self._conflicts):
            f = c.foe
            here = self.odometer
            if c.ego_in is None and here >= f.ego_in:
                c.ego_in = t
            if c.ego_out is None and here >= f.ego_out:
                c.ego_out = t
            gone = f.id not in present
            if not gone:
                odo = float(ts.vehicle.getDistance(f.id))
                if c.foe_in is None and odo >= f.foe_in:
                    c.foe_in = t
                if c.foe_out is None and odo >= f.foe_out:
                    c.foe_out = t
                if c.foe_in is None and c.ego_in is not None and c.ego_out is None \
                        and -float(ts.vehicle.getAcceleration(f.id)) \
                        > float(ts.vehicle.getDecel(f.id)) + BRAKE_TOLERANCE:
                    # The ego is in the conflict area and the foe, before it, brakes beyond
                    # its comfortable maximum: forced to brake (StVO §8(2): the one giving
                    # way must not substantially impede the one with priority).
                    c.forced = True
            pet = -1.0 if c.forced else _post_encroachment(c, t, gone)
            if pet is None and t - c.since < CONFLICT_WATCH:
                continue
            self._conflicts.remove(c)
            if pet is not None and pet < YIELD_GAP and c.key not in self._failed_to_yield:
                self._failed_to_yield.add(c.key)
                what = "it had to brake hard" if c.forced else \
                    f"{max(pet, 0.0):.1f} s apart in the conflict area"
                self._add("failure_to_yield", t, c.key,
                          f"{f.id} had priority ({f.dist:.1f} m from the conflict at "
                          f"{f.speed:.1f} m/s when the ego crossed the line): {what}")

    # ---- along the way

    def _left_edge(self, t: float) -> None:
        """The ego left a route edge: it must have been back in the rightmost car lane
        unless the overtaking zone goes on or the route needs the lane it was in (it goes on
        into a lane of its own: a turn lane, or one of several lanes the route continues
        on, where a car may choose its lane — StVO §7(3))."""
        i = self._route_index
        if not (0 <= i < len(self.map.route)) or self._edge.startswith(":"):
            return
        lanes = self.map.net.car_lanes(self.map.route[i])
        if not lanes or self._lane == lanes[0] or self._lane_needed:
            return
        nxt = i + 1
        at_line = any(e.route_index == i for e in self.map.elements)
        if nxt < len(self.map.zone) and self.map.zone[nxt] and not at_line:
            return
        where = "on the opposite lane" if self._lane == OPPOSITE_LANE else \
            f"in lane {self._lane}"
        self._add("illegal_overtaking", t, self.map.route[i],
                  f"still {where} where the overtaking zone ends")

    def _braking_check(self, ts: Any, t: float) -> None:
        """Hard braking: an episode of deceleration beyond HARD_BRAKE (by more than float
        noise: SUMO's driver brakes at exactly its maximum at times, 4.5000001 after
        rounding) that takes off at least HARD_BRAKE_LOSS — not a jolt at walking pace —
        unless a person stepped onto a crossing ahead where pedestrians must give way
        (forced: the person broke the rule, StVO §25(3))."""
        ego = self.ego
        speed = float(ts.vehicle.getSpeed(ego))
        self._watch_crossings(ts, t)
        hard = float(ts.vehicle.getAcceleration(ego)) < -HARD_BRAKE - BRAKE_TOLERANCE
        if hard and not self._braking:
            self._brake_from = max(self._prev_speed, speed)
            self._brake_t = t
            self._brake_hardest = 0.0
            self._brake_forced = self._stepped_out(ts, t)
            self._brake_flagged = False
        if hard:
            self._brake_hardest = max(self._brake_hardest, -float(ts.vehicle.getAcceleration(ego)))
            if not self._brake_flagged and not self._brake_forced \
                    and self._brake_from - speed >= HARD_BRAKE_LOSS:
                self._brake_flagged = True
                self._add("hard_braking", self._brake_t, str(ts.vehicle.getRoadID(ego)),
                          f"braked at {self._brake_hardest:.1f} m/s^2 from "
                          f"{self._brake_from:.1f} m/s")
        self._braking = hard
        self._prev_speed = speed

    def _watch_crossings(self, ts: Any, t: float) -> None:
        """When each person on a crossing of the next elements stepped onto it."""
        idx = int(ts.vehicle.getRouteIndex(self.ego))
        on: dict[str, tuple[float, str]] = {}
        for e in self.map.elements:
            if e.crossing and idx <= e.route_index <= idx + 1:
                for p in ts.edge.getLastStepPersonIDs(e.crossing):
                    on[str(p)] = (self._on_crossing.get(str(p), (t, e.crossing))[0], e.crossing)
        self._on_crossing = on

    def _stepped_out(self, ts: Any, t: float) -> bool:
        """Someone stepped onto a crossing ahead within the last STEPPED_OUT seconds where
        pedestrians do not have the right of way now."""
        return any(t - since <= STEPPED_OUT
                   and not pedestrians_have_priority(ts, self.map.net, crossing)
                   for since, crossing in self._on_crossing.values())

    def _stuck_check(self, ts: Any, t: float, speed: float) -> None:
        leader = ts.vehicle.getLeader(self.ego, FRONT_FREE)  # a minimum look-ahead
        blocked = bool(leader and leader[0] and float(leader[1]) <= FRONT_FREE)
        if speed > STOP_SPEED or blocked:
            self._still_since = None
            return
        if self._still_since is None:
            self._still_since = t
        elif not self._stuck and t - self._still_since >= STUCK_TIME:
            self._stuck = True
            self._add("stuck", t, str(ts.vehicle.getRoadID(self.ego)),
                      f"no progress for {STUCK_TIME:g} s with nothing in front")

    def teleported(self, t: float) -> None:
        if not self._stuck:
            self._stuck = True
            self._add("stuck", t, "", "SUMO teleported the ego (it was jammed)")


def minor_green(ts: Any, ego: str, e: Element) -> bool:
    """The ego's link at the element's signal shows a green that must yield (SUMO `g`)."""
    return any(tls == e.tls and str(state) == "g"
               for tls, _link, _dist, state in ts.vehicle.getNextTLS(ego))


def lane_needed(ts: Any, ego: str, lane: int) -> bool:
    """The route needs the ego's lane: SUMO's best lanes say it continues the route, into a
    next lane no lane to its right leads into (at a lane drop both lanes lead into the one
    that goes on: the left one is not needed)."""
    best = list(ts.vehicle.getBestLanes(ego))
    mine = next((b for b in best if str(b[0]).endswith(f"_{lane}")
                 and str(b[0]).rsplit("_", 1)[0] == str(ts.vehicle.getRoadID(ego))), None)
    if mine is None or not mine[4]:
        return False
    onward = tuple(mine[5])
    if len(onward) < 2:
        return True  # the route ends on this edge
    for b in best:
        index = int(str(b[0]).rsplit("_", 1)[1])
        if index < lane and b[4] and len(b[5]) >= 2 and b[5][1] == onward[1]:
            return False
    return True


def _post_encroachment(c: _Conflict, t: float, foe_gone: bool) -> float | None:
    """The post-encroachment time (s) of a conflict once it is known: the gap between one
    leaving the conflict area and the other entering it, -1 when both were in it at once;
    a large value when one went through and the other did not come within YIELD_GAP; None
    while it is not known yet."""
    if c.ego_in is not None and c.foe_in is not None:
        if c.foe_out is not None and c.foe_out <= c.ego_in:
            return c.ego_in - c.foe_out
        if c.ego_out is not None and c.ego_out <= c.foe_in:
            return c.foe_in - c.ego_out
        return -1.0
    if c.foe_out is not None and c.ego_in is None and t - c.foe_out >= YIELD_GAP:
        return YIELD_GAP  # the foe went through; the ego waited
    if c.ego_out is not None and c.foe_in is None and (foe_gone or t - c.ego_out >= YIELD_GAP):
        return YIELD_GAP  # the ego went through well before the foe came
    if foe_gone and c.foe_in is None:
        return YIELD_GAP  # the foe took another way
    return None
