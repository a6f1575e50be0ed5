"""The layout of a net: its Graphviz graph (DOT text) and where the engine puts its nodes.

One layout concept for everything that shows a net: `rulelang diagram`, the review site and
the monitor draw `net_dot` laid out by the engine, and the compiler writes the node positions
the same engine gives that same graph into the PNML (`<graphics>`, `positions`), so a PNML
editor opens a net laid out as its diagram. It sits in the compiler because the compiler needs
it and the tools (a later stage) may use the compiler, not the other way round.

Places are circles (a dot for the initial marking, a double circle for END), transitions are
black bars labelled with their event, guard and actions, timers with their duration, place
entry actions are compact annotations beside the place, and sub-net runs link to the called
net's diagram. `hierarchy_dot` draws which net starts which.

Layout engine: the pip package `graphviz-pure` (a `dot` drop-in, installed into the venv by
the project's set-up; see docs/diagrams.md for why), else a `dot` on PATH. A net of more than
`ENGINE_MAX_NODES` places and transitions (a selector of hundreds of behaviours) is laid out
by `layered_boxes` instead, in time linear in its size: dot's crossing minimisation is not
(the selector of 700 behaviours with a transition per preemption pair hit the 120 s timeout
at 1.13 GB), and the `<graphics>` are only a convenience for PNML editors.
"""

from __future__ import annotations

import html
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from rulecore.errors import RulelangError
from rulecore.exprtext import action_text, seconds_text, trigger_text
from rulecore.netmodel import (
    Action,
    Net,
    Place,
    RunNet,
    SourceRef,
    StartTimer,
    TimeoutTrigger,
    Transition,
)
from rulecore.pnml import Box

Linker = Callable[[str], str]
SourceLinker = Callable[[SourceRef], str]

FONT = "Helvetica"
RENDER_TIMEOUT_S = 120.0
WRAP = 64  # characters of one annotation line
MAX_ACTION_LINES = 2
WIDE = 5  # a place with more outgoing transitions than this is laid out left to right
# Graphviz's own default for the DOT language's XML-ish labels is not needed: every text
# reaches DOT through `_q` (quoted strings) or `_h` (HTML-like labels), both escaped.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")
# The transition bar (in points): long side across the flow, short side along it.
BAR_LONG, BAR_SHORT = 40.0, 6.0
POINTS_PER_INCH = 72.0
# Above this many places + transitions a net is laid out by `layered_boxes` (graphviz-pure
# takes ~3 s for a star of 3,000 nodes, and more as crossings grow).
ENGINE_MAX_NODES = 1_000
LAYER_GAP, NODE_GAP, PLACE_SIZE = 90.0, 60.0, 36.0  # points
ROW_NODES = 40  # a layer wider than this wraps onto several rows


class DiagramError(RulelangError):
    """The layout engine is missing or failed; the message says what to do."""


# =========================================================================== DOT text


def _clean(text: str) -> str:
    return _CONTROL.sub("?", text.replace("\r", " ").replace("\n", " ").replace("\t", " "))


def _q(text: str) -> str:
    """A DOT quoted string (escString): backslashes and quotes escaped."""
    return '"' + _clean(text).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _h(text: str) -> str:
    """Text for an HTML-like label."""
    return html.escape(_clean(text), quote=True)


def _attrs(**attrs: str) -> str:
    return "[" + ", ".join(f"{k}={_q(v)}" for k, v in attrs.items()) + "]"


def _html_attr(name: str, value: str) -> str:
    return f"{name}=<{value}>"


def _wrapped(text: str, first: bool) -> tuple[list[str], bool]:
    """A line wrapped at word boundaries. The trigger line (`first`) is never cut: its guard
    is what a reviewer reads; action lines (long selector error texts) keep MAX_ACTION_LINES
    and say so with an ellipsis (the full text is in the tooltip and the review tables)."""
    parts = textwrap.wrap(text, WRAP, break_long_words=False, break_on_hyphens=False) or [""]
    if first or len(parts) <= MAX_ACTION_LINES:
        return parts, False
    return parts[: MAX_ACTION_LINES - 1] + [parts[MAX_ACTION_LINES - 1] + " \u2026"], True


