"""The map manager from a SUMO network: the regulatory elements along the ego's route (kind,
stable id, junction, stop line, position), each one within the horizon ahead with its live
distance, each one passed, the overtaking zone ahead, and the route planner that answers
`plan_route`.

Everything is derived from the network, for any network: the features of the ego's link at
each junction of the route (SUMO's node type, link state and signal, roundabouts, foes) and of
each pedestrian crossing over a road of the route, named by the kinds table (kinds.py: the
shipped default plus a world's own rules).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any

from dispatcher.sim.sumo.kinds import (
    NONE,
    UNKNOWN,
    KindTable,
    classify,
    default_table,
    reported_kind,
)
from dispatcher.sim.sumo.network import Network
from rulecore.car import ELEMENT_PASSED, NEXT_ELEMENT, OVERTAKING_ZONE, SPEED_LIMIT

INVALID = -1e9  # libsumo's INVALID_DOUBLE_VALUE is -2^30; anything below this is "not ahead"
HORIZON_MIN = 150.0  # m: every element this near is reported, whatever the speed
HORIZON_DECEL = 2.5  # m/s^2: the comfortable deceleration the horizon must cover ...
HORIZON_REACTION = 1.0  # s of reaction at the road's limit ...
HORIZON_MARGIN = 50.0  # m ... plus this margin
# Node types libsumo's getJunctionFoes must not be asked from inside (it crashed there)
ASK_NOT_FROM = frozenset({"unregulated"})
# Node types that regulate even a single road through them (a signal for a crossing).
REGULATED = frozenset({"traffic_light", "traffic_light_right_on_red", "rail_crossing",
                       "rail_signal", "allway_stop", "priority_stop"})


def element_id(key: str) -> int:
    """A stable int32 id from the element's SUMO identity (same network -> same id)."""
    return zlib.crc32(key.encode()) & 0x7FFFFFFF


def horizon(limit: float, minimum: float = HORIZON_MIN) -> float:
    """How far ahead elements are reported at a road limit of `limit` m/s: at least the
    comfortable stopping distance from it, a reaction time and a margin."""
    v = max(limit, 0.0)
    return max(minimum, v * v / (2 * HORIZON_DECEL) + HORIZON_REACTION * v + HORIZON_MARGIN)


@dataclass(frozen=True)
class Element:
    kind: str  # the kinds table's name: traffic_light, stop, allway_stop, yield, crosswalk, ...
    key: str  # its SUMO identity: "traffic_light:J", "crosswalk::J_c1", ...
    id: int
    node: str  # the junction (SUMO node id)
    edge: str  # the route edge whose end is the junction's stop line
    route_index: int  # that edge's index in the route
    length: float  # of that edge: the stop line's position on it
    position: tuple[float, float]  # the element's line
    link_state: str  # the ego's link at the junction
    tls: str = ""  # the signal controlling the ego's link
    crossing: str = ""  # the pedestrian crossing of a crosswalk
    # m from the junction's stop line to where the ego's path meets the crossing: > 0 for a
    # crossing on the exit side, whose own line is there
    beyond: float = 0.0
    path: tuple[tuple[float, float], ...] = ()  # the ego's lane through the junction
    junction: str = ""  # the junction or signal cluster the element belongs to
    reported: str = ""  # the kind sent (the kind, or its fallback while unhandled)
    via_length: float = 0.0  # m of the ego's lane through the junction
    junction_type: str = ""  # SUMO's node type
    exit_edge: str = ""  # the route edge after the junction
    link_index: int = -1  # the ego's link in the signal program (tls)
    # the junction the approach starts at, where its foes may be asked from inside it too
    # ("" where libsumo cannot be asked from there: an unregulated junction)
    before: str = ""

    @property
    def exit_side(self) -> bool:
        return self.beyond > 0

    def fields(self, distance: float, stamp: dict[str, int]) -> dict[str, Any]:
        """rulelang_msgs/msg/RegulatoryElement fields."""
        return {"header": {"stamp": stamp, "frame_id": "map"},
                "kind": self.reported or self.kind, "id": self.id,
                "distance": float(distance), "junction": self.junction,
                "position": {"x": self.position[0], "y": self.position[1], "z": 0.0}}


@dataclass(frozen=True)
class Finding:
    """Something the map could not say about a junction of the route (world-* notes)."""

    code: str  # world-junction-unclassified, world-junction-no-element
    sumo_id: str
    values: dict[str, str] = field(default_factory=dict)


