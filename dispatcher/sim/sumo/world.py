"""World files: a SUMO network (built from plain-XML sources with netconvert, or given built),
its traffic, the ego's start and destination and the user's start button; read with sumolib.

A world file (YAML)::

    name: traffic light
    situation: traffic_light          # the report's row (default: the file's folder name)
    network:                          # plain-XML sources, built with SUMO's netconvert ...
      nodes: tl.nod.xml
      edges: tl.edg.xml
      connections: tl.con.xml         # optional
      options: {crossings.guess: true}   # netconvert options (name: value)
    # network: city.net.xml           # ... or a network SUMO already built (OSM imports)
    # network: {generate: {grid: true, grid.number: 5, tls.guess: true}}  # ... or netgenerate's
    traffic: tl.rou.xml               # optional: SUMO's own vehicles, flows and persons
    # traffic: {random: {cars: {period: 2}, pedestrians: {period: 4}}}  # randomTrips.py,
    #                                 # its --seed the run's seed (the traffic varies per seed)
    ego: {from: w_in, to: e_out, depart_pos: 5.0}
    # ego: {pick: {candidates: 400, min_length: 1000}}  # a long route through the most kinds
    # kinds: {junctions: [...], crossings: [...]}      # rules before kinds.yaml's
    # horizon: 200                    # m: every element this near is reported (default 150)
    start: 1.0                        # s: the user gives the destination and presses start
    until: 120                        # s of simulated time at most

Mistakes are reported as one `Diagnostic` with the file, line and column (`WorldError`); a built
network is cached beside the world under `.build/`, named by the hash of its sources, and
written through a temporary file so nothing half-written is ever used.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dispatcher.sim.sumo.kinds import KindTable, KindTableError, default_table, parse_table
from rulecore.diagnostics import Span
from rulecore.errors import DiagnosticError
from rulecore.messages import hint_for, known, make

MAX_WORLD_BYTES = 256 * 1024
SOURCE_KEYS = ("nodes", "edges", "connections", "types")
_NETCONVERT_FLAG = {"nodes": "-n", "edges": "-e", "connections": "-x", "types": "-t"}
_OPTION = re.compile(r"^[a-z][a-z0-9.-]*$")
TOP_KEYS = {"name", "situation", "network", "traffic", "ego", "start", "until", "description",
            "kinds", "horizon"}
EGO_KEYS = {"from", "to", "depart_pos", "pick"}
PICK_KEYS = {"candidates", "min_length", "max_length"}
TRAFFIC_KEYS = {"cars", "pedestrians"}


class WorldError(DiagnosticError):
    """A world that cannot be driven; `diagnostic` names the file and line."""


@dataclass(frozen=True)
class World:
    name: str
    situation: str
    path: Path  # the world file
    network: Path  # the built .net.xml
    traffic: Path | None
    ego_from: str
    ego_to: str
    depart_pos: float
    start: float
    until: float
    spans: dict[str, Span] = field(default_factory=dict, compare=False, repr=False)
    # the kinds table: the world's own rules (`kinds:`) before the shipped default
    kinds: KindTable = field(default_factory=default_table, compare=False, repr=False)
    # m: the least distance ahead within which the map reports every element (None: the
    # map manager's default)
    horizon: float | None = None
    # random traffic (randomTrips.py options per kind), made per traffic seed
    random_traffic: dict[str, dict[str, str]] = field(default_factory=dict, compare=False)

    def traffic_files(self, seed: int) -> list[Path]:
        """The route files SUMO loads for a run with this seed: the world's own, and the
        random trips of this traffic seed (built on first use, cached)."""
        from dispatcher.sim.sumo.generate import GenerateError, random_traffic

        files = [self.traffic] if self.traffic is not None else []
        if self.random_traffic:
            try:
                files += random_traffic(self.path, self.network, self.random_traffic, seed,
                                        self.until)
            except GenerateError as exc:
                raise _fail("world-traffic-rejected", self.spans.get("traffic"),
                            reason=f"randomTrips.py: {exc}",
                            hint="check the traffic options against randomTrips.py --help"
                            ) from None
        return files


# --------------------------------------------------------------------------- YAML with places


def _span(file: str, node: yaml.Node) -> Span:
    m = node.start_mark
    length = max(1, node.end_mark.column - m.column) if node.end_mark.line == m.line else 1
    return Span.point(file, m.line + 1, m.column + 1, length)


def _fail(code: str, span: Span | None, **values: Any) -> WorldError:
    values.setdefault("hint", "")
    return WorldError(make(known(code), span, **values))


def _mapping(file: str, node: yaml.Node, what: str) -> dict[str, yaml.Node]:
    if not isinstance(node, yaml.MappingNode):
        raise _fail("world-invalid", _span(file, node), reason=f"{what} must be a mapping")
    out: dict[str, yaml.Node] = {}
    for k, v in node.value:
        if not isinstance(k, yaml.ScalarNode):
            raise _fail("world-invalid", _span(file, k), reason=f"{what}: keys must be names")
        out[str(k.value)] = v
    return out


def _scalar(file: str, node: yaml.Node, what: str) -> Any:
    if not isinstance(node, yaml.ScalarNode):
        raise _fail("world-invalid", _span(file, node), reason=f"{what} must be a single value")
    return yaml.safe_load(yaml.serialize(node))


def _text(file: str, node: yaml.Node, what: str) -> str:
    value = _scalar(file, node, what)
    if not isinstance(value, str) or not value.strip():
        raise _fail("world-invalid", _span(file, node), reason=f"{what} must be a name")
    return value


def _edge(file: str, node: yaml.Node, what: str) -> str:
    """An edge id. OpenStreetMap imports and netgenerate number their edges (-1386): YAML
    reads a bare number as one, which is taken as the id it spells; a float or anything
    else that is no name is refused with the hint to quote it."""
    value = _scalar(file, node, what)
    if isinstance(value, int) and not isinstance(value, bool):
        return str(node.value)
    if not isinstance(value, str) or not value.strip():
        raise _fail("world-invalid", _span(file, node), reason=f"{what} must be an edge id",
                    hint=f"quote the id as the network spells it: {what.split('.')[-1]}: "
                         f"\"{node.value}\"" if isinstance(node, yaml.ScalarNode) else "")
    return value


def _kinds(file: str, node: yaml.Node) -> KindTable:
    """A world's `kinds:` rules (the format of dispatcher/sim/sumo/kinds.yaml), before the
    shipped default table."""
    data = yaml.safe_load(yaml.serialize(node))
    try:
        own = parse_table(data, file)
    except KindTableError as exc:
        span = _span(file, node)
        if exc.where and isinstance(node, yaml.MappingNode):
            section, index = exc.where
            for k, v in node.value:
                if k.value == section and isinstance(v, yaml.SequenceNode) \
                        and index < len(v.value):
                    span = _span(file, v.value[index])
        raise _fail("world-invalid", span, reason=f"kinds: {exc}",
                    hint="see dispatcher/sim/sumo/kinds.yaml for the format") from None
    return own.before(default_table())


def _number(file: str, node: yaml.Node, what: str, low: float = 0.0) -> float:
    value = _scalar(file, node, what)
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < low:
        raise _fail("world-invalid", _span(file, node),
                    reason=f"{what} must be a finite number of at least {low:g}")
    return float(value)


def _unknown(file: str, keys: dict[str, yaml.Node], known: set[str], what: str) -> None:
    for k, node in keys.items():
        if k not in known:
            raise _fail("world-invalid", _span(file, node),
                        reason=f"unknown key {k!r} in {what}", hint=hint_for(k, known, "keys"))


def _file(file: str, base: Path, node: yaml.Node, what: str) -> Path:
    name = _text(file, node, what)
    path = (base / name).resolve()
    if not path.is_file():
        raise _fail("world-invalid", _span(file, node), reason=f"{what}: no file {name!r} "
                    f"beside the world file")
    return path


# --------------------------------------------------------------------------- building


def sumo_binary(name: str) -> str:
    """The path of a SUMO program (from the `eclipse-sumo` wheel of the `sim` extra)."""
    import sumolib

    path = sumolib.checkBinary(name)
    if not os.path.isfile(path):
        raise WorldError(make("world-invalid", reason=f"SUMO's {name} is not installed",
                              hint="install the simulation extra: pip install -e '.[sim]'"))
    return str(path)


def _netconvert_error(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("Error:")]
    return (lines[0][len("Error:"):].strip() if lines else text.strip().splitlines()[-1]
            if text.strip() else "netconvert failed")


def build_network(world_file: Path, sources: dict[str, Path], options: dict[str, str],
                  span: Span | None = None) -> Path:
    """The network built from plain-XML `sources` by netconvert, cached under `.build/`."""
    digest = hashlib.sha256()
    for key in SOURCE_KEYS:
        if key in sources:
            digest.update(key.encode() + b"\0" + sources[key].read_bytes() + b"\0")
    for k in sorted(options):
        digest.update(f"--{k}={options[k]}\0".encode())
    digest.update(sumo_binary("netconvert").encode())
    out_dir = world_file.parent / ".build"
    out = out_dir / f"{world_file.stem}-{digest.hexdigest()[:16]}.net.xml"
    if out.is_file():
        return out
    out_dir.mkdir(exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out_dir, suffix=".net.xml.tmp")
    os.close(fd)
    cmd = [sumo_binary("netconvert"), "--no-warnings", "true", "--output-file", tmp]
    for key in SOURCE_KEYS:
        if key in sources:
            cmd += [_NETCONVERT_FLAG[key], str(sources[key])]
    for k in sorted(options):
        cmd += [f"--{k}", options[k]]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        if proc.returncode != 0:
            raise _fail("world-network-rejected", span,
                        reason=_netconvert_error(proc.stderr + proc.stdout),
                        hint="netconvert names the source file and element")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


# --------------------------------------------------------------------------- loading


def load_world(path: Path | str) -> World:
    """Read, check and build a world (see the module docstring); raises `WorldError`.
    A world's folder stands for the `world.yaml` in it (`rulelang drive NETS worlds/town`)."""
    path = Path(path)
    if path.is_dir():
        path = path / "world.yaml"
    file = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise _fail("world-invalid", Span.point(file, 1, 1),
                    reason=f"cannot read {file!r}: {exc.strerror}") from None
    if len(raw) > MAX_WORLD_BYTES:
        raise _fail("world-invalid", Span.point(file, 1, 1),
                    reason=f"the world file is larger than {MAX_WORLD_BYTES} bytes")
    try:
        root = yaml.compose(raw.decode("utf-8"), Loader=yaml.SafeLoader)
    except UnicodeDecodeError:
        raise _fail("world-invalid", Span.point(file, 1, 1),
                    reason="the world file is not UTF-8 text") from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        span = Span.point(file, mark.line + 1, mark.column + 1) if mark else None
        raise _fail("world-invalid", span, reason=f"not valid YAML: {exc.problem}") from None
    if root is None:
        raise _fail("world-invalid", Span.point(file, 1, 1), reason="the world file is empty")
    top = _mapping(file, root, "the world")
    _unknown(file, top, TOP_KEYS, "the world")
    base = path.parent
    spans = {k: _span(file, v) for k, v in top.items()}
    for need in ("network", "ego"):
        if need not in top:
            raise _fail("world-invalid", Span.point(file, 1, 1),
                        reason=f"the world has no {need!r}")
    network = _network(file, base, path, top["network"])
    kinds = _kinds(file, top["kinds"]) if "kinds" in top else default_table()
    traffic, random_traffic = _traffic(file, base, top["traffic"]) if "traffic" in top \
        else (None, {})
    ego = _mapping(file, top["ego"], "ego")
    _unknown(file, ego, EGO_KEYS, "ego")
    if "pick" in ego:
        if "from" in ego or "to" in ego:
            raise _fail("world-invalid", _span(file, ego["pick"]),
                        reason="ego: pick chooses from and to; give either")
        ego_from, ego_to = _pick(file, path, network, ego["pick"], kinds)
    else:
        for need in ("from", "to"):
            if need not in ego:
                raise _fail("world-invalid", _span(file, top["ego"]),
                            reason=f"ego has no {need!r}",
                            hint="ego: {from: START_EDGE, to: DESTINATION_EDGE}, or "
                                 "ego: {pick: {}} for a long route through the most kinds")
        ego_from, ego_to = (_edge(file, ego["from"], "ego.from"),
                            _edge(file, ego["to"], "ego.to"))
    spans.update({f"ego.{k}": _span(file, v) for k, v in ego.items()})
    world = World(
        name=_text(file, top["name"], "name") if "name" in top else base.name,
        situation=_text(file, top["situation"], "situation") if "situation" in top
        else base.name,
        path=path, network=network, traffic=traffic,
        ego_from=ego_from, ego_to=ego_to,
        depart_pos=_number(file, ego["depart_pos"], "ego.depart_pos")
        if "depart_pos" in ego else 0.0,
        start=_number(file, top["start"], "start") if "start" in top else 1.0,
        until=_number(file, top["until"], "until", low=1.0) if "until" in top else 300.0,
        spans=spans,
        kinds=kinds,
        horizon=_number(file, top["horizon"], "horizon", low=1.0) if "horizon" in top else None,
        random_traffic=random_traffic)
    check_route(world)
    if traffic is not None:
        _check_xml(traffic, "world-traffic-rejected")
    return world