def _lines_table(lines: Sequence[tuple[str, str | None, str]], size: int,
                 first_is_trigger: bool = False) -> str:
    """A left-aligned table of lines: (text, link or None, colour)."""
    rows = []
    for i, (text, link, colour) in enumerate(lines):
        parts, cut = _wrapped(text, first_is_trigger and i == 0)
        attrs = 'align="left"'
        if link is not None:
            attrs += f' href="{_h(link)}" title="open {_h(link)}"'
        elif cut:
            attrs += f' title="{_h(text)}"'
        for part in parts:
            body = f'<font color="{colour}" point-size="{size}">{_h(part)}</font>'
            if link is not None:
                body = f"<u>{body}</u>"
            rows.append(f"<tr><td {attrs}>{body}</td></tr>")
    return (f'<table border="0" cellborder="0" cellspacing="0" cellpadding="1">'
            f'{"".join(rows)}</table>')


def timer_durations(net: Net) -> dict[str, list[str]]:
    """Timer name -> the durations it is started with (usually one), as text."""
    out: dict[str, list[str]] = {}
    actions: list[Action] = [a for p in net.places for a in p.entry]
    actions += [a for t in net.transitions for a in t.actions]
    for a in actions:
        if isinstance(a, StartTimer):
            text = seconds_text(a.seconds)
            if text not in out.setdefault(a.timer, []):
                out[a.timer].append(text)
    return out


def transition_label_lines(t: Transition, timers: dict[str, list[str]]) -> list[str]:
    """The trigger (with the timer's duration), then `/ action` lines."""
    head = trigger_text(t.trigger)
    if isinstance(t.trigger, TimeoutTrigger) and timers.get(t.trigger.timer):
        head += f" ({' | '.join(timers[t.trigger.timer])})"
    if t.priority:
        head += f", priority {t.priority}"
    return [head] + [f"/ {action_text(a)}" for a in t.actions]


def _action_lines(actions: Iterable[Action], known: set[str], link: Linker,
                  colour: str) -> list[tuple[str, str | None, str]]:
    lines: list[tuple[str, str | None, str]] = []
    for a in actions:
        target = link(a.net) if isinstance(a, RunNet) and a.net in known else None
        lines.append((action_text(a), target, colour))
    return lines


def _source_url(src: SourceRef | None, source_link: SourceLinker | None) -> dict[str, str]:
    if src is None or source_link is None:
        return {}
    return {"URL": source_link(src)}


def _place_node(p: Place, glyph_tokens: bool, source_link: SourceLinker | None) -> str:
    classes = ["place"] + (["marked", "initial"] if p.initial else []) + (["end"] if p.end else [])
    tip = p.name + (f" ({p.source})" if p.source else "")
    return (f"  {_q(p.id)} "
            + _attrs(shape="doublecircle" if p.end else "circle", width="0.42" if p.end else "0.5",
                     fixedsize="true", label="\u25cf" if glyph_tokens and p.initial else "",
                     xlabel=p.name, id=p.id,
                     **{"class": " ".join(classes)}, tooltip=tip,
                     **_source_url(p.source, source_link))
            + ";")


def _transition_node(t: Transition, lines: Sequence[tuple[str, str | None, str]],
                     source_link: SourceLinker | None, across: bool) -> str:
    """The bar and its label in one node (an HTML-like table), so the label always sits
    right beside its bar: as separate nodes, the layout could put other nodes between."""
    tip = t.name + (f" ({t.source})" if t.source else "")
    # A bar lies across the flow: horizontal when the net flows downwards, vertical when it
    # flows left to right (`across`).
    size = (f'width="{BAR_SHORT:g}" height="{BAR_LONG:g}"' if across
            else f'width="{BAR_LONG:g}" height="{BAR_SHORT:g}"')
    bar = f'port="bar" {size} fixedsize="true" bgcolor="black"'
    bar += f' title="{_h(tip)}"'
    if t.source is not None and source_link is not None:
        bar += f' href="{_h(source_link(t.source))}"'
    # The bar sits in a table of its own so that it keeps its height when the label is
    # several lines high (a fixed-size cell alone is stretched to the row).
    label = ('<table border="0" cellborder="0" cellspacing="0" cellpadding="0"><tr>'
             '<td><table border="0" cellborder="0" cellspacing="0" cellpadding="0">'
             f'<tr><td {bar}></td></tr></table></td><td width="6"></td>'
             f"<td>{_lines_table(lines, 10, first_is_trigger=True)}</td></tr></table>")
    return (f"  {_q(t.id)} [shape=plain, {_html_attr('label', label)}, id={_q(t.id)}, "
            f'class="transition"];')