def _car_lane(net: Network, edge: str) -> Any:
    e = net.sumo.getEdge(edge)
    lanes = [ln for ln in e.getLanes() if ln.allows("passenger")]
    return lanes[0] if lanes else e.getLanes()[0]


def route_elements(net: Network, route: list[str], table: KindTable | None = None,
                   handled: frozenset[str] | None = None) -> list[Element]:
    """The regulatory elements the route passes, in route order (at one junction: the
    crossings over the incoming road, the junction's own element, the crossings over the
    outgoing road)."""
    return route_survey(net, route, table, handled)[0]


def route_survey(net: Network, route: list[str], table: KindTable | None = None,
                 handled: frozenset[str] | None = None) -> tuple[list[Element], list[Finding]]:
    """The route's elements and what the kinds table could not say about its junctions."""
    table = table or default_table()
    fallbacks = table.fallbacks()
    out: list[Element] = []
    findings: list[Finding] = []
    seen: dict[str, int] = {}
    for i, edge_id in enumerate(route[:-1]):
        edge, nxt = net.sumo.getEdge(edge_id), net.sumo.getEdge(route[i + 1])
        node_obj = edge.getToNode()
        node = node_obj.getID()
        lane = _car_lane(net, edge_id)
        x, y = lane.getShape()[-1]
        conns = [c for c in edge.getConnections(nxt) if c.getFromLane().allows("passenger")]
        state = conns[0].getState() if conns else ""
        tls = conns[0].getTLSID() if conns else ""
        path, via = _junction_path(net, conns[0]) if conns else ([], 0.0)
        junction = _junction_of(node_obj, conns)
        start = edge.getFromNode()
        before = "" if start.getType() in ASK_NOT_FROM else str(start.getID())

        def add(kind: str, name: str, crossing: str = "", tls_id: str = "",
                beyond: float = 0.0, pos: tuple[float, float] | None = None, *,
                _i: int = i, _e: str = edge_id, _n: str = node, _l: float = edge.getLength(),
                _p: tuple[float, float] = (x, y), _s: str = state, _path: Any = path,
                _via: float = via, _j: str = junction, _t: str = node_obj.getType(),
                _x: str = route[i + 1],
                _k: int = int(conns[0].getTLLinkIndex()) if conns else -1,
                _b: str = before) -> None:
            key = f"{kind}:{name}"
            # A junction the route passes again is another element (its own id).
            n = seen.get(key, 0)
            seen[key] = n + 1
            key = key if n == 0 else f"{key}#{n + 1}"
            out.append(Element(kind, key, element_id(key), _n, _e, _i, _l, pos or _p, _s,
                               tls_id, crossing, beyond, tuple(_path), _j,
                               reported_kind(kind, handled, fallbacks), _via, _t, _x,
                               _k if tls_id else -1, _b))

        for c in net.crossings_over(edge_id, node):
            rule = classify(table.crossings, _crossing_features(net, c, "entry"))
            if rule is not None and rule.kind != NONE:
                add(rule.kind, c, crossing=c)
        features = {"junction_type": node_obj.getType(), "link_state": state,
                    "signal": bool(tls), "car_foe": bool(conns) and _vehicle_foe(edge, conns[0]),
                    "roundabout_entry": node in net.roundabout_nodes
                    and edge_id not in net.roundabout_edges}
        if conns and _is_junction(node_obj):
            rule = classify(table.junctions, features)
            if rule is None or rule.kind == UNKNOWN:
                findings.append(Finding("world-junction-unclassified", node, {
                    "type": node_obj.getType(), "state": state}))
            elif rule.kind != NONE:
                add(rule.kind, node, tls_id=tls)
            elif features["car_foe"] and state not in ("M", "O"):
                findings.append(Finding("world-junction-no-element", node, {
                    "type": node_obj.getType(), "state": state}))
        for c in net.crossings_over(route[i + 1], node):
            rule = classify(table.crossings, _crossing_features(net, c, "exit"))
            if rule is None or rule.kind == NONE:
                continue
            beyond = _crossing_offset(net, path, c) if path else 0.0
            add(rule.kind, c, crossing=c, beyond=max(beyond, 0.01) if path else 0.0,
                pos=_point_at(path, beyond) if path else None)
    return out, findings


def _is_junction(node: Any) -> bool:
    """A node where roads meet (not a mere change of the road's lanes or a dead end)."""
    cars = [e for e in node.getIncoming() if e.allows("passenger") and e.getFunction() == ""]
    outs = [e for e in node.getOutgoing() if e.allows("passenger") and e.getFunction() == ""]
    return node.getType() != "dead_end" and bool(cars) and bool(outs) and (
        len(cars) > 1 or node.getType() in REGULATED)