def _options(file: str, node: yaml.Node, what: str,
             forbidden: frozenset[str] | set[str] = frozenset()) -> dict[str, str]:
    """SUMO tool options (name: value) as command-line values."""
    options: dict[str, str] = {}
    for k, v in _mapping(file, node, what).items():
        if not _OPTION.match(k) or k in forbidden:
            raise _fail("world-invalid", _span(file, v),
                        reason=f"{k!r} is not an option this file may set")
        value = _scalar(file, v, f"{what}.{k}")
        options[k] = str(value).lower() if isinstance(value, bool) else str(value)
    return options


def _traffic(file: str, base: Path,
             node: yaml.Node) -> tuple[Path | None, dict[str, dict[str, str]]]:
    """A route file, or `random: {cars: {...}, pedestrians: {...}}` (randomTrips.py options)."""
    if isinstance(node, yaml.ScalarNode):
        return _file(file, base, node, "traffic"), {}
    spec = _mapping(file, node, "traffic")
    _unknown(file, spec, {"random", "routes"}, "traffic")
    routes = _file(file, base, spec["routes"], "traffic.routes") if "routes" in spec else None
    random: dict[str, dict[str, str]] = {}
    if "random" in spec:
        kinds = _mapping(file, spec["random"], "traffic.random")
        _unknown(file, kinds, TRAFFIC_KEYS, "traffic.random")
        from dispatcher.sim.sumo.generate import TRIPS_FORBIDDEN

        for k, v in kinds.items():
            random[k] = _options(file, v, f"traffic.random.{k}", TRIPS_FORBIDDEN)
    return routes, random


