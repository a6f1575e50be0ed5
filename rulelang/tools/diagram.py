"""Net diagrams: a net (as read from its PNML) to Graphviz DOT, laid out to SVG/PNG.

Places are circles (a dot for the initial marking, a double circle for END), transitions are
black bars labelled with their event, guard and actions, timers with their duration, place
entry actions are compact annotations beside the place, and sub-net runs link to the called
net's diagram. `hierarchy_dot` draws which net starts which.

Builders (`net_dot`, `hierarchy_dot`) return DOT text; `render_dot` runs the layout engine
and `write_diagrams` writes files. The SVG carries the net's own ids (`<g id="stop.p.wait"
class="node place">`) and a hidden token in every place, so the monitor can show any marking
on the same picture by toggling the class `marked` (and `enabled` on transitions).

Layout engine: the pip package `graphviz-pure` (a `dot` drop-in, installed into the venv by
the project's set-up; see docs/diagrams.md for why), else a `dot` on PATH.
"""

from __future__ import annotations

import html
import os
import re
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from lxml import etree

from rulecore.diagnostics import Diagnostic, SourceCache, render_all
from rulecore.exprtext import action_text, seconds_text, trigger_text
from rulecore.manifest import MANIFEST, ManifestError, read_manifest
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
from rulecore.pnml import read_pnml, render_pnml
from rulelang.compiler.inputs import read_net_file, split_inputs

Format = Literal["svg", "png", "dot"]  # dot: the Graphviz source, for other tools
Linker = Callable[[str], str]
SourceLinker = Callable[[SourceRef], str]

SVG_NS = "http://www.w3.org/2000/svg"
_S = f"{{{SVG_NS}}}"
FONT = "Helvetica"
RENDER_TIMEOUT_S = 120.0
WRAP = 64  # characters of one annotation line
MAX_ACTION_LINES = 2
WIDE = 5  # a place with more outgoing transitions than this is laid out left to right
# Graphviz's own default for the DOT language's XML-ish labels is not needed: every text
# reaches DOT through `_q` (quoted strings) or `_h` (HTML-like labels), both escaped.
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")

# Shown inside every SVG so a standalone file already draws its marking; the monitor and the
# review pages add their own styles on top.
SVG_STYLE = """
.place .token { display: none; }
.place.marked .token { display: inline; }
.transition.enabled polygon { fill: #e8590c; stroke: #e8590c; }
.annotation text { fill: #444444; }
"""


class DiagramError(Exception):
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
    size = 'width="6" height="40"' if across else 'width="40" height="6"'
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


# =========================================================================== layout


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


def render_dot(dot: str, fmt: Format = "svg") -> bytes:
    """Lay out DOT text with the engine; SVG output is post-processed (`finish_svg`)."""
    cmd = find_layout_engine() + [f"-T{fmt}", "-q"]
    try:
        done = subprocess.run(cmd, input=dot.encode("utf-8"), capture_output=True,
                              timeout=RENDER_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise DiagramError(f"layout engine {cmd[0]} failed: {exc}") from None
    if done.returncode != 0 or not done.stdout:
        err = done.stderr.decode("utf-8", "replace").strip() or f"exit code {done.returncode}"
        raise DiagramError(f"layout engine {cmd[0]} failed: {err}")
    return finish_svg(done.stdout) if fmt == "svg" else done.stdout


_PARSER = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                          huge_tree=False, remove_blank_text=False)


def parse_svg(data: bytes) -> etree._Element:
    """Parse an SVG of ours (no DTD, no entities, no network)."""
    return etree.fromstring(data, _PARSER)


def finish_svg(data: bytes) -> bytes:
    """Add a hidden token to every place and the marking styles; drop the DOCTYPE so the SVG
    can be inlined into an HTML page as it is."""
    root = parse_svg(data)
    style = etree.Element(_S + "style")
    style.text = SVG_STYLE
    root.insert(0, style)
    for group in root.iter(_S + "g"):
        if "place" not in (group.get("class") or "").split():
            continue
        ellipse = next(group.iter(_S + "ellipse"), None)
        if ellipse is None:
            continue
        rx = float(ellipse.get("rx", "10"))
        token = etree.SubElement(group, _S + "circle", {
            "class": "token", "cx": ellipse.get("cx", "0"), "cy": ellipse.get("cy", "0"),
            "r": f"{max(rx * 0.3, 3.0):.2f}", "fill": "black"})
        token.tail = "\n"
    out: bytes = etree.tostring(root, encoding="UTF-8", xml_declaration=True)
    return out


def svg_ids(svg: bytes) -> dict[str, set[str]]:
    """class -> ids of the node groups of that class (`place`, `transition`, ...)."""
    root = parse_svg(svg)
    out: dict[str, set[str]] = {}
    for group in root.iter(_S + "g"):
        gid = group.get("id")
        for cls in (group.get("class") or "").split():
            if gid:
                out.setdefault(cls, set()).add(gid)
    return out


