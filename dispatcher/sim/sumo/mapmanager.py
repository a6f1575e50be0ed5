"""The map manager from a SUMO network: the regulatory elements along the ego's route (kind,
stable id, stop line, position), the next one with its live distance, the one just passed,
the overtaking zone ahead, and the route planner that answers `plan_route`.

Everything is derived from the network, for any network: the kind of a junction element from
the ego's link at that junction (SUMO's link state and signal), a crosswalk from a pedestrian
crossing over an edge of the route, a roundabout from netconvert's roundabouts, an overtaking
zone from a stretch of route with a second car lane to the left.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from typing import Any

from dispatcher.sim.sumo.network import Network
from rulecore.car import ELEMENT_PASSED, NEXT_ELEMENT, OVERTAKING_ZONE, SPEED_LIMIT

# A link state at the ego's junction -> the element (SUMO "link state" letters:
# s stop sign, w all-way stop, m minor road, = right before left; M major: no element).
LINK_KIND = {"s": "stop", "w": "stop", "m": "yield", "=": "yield"}
INVALID = -1e9  # libsumo's INVALID_DOUBLE_VALUE is -2^30; anything below this is "not ahead"


def element_id(key: str) -> int:
    """A stable int32 id from the element's SUMO identity (same network -> same id)."""
    return zlib.crc32(key.encode()) & 0x7FFFFFFF


@dataclass(frozen=True)
class Element:
    kind: str  # traffic_light, stop, yield, crosswalk, roundabout
    key: str  # its SUMO identity: "traffic_light:J", "crosswalk::J_c1", ...
    id: int
    node: str  # the junction
    edge: str  # the route edge whose end is the stop line
    route_index: int  # that edge's index in the route
    length: float  # of that edge: the stop line's position on it
    position: tuple[float, float]  # the stop line
    link_state: str  # the ego's link at the junction
    tls: str = ""  # the signal controlling the ego's link
    crossing: str = ""  # the pedestrian crossing of a crosswalk
    beyond: float = 0.0  # m from the stop line to where the ego's path meets the crossing
    path: tuple[tuple[float, float], ...] = ()  # the ego's lane through the junction

    def fields(self, distance: float, stamp: dict[str, int]) -> dict[str, Any]:
        """rulelang_msgs/msg/RegulatoryElement fields."""
        return {"header": {"stamp": stamp, "frame_id": "map"}, "kind": self.kind,
                "id": self.id, "distance": float(distance),
                "position": {"x": self.position[0], "y": self.position[1], "z": 0.0}}


def _car_lane(net: Network, edge: str) -> Any:
    e = net.sumo.getEdge(edge)
    lanes = [ln for ln in e.getLanes() if ln.allows("passenger")]
    return lanes[0] if lanes else e.getLanes()[0]


def route_elements(net: Network, route: list[str]) -> list[Element]:
    """The regulatory elements the route passes, in route order (at one stop line: the
    crosswalk before the junction, the junction's own element, the crosswalk after it)."""
    out: list[Element] = []
    seen: set[str] = set()
    for i, edge_id in enumerate(route[:-1]):
        edge, nxt = net.sumo.getEdge(edge_id), net.sumo.getEdge(route[i + 1])
        node = edge.getToNode().getID()
        lane = _car_lane(net, edge_id)
        x, y = lane.getShape()[-1]
        conns = [c for c in edge.getConnections(nxt) if c.getFromLane().allows("passenger")]
        state = conns[0].getState() if conns else ""
        tls = conns[0].getTLSID() if conns else ""

        def add(kind: str, key: str, crossing: str = "", tls_id: str = "",
                *, _i: int = i, _e: str = edge_id, _n: str = node, _l: float = edge.getLength(),
                _p: tuple[float, float] = (x, y), _s: str = state, _c: Any = conns) -> None:
            if key not in seen:
                seen.add(key)
                path = _junction_path(net, _c[0]) if _c else []
                beyond = _crossing_offset(net, path, crossing) if crossing else 0.0
                out.append(Element(kind, key, element_id(key), _n, _e, _i, _l, _p, _s,
                                   tls_id, crossing, beyond, tuple(path)))

        for c in net.crossings_over(edge_id, node):
            add("crosswalk", f"crosswalk:{c}", crossing=c)
        if tls:
            add("traffic_light", f"traffic_light:{node}", tls_id=tls)
        elif node in net.roundabout_nodes and edge_id not in net.roundabout_edges:
            add("roundabout", f"roundabout:{node}")
        elif state in LINK_KIND and conns and _vehicle_foe(edge, conns[0]):
            add(LINK_KIND[state], f"{LINK_KIND[state]}:{node}")
        for c in net.crossings_over(route[i + 1], node):
            add("crosswalk", f"crosswalk:{c}", crossing=c)
    return out


