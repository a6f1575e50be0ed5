"""The language server's answers, over an `Analysis`: hover, definition, completion, symbols
and the rename of a state. Pure functions of data (no protocol types): the server converts.

Positions are 1-based (line, column), as the compiler's spans are.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from rulecore import netmodel as nm
from rulecore.diagnostics import Span
from rulecore.errors import InputError
from rulecore.exprtext import expr_text
from rulecore.schemas import FieldType
from rulelang.compiler.inputs import RULE_SUFFIX
from rulelang.language import ast
from rulelang.lsp.documents import Analysis, Occurrence, occurrences

END = "END"
KEYWORDS = ("state", "initial", "entry", "on", "current", "timeout", "end of", "immediately",
            "when", "send", "set", "start timer", "cancel timer", "run", "kill", "finally",
            "param", "var", "input", "activate on", "priority", "deadline", "property",
            "never", "after", "until", "reach", "before", "abort", "stay", "interruptible by",
            "uninterruptible in", "forever", "autostart", "doc", "import")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class Location:
    path: Path
    span: Span


@dataclass(frozen=True)
class Completion:
    label: str
    kind: str  # event | field | state | command | param | variable | input | keyword | net
    detail: str = ""


@dataclass
class Symbol:
    name: str
    kind: str  # behaviour | interface | module | state | param | event | command | property
    span: Span
    selection: Span
    detail: str = ""
    children: list[Symbol] = field(default_factory=list)


# --------------------------------------------------------------------------- resolution


def _states(an: Analysis) -> dict[str, ast.State]:
    b = an.behaviour
    return {} if b is None else {s.name.name: s for s in b.states}


def _decl(an: Analysis, name: str) -> ast.ParamDecl | ast.VarDecl | ast.InputDecl | None:
    b = an.behaviour
    if b is None:
        return None
    decls: list[ast.ParamDecl | ast.VarDecl | ast.InputDecl] = [
        *b.params, *b.variables, *b.inputs]
    return next((d for d in decls if d.name.name == name), None)


def _message_type(an: Analysis, head: str) -> str | None:
    """The message type a dotted name's head reads: an input's or an event's."""
    decl = _decl(an, head)
    if isinstance(decl, ast.InputDecl):
        return decl.type.name if "/" in decl.type.name else None
    event = an.result.interface.events.get(head)
    return None if event is None else event.type


def _field_type(an: Analysis, occ: Occurrence) -> tuple[str, FieldType | str] | None:
    """(message type, the field's type or a reason) of a field occurrence."""
    schemas = an.result.interface.schemas
    if occ.owner:
        cmd = an.result.interface.commands.get(occ.owner)
        if cmd is None:
            return None
        type_, path = cmd.type, (*occ.prefix, occ.ident.name)
    else:
        found = _message_type(an, occ.prefix[0])
        if found is None:
            return None
        type_, path = found, (*occ.prefix[1:], occ.ident.name)
    if not schemas.knows(type_):
        return None
    return type_, schemas.resolve(type_, path)


def _fields_text(an: Analysis, type_: str) -> str:
    schemas = an.result.interface.schemas
    if not schemas.knows(type_):
        return ""
    shown = [f"`{n}` ({t.message if t.kind == 'message' else t.kind}{'[]' if t.array else ''})"
             for n, t in schemas.fields(type_).items()]
    return "fields: " + ", ".join(shown)


def _event_text(an: Analysis, b: nm.EventBinding) -> str:
    lines = [f"**event** `{b.name}` : `{b.type}` on `{b.topic}`"
             + (f" (module {b.module})" if b.module else "")]
    if b.about:
        lines.append(f"about `{'.'.join(b.about)}`: heard only about the behaviour's element")
    if b.where is not None:
        lines.append(f"where `{expr_text(b.where)}`")
    if b.ranges:
        lines.append("valid " + ", ".join(f"`{r}`" for r in b.ranges))
    answered = [m.name for m in an.result.interface.monitors.values() if b.name in m.answers]
    if answered:
        lines.append("answers monitor " + ", ".join(f"`{m}`" for m in answered))
    lines.append(_fields_text(an, b.type))
    return "\n\n".join(x for x in lines if x)