def _junction_of(node: Any, conns: list[Any]) -> str:
    """The junction an element belongs to: the signal program controlling the ego's link
    (one program may control a cluster of stop lines), else the node."""
    tls = conns[0].getTLSID() if conns else ""
    return str(tls or node.getID())


def _crossing_features(net: Network, crossing: str, side: str) -> dict[str, Any]:
    return {"priority": net.crossing_priority.get(crossing, False),
            "signal": bool(net.crossing_signal.get(crossing)), "side": side}


def _point_at(path: list[tuple[float, float]], offset: float) -> tuple[float, float]:
    from sumolib.geomhelper import positionAtShapeOffset

    x, y = positionAtShapeOffset(path, offset)
    return float(x), float(y)


def conflicts_with(net: Network, e: Element) -> list[tuple[str, str, float, float]]:
    """The links at the element's junction that have priority over the ego's (SUMO's
    request and response of the junction, which at a signal say whom a green without
    priority, `g`, must let go first), with where the two paths cross: (the foe's lane,
    the road it goes to, metres along the ego's path, metres along the foe's)."""
    from sumolib.geomhelper import intersectsAtLengths2D

    edge = net.sumo.getEdge(e.edge)
    nxt = net.sumo.getEdge(e.exit_edge)
    mine = [c for c in edge.getConnections(nxt) if c.getFromLane().allows("passenger")]
    if not mine or not e.path:
        return []
    node = edge.getToNode()
    out = []
    for inc in node.getIncoming():
        if inc is edge or inc.getFunction() != "" or not inc.allows("passenger"):
            continue
        for conns in inc.getOutgoing().values():
            for c in conns:
                if not c.getFromLane().allows("passenger") or not _forbids(node, c, mine[0]):
                    continue
                path, _ = _junction_path(net, c)
                ego_at = intersectsAtLengths2D(list(e.path), path) if path else []
                foe_at = intersectsAtLengths2D(path, list(e.path)) if path else []
                if ego_at and foe_at:
                    out.append((c.getFromLane().getID(), c.getTo().getID(),
                                float(min(ego_at)), float(min(foe_at))))
    return out


def _junction_path(net: Network, conn: Any) -> tuple[list[tuple[float, float]], float]:
    """The ego's lane through the junction, and its length: the internal lanes of its
    connection, chained (SUMO splits them where the car may have to wait, e.g. before a
    crossing)."""
    shape: list[tuple[float, float]] = []
    length = 0.0
    lane_id = conn.getViaLaneID()
    for _ in range(8):
        if not lane_id:
            break
        lane = net.sumo.getLane(lane_id)
        shape += [(float(p[0]), float(p[1])) for p in lane.getShape()]
        length += float(lane.getLength())
        outs = [c for c in lane.getOutgoing() if c.getViaLaneID()]
        nxt = outs[0].getViaLaneID() if outs else ""
        lane_id = nxt if nxt.startswith(":") and nxt != lane_id else ""
    return shape, length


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
                if other.getFromLane().allows("passenger") and _forbids(node, other, conn):
                    return True
    return False