def is_wide(net: Net) -> bool:
    """A star such as the selector (one place choosing among many branches) reads better
    left to right: top to bottom it becomes a picture many screens wide."""
    fan_out: dict[str, int] = {}
    for t in net.transitions:
        for src in t.inputs:
            fan_out[src] = fan_out.get(src, 0) + 1
    return max(fan_out.values(), default=0) > WIDE


def net_dot(net: Net, *, link: Linker = lambda name: f"{name}.svg",
            known: Iterable[str] | None = None, glyph_tokens: bool = False,
            source_link: SourceLinker | None = None) -> str:
    """The DOT text of one net. `link(net)` is the address a sub-net run links to; runs of
    nets not in `known` (when given) are not linked, so a site never has dead links.
    `glyph_tokens` draws the initial marking as a text dot, for formats (PNG) that do not go
    through `finish_svg`. `source_link(ref)`, when given, links places and transitions to
    their rule source (the review site links them to its line-numbered listing)."""
    known_set = set(known) if known is not None else {r.net for r in runs_of(net)}
    timers = timer_durations(net)
    rankdir = "LR" if is_wide(net) else "TB"
    title = f"{net.name} ({net.kind}{', forever' if net.forever else ''})"
    out = [
        f"digraph {_q(net.name)} {{",
        "  graph " + _attrs(rankdir=rankdir, fontname=FONT, fontsize="13", labelloc="t",
                            label=title, nodesep="0.3", ranksep="0.35", forcelabels="true",
                            id=f"net.{net.name}", tooltip=net.doc or net.name) + ";",
        "  node " + _attrs(fontname=FONT, fontsize="11") + ";",
        "  edge " + _attrs(arrowsize="0.7") + ";",
    ]
    for p in net.places:
        out.append(_place_node(p, glyph_tokens, source_link))
        if p.entry:
            note = f"{p.id}.actions"
            label = _lines_table(_action_lines(p.entry, known_set, link, "#444444"), 9)
            out.append(f"  {_q(note)} [shape=plain, {_html_attr('label', label)}, "
                       f"id={_q(note)}, class=\"annotation\"];")
            out.append(f"  {{rank=same; {_q(p.id)}; {_q(note)}}}")
            out.append(f"  {_q(p.id)} -> {_q(note)} [style=dotted, arrowhead=none, "
                       f"color=\"#888888\", id={_q(note + '.link')}];")
    for t in net.transitions:
        lines: list[tuple[str, str | None, str]] = [
            (text, None, "#000000" if i == 0 else "#555555")
            for i, text in enumerate(transition_label_lines(t, timers))]
        for line_no, a in enumerate(t.actions, start=1):
            if isinstance(a, RunNet) and a.net in known_set:
                lines[line_no] = (lines[line_no][0], link(a.net), "#555555")
        out.append(_transition_node(t, lines, source_link, rankdir == "LR"))
        # Arcs end at the bar (port `bar`), not at the label beside it.
        for src in t.inputs:
            out.append(f"  {_q(src)} -> {_q(t.id)}:bar [id={_q(f'a.{src}.to.{t.id}')}];")
        for dst in t.outputs:
            out.append(f"  {_q(t.id)}:bar -> {_q(dst)} [id={_q(f'a.{t.id}.to.{dst}')}];")
    out.append("}")
    return "\n".join(out) + "\n"


def runs_of(net: Net) -> list[RunNet]:
    """Every sub-net run a net can request, in declaration order."""
    runs = [a for p in net.places for a in p.entry if isinstance(a, RunNet)]
    runs += [a for t in net.transitions for a in t.actions if isinstance(a, RunNet)]
    return runs


def hierarchy_edges(nets: Sequence[Net]) -> list[tuple[str, str]]:
    """(caller, called) pairs, each once, in net order."""
    edges: list[tuple[str, str]] = []
    for net in nets:
        for run in runs_of(net):
            if (net.name, run.net) not in edges:
                edges.append((net.name, run.net))
    return edges


