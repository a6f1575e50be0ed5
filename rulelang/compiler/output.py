"""The compiler's output folder: PNML files plus manifest.json, built, written and compared.

`build_output` returns the exact bytes of every file (a builder); `write_output` puts them
on disk and removes stale nets; `compare_output` says which files of a folder differ from a
fresh compile (what `rulelang compile --check` and CI use).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from rulecore import __version__
from rulecore import netmodel as nm
from rulecore.manifest import MANIFEST, MANIFEST_FORMAT
from rulecore.pnml import DEFAULT_LIMITS
from rulecore.pnml_write import render_pnml
from rulelang.compiler.compile import CompileResult
from rulelang.compiler.layout import positions


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def build_output(result: CompileResult, layout_problems: list[str] | None = None
                 ) -> dict[str, bytes]:
    """File name -> bytes for every file of the output folder. The nets carry their diagram's
    layout as PNML `<graphics>` (one engine run; raises `layout.DiagramError` without one,
    or with `layout_problems` appends why to it and lays the nets out in layers)."""
    layout = positions(result.nets, fallback=layout_problems)
    files: dict[str, bytes] = {f"{net.name}.pnml": render_pnml(net, layout[net.name])
                               for net in result.nets}
    # The readers' limits follow from the largest file written (docs/pnml-extension.md).
    limits = DEFAULT_LIMITS
    for net in result.nets:
        data = files[f"{net.name}.pnml"]
        limits = limits.covering(len(data), _elements(data))
    nets = []
    for net in result.nets:
        entry = {"name": net.name, "file": f"{net.name}.pnml",
                 "sha256": _sha(files[f"{net.name}.pnml"]), "kind": net.kind,
                 "source": net.source_file or None,
                 "source_sha256": _sha(result.sources[net.source_file].encode("utf-8"))
                 if net.source_file in result.sources else None,
                 # Which nets this one starts (run actions): the hierarchy, for other tools.
                 "runs": sorted({a.net for a in _actions(net) if isinstance(a, nm.RunNet)}),
                 # What a deployment may override, and within which range.
                 "params": [_param_entry(p) for p in net.params]}
        nets.append(entry)
    events = {(e.name, e.topic, e.type, e.qos) for n in result.nets for e in n.events}
    commands = {(c.name, c.topic, c.type, c.qos) for n in result.nets for c in n.commands}
    manifest: dict[str, Any] = {
        "format": MANIFEST_FORMAT,
        "compiler": f"rulelang {__version__}",
        "nets": nets,
        "start": sorted(n.name for n in result.nets if n.autostart),
        "events": [_binding_entry(*b) for b in sorted(events, key=lambda b: b[:3])],
        "commands": [_binding_entry(*b) for b in sorted(commands, key=lambda b: b[:3])],
    }
    # What the interface declares for run-time tools (a map bridge's kind table, the monitors
    # a `watch` may name and the readings each answers): rulecore.manifest reads it back.
    iface = result.interface
    if iface.element_kinds:
        manifest["element_kinds"] = sorted(iface.element_kinds)
    if iface.monitors:
        manifest["monitors"] = [{"name": m.name, "answers": list(m.answers)}
                                for m in sorted(iface.monitors.values(), key=lambda m: m.name)]
    if limits != DEFAULT_LIMITS:  # a bundle within the defaults needs no block
        manifest["limits"] = limits.to_json()
    files[MANIFEST] = (json.dumps(manifest, indent=2, sort_keys=False) + "\n").encode("utf-8")
    return files


def _elements(data: bytes) -> int:
    """The XML elements of a file `render_pnml` wrote: one start tag each (text never holds a
    raw `<`; it writes no comments, CDATA or DTD, one XML declaration)."""
    return data.count(b"<") - data.count(b"</") - data.count(b"<?") - data.count(b"<!")


def _actions(net: nm.Net) -> list[nm.Action]:
    return [a for p in net.places for a in p.entry] + [a for t in net.transitions
                                                       for a in t.actions]


def _param_entry(p: nm.Param) -> dict[str, Any]:
    entry: dict[str, Any] = {"name": p.name, "type": p.type, "default": p.default}
    if p.range is not None:
        entry["range"] = list(p.range)
    return entry


def _binding_entry(name: str, topic: str, type_: str, qos: nm.Qos | None) -> dict[str, Any]:
    """A binding in the manifest; a declared QoS is given resolved, for tools that do not
    know the profiles."""
    entry: dict[str, Any] = {"name": name, "topic": topic, "type": type_}
    if qos is not None:
        reliability, durability, depth = qos.resolved()
        entry["qos"] = {"profile": qos.profile, "reliability": reliability,
                        "durability": durability, "history": "keep_last", "depth": depth}
    return entry


def _owned(out_dir: Path) -> set[str]:
    """Files in `out_dir` that a compile produces (others are left alone)."""
    if not out_dir.is_dir():
        return set()
    return {p.name for p in out_dir.iterdir() if p.suffix == ".pnml" or p.name == MANIFEST}


def write_output(files: dict[str, bytes], out_dir: Path) -> list[str]:
    """Write `files` into `out_dir`; remove nets no rule produces any more. Returns what
    changed."""
    out_dir.mkdir(parents=True, exist_ok=True)
    changed = []
    for name in sorted(_owned(out_dir) - set(files)):
        (out_dir / name).unlink()
        changed.append(f"removed {name}")
    for name, data in sorted(files.items()):
        path = out_dir / name
        if not path.exists() or path.read_bytes() != data:
            tmp = path.with_suffix(path.suffix + ".tmp")
            tmp.write_bytes(data)
            tmp.replace(path)
            changed.append(f"wrote {name}")
    return changed


def compare_output(files: dict[str, bytes], out_dir: Path) -> list[tuple[str, str]]:
    """(file, why) for every difference between `out_dir` and a fresh compile."""
    diffs = []
    present = _owned(out_dir)
    for name in sorted(set(files) | present):
        path = out_dir / name
        if name not in present:
            diffs.append((str(path), "missing"))
        elif name not in files:
            diffs.append((str(path), "no rule produces it any more"))
        elif path.read_bytes() != files[name]:
            diffs.append((str(path), "content differs"))
    return diffs
