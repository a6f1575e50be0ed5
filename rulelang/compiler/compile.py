"""The compile driver: rule files loaded, their imports resolved, then lowered to nets.

`compile_paths` reads every rule file once (following imports), parses it, builds the
interface the rules import (`rulelang.compiler.declarations`), lowers each behaviour and task
(`rulelang.compiler.behaviour`), and generates the selector from the behaviours' activations.
It collects every diagnostic; nets with errors are not returned.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from rulecore import netmodel as nm
from rulecore.diagnostics import Diagnostic, Sink, Span, source_name, source_root
from rulecore.messages import make
from rulelang.compiler.behaviour import NetBuilder, NetSignature
from rulelang.compiler.declarations import build_interface, input_type, report_duplicate
from rulelang.compiler.inputs import RULE_SUFFIX
from rulelang.compiler.lower import Interface
from rulelang.language import ast
from rulelang.language.parser import parse

SELECTOR = "selector"


@dataclass
class CompileResult:
    nets: list[nm.Net] = field(default_factory=list)
    diagnostics: list[Diagnostic] = field(default_factory=list)
    sources: dict[str, str] = field(default_factory=dict)  # display path -> text
    roots: dict[str, Path] = field(default_factory=dict)  # display path -> its rules root
    rule_files: list[str] = field(default_factory=list)  # files that hold a behaviour/task
    interface: Interface = field(default_factory=Interface)

    @property
    def ok(self) -> bool:
        return not any(d.severity == "error" for d in self.diagnostics)


def display_path(path: Path) -> str:
    """Paths in diagnostics and source maps: relative to the rules root (see
    `rulecore.diagnostics.source_name`), so that no output depends on the working folder."""
    return source_name(path)


def collect_rule_files(paths: list[Path], sink: Sink) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        if p.is_dir():
            found = sorted(p.glob(f"*{RULE_SUFFIX}"))
            if not found:
                sink.add(make("no-rules", None, path=str(p)))
            files += found
        elif p.is_file():
            files.append(p)
        else:
            sink.add(make("io-error", None, path=str(p), message="no such file or folder"))
    return list({f.resolve(): f for f in files}.values())


# =========================================================================== loading


@dataclass
class _Loaded:
    path: Path
    display: str
    tree: ast.RuleFile | None


class _Loader:
    """Reads and parses files once each, following imports."""

    def __init__(self, sink: Sink, result: CompileResult,
                 overlay: dict[Path, str] | None = None) -> None:
        self.sink = sink
        self.result = result
        self.files: dict[Path, _Loaded] = {}
        self.overlay = overlay or {}  # resolved path -> text not saved yet (an editor's)

    def load(self, path: Path) -> _Loaded:
        key = path.resolve()
        if key in self.files:
            return self.files[key]
        display = display_path(path)
        try:
            text = self.overlay[key] if key in self.overlay else path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            self.sink.add(make("io-error", None, path=display, message=str(exc)))
            self.files[key] = _Loaded(path, display, None)
            return self.files[key]
        self.result.sources[display] = text
        self.result.roots[display] = source_root(path)
        parsed = parse(text, display)
        self.sink.extend(parsed.diagnostics)
        self.files[key] = _Loaded(path, display, parsed.file)
        return self.files[key]

    def interfaces_of(self, loaded: _Loaded, stack: tuple[Path, ...] = ()) -> list[
            tuple[ast.Interface, Path]]:
        """The interfaces a file imports, transitively, in import order."""
        out: list[tuple[ast.Interface, Path]] = []
        if loaded.tree is None:
            return out
        for imp in loaded.tree.imports:
            target = loaded.path.parent / f"{imp.name.name}{RULE_SUFFIX}"
            if target.resolve() in stack:
                self.sink.add(make("import-cycle", imp.name.span, name=imp.name.name))
                continue
            if not target.is_file():
                self.sink.add(make("import-not-found", imp.name.span, name=imp.name.name,
                                   file=display_path(target)))
                continue
            dep = self.load(target)
            out += self.interfaces_of(dep, stack + (loaded.path.resolve(),))
            if dep.tree is not None:
                out += [(u, dep.path) for u in dep.tree.units if isinstance(u, ast.Interface)]
        return out


# =========================================================================== driver


def compile_paths(paths: list[Path], overlay: dict[Path, str] | None = None) -> CompileResult:
    """Compile every rule file under `paths` (files or folders) into nets + the selector.
    `overlay` gives the text of files by resolved path where it is not the saved one (a
    language server compiles what the editor shows)."""
    from rulelang.compiler.selector import build_selector  # the selector stage builds on this one

    result = CompileResult()
    sink = Sink()
    loader = _Loader(sink, result, overlay)
    units: list[tuple[ast.Behaviour, _Loaded]] = []
    interfaces: list[tuple[ast.Interface, Path]] = []
    for path in collect_rule_files(paths, sink):
        loaded = loader.load(path)
        if loaded.tree is None:
            continue
        interfaces += loader.interfaces_of(loaded)
        behaviours = [u for u in loaded.tree.units if isinstance(u, ast.Behaviour)]
        interfaces += [(u, path) for u in loaded.tree.units if isinstance(u, ast.Interface)]
        for extra in behaviours[1:]:
            sink.add(make("one-behaviour-per-file", extra.name.span, name=extra.name.name))
        if behaviours:
            b = behaviours[0]
            result.rule_files.append(loaded.display)
            if path.stem != b.name.name:
                sink.add(make("file-name-mismatch", b.name.span, name=b.name.name,
                              file=path.name, expected=f"{b.name.name}{RULE_SUFFIX}"))
            units.append((b, loaded))
    iface = build_interface(interfaces, sink)
    result.interface = iface
    signatures = _signatures(units, iface, sink)
    nets: list[nm.Net] = []
    for b, loaded in units:
        before = len(sink.errors)
        net = NetBuilder(b, iface, signatures, sink, loaded.display).build()
        if len(sink.errors) == before:
            nets.append(net)
    if not sink.has_errors and nets:
        selector = build_selector([n for n in nets if n.activation is not None], iface, sink)
        if selector is not None:
            nets.append(selector)
    result.nets = sorted(nets, key=lambda n: n.name) if not sink.has_errors else []
    # Reading order within each file, files in the order given; file-less ones last.
    order = {f: i for i, f in enumerate(dict.fromkeys(
        d.span.file for d in sink.items if d.span is not None))}
    # A diagnostic about a file that several rules import is kept once, whichever stage
    # met it again through another importer.
    unique = list({(d.code, d.span, d.message, d.net): d for d in sink.items}.values())
    result.diagnostics = sorted(unique, key=lambda d: (
        (len(order), 0, 0) if d.span is None else (order[d.span.file], d.span.line, d.span.col)))
    return result


def _signatures(units: list[tuple[ast.Behaviour, _Loaded]], iface: Interface,
                sink: Sink) -> dict[str, NetSignature]:
    sigs: dict[str, NetSignature] = {
        SELECTOR: NetSignature(SELECTOR, "selector", {}, True)}
    first: dict[tuple[str, str], Span] = {}
    for b, _ in units:
        if b.name.name == SELECTOR:
            sink.add(make("duplicate-name", b.name.span, what="net", name=SELECTOR,
                          first="the generated selector"))
            continue
        if report_duplicate(("behaviour", b.name.name), b.name.span, first, sink):
            continue
        quiet = Sink()  # input types are reported when the behaviour itself is lowered
        sigs[b.name.name] = NetSignature(b.name.name, b.kind,
                                         {i.name.name: input_type(i, iface, quiet)
                                          for i in b.inputs}, b.forever)
    return sigs
