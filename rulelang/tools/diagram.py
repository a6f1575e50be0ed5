"""Net diagrams: a net (as read from its PNML) laid out to SVG/PNG, or its Graphviz DOT.

The graph and its layout are `rulelang.compiler.layout` (one layout concept: the compiler
writes the same node positions into the PNML); here they become pictures and files.
`render_dot` runs the layout engine and finishes the SVG, `write_diagrams` writes files.
The SVG carries the net's own ids (`<g id="stop.p.wait" class="node place">`) and a hidden token in every place, so the monitor can show any marking
on the same picture by toggling the class `marked` (and `enabled` on transitions).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from lxml import etree

from rulecore.diagnostics import Diagnostic, SourceCache, render_all
from rulecore.manifest import MANIFEST, ManifestError, read_manifest
from rulecore.netmodel import (
    Net,
)
from rulecore.pnml import read_pnml
from rulecore.pnml_write import render_pnml
from rulelang.compiler.inputs import read_net_file, split_inputs
from rulelang.compiler.layout import file_stem, hierarchy_dot, net_dot, run_engine

Format = Literal["svg", "png", "dot"]  # dot: the Graphviz source, for other tools
SVG_NS = "http://www.w3.org/2000/svg"
_S = f"{{{SVG_NS}}}"

# Shown inside every SVG so a standalone file already draws its marking; the monitor and the
# review pages add their own styles on top.
SVG_STYLE = """
.place .token { display: none; }
.place.marked .token { display: inline; }
.transition.enabled polygon { fill: #e8590c; stroke: #e8590c; }
.annotation text { fill: #444444; }
"""


# =========================================================================== layout


def render_dot(dot: str, fmt: Format = "svg") -> bytes:
    """Lay out DOT text with the engine; SVG output is post-processed (`finish_svg`)."""
    out = run_engine(dot, fmt)
    return finish_svg(out) if fmt == "svg" else out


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
