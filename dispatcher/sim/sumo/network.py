"""A SUMO network as the bridge reads it: sumolib's net plus what sumolib 1.28 leaves out
(which edges a pedestrian crossing crosses, whether pedestrians have priority on it and the
signal links controlling it), roundabout membership, and car routes."""

from __future__ import annotations

import functools
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rulecore.errors import InputError
from rulecore.messages import make

CAR = "passenger"


class NetworkError(InputError):
    """A network file sumolib cannot read (the text names the file)."""


@dataclass(frozen=True)
class Network:
    path: Path
    sumo: Any  # sumolib.net.Net (untyped library)
    crossings: dict[str, tuple[str, ...]]  # crossing edge id -> the road edges it crosses
    crossing_node: dict[str, str]  # crossing edge id -> its junction
    roundabout_nodes: frozenset[str]
    roundabout_edges: frozenset[str]
    # edge id -> the edge in the opposite direction beside it, where the network says its
    # leftmost car lane has that neighbour (netconvert --opposites.guess, or <neigh> in the
    # edge sources): where a car may pass on the opposite lane.
    opposite: dict[str, str] = field(default_factory=dict)
    # crossing edge id -> pedestrians have priority on it (SUMO: its links are major, `M`;
    # netconvert sets it at signals and where a crossing says priority="true")
    crossing_priority: dict[str, bool] = field(default_factory=dict)
    # crossing edge id -> the signal links controlling it, (tls id, link index) per side
    crossing_signal: dict[str, tuple[tuple[str, int], ...]] = field(default_factory=dict)
    # crossing edge id -> the walking areas leading onto it (where people wait at the curb)
    crossing_approaches: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def route(self, start: str, dest: str) -> list[str]:
        """The fastest car route as edge ids (empty: unreachable)."""
        try:
            path, _cost = self.sumo.getFastestPath(self.sumo.getEdge(start),
                                                   self.sumo.getEdge(dest), vClass=CAR)
        except KeyError:
            return []
        return [e.getID() for e in path] if path else []

    def crossings_over(self, edge: str, node: str) -> list[str]:
        return sorted(c for c, crossed in self.crossings.items()
                      if edge in crossed and self.crossing_node[c] == node)

    def opposite_lane(self, edge: str) -> str:
        """The lane of the opposite edge beside `edge`'s leftmost car lane ("" for none)."""
        other = self.opposite.get(edge)
        return f"{other}_{self.car_lanes(other)[-1]}" if other and self.car_lanes(other) else ""

    def car_lanes(self, edge: str) -> list[int]:
        """Indices of the lanes of `edge` a car may use, right to left."""
        return [lane.getIndex() for lane in self.sumo.getEdge(edge).getLanes()
                if lane.allows(CAR)]


@functools.lru_cache(maxsize=16)
def read_network(path: Path) -> Network:
    """Read once per process (sumolib parsing is the slow part of starting a run)."""
    import sumolib
    from lxml import etree

    try:
        with warnings.catch_warnings():
            # Without the optional rtree module sumolib searches by brute force (warns).
            warnings.simplefilter("ignore", UserWarning)
            net = sumolib.net.readNet(str(path), withInternal=True,
                                      withPedestrianConnections=True)
    except Exception as exc:  # noqa: BLE001 - sumolib raises anything from SAX/ValueError
        raise NetworkError(f"{path}: " + make("world-network-rejected", reason=str(exc),
                                              hint="build it with SUMO's netconvert").message) from None
    crossings: dict[str, tuple[str, ...]] = {}
    nodes: dict[str, str] = {}
    links: dict[str, list[tuple[str, str, int]]] = {}  # crossing -> (state, tls, index)
    approaches: dict[str, list[str]] = {}  # crossing -> the walking areas onto it
    # sumolib reads crossingEdges but does not link them (1.28), nor a crossing's links
    # from the walking areas: read the attributes here.
    for _, el in etree.iterparse(str(path), events=("end",), tag=("edge", "connection"),
                                 resolve_entities=False, no_network=True):
        if el.tag == "edge" and el.get("function") == "crossing":
            edge_id = el.get("id", "")
            crossings[edge_id] = tuple((el.get("crossingEdges") or "").split())
            nodes[edge_id] = edge_id[1:edge_id.rfind("_")]
        elif el.tag == "connection" and "_c" in el.get("to", "") \
                and el.get("from", "").startswith(":"):
            links.setdefault(el.get("to", ""), []).append(
                (el.get("state", ""), el.get("tl", ""), int(el.get("linkIndex", "-1"))))
            approaches.setdefault(el.get("to", ""), []).append(el.get("from", ""))
        elif el.tag == "connection" and "_c" in el.get("from", "") \
                and el.get("to", "").startswith(":"):
            # People walk a crossing both ways: the walking area at its other end too.
            approaches.setdefault(el.get("from", ""), []).append(el.get("to", ""))
        el.clear()
    priority = {c: any(st == "M" or tl for st, tl, _ in links.get(c, [])) for c in crossings}
    signals = {c: tuple((tl, i) for _, tl, i in links.get(c, []) if tl and i >= 0)
               for c in crossings}
    r_nodes: set[str] = set()
    r_edges: set[str] = set()
    for r in net.getRoundabouts():
        r_nodes |= set(r.getNodes())
        r_edges |= set(r.getEdges())
    opposite: dict[str, str] = {}
    for edge in net.getEdges():
        lanes = [ln for ln in edge.getLanes() if ln.allows(CAR)]
        neigh = lanes[-1].getNeigh() if lanes else None
        if neigh:  # sumolib 1.28 keeps the neighbour's lane id
            lane = net.getLane(neigh) if isinstance(neigh, str) else neigh
            opposite[edge.getID()] = lane.getEdge().getID()
    return Network(path, net, crossings, nodes, frozenset(r_nodes), frozenset(r_edges),
                   opposite, priority, signals,
                   {c: tuple(sorted(set(approaches.get(c, [])))) for c in crossings})
