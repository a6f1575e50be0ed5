"""What the language server knows of one rule file: its compile, its check, and its names.

`analyse` compiles a document as the editor shows it (unsaved text of every open file via
the compiler's overlay), checks the document's own net, and indexes every name written in it
(`Occurrence`: the identifier, its role, and what it is read against), so that hover,
definition, completion and rename (`rulelang.lsp.features`) answer without compiling again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rulecore.bindings import MessageTypes
from rulecore.diagnostics import Diagnostic, Span, source_name
from rulelang.analysis.checker import check_nets
from rulelang.compiler.compile import CompileResult, compile_paths
from rulelang.language import ast
from rulelang.language.parser import parse

# The role of an identifier by the node and field it is written in. A name of the same
# spelling can be a state, a command and an event at once (`state reduce_speed` sends
# `reduce_speed`), so features go by role, never by spelling alone.
_ROLES: dict[tuple[type, str], str] = {
    (ast.State, "name"): "state",
    (ast.OnClause, "targets"): "state",
    (ast.Join, "sources"): "state",
    (ast.Behaviour, "uninterruptible"): "state",
    (ast.SfMarked, "state"): "state",
    (ast.LeadsToProp, "reach"): "state",
    (ast.LeadsToProp, "before"): "state",
    (ast.LeadsToProp, "after"): "state-or-event",
    (ast.MessageTrig, "event"): "event",
    (ast.Activate, "event"): "event",
    (ast.NeverSendProp, "after"): "event",
    (ast.NeverSendProp, "until"): "event",
    (ast.MonitorDecl, "answers"): "event",
    (ast.NeverSendProp, "command"): "command",
    (ast.Send, "command"): "command",
    (ast.StartTimer, "timer"): "timer",
    (ast.CancelTimer, "timer"): "timer",
    (ast.TimeoutTrig, "timer"): "timer",
    (ast.Run, "net"): "net",
    (ast.Kill, "net"): "net",
    (ast.EndedTrig, "net"): "net",
    (ast.Interruptible, "names"): "net",
    (ast.Import, "name"): "import",
    (ast.ParamDecl, "name"): "param",
    (ast.VarDecl, "name"): "var",
    (ast.InputDecl, "name"): "input",
    (ast.InputDecl, "type"): "type",
    (ast.EventDecl, "name"): "event",
    (ast.EventDecl, "type"): "type",
    (ast.CommandDecl, "name"): "command",
    (ast.CommandDecl, "type"): "type",
    (ast.MonitorDecl, "name"): "monitor",
    (ast.ElementKindDecl, "names"): "kind",
    (ast.Behaviour, "name"): "net",
    (ast.CallExpr, "fn"): "function",
    (ast.Arg, "name"): "arg",
}


@dataclass(frozen=True)
class Occurrence:
    """One identifier as written: its role (`state`, `event`, `command`, `param`, `name` —
    the head of a dotted name —, `field`, ...) and, for a field, the names before it (or
    the command whose field it is: `owner`)."""

    ident: ast.Ident
    role: str
    prefix: tuple[str, ...] = ()
    owner: str = ""


@dataclass
class Analysis:
    """One document analysed: `tree` is its AST (None when it does not parse), `result` the
    compile of it and its imports, `diagnostics` the compiler's and the checker's by file."""

    path: Path
    display: str
    text: str
    tree: ast.RuleFile | None
    result: CompileResult
    diagnostics: dict[Path, list[Diagnostic]] = field(default_factory=dict)
    occurrences: list[Occurrence] = field(default_factory=list)
    # Other files' trees (the imported interface), for definitions inside them.
    trees: dict[Path, ast.RuleFile] = field(default_factory=dict)

    @property
    def behaviour(self) -> ast.Behaviour | None:
        if self.tree is None:
            return None
        return next((u for u in self.tree.units if isinstance(u, ast.Behaviour)), None)

    def file_of(self, display: str) -> Path:
        """The file a display path (`rules/car.rl`) names."""
        root = self.result.roots.get(display)
        return (root / display).resolve() if root is not None else Path(display).resolve()

    def at(self, line: int, col: int) -> Occurrence | None:
        """The occurrence under a 1-based line and column."""
        for occ in self.occurrences:
            s = occ.ident.span
            if s.line == line and s.col <= col <= s.end_col + 1:
                return occ
        return None


def occurrences(node: Any) -> list[Occurrence]:
    """Every identifier written in `node` (a tree or part of one), with its role."""
    out: list[Occurrence] = []
    _walk(node, out)
    return out


def _walk(node: Any, out: list[Occurrence]) -> None:
    if isinstance(node, tuple):
        for item in node:
            _walk(item, out)
        return
    if not dataclasses.is_dataclass(node) or isinstance(node, (ast.Ident, type)):
        return
    if isinstance(node, ast.String):  # a monitor or an element kind is named by a string
        out.append(Occurrence(ast.Ident(node.value, node.span), "string"))
        return
    if isinstance(node, ast.Name):
        out.append(Occurrence(node.parts[0], "name"))
        names = tuple(p.name for p in node.parts)
        out += [Occurrence(p, "field", names[:i + 1]) for i, p in enumerate(node.parts[1:])]
        return
    if isinstance(node, ast.Send):
        out.append(Occurrence(node.command, "command"))
        for fv in node.fields:
            names = tuple(p.name for p in fv.path)
            out += [Occurrence(p, "field", names[:i], node.command.name)
                    for i, p in enumerate(fv.path)]
            _walk(fv.value, out)
        return
    for member in dataclasses.fields(node):
        value = getattr(node, member.name)
        role = _ROLES.get((type(node), member.name))
        idents = value if isinstance(value, tuple) else (value,)
        if role is not None and all(isinstance(i, ast.Ident) for i in idents):
            out += [Occurrence(i, role) for i in idents]
        elif member.name != "span":
            _walk(value, out)


def analyse(path: Path, text: str, overlay: dict[Path, str] | None = None, *,
            check: bool = True) -> Analysis:
    """Compile (and, when it compiles, check) the document at `path` showing `text`."""
    path = path.resolve()
    texts = dict(overlay or {})
    texts[path] = text
    display = source_name(path)
    parsed = parse(text, display)
    result = compile_paths([path], texts)
    diags = list(result.diagnostics)
    if check and result.ok:
        own = [n for n in result.nets if n.source_file == display]
        if own:
            found = check_nets(own, types=MessageTypes(result.interface.schemas)).diagnostics
            diags += [d for d in found if d.span is not None]
    an = Analysis(path, display, text, parsed.file, result)
    for d in diags:
        where = an.file_of(d.span.file) if d.span is not None else path
        an.diagnostics.setdefault(where, []).append(d)
    if parsed.file is not None:
        an.occurrences = occurrences(parsed.file)
    for shown, source in result.sources.items():
        other = an.file_of(shown)
        if other != path:
            tree = parse(source, shown).file
            if tree is not None:
                an.trees[other] = tree
    return an


def span_in(an: Analysis, span: Span) -> tuple[Path, Span]:
    """The file a span of the analysis points into, with the span."""
    return an.file_of(span.file), span