def _command_text(an: Analysis, c: nm.CommandBinding) -> str:
    lines = [f"**command** `{c.name}` : `{c.type}` on `{c.topic}`"
             + (f" (module {c.module})" if c.module else "")]
    if c.selects:
        lines.append(f"`{'.'.join(c.selects)}` names a monitor: "
                     + ", ".join(f"`{m}`" for m in c.choices))
    lines.append(_fields_text(an, c.type))
    return "\n\n".join(x for x in lines if x)


def _clause_text(an: Analysis, span: Span) -> str:
    """The text a span covers (its first line, for one spanning several)."""
    lines = an.text.splitlines()
    if not 0 < span.line <= len(lines):
        return ""
    line = lines[span.line - 1]
    end = span.end_col if span.end_line == span.line else len(line)
    return line[span.col - 1:end].strip()


def _state_text(an: Analysis, s: ast.State) -> str:
    head = f"**state** `{s.name.name}`" + (" (initial)" if s.initial else "")
    out = [head]
    if s.entry:
        out.append("entry: " + "; ".join(_clause_text(an, a.span) for a in s.entry))
    shown = [f"- `{_clause_text(an, c.span)}`" for c in s.clauses]
    b = an.behaviour
    if b is not None:
        shown += [f"- `{_clause_text(an, j.span)}` (join)" for j in b.joins
                  if s.name.name in {x.name for x in j.sources}]
    out.append("transitions:\n" + ("\n".join(shown) if shown else "- none"))
    return "\n\n".join(out)


def _decl_text(d: ast.ParamDecl | ast.VarDecl | ast.InputDecl) -> str:
    if isinstance(d, ast.InputDecl):
        return f"**input** `{d.name.name}` : `{d.type.name}` (start data)"
    value = d.value.value
    shown = repr(value) if isinstance(value, str) else str(value).lower() \
        if isinstance(value, bool) else str(value)
    if isinstance(d, ast.VarDecl):
        return f"**var** `{d.name.name}` = `{shown}`"
    text = f"**param** `{d.name.name}` = `{shown}` (default)"
    if d.range is not None:
        text += f"\n\nrange `{d.range.low.value}..{d.range.high.value}`: a deployment may " \
                "set it within"
    return text


def hover(an: Analysis, line: int, col: int) -> str | None:
    """Markdown for the name under the position (None: nothing known there)."""
    occ = an.at(line, col)
    if occ is None:
        return None
    name, iface = occ.ident.name, an.result.interface
    states = _states(an)
    if occ.role in ("state", "state-or-event") and name in states:
        return _state_text(an, states[name])
    if occ.role in ("event", "state-or-event") and name in iface.events:
        return _event_text(an, iface.events[name])
    if occ.role == "command" and name in iface.commands:
        return _command_text(an, iface.commands[name])
    if occ.role in ("name", "param", "var", "input"):
        decl = _decl(an, name)
        if decl is not None:
            return _decl_text(decl)
        if name in iface.events:
            return _event_text(an, iface.events[name])
    if occ.role == "field":
        found = _field_type(an, occ)
        if found is not None:
            type_, t = found
            if isinstance(t, str):
                return f"`{type_}` has no field `{t}`"
            return f"**field** `{name}` of `{type_}`: {t.describe()}"
    if occ.role == "monitor" and name in iface.monitors:
        answers = ", ".join(f"`{a}`" for a in iface.monitors[name].answers)
        return f"**monitor** `{name}` answers {answers}"
    if occ.role == "kind" or (occ.role == "string" and name in iface.element_kinds):
        return f"**element kind** `{name}` (declared in the interface)"
    if occ.role == "string" and name in iface.monitors:
        answers = ", ".join(f"`{a}`" for a in iface.monitors[name].answers)
        return f"**monitor** `{name}` answers {answers}"
    if occ.role == "import":
        return f"**import** `{an.path.parent / (name + RULE_SUFFIX)}`"
    return None


