"""Loading compiled nets: manifest.json + PNML files checked, parsed safely and prepared.

`load_bundle(dir)` reads the manifest the compiler writes, and for each net listed: checks
that the file name stays inside the directory, that its sha256 is the manifest's, parses it
with `rulecore.pnml.read_pnml` (no DTD, no entities, no network, a size limit, the ISO
grammar), checks its bindings against the manifest's interface and prepares it for the engine
(`dispatcher.engine.program.prepare`). A file that fails any step is reported as a diagnostic and
skipped; every other net is loaded. The dispatcher never imports the compiler.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dispatcher.engine.program import Program, ProgramError, prepare
from rulecore.bindings import root_resolved, rooted
from rulecore.diagnostics import Diagnostic
from rulecore.manifest import ManifestError, read_manifest
from rulecore.messages import make
from rulecore.netmodel import Net
from rulecore.pnml import DEFAULT_LIMITS, PnmlError, ReadLimits, read_limited, read_pnml


class _Invalid(ValueError):
    """Content of the manifest or of a net file that the loader refuses."""


class _HashMismatch(Exception):
    def __init__(self, actual: str, expected: str) -> None:
        super().__init__(actual)
        self.actual, self.expected = actual, expected


@dataclass
class Bundle:
    """What a nets directory holds: the nets that loaded, and what went wrong with the rest."""

    directory: Path
    programs: dict[str, Program] = field(default_factory=dict)
    start: list[str] = field(default_factory=list)
    events: dict[str, tuple[str, str]] = field(default_factory=dict)  # name -> (topic, type)
    commands: dict[str, tuple[str, str]] = field(default_factory=dict)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    # Topics are spelt as they resolve in the root namespace (bindings.root_resolved); these
    # were written relative, and a ROS node makes their endpoints in its own namespace.
    relative: set[str] = field(default_factory=set)

    @property
    def nets(self) -> dict[str, Net]:
        return {n: p.net for n, p in self.programs.items()}

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.diagnostics if d.severity == "error"]

    def event_topics(self) -> dict[str, str]:
        """Event name (rules/car.rl) -> the topic it is heard on: the interface's, then the
        nets' own bindings."""
        out = {name: topic for name, (topic, _) in self.events.items()}
        for prog in self.programs.values():
            for e in prog.net.events:
                out.setdefault(e.name, e.topic)
        return out

    def command_topics(self) -> dict[str, str]:
        """Every topic the nets send on, with its type: the interface's commands, then the
        nets' own (the one place this is computed: node, simulated car, replay, bridge)."""
        out = dict(self.commands.values())
        for prog in self.programs.values():
            out.update({c.topic: c.type for c in prog.net.commands})
        return out

    def topic_types(self) -> dict[str, str]:
        """Every topic the nets hear or send, with its type (for a simulator or a host)."""
        out = {topic: type_ for topic, type_ in self.events.values()}
        out.update({topic: type_ for topic, type_ in self.commands.values()})
        for prog in self.programs.values():
            out.update({b.topic: b.type for b in prog.bindings.values()})
            out.update({c.topic: c.type for c in prog.net.commands})
        return out


def _safe_file(directory: Path, name: Any) -> Path:
    """The net file inside `directory`; the manifest must not point anywhere else."""
    if not isinstance(name, str) or not name.endswith(".pnml") or "/" in name \
            or "\\" in name or name.startswith("."):
        raise _Invalid(f"file name {name!r} is not a plain *.pnml name in the directory")
    path = directory / name
    if path.is_symlink() or not path.resolve().is_relative_to(directory.resolve()):
        raise _Invalid(f"{name!r} points outside the nets directory")
    return path


def _check_bindings(net: Net, events: dict[str, tuple[str, str]],
                    commands: dict[str, tuple[str, str]]) -> None:
    """A net's bindings must agree with the interface the manifest declares."""
    checks: list[tuple[str, dict[str, tuple[str, str]], Any]] = [
        ("event", events, net.events), ("command", commands, net.commands)]
    for what, declared, bindings in checks:
        for b in bindings:
            want = declared.get(b.name)
            if declared and want is None:
                raise _Invalid(f"{what} {b.name!r} is not in the manifest's interface")
            if want is not None and want != (b.topic, b.type):
                raise _Invalid(f"{what} {b.name!r} is bound to {b.topic} ({b.type}), the "
                               f"manifest says {want[0]} ({want[1]})")