def _pick(file: str, world_file: Path, network: Path, node: yaml.Node,
          table: KindTable) -> tuple[str, str]:
    """ego: pick — the start and destination of a long route through the most element
    kinds (dispatcher/sim/sumo/picker.py), cached beside the network."""
    spec = _mapping(file, node, "ego.pick")
    _unknown(file, spec, PICK_KEYS, "ego.pick")
    opts = {k: _number(file, v, f"ego.pick.{k}") for k, v in spec.items()}
    # The picker reads the route's elements (a later stage than world files): imported here.
    from dispatcher.sim.sumo.picker import pick_route

    found = pick_route(network, world_file, opts.get("candidates", 400),
                       opts.get("min_length", 800.0), opts.get("max_length", 5000.0), table)
    if found is None:
        raise _fail("world-unreachable", _span(file, node), to="(any)", frm="(any)",
                    hint="the network has no car route between two of its edges")
    return found


def _network(file: str, base: Path, world_file: Path, node: yaml.Node) -> Path:
    if isinstance(node, yaml.ScalarNode):
        built = _file(file, base, node, "network")
        _check_xml(built, "world-network-rejected")
        return built
    spec = _mapping(file, node, "network")
    if "generate" in spec:
        _unknown(file, spec, {"generate"}, "network")
        from dispatcher.sim.sumo.generate import FORBIDDEN, GenerateError, generate_network

        generate = _options(file, spec["generate"], "network.generate", FORBIDDEN)
        try:
            return generate_network(world_file, generate, sumo_binary("netgenerate"))
        except GenerateError as exc:
            raise _fail("world-network-rejected", _span(file, spec["generate"]),
                        reason=f"netgenerate: {exc}",
                        hint="check the options against netgenerate --help") from None
    _unknown(file, spec, set(SOURCE_KEYS) | {"options"}, "network")
    for need in ("nodes", "edges"):
        if need not in spec:
            raise _fail("world-invalid", _span(file, node),
                        reason=f"network sources need {need!r}",
                        hint="or name a built network: network: city.net.xml")
    sources = {k: _file(file, base, spec[k], f"network.{k}") for k in SOURCE_KEYS if k in spec}
    for src in sources.values():
        _check_xml(src, "world-network-rejected")
    options: dict[str, str] = {}
    if "options" in spec:
        options = _options(file, spec["options"], "network.options",
                           {"output-file", "o", "configuration-file", "c"})
    return build_network(world_file, sources, options, _span(file, node))