def definition(an: Analysis, line: int, col: int) -> list[Location]:
    """Where the name under the position is declared."""
    occ = an.at(line, col)
    if occ is None:
        return []
    name, iface = occ.ident.name, an.result.interface
    states = _states(an)
    if occ.role in ("state", "state-or-event") and name in states:
        return [Location(an.path, states[name].name.span)]
    if occ.role == "import":
        return [Location(an.path.parent / f"{name}{RULE_SUFFIX}", Span.point("", 1, 1))]
    if occ.role == "net":
        target = an.path.parent / f"{name}{RULE_SUFFIX}"
        return [Location(target, Span.point("", 1, 1))] if target.is_file() else []
    if occ.role in ("name", "param", "var", "input"):
        decl = _decl(an, name)
        if decl is not None:
            return [Location(an.path, decl.name.span)]
    if occ.role == "string" or occ.role in ("monitor", "kind"):
        return _declaration_of(an, name, "kind" if name in iface.element_kinds else "monitor")
    if occ.role == "timer" and an.behaviour is not None:
        starts = [o for o in an.occurrences if o.role == "timer" and o.ident.name == name]
        return [Location(an.path, starts[0].ident.span)] if starts else []
    binding: nm.EventBinding | nm.CommandBinding | None = None
    if occ.role in ("event", "name", "state-or-event"):
        binding = iface.events.get(name)
    elif occ.role == "command":
        binding = iface.commands.get(name)
    if binding is None or binding.source is None:
        return []
    return [_declared(an, binding.name, binding.source)]


def _declaration_of(an: Analysis, name: str, role: str) -> list[Location]:
    """Where the interface declares monitor or element kind `name`."""
    trees = [(an.path, an.tree), *an.trees.items()]
    for path, tree in trees:
        if tree is None:
            continue
        for occ in occurrences(tree):
            if occ.role == role and occ.ident.name == name:
                return [Location(path, occ.ident.span)]
    return []


def _declared(an: Analysis, name: str, src: nm.SourceRef) -> Location:
    """The name's own span in the file that declares it (the binding's source is the start
    of its declaration)."""
    path = an.file_of(src.file)
    tree = an.tree if path == an.path else an.trees.get(path)
    if tree is not None:
        for occ in occurrences(tree):
            if occ.ident.name == name and occ.ident.span.line == src.line:
                return Location(path, occ.ident.span)
    return Location(path, Span.point(src.file, src.line, src.col))


# --------------------------------------------------------------------------- completion


def completion(an: Analysis, text: str, line: int, col: int) -> list[Completion]:
    """What may be written at the position of `text` (the editor's current text, which may
    not parse: the names come from the last analysis)."""
    lines = text.splitlines()
    before = lines[line - 1][:col - 1] if 0 < line <= len(lines) else ""
    iface = an.result.interface
    dotted = re.search(r"([A-Za-z_][\w.]*)\.(\w*)$", before)
    if dotted is not None:
        return _field_completions(an, dotted.group(1).split("."), before)
    if re.search(r"\bsend\s+\w*$", before):
        return [Completion(n, "command", f"{c.type} on {c.topic}")
                for n, c in sorted(iface.commands.items())]
    if re.search(r"(->|\bfrom|\bin)\s*(\w+\s*,\s*)*\w*$", before) or \
            re.search(r"\bnever\s+(not\s+)?\w*$", before):
        return [Completion(n, "state") for n in [*_states(an), END]]
    if re.search(r"\bon\s+(current\s+)?\w*$", before) or \
            re.search(r"\b(after|until|or)\s+\w*$", before):
        return _event_completions(an)
    if re.search(r'\bmonitor\s*=\s*"\w*$', before):
        return [Completion(m, "monitor", ", ".join(x.answers))
                for m, x in sorted(iface.monitors.items())]
    if re.search(r'\bkind\s*[!=]=\s*"\w*$', before):
        return [Completion(k, "kind") for k in sorted(iface.element_kinds)]
    out = _event_completions(an)
    b = an.behaviour
    if b is not None:
        out += [Completion(p.name.name, "param", f"= {p.value.value}") for p in b.params]
        out += [Completion(v.name.name, "variable") for v in b.variables]
        out += [Completion(i.name.name, "input", i.type.name) for i in b.inputs]
        out += [Completion(s, "state") for s in _states(an)]
    out += [Completion(k, "keyword") for k in KEYWORDS]
    return out