def _load_entry(bundle: Bundle, entry: Any, limits: ReadLimits = DEFAULT_LIMITS) -> Program:
    if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
        raise _Invalid("a manifest entry needs a name")
    path = _safe_file(bundle.directory, entry.get("file"))
    data = read_limited(path, limits.max_bytes)
    expected = entry.get("sha256")
    actual = hashlib.sha256(data).hexdigest()
    if expected != actual:
        raise _HashMismatch(str(actual), str(expected))
    nets = read_pnml(data, limits=limits)
    if len(nets) != 1:
        raise _Invalid(f"holds {len(nets)} nets, a net file holds one")
    net, relative = rooted(nets[0])
    bundle.relative |= relative
    if net.name != entry["name"]:
        raise _Invalid(f"holds net {net.name!r}, the manifest says {entry['name']!r}")
    if entry.get("kind") not in (None, net.kind):
        raise _Invalid(f"is a {net.kind}, the manifest says {entry.get('kind')}")
    _check_bindings(net, bundle.events, bundle.commands)
    return prepare(net)


def load_bundle(directory: Path | str) -> Bundle:
    """Every loadable net of a compiled nets directory (never raises on bad content)."""
    bundle = Bundle(Path(directory))
    try:
        manifest = read_manifest(bundle.directory)
        bundle.events, bundle.commands = ({name: (root_resolved(topic), type_)
                                           for name, (topic, type_) in table.items()}
                                          for table in (manifest.events, manifest.commands))
    except ManifestError as exc:
        bundle.diagnostics.append(make("manifest-unreadable", dir=str(directory), reason=str(exc)))
        return bundle
    for entry in manifest.nets:
        file = str(entry.get("file", "?")) if isinstance(entry, dict) else "?"
        name = entry.get("name") if isinstance(entry, dict) else None
        try:
            if name in bundle.programs:
                raise _Invalid(f"a second net named {name!r}")
            prog = _load_entry(bundle, entry, manifest.limits)
        except _HashMismatch as exc:
            bundle.diagnostics.append(make("net-hash-mismatch", net=name, file=file,
                                           actual=exc.actual[:12], expected=exc.expected[:12]))
        except (ValueError, OSError, PnmlError, ProgramError) as exc:
            reason = exc.strerror or str(exc) if isinstance(exc, OSError) else str(exc)
            bundle.diagnostics.append(make("net-rejected", net=name if isinstance(name, str)
                                           else None, file=file, reason=reason))
        else:
            bundle.programs[prog.name] = prog
    bundle.start = [s for s in manifest.start if _start_ok(bundle, s)]
    _cross_check(bundle)
    return bundle


def _start_ok(bundle: Bundle, name: str) -> bool:
    if name in bundle.programs:
        return True
    bundle.diagnostics.append(make("start-not-loaded", name=name))
    return False


def _cross_check(bundle: Bundle) -> None:
    """Sub-nets a loaded net runs or waits for but that did not load (warnings)."""
    for prog in bundle.programs.values():
        for child in sorted(prog.children - bundle.programs.keys()):
            bundle.diagnostics.append(make("net-not-loaded", net=prog.name, name=prog.name, what="runs",
                                           other=child))
        for child in sorted({c for c, _ in prog.ended} - prog.children - bundle.programs.keys()):
            bundle.diagnostics.append(make("net-not-loaded", net=prog.name, name=prog.name,
                                           what="waits for",
                                           other=child))


def load_net_bytes(data: bytes) -> Program:
    """One PNML document as an executable net, without a manifest (benchmarks, tools).
    Raises `PnmlError` or `ProgramError`."""
    nets = read_pnml(data)
    if len(nets) != 1:
        raise ProgramError(f"the document holds {len(nets)} nets, expected one")
    return prepare(nets[0])


__all__ = ["Bundle", "load_bundle", "load_net_bytes"]
