"""The route picker of a world (`ego: {pick: ...}`): among car routes between sampled pairs
of edges, the one through the most element kinds, then the most elements, then the longest
within bounds; deterministic for a network, cached beside it."""

from __future__ import annotations

import json
import os
import random
import tempfile
from pathlib import Path

from dispatcher.sim.sumo.generate import digest
from dispatcher.sim.sumo.kinds import KindTable
from dispatcher.sim.sumo.mapmanager import route_elements
from dispatcher.sim.sumo.network import CAR, read_network

MIN_EDGE = 30.0  # m: the start and destination edges are at least this long


def pick_route(network: Path, world_file: Path, candidates: float = 400,
               min_length: float = 800.0, max_length: float = 5000.0,
               table: KindTable | None = None) -> tuple[str, str] | None:
    """(from, to) edge ids of the picked route, or None when no pair is connected."""
    stat = network.stat()
    key = digest(str(network.resolve()), str(stat.st_size), str(stat.st_mtime_ns),
                 f"{candidates:g}", f"{min_length:g}", f"{max_length:g}", table.signature() if table else "")
    cache = world_file.parent / ".build" / f"{world_file.stem}-pick-{key}.json"
    if cache.is_file():
        pair = json.loads(cache.read_text(encoding="utf-8"))
        return str(pair[0]), str(pair[1])
    found = _search(network, int(candidates), min_length, max_length, table)
    if found is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache.parent, suffix=".json.tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(list(found), fh)
        os.replace(tmp, cache)
    return found


def _search(network: Path, candidates: int, min_length: float, max_length: float,
            table: KindTable | None) -> tuple[str, str] | None:
    net = read_network(network)
    edges = sorted(e.getID() for e in net.sumo.getEdges()
                   if e.allows(CAR) and e.getFunction() == "" and e.getLength() >= MIN_EDGE)
    if len(edges) < 2:
        return None
    rng = random.Random(len(edges))  # the same sample for the same network
    best: tuple[tuple[int, int, float], tuple[str, str]] | None = None
    for _ in range(max(candidates, 1)):
        a, b = rng.sample(edges, 2)
        route = net.route(a, b)
        if len(route) < 2:
            continue
        length = sum(net.sumo.getEdge(e).getLength() for e in route)
        if length > max_length:
            continue
        elements = route_elements(net, route, table)
        score = (len({e.kind for e in elements}) if length >= min_length else 0,
                 len(elements), length)
        if best is None or score > best[0]:
            best = (score, (a, b))
    return best[1] if best else None
