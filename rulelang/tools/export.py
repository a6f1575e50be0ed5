"""Nets for other Petri-net tools: the ISO PNML files in the flavour a tool reads.

`pm4py`: PM4Py (and ProM, whose format it follows) read a net's final marking from a
`<finalmarkings>` element in `<net>`, which the ISO grammar does not have, so the compiler's
ISO files keep it in `rl:final-marking` (docs/pnml-extension.md) and this export adds the
`<finalmarkings>` element. An exported file is therefore not ISO PNML any more: it is for
PM4Py; the compiled files stay the reference. Everything else (structure, names, initial
marking, `<graphics>`, the toolspecific payloads, which PM4Py ignores) is kept as it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from lxml import etree

from rulecore.diagnostics import Diagnostic
from rulecore.messages import make
from rulecore.pnml import NS, PNML_NS, TOOL, PnmlError, parse_document, read_limited
from rulelang.compiler.compile import compile_paths
from rulelang.compiler.inputs import read_net_file, split_inputs
from rulelang.compiler.output import build_output

ExportFormat = Literal["pm4py"]
_P, _R = f"{{{PNML_NS}}}", f"{{{NS}}}"


def final_marking(net_el: etree._Element) -> list[str]:
    """The place ids of a `<net>`'s declared final marking (`rl:final-marking`); [] if none
    (a `forever` net, or a net from another tool)."""
    out: list[str] = []
    for ts in net_el.findall(_P + "toolspecific"):
        if ts.get("tool") == TOOL:
            out += [str(m.get("place")) for m in
                    ts.iterfind(f"{_R}net/{_R}final-marking/{_R}marked") if m.get("place")]
    return out


def pm4py_pnml(data: bytes) -> bytes:
    """The PNML document `data` with PM4Py's `<finalmarkings>` added to every net that
    declares a final marking. Raises `PnmlError` for a document the bounded reader refuses."""
    doc = parse_document(data)
    for net_el in doc.getroot().findall(_P + "net"):
        marked = final_marking(net_el)
        if not marked:
            continue
        marking = etree.SubElement(etree.SubElement(net_el, _P + "finalmarkings"),
                                   _P + "marking")
        for pid in marked:
            place = etree.SubElement(marking, _P + "place", idref=pid)
            etree.SubElement(place, _P + "text").text = "1"
    etree.indent(doc, space="  ")
    out: bytes = etree.tostring(doc, xml_declaration=True, encoding="UTF-8")
    return out + b"\n"


@dataclass
class Exported:
    """File name -> bytes of the export, and what could not be exported."""

    files: dict[str, bytes] = field(default_factory=dict)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # rule texts, for the excerpts


def export_nets(paths: Sequence[Path], fmt: ExportFormat = "pm4py") -> Exported:
    """The export of compiled nets (files, folders of them) or of rules, compiled in memory
    exactly as `rulelang compile` writes them (layout included). A builder: it never writes.
    A file the bounded reader refuses, or rules with errors, are diagnostics."""
    out = Exported()
    rules, nets = split_inputs(list(paths), out.diagnostics, prefer_nets=True)
    for path in nets:
        if not read_net_file(path, out.diagnostics):  # refused: its diagnostic says why
            continue
        try:
            out.files[path.name] = pm4py_pnml(read_limited(path))
        except (OSError, PnmlError) as exc:  # it changed since it was read
            out.diagnostics.append(make("io-error", None, path=str(path), message=str(exc)))
    if rules:
        result = compile_paths(rules)
        out.diagnostics += result.diagnostics
        out.sources.update(result.sources)
        if result.ok:
            out.files.update({name: pm4py_pnml(data) for name, data in
                              build_output(result).items() if name.endswith(".pnml")})
    return out


def write_export(exported: Exported, out_dir: Path) -> list[Path]:
    """Write the exported files into `out_dir`; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, data in sorted(exported.files.items()):
        (out_dir / name).write_bytes(data)
        written.append(out_dir / name)
    return written
