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
    traffic: tl.rou.xml               # optional: SUMO's own vehicles, flows and persons
    ego: {from: w_in, to: e_out, depart_pos: 5.0}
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

from rulecore.diagnostics import Span
from rulecore.errors import DiagnosticError
from rulecore.messages import hint_for, known, make

MAX_WORLD_BYTES = 256 * 1024
SOURCE_KEYS = ("nodes", "edges", "connections", "types")
_NETCONVERT_FLAG = {"nodes": "-n", "edges": "-e", "connections": "-x", "types": "-t"}
_OPTION = re.compile(r"^[a-z][a-z0-9.-]*$")
TOP_KEYS = {"name", "situation", "network", "traffic", "ego", "start", "until", "description"}
EGO_KEYS = {"from", "to", "depart_pos"}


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
    traffic = _file(file, base, top["traffic"], "traffic") if "traffic" in top else None
    ego = _mapping(file, top["ego"], "ego")
    _unknown(file, ego, EGO_KEYS, "ego")
    for need in ("from", "to"):
        if need not in ego:
            raise _fail("world-invalid", _span(file, top["ego"]), reason=f"ego has no {need!r}",
                        hint="ego: {from: START_EDGE, to: DESTINATION_EDGE}")
    spans.update({f"ego.{k}": _span(file, v) for k, v in ego.items()})
    world = World(
        name=_text(file, top["name"], "name") if "name" in top else base.name,
        situation=_text(file, top["situation"], "situation") if "situation" in top
        else base.name,
        path=path, network=network, traffic=traffic,
        ego_from=_text(file, ego["from"], "ego.from"), ego_to=_text(file, ego["to"], "ego.to"),
        depart_pos=_number(file, ego["depart_pos"], "ego.depart_pos")
        if "depart_pos" in ego else 0.0,
        start=_number(file, top["start"], "start") if "start" in top else 1.0,
        until=_number(file, top["until"], "until", low=1.0) if "until" in top else 300.0,
        spans=spans)
    check_route(world)
    if traffic is not None:
        _check_xml(traffic, "world-traffic-rejected")
    return world


def _network(file: str, base: Path, world_file: Path, node: yaml.Node) -> Path:
    if isinstance(node, yaml.ScalarNode):
        built = _file(file, base, node, "network")
        _check_xml(built, "world-network-rejected")
        return built
    spec = _mapping(file, node, "network")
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
        for k, v in _mapping(file, spec["options"], "network.options").items():
            if not _OPTION.match(k) or k in ("output-file", "o", "configuration-file", "c"):
                raise _fail("world-invalid", _span(file, v),
                            reason=f"{k!r} is not a netconvert option this file may set")
            value = _scalar(file, v, f"network.options.{k}")
            options[k] = str(value).lower() if isinstance(value, bool) else str(value)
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