def hierarchy_dot(nets: Sequence[Net], *, link: Linker = lambda name: f"{file_stem(name)}.svg",
                  start: Sequence[str] = ()) -> str:
    """Which net starts which (start -> selector -> behaviours); every net box links to its
    diagram. Nets named in `start` (the manifest's) are drawn bold."""
    names = {n.name for n in nets}
    out = [
        'digraph "hierarchy" {',
        "  graph " + _attrs(rankdir="LR", fontname=FONT, fontsize="13", labelloc="t",
                            label="which net starts which", id="hierarchy",
                            nodesep="0.25", ranksep="0.6") + ";",
        "  node " + _attrs(fontname=FONT, fontsize="11", shape="box", style="rounded") + ";",
        "  edge " + _attrs(arrowsize="0.7", fontname=FONT, fontsize="9") + ";",
    ]
    for net in nets:
        bold = net.name in start
        label = f"<b>{_h(net.name)}</b>" if bold else _h(net.name)
        label += f'<br/><font point-size="9" color="#555555">{_h(net.kind)}</font>'
        out.append(f"  {_q('net:' + net.name)} [{_html_attr('label', label)}, "
                   f"id={_q('net.' + net.name)}, URL={_q(link(net.name))}, "
                   f"tooltip={_q(net.doc or net.name)}, class=\"net {_h(net.kind)}\""
                   + (", penwidth=2" if bold else "") + "];")
    for caller, called in hierarchy_edges(nets):
        if called not in names:
            out.append(f"  {_q('net:' + called)} [label={_q(called + ' (missing)')}, "
                       "color=red, fontcolor=red];")
            names.add(called)
        out.append(f"  {_q('net:' + caller)} -> {_q('net:' + called)} "
                   f"[id={_q(f'run.{caller}.{called}')}];")
    out.append("}")
    return "\n".join(out) + "\n"


def file_stem(net_name: str) -> str:
    """A file name for a net: its name when that is a plain word (it always is for compiled
    nets), otherwise a sanitised form, so a hostile net name cannot write outside the folder."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", net_name).lstrip(".") or "net"
    return stem[:100]


# =========================================================================== the engine


def find_layout_engine() -> list[str]:
    """The command that lays out DOT: $RULELANG_DOT, the venv's `graphviz-pure`, or `dot`."""
    override = os.environ.get("RULELANG_DOT")
    if override:
        return [override]
    beside = Path(sys.executable).parent / "graphviz-pure"
    if beside.is_file():
        return [str(beside)]
    for name in ("graphviz-pure", "dot"):
        found = shutil.which(name)
        if found:
            return [found]
    raise DiagramError("no Graphviz layout engine found: install the project "
                       "(`pip install -e .` brings graphviz-pure) or set RULELANG_DOT")