def _forbids(node: Any, other: Any, conn: Any) -> bool:
    """`other` has priority over `conn` at the node; where sumolib cannot say (1.28 loses
    the request of some links at junctions with crossings: KeyError), a foe is assumed."""
    try:
        return bool(node.forbids(other, conn))
    except (KeyError, IndexError):
        return True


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
    """The live map manager for one ego; `update` is called on every report cycle.
    `table`: the kinds table (default: the shipped one); `handled`: the kinds the nets'
    behaviours start for (None: report every kind as it is); `reach`: the least horizon."""

    def __init__(self, net: Network, route: list[str], table: KindTable | None = None,
                 handled: frozenset[str] | None = None, reach: float = HORIZON_MIN) -> None:
        self.net = net
        self.table = table
        self.handled = handled
        self.reach = reach
        self.limit = 0.0  # the last legal limit seen (m/s)
        self.told: set[int] = set()  # elements reported in next_element at least once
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
        self.elements, self.findings = route_survey(self.net, self.route, self.table,
                                                    self.handled)
        self.by_id = {e.id: e for e in self.elements}
        self.zone = zone_edges(self.net, self.route)
        self.passed: set[int] = set()

    # ---- where the ego is

    def is_passed(self, e: Element, route_index: int, road: str) -> bool:
        """The ego's front is past the junction's stop line (for an exit-side crossing:
        past the line of the junction it belongs to)."""
        return route_index > e.route_index or (route_index == e.route_index
                                                and road.startswith(":"))

    def line_passed(self, ts: Any, ego: str, e: Element, route_index: int, road: str) -> bool:
        """The ego's front is past the element's own line."""
        if not e.exit_side or route_index > e.route_index:
            return self.is_passed(e, route_index, road)
        return road.startswith(":") and self.distance_to(ts, ego, e) <= 0.0

    def distance_to(self, ts: Any, ego: str, e: Element) -> float:
        """Along the route from the ego's front to the element's line (negative once past;
        -1 once past the junction's line, for an element at it)."""
        road = str(ts.vehicle.getRoadID(ego))
        if e.exit_side and road.startswith(":"):
            # Inside the junction: to the start of the road after it, less the part of
            # the junction beyond the crossing.
            d = float(ts.vehicle.getDrivingDistance(ego, e.exit_edge, 0.0))
            return d - (e.via_length - e.beyond) if d > INVALID else -1.0
        if self.opposite(ts, ego):
            # SUMO has no driving distance from the opposite lane: from the same place on
            # the ego's own edge (opposite edges have the same length).
            edge = self.route[int(ts.vehicle.getRouteIndex(ego))]
            here = float(ts.lane.getLength(ts.vehicle.getLaneID(ego))
                         - ts.vehicle.getLanePosition(ego))
            d = float(ts.simulation.getDistanceRoad(edge, here, e.edge, e.length, True))
        else:
            d = float(ts.vehicle.getDrivingDistance(ego, e.edge, e.length))
        return d + e.beyond if d > INVALID else -1.0

    def opposite(self, ts: Any, ego: str) -> bool:
        return on_opposite(self.net, self.route, ts, ego)

    def upcoming(self, ts: Any, ego: str,
                 within: float | None = None) -> list[tuple[Element, float]]:
        """Elements whose line the ego has not passed, with their distances, nearest first
        (only those within `within` metres, if given)."""
        idx, road = int(ts.vehicle.getRouteIndex(ego)), str(ts.vehicle.getRoadID(ego))
        out = []
        for e in self.elements:
            if e.route_index < idx or e.id in self.passed:
                continue
            if not e.exit_side and self.is_passed(e, idx, road):
                continue
            d = self.distance_to(ts, ego, e)
            if e.exit_side and road.startswith(":") and d <= 0.0:
                continue
            if within is not None and d > within + 100.0:
                break  # in route order: the rest are farther still
            if within is None or d <= within:
                out.append((e, d))
        # Nearest first; at one line, the junction's own element before its crossings (the
        # more restrictive rule: a stop or a signal holds the car at the line).
        out.sort(key=lambda ed: (round(ed[1], 1), bool(ed[0].crossing)))
        return out

    def zone_remaining(self, ts: Any, ego: str) -> float:
        """Metres of overtaking zone ahead of the ego (0 outside a zone)."""
        road = str(ts.vehicle.getRoadID(ego))
        idx = int(ts.vehicle.getRouteIndex(ego))
        if not road or road.startswith(":") or not (0 <= idx < len(self.route)) \
                or not self.zone[idx]:
            return 0.0  # "" while SUMO teleports the ego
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
        """element_passed (each element whose line the front crossed since the last call),
        next_element for every element within the horizon (nearest first; the nearest one
        whatever its distance), the overtaking distance and the speed limit, as (topic,
        fields)."""
        out: list[tuple[str, dict[str, Any]]] = []
        stamp = stamp_of(t)
        idx, road = int(ts.vehicle.getRouteIndex(ego)), str(ts.vehicle.getRoadID(ego))
        for e in self.elements:
            if e.id not in self.passed and e.route_index <= idx \
                    and self.line_passed(ts, ego, e, idx, road):
                self.passed.add(e.id)
                out.append((ELEMENT_PASSED, e.fields(0.0, stamp)))
        limit = self.speed_limit(ts, ego)
        reach = horizon(limit, self.reach)
        ahead = self.upcoming(ts, ego, None if not self.elements else reach)
        if not ahead:
            # Nothing within the horizon: the nearest element all the same, at whatever
            # distance (as the map has always said what comes next).
            ahead = self.upcoming(ts, ego)[:1]
        for e, d in ahead:
            self.told.add(e.id)
            out.append((NEXT_ELEMENT, e.fields(max(d, 0.0), stamp)))
        out.append((OVERTAKING_ZONE,
                    {"data": self.zone_remaining(ts, ego)}))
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