def _event_completions(an: Analysis) -> list[Completion]:
    return [Completion(n, "event", f"{e.type} on {e.topic}")
            for n, e in sorted(an.result.interface.events.items())]


def _field_completions(an: Analysis, names: list[str], before: str) -> list[Completion]:
    schemas = an.result.interface.schemas
    send = re.search(r"\bsend\s+(\w+)\s*\([^)]*$", before)
    if send is not None and not re.search(r"=\s*[\w.]*$", before):
        cmd = an.result.interface.commands.get(send.group(1))
        type_, path = (cmd.type if cmd else None), tuple(names)
    else:
        type_, path = _message_type(an, names[0]), tuple(names[1:])
    if type_ is None or not schemas.knows(type_):
        return []
    t = schemas.resolve(type_, path) if path else FieldType("message", type_)
    if isinstance(t, str) or t.kind != "message":
        return []
    return [Completion(n, "field", ft.describe()) for n, ft in schemas.fields(t.message).items()]


# --------------------------------------------------------------------------- symbols, rename


def symbols(an: Analysis) -> list[Symbol]:
    """The document's outline: a behaviour's states, parameters and properties; an
    interface's modules and their events and commands."""
    if an.tree is None:
        return []
    out: list[Symbol] = []
    for unit in an.tree.units:
        if isinstance(unit, ast.Behaviour):
            sym = Symbol(unit.name.name, unit.kind, unit.span, unit.name.span, unit.doc)
            sym.children += [Symbol(s.name.name, "state", s.span, s.name.span,
                                    "initial" if s.initial else "") for s in unit.states]
            sym.children += [Symbol(p.name.name, "param", p.span, p.name.span,
                                    str(p.value.value)) for p in unit.params]
            sym.children += [Symbol(p.name.name, "property", p.span, p.name.span)
                             for p in unit.properties]
            out.append(sym)
        else:
            sym = Symbol(unit.name.name, "interface", unit.span, unit.name.span)
            sym.children += [Symbol(e.name.name, "event", e.span, e.name.span, e.type.name)
                             for e in unit.events]
            sym.children += [Symbol(c.name.name, "command", c.span, c.name.span, c.type.name)
                             for c in unit.commands]
            out.append(sym)
    return out


_DID_YOU_MEAN = re.compile(r"did you mean '([A-Za-z_][A-Za-z0-9_]*)'\?")


def quick_fix(help_text: str | None) -> str | None:
    """The replacement a diagnostic's did-you-mean help proposes (None: it proposes none)."""
    found = _DID_YOU_MEAN.search(help_text or "")
    return None if found is None else found.group(1)


class RenameError(InputError):
    """Why a rename cannot be done (shown to the user)."""


def rename_state(an: Analysis, line: int, col: int, new: str) -> list[Span]:
    """Every span to replace with `new` to rename the state under the position (its
    declaration, the transitions to and from it, joins, `uninterruptible in`, properties)."""
    occ = an.at(line, col)
    states = _states(an)
    if occ is None or occ.role not in ("state", "state-or-event") or \
            occ.ident.name not in states:
        raise RenameError("only a state of this behaviour can be renamed here")
    if not _IDENT.fullmatch(new) or new in KEYWORDS or new == END:
        raise RenameError(f"{new!r} is not a name a state can take")
    if new in states:
        raise RenameError(f"state {new!r} exists already")
    old = occ.ident.name
    return [o.ident.span for o in an.occurrences
            if o.ident.name == old and o.role in ("state", "state-or-event")]