def run_engine(dot: str, fmt: str) -> bytes:
    """The engine's output (`fmt`: svg, png, json) for DOT text (one graph or several)."""
    cmd = find_layout_engine() + [f"-T{fmt}", "-q"]
    try:
        done = subprocess.run(cmd, input=dot.encode("utf-8"), capture_output=True,
                              timeout=RENDER_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise DiagramError(f"layout engine {cmd[0]} failed: {exc}") from None
    if done.returncode != 0 or not done.stdout:
        err = done.stderr.decode("utf-8", "replace").strip() or f"exit code {done.returncode}"
        raise DiagramError(f"layout engine {cmd[0]} failed: {err}")
    return done.stdout


# =========================================================================== node positions


def positions(nets: Sequence[Net], *, fallback: list[str] | None = None
              ) -> dict[str, dict[str, Box]]:
    """Net name -> node id -> where the engine puts that place's circle or transition's bar
    in the layout of `net_dot(net)`: the centre in points, from the top left of the drawing,
    y downwards (PNML's axes; the SVG diagram has the same numbers, shifted by its margin).
    One engine run lays out all the nets. When the engine is missing or fails, raises
    `DiagramError`, or with `fallback` appends why to it and lays them out in layers
    (`layered_boxes`): a compile never fails on the layout, the `<graphics>` being optional."""
    if not nets:
        return {}
    big = {n.name: layered_boxes(n) for n in nets if is_big(n)}
    nets = [n for n in nets if n.name not in big]
    if not nets:
        return big
    try:
        return {**big, **_engine_positions(nets)}
    except DiagramError as exc:
        if fallback is None:
            raise
        fallback.append(str(exc))
        return {**big, **{n.name: layered_boxes(n) for n in nets}}


def _engine_positions(nets: Sequence[Net]) -> dict[str, dict[str, Box]]:
    text = run_engine("".join(net_dot(n) for n in nets), "json").decode("utf-8")
    graphs: dict[str, dict[str, object]] = {}
    decoder, at = json.JSONDecoder(), 0
    while text[at:].strip():  # the engine writes one JSON document per graph, in input order
        at += len(text[at:]) - len(text[at:].lstrip())
        graph, at = decoder.raw_decode(text, at)
        graphs[str(graph["name"])] = graph
    return {n.name: _boxes(n, graphs.get(n.name, {})) for n in nets}


def is_big(net: Net) -> bool:
    """Laid out by `layered_boxes`, not the engine."""
    return len(net.places) + len(net.transitions) > ENGINE_MAX_NODES


def layered_boxes(net: Net) -> dict[str, Box]:
    """A layered layout in linear time: each node's layer is its breadth-first distance from
    the initial places along the arcs (nodes not reached start layers of their own after),
    nodes in a layer in the order the search met them, a layer wider than `ROW_NODES` wrapped
    onto several rows. Layers run top to bottom, or left to right for a wide net (`is_wide`),
    as the engine's layout would. Hand-written: networkx's layouts (multipartite, spring)
    are not linear or need the layers anyway, and the engine is what is being avoided."""
    succ: dict[str, list[str]] = {p.id: [] for p in net.places}
    for t in net.transitions:
        succ[t.id] = list(t.outputs)
        for src in t.inputs:
            succ.setdefault(src, []).append(t.id)
    layer: dict[str, int] = {}
    order: list[list[str]] = []
    roots = [p.id for p in net.places if p.initial] + list(succ)
    for root in roots:
        if root in layer:
            continue
        base = len(order)
        layer[root] = base
        frontier = [root]
        while frontier:
            depth = layer[frontier[0]]
            while len(order) <= depth:
                order.append([])
            order[depth] += frontier
            nxt = []
            for node in frontier:
                for dst in succ.get(node, ()):
                    if dst not in layer:
                        layer[dst] = depth + 1
                        nxt.append(dst)
            frontier = nxt
    across = is_wide(net)
    bars = {t.id for t in net.transitions}
    out: dict[str, Box] = {}
    row = 0
    for nodes in order:
        for i, node in enumerate(nodes):
            r, col = row + i // ROW_NODES, i % ROW_NODES
            along, side = LAYER_GAP * (r + 0.5), NODE_GAP * (col + 0.5)
            x, y = (along, side) if across else (side, along)
            if node in bars:
                w, h = (BAR_SHORT, BAR_LONG) if across else (BAR_LONG, BAR_SHORT)
            else:
                w = h = PLACE_SIZE
            out[node] = Box(round(x, 2), round(y, 2), w, h)
        row += max(1, -(-len(nodes) // ROW_NODES))
    return out


def _boxes(net: Net, graph: dict[str, object]) -> dict[str, Box]:
    """The boxes of a net's places and transitions in the engine's JSON of its graph."""
    try:
        height = float(str(graph["bb"]).split(",")[3])
        objects = {str(o["name"]): o for o in graph.get("objects", [])  # type: ignore[attr-defined]
                   if "pos" in o}
    except (KeyError, IndexError, ValueError, TypeError):
        raise DiagramError(f"the layout engine gave no layout for net {net.name!r}") from None
    across = graph.get("rankdir") == "LR"
    bar_w, bar_h = (BAR_SHORT, BAR_LONG) if across else (BAR_LONG, BAR_SHORT)
    out: dict[str, Box] = {}
    for node_id, is_bar in [(p.id, False) for p in net.places] + [
            (t.id, True) for t in net.transitions]:
        obj = objects.get(node_id)
        if obj is None:
            raise DiagramError(f"the layout engine placed no node {node_id!r}")
        x, y = (float(v) for v in str(obj["pos"]).split(","))
        width = float(obj["width"]) * POINTS_PER_INCH
        if is_bar:
            # A transition is drawn as one node, its bar at the left of its label (see
            # `_transition_node`): the bar's centre is half a bar in from the node's left edge.
            x, size = x - width / 2 + bar_w / 2, (bar_w, bar_h)
        else:
            size = (width, float(obj["height"]) * POINTS_PER_INCH)
        out[node_id] = Box(round(x, 2), round(height - y, 2), round(size[0], 1),
                           round(size[1], 1))
    return out
