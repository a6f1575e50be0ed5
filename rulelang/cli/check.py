"""`rulelang check`: prove rule files or PNML nets binary, deadlock-free and terminating.

Output formats (see docs/checker.md): ruff-like text; ``--format json``, a list of findings,
or with ``--stats`` an object ``{"findings": [...], "stats": [...]}``; ``--format sarif``.
Exit 0 without errors (warnings allowed), 1 on any error, 2 on usage or I/O errors.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.analysis.space import DEFAULT_MAX_MARKINGS

# The checker (z3, numpy, networkx) and the readers are imported where they are used, not
# here: `rulelang --help` imports every command's module and must not pay for them.
if TYPE_CHECKING:
    from rulecore.diagnostics import Diagnostic
    from rulecore.netmodel import Net
    from rulecore.pnml import ReadLimits
    from rulecore.schemas import Schemas
    from rulelang.analysis.checker import CheckResult, NetStats
    from rulelang.analysis.system import SystemResult

_IO_CODES = ("io-error", "no-rules", "no-input")


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("check", help="check nets: binary, deadlock-free, terminating, bindings",
                       description="Check rule files, folders of rules, or PNML files (plain "
                                   "ISO P/T nets too) and report findings with witnesses.")
    p.add_argument("paths", nargs="+", type=Path, metavar="PATH",
                   help="rule files (*.rl), PNML files, or folders of either")
    p.add_argument("--format", choices=("text", "json", "sarif"), default="text")
    p.add_argument("--stats", action="store_true",
                   help="also report per-net state-space statistics")
    p.add_argument("--max-markings", type=_positive, default=DEFAULT_MAX_MARKINGS,
                   metavar="N", help="stop exploring a net after N markings "
                                     f"(default {DEFAULT_MAX_MARKINGS})")
    p.add_argument("--no-reduction", action="store_true",
                   help="do not decide deadlock and termination on the stubborn-set reduced "
                        "state space (compare its size with --stats)")
    p.add_argument("--scenarios", type=Path, metavar="DIR",
                   help="write each counterexample of a system property as a scenario file "
                        "that `rulelang simulate` replays to the same violation")
    p.set_defaults(func=run)


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError("must be at least 1")
    return value


# --------------------------------------------------------------------------- loading


@dataclass
class Loaded:
    nets: list[Net] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)
    net_files: dict[str, str] = field(default_factory=dict)  # net name -> PNML file
    roots: dict[str, Path] = field(default_factory=dict)  # file as named -> its rules root
    # The message schemas the compiler used (with the interface's `messages from` folders),
    # so the checker judges field paths by the same definitions.
    schemas: Schemas = field(default_factory=lambda: _installed_schemas())
    properties: list[Any] = field(default_factory=list)  # the interface's system properties


def _installed_schemas() -> Schemas:
    from rulecore.schemas import Schemas

    return Schemas(search_installed=True)


def load(paths: list[Path]) -> Loaded:
    from rulelang.compiler.inputs import folder_limits, split_inputs

    loaded = Loaded()
    rule_paths, net_paths = split_inputs(paths, loaded.diagnostics)
    if rule_paths:
        _compile(rule_paths, loaded)
    compiled = {n.name: n for n in loaded.nets}
    limits: dict[Path, ReadLimits] = {}  # per folder: its manifest read once, not per net
    for path in net_paths:
        if path.parent not in limits:
            limits[path.parent] = folder_limits(path.parent)
        _read_net_file(path, loaded, compiled, rule_paths, limits[path.parent])
    return loaded


def _compile(paths: list[Path], loaded: Loaded) -> None:
    from rulelang.compiler.compile import compile_paths  # only when there are rules to compile

    result = compile_paths(paths)
    loaded.diagnostics += result.diagnostics
    loaded.sources.update(result.sources)
    loaded.roots.update(result.roots)
    loaded.nets += result.nets
    loaded.properties += result.interface.properties
    loaded.diagnostics += _unused_declarations(result.nets, result.interface)
    loaded.schemas = result.interface.schemas
    loaded.schemas.search_installed = True


def _unused_declarations(nets: list[Net], interface: Any) -> list[Diagnostic]:
    """Interface declarations that no compiled net uses (the nets keep only used ones)."""
    from rulecore.bindings import events_used, publishes
    from rulecore.messages import make
    from rulelang.analysis.checker import span_of

    if not nets:
        return []
    used_events = set().union(*(events_used(n) for n in nets))
    used_commands = {pub.command for n in nets for pub, _, _ in publishes(n)}
    out = []
    for name, ev in sorted(getattr(interface, "events", {}).items()):
        if name not in used_events:
            out.append(make("unused-event", span_of(ev.source), name=name))
    for name, cmd in sorted(getattr(interface, "commands", {}).items()):
        if name not in used_commands:
            out.append(make("unused-command", span_of(cmd.source), name=name))
    return out


def _read_net_file(path: Path, loaded: Loaded, compiled: dict[str, Net],
                   rule_paths: list[Path], limits: ReadLimits) -> None:
    from rulecore.diagnostics import source_name, source_root
    from rulecore.messages import make
    from rulelang.compiler.inputs import read_net_file

    for net in read_net_file(path, loaded.diagnostics, limits):
        same = compiled.get(net.name)
        if same is not None:
            # Rules and the nets compiled from them, checked together: check each net once
            # (the compiled one, whose findings point at the rule). A net file that is not
            # what its rule compiles to is stale, which is an error of its own.
            if net != same:
                loaded.diagnostics.append(make(
                    "generated-stale", None, net=net.name, file=str(path),
                    why=f"net {net.name!r} differs from the one compiled from the rules",
                    rules=" ".join(str(p) for p in rule_paths), out=str(path.parent)))
            continue
        loaded.nets.append(net)
        loaded.net_files[net.name] = source_name(path)
        loaded.roots[source_name(path)] = source_root(path)


# --------------------------------------------------------------------------- output


def finding_json(d: Diagnostic, net_files: dict[str, str]) -> dict[str, Any]:
    """`{code, severity, net, message, location, witness}` (+ element, help, notes)."""
    out = d.to_json()
    if d.span is None:
        out["location"] = {"file": net_files.get(d.net or ""), "net": d.net,
                           "element": d.element}
    out["notes"] = list(d.notes)
    return out


def _render(loaded: Loaded, result: CheckResult, args: argparse.Namespace) -> str:
    from rulecore.diagnostics import SourceCache, render_all
    from rulelang.analysis.sarif import build_sarif

    diags = loaded.diagnostics + result.diagnostics
    if args.format == "json":
        findings = [finding_json(d, loaded.net_files) for d in diags]
        body: Any = findings if not args.stats else {
            "findings": findings, "stats": [s.to_json() for s in result.stats]}
        return json.dumps(body, indent=2)
    if args.format == "sarif":
        return json.dumps(build_sarif(diags, loaded.net_files, loaded.nets,
                                      roots=loaded.roots), indent=2)
    text = render_all(diags, SourceCache(loaded.sources))
    if args.stats:
        text += "\n\n" + stats_table(result.stats)
    return text


def write_scenarios(system: SystemResult, folder: Path) -> list[Diagnostic]:
    """One scenario file per counterexample (notes say where, or why one cannot be)."""
    import yaml

    from rulecore.messages import make
    from rulelang.analysis.scenarios import scenario_of

    out = []
    folder.mkdir(parents=True, exist_ok=True)
    for v in system.violations:
        doc, why = scenario_of(v, system)
        if doc is None:
            out.append(make("scenario-not-written", None, name=v.prop, why=why))
            continue
        path = folder / f"counterexample_{v.prop}.yaml"
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        out.append(make("scenario-written", None, name=v.prop, file=str(path)))
    return out


def stats_table(stats: list[NetStats]) -> str:
    rows = [f"{'net':<20} {'places':>6} {'trans':>6} {'markings':>9} {'edges':>9} {'ms':>8} "
            f"{'reduced':>8}"]
    rows += [f"{s.net:<20} {s.places:>6} {s.transitions:>6} {s.reachable_markings:>9} "
             f"{s.edges:>9} {s.seconds * 1000:>8.1f} "
             f"{'' if s.reduced_markings is None else s.reduced_markings:>8}" for s in stats]
    return "\n".join(rows)


def run(args: argparse.Namespace) -> int:
    from rulecore.bindings import MessageTypes
    from rulelang.analysis.checker import NetStats, check_nets, check_whole_system

    loaded = load(args.paths)
    result = check_nets(loaded.nets, max_markings=args.max_markings,
                        types=MessageTypes(loaded.schemas), reduction=not args.no_reduction)
    found, system = check_whole_system(loaded.nets, loaded.properties, args.max_markings)
    result.diagnostics += found
    if system is not None:
        result.stats.append(NetStats("system", sum(len(n.places) for n in loaded.nets),
                                     sum(len(n.transitions) for n in loaded.nets),
                                     system.states, system.edges, system.seconds))
        if args.scenarios is not None:
            result.diagnostics += write_scenarios(system, args.scenarios)
    print(_render(loaded, result, args))
    diags = loaded.diagnostics + result.diagnostics
    if any(d.code in _IO_CODES for d in diags):
        return 2
    return 1 if any(d.severity == "error" for d in diags) else 0