def inline_svg(svg: bytes) -> str:
    """SVG text without the XML declaration, for pasting into HTML."""
    text = svg.decode("utf-8")
    return re.sub(r"^<\?xml[^>]*\?>\s*", "", text)


# =========================================================================== loading


@dataclass
class LoadedNets:
    """Nets with where they came from; `problems` are readable one-line errors."""

    nets: list[Net] = field(default_factory=list)
    start: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    # Set when the nets were compiled from rules in memory, for the caller to report.
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # rule file (as nets name it) -> text


def _read_pnml_file(path: Path, out: LoadedNets) -> None:
    found: list[Diagnostic] = []
    out.nets.extend(read_net_file(path, found))
    out.problems += [f"{d.location}: {d.message}" for d in found]


def _read_manifest_start(folder: Path, out: LoadedNets) -> None:
    if not (folder / MANIFEST).is_file():
        return
    try:
        out.start.extend(read_manifest(folder).start)
    except ManifestError as exc:
        out.problems.append(f"{folder}: {exc}")


def _compile_rules(paths: list[Path], out: LoadedNets) -> None:
    """Compile rules in memory, then write and re-read their PNML, so the diagram shows
    exactly what a deployment of these rules would hold."""
    # Imported here, not at the top: the monitor draws compiled nets and should not pay for
    # (or depend on) the compiler.
    from rulelang.compiler.compile import compile_paths

    result = compile_paths(paths)
    out.diagnostics.extend(result.diagnostics)
    out.sources.update(result.sources)
    errors = [d for d in result.diagnostics if d.severity == "error"]
    if errors:
        out.problems.append(f"the rules have {len(errors)} error(s), shown above; "
                            "nothing is drawn from them")
        return
    for net in result.nets:
        out.nets.extend(read_pnml(render_pnml(net)))
    # As the manifest does (rulelang/compiler/output.py): the `autostart` nets start on their own.
    out.start.extend(sorted(n.name for n in out.nets if n.autostart))


def print_problems(loaded: LoadedNets) -> None:
    """What went wrong loading, on stderr: the compiler's diagnostics as `rulelang compile`
    shows them, then one line per problem."""
    if loaded.diagnostics:
        print(render_all(loaded.diagnostics, SourceCache(loaded.sources)), file=sys.stderr)
    for problem in loaded.problems:
        print(f"error: {problem}", file=sys.stderr)


def load_or_report(paths: Sequence[Path]) -> LoadedNets | None:
    """`load_nets`, with its problems printed; None when there is nothing to work on."""
    loaded = load_nets(paths)
    print_problems(loaded)
    if not loaded.nets:
        if not loaded.problems:
            print("error: no nets found", file=sys.stderr)
        return None
    return loaded


def load_nets(paths: Sequence[Path]) -> LoadedNets:
    """Nets from .pnml files, folders of them (with manifest.json), or rule files/folders
    (`rulelang.compiler.inputs`: a folder holding nets gives those, not its rules)."""
    out = LoadedNets()
    found: list[Diagnostic] = []
    rules, nets = split_inputs(list(paths), found, prefer_nets=True)
    out.problems += [f"{d.location}: {d.message}" for d in found]
    for file in nets:
        _read_pnml_file(file, out)
    for folder in dict.fromkeys(p.parent for p in nets if p.parent in set(paths)):
        _read_manifest_start(folder, out)
    if rules:
        _compile_rules(rules, out)
    return out


# =========================================================================== writing


def file_stem(net_name: str) -> str:
    """A file name for a net: its name when that is a plain word (it always is for compiled
    nets), otherwise a sanitised form, so a hostile net name cannot write outside the folder."""
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", net_name).lstrip(".") or "net"
    return stem[:100]


def write_diagrams(nets: Sequence[Net], out_dir: Path, formats: Sequence[Format] = ("svg",),
                   start: Sequence[str] = ()) -> list[Path]:
    """One file per net and format, plus `hierarchy.<fmt>`; returns the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    known = [n.name for n in nets]
    written: list[Path] = []
    for fmt in formats:
        ext = fmt

        def link(name: str, ext: str = ext) -> str:
            return f"{file_stem(name)}.{ext}"

        jobs = [(n.name, net_dot(n, link=link, known=known, glyph_tokens=fmt == "png"))
                for n in nets]
        jobs.append(("hierarchy", hierarchy_dot(nets, link=link, start=start)))
        for name, dot in jobs:
            target = out_dir / f"{file_stem(name)}.{ext}"
            target.write_bytes(dot.encode("utf-8") if fmt == "dot" else render_dot(dot, fmt))
            written.append(target)
    return written