def _check_xml(path: Path, code: str) -> None:
    """Well-formed XML, or the file's line and column (SUMO's own messages have none)."""
    from lxml import etree

    try:
        for _ in etree.iterparse(str(path), events=("end",), resolve_entities=False,
                                 no_network=True, huge_tree=False):
            pass
    except etree.XMLSyntaxError as exc:
        line, col = exc.position if exc.position else (1, 1)
        raise _fail(code, Span.point(str(path), line, max(col, 1)),
                    reason=exc.msg or "not well-formed XML") from None


def check_route(world: World) -> None:
    """The ego's edges exist, take cars, and the destination is reachable."""
    from dispatcher.sim.sumo.network import read_network

    net = read_network(world.network)
    ids = {e.getID() for e in net.sumo.getEdges()}
    for key, edge in (("ego.from", world.ego_from), ("ego.to", world.ego_to)):
        if edge not in ids:
            raise _fail("world-invalid", world.spans.get(key),
                        reason=f"{key}: the network has no edge {edge!r}",
                        hint=hint_for(edge, sorted(ids), "edges"))
        if not net.sumo.getEdge(edge).allows("passenger"):
            raise _fail("world-invalid", world.spans.get(key),
                        reason=f"{key}: edge {edge!r} does not allow cars")
    if not net.route(world.ego_from, world.ego_to):
        raise _fail("world-unreachable", world.spans.get("ego.to"), to=world.ego_to,
                    frm=world.ego_from, hint="no sequence of edges connects them for a car")