def _junction_path(net: Network, conn: Any) -> list[tuple[float, float]]:
    """The ego's lane through the junction: the internal lanes of its connection, chained
    (SUMO splits them where the car may have to wait, e.g. before a crossing)."""
    shape: list[tuple[float, float]] = []
    lane_id = conn.getViaLaneID()
    for _ in range(8):
        if not lane_id:
            break
        lane = net.sumo.getLane(lane_id)
        shape += [(float(p[0]), float(p[1])) for p in lane.getShape()]
        outs = [c for c in lane.getOutgoing() if c.getViaLaneID()]
        nxt = outs[0].getViaLaneID() if outs else ""
        lane_id = nxt if nxt.startswith(":") and nxt != lane_id else ""
    return shape


def _crossing_offset(net: Network, path: list[tuple[float, float]], crossing: str) -> float:
    """How far past the stop line the ego's path through the junction meets the crossing
    (its near edge): 0 for a crossing over the incoming road, which starts at the line."""
    from sumolib.geomhelper import intersectsAtLengths2D

    c_lane = net.sumo.getEdge(crossing).getLanes()[0]
    hits = intersectsAtLengths2D(path, [tuple(p) for p in c_lane.getShape()]) if path else []
    if not hits:
        return 0.0
    return max(0.0, float(min(hits)) - float(c_lane.getWidth()) / 2)


def _vehicle_foe(edge: Any, conn: Any) -> bool:
    """Some car coming from another road has priority over the ego's link here (a minor
    link whose only foe is a pedestrian crossing is not a yield)."""
    node = edge.getToNode()
    for inc in node.getIncoming():
        if inc is edge or inc.getFunction() != "" or not inc.allows("passenger"):
            continue
        for others in inc.getOutgoing().values():
            for other in others:
                if other.getFromLane().allows("passenger") and node.forbids(other, conn):
                    return True
    return False


def zone_edges(net: Network, route: list[str]) -> list[bool]:
    """Per route edge: part of an overtaking zone — a second car lane on the left, or the
    opposite lane beside it where the network says passing there is allowed — so a car may
    pass and come back within the edge."""
    return [len(net.car_lanes(e)) >= 2 or bool(net.opposite_lane(e)) for e in route]


def on_opposite(net: Network, route: list[str], ts: Any, ego: str) -> bool:
    """The ego is passing on the opposite lane: on the opposite edge of its route edge.
    SUMO then gives its lane position (and odometer, driving distances) in that edge's
    direction, not in the ego's."""
    idx = int(ts.vehicle.getRouteIndex(ego))
    road = str(ts.vehicle.getRoadID(ego))
    return 0 <= idx < len(route) and road != route[idx] and net.opposite.get(route[idx]) == road


def stamp_of(t: float) -> dict[str, int]:
    ns = round(max(t, 0.0) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


class MapManager:
    """The live map manager for one ego; `update` is called on every report cycle."""

    def __init__(self, net: Network, route: list[str]) -> None:
        self.net = net
        self.limit = 0.0  # the last legal limit seen (m/s)
        self.set_route(route)

    def speed_limit(self, ts: Any, ego: str) -> float:
        """The legal limit (m/s) of the road the ego is on: its lane's; inside a junction
        (whose internal lanes carry SUMO's curve speed, not a legal limit) the limit of the
        road it came from."""
        lane = str(ts.vehicle.getLaneID(ego))
        if lane and not lane.startswith(":"):
            self.limit = float(ts.lane.getMaxSpeed(lane))
        elif self.limit <= 0:
            idx = int(ts.vehicle.getRouteIndex(ego))
            if 0 <= idx < len(self.route):
                self.limit = float(self.net.sumo.getEdge(self.route[idx]).getSpeed())
        return self.limit

    def set_route(self, route: list[str]) -> None:
        self.route = list(route)
        self.elements = route_elements(self.net, self.route)
        self.by_id = {e.id: e for e in self.elements}
        self.zone = zone_edges(self.net, self.route)
        self.passed: set[int] = set()

    # ---- where the ego is

    def is_passed(self, e: Element, route_index: int, road: str) -> bool:
        return route_index > e.route_index or (route_index == e.route_index
                                                and road.startswith(":"))

    def distance_to(self, ts: Any, ego: str, e: Element) -> float:
        """Along the route from the ego's front to the stop line (negative once past)."""
        if self.opposite(ts, ego):
            # SUMO has no driving distance from the opposite lane: from the same place on
            # the ego's own edge (opposite edges have the same length).
            edge = self.route[int(ts.vehicle.getRouteIndex(ego))]
            here = float(ts.lane.getLength(ts.vehicle.getLaneID(ego))
                         - ts.vehicle.getLanePosition(ego))
            d = float(ts.simulation.getDistanceRoad(edge, here, e.edge, e.length, True))
        else:
            d = float(ts.vehicle.getDrivingDistance(ego, e.edge, e.length))
        return d if d > INVALID else -1.0

    def opposite(self, ts: Any, ego: str) -> bool:
        return on_opposite(self.net, self.route, ts, ego)

    def upcoming(self, ts: Any, ego: str) -> list[tuple[Element, float]]:
        """Not yet passed elements with their distances, nearest first."""
        idx, road = int(ts.vehicle.getRouteIndex(ego)), str(ts.vehicle.getRoadID(ego))
        out = []
        for e in self.elements:
            if e.id in self.passed or self.is_passed(e, idx, road):
                continue
            out.append((e, self.distance_to(ts, ego, e)))
        return out

    def zone_remaining(self, ts: Any, ego: str) -> float:
        """Metres of overtaking zone ahead of the ego (0 outside a zone)."""
        road = str(ts.vehicle.getRoadID(ego))
        idx = int(ts.vehicle.getRouteIndex(ego))
        if road.startswith(":") or not (0 <= idx < len(self.route)) or not self.zone[idx]:
            return 0.0
        pos = float(ts.vehicle.getLanePosition(ego))
        # On the opposite lane the ego drives toward that lane's start.
        remaining = pos if self.opposite(ts, ego) else float(
            ts.lane.getLength(ts.vehicle.getLaneID(ego))) - pos
        # The zone goes on through a junction with no element into the next zone edge.
        at_line = {e.route_index for e in self.elements}
        j = idx
        while j + 1 < len(self.route) and self.zone[j + 1] and j not in at_line:
            j += 1
            remaining += float(self.net.sumo.getEdge(self.route[j]).getLength())
        return max(0.0, remaining)

    # ---- the reports

    def update(self, ts: Any, ego: str, t: float) -> list[tuple[str, dict[str, Any]]]:
        """next_element (the nearest element ahead), element_passed (each element passed
        since the last call), the overtaking distance and the speed limit, as (topic,
        fields)."""
        out: list[tuple[str, dict[str, Any]]] = []
        stamp = stamp_of(t)
        idx, road = int(ts.vehicle.getRouteIndex(ego)), str(ts.vehicle.getRoadID(ego))
        for e in self.elements:
            if e.id not in self.passed and self.is_passed(e, idx, road):
                self.passed.add(e.id)
                out.append((ELEMENT_PASSED, e.fields(0.0, stamp)))
        ahead = self.upcoming(ts, ego)
        if ahead:
            e, d = ahead[0]
            out.append((NEXT_ELEMENT, e.fields(max(d, 0.0), stamp)))
        out.append((OVERTAKING_ZONE,
                    {"data": self.zone_remaining(ts, ego)}))
        limit = self.speed_limit(ts, ego)
        if limit > 0:
            out.append((SPEED_LIMIT, {"data": limit}))
        return out

    # ---- the route planner

    def plan(self, ts: Any, ego: str, x: float, y: float) -> list[str]:
        """The route from the ego's edge to the car edge nearest (x, y); [] if none."""
        start = str(ts.vehicle.getRoadID(ego))
        if start.startswith(":"):
            start = self.route[int(ts.vehicle.getRouteIndex(ego))]
        dest = nearest_car_edge(self.net, x, y)
        if dest is None:
            return []
        return list(self.net.route(start, dest))


def nearest_car_edge(net: Network, x: float, y: float, radius: float = 50.0) -> str | None:
    import warnings

    best: tuple[float, str] | None = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # sumolib without rtree: brute force
        near = net.sumo.getNeighboringEdges(x, y, radius, includeJunctions=False)
    for edge, dist in near:
        if edge.allows("passenger") and edge.getFunction() == "" and (
                best is None or dist < best[0]):
            best = (dist, edge.getID())
    return best[1] if best else None


def edge_end(net: Network, edge: str) -> tuple[float, float]:
    """A point near the end of an edge's car lane: where a destination on it is given (not
    the very end, which is as near to the next edge)."""
    from sumolib.geomhelper import positionAtShapeOffset

    lane = _car_lane(net, edge)
    x, y = positionAtShapeOffset(lane.getShape(), max(0.0, lane.getLength() - min(
        10.0, lane.getLength() / 2)))
    return float(x), float(y)
