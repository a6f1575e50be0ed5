"""Text to typed AST: the Lark parser, syntax diagnostics, and the tree transformer.

This is the only module that touches Lark; what it returns is `rulelang.language.ast` and
`Diagnostic`s. Transformer methods are named after grammar rules and take their children
by name (inline arguments with `maybe_placeholders`), never by index.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from importlib import resources
from typing import Any

from lark import Lark, Token, Transformer, v_args
from lark.exceptions import UnexpectedCharacters, UnexpectedEOF, UnexpectedInput, UnexpectedToken
from lark.tree import Meta

from rulecore.diagnostics import Diagnostic, Span
from rulecore.messages import make
from rulelang.language import ast

MAX_SYNTAX_ERRORS = 8
MAX_EXPR_DEPTH = 32  # also enforced by the compiler; net readers refuse deeper expressions

# How a terminal is named in "expected ..." hints; keywords and punctuation show as written.
_FRIENDLY = {
    "NAME": "a name",
    "TYPENAME": "a message type (pkg/msg/Type)",
    "TOPIC": "a topic (/like/this or like/this)",
    "NUMBER": "a number",
    "SIGNED_NUMBER_LIT": "a number",
    "SIGNED_INT": "an integer",
    "STRING": "a string",
    "COMP_OP": "a comparison",
    "ADD_OP": "'+' or '-'",
    "MUL_OP": "'*', '/' or '%'",
    "KIND": "'behaviour' or 'task'",
    "RUN_MODE": "'serial' or 'parallel'",
    "$END": "the end of the file",
}


class _GluedKeyword(Exception):
    def __init__(self, keyword: Token, rest: Token) -> None:
        super().__init__(f"{keyword}{rest}")
        self.keyword = keyword
        self.rest = rest


class _KeywordBoundary:
    """Lark's contextual lexer matches a keyword as a prefix of a longer word when no name
    is expected there (`sendd_x` would lex as `send d_x`); this post-lexer refuses a keyword
    glued to the word that follows it."""

    always_accept: tuple[str, ...] = ()

    def process(self, stream: Any) -> Any:
        prev: Token | None = None
        for tok in stream:
            if (prev is not None and prev.end_pos == tok.start_pos and str(prev).isalpha()
                    and str(prev).lower() == str(prev) and prev.type != "NAME"
                    and (str(tok)[:1].isalnum() or str(tok)[:1] == "_")):
                raise _GluedKeyword(prev, tok)
            prev = tok
            yield tok


@functools.cache
def _lark() -> Lark:
    text = (resources.files("rulelang.language") / "grammar.lark").read_text(encoding="utf-8")
    return Lark(text, parser="lalr", propagate_positions=True, maybe_placeholders=True,
                postlex=_KeywordBoundary())  # type: ignore[arg-type]


def _describe_terminal(name: str) -> str:
    if name in _FRIENDLY:
        return _FRIENDLY[name]
    try:
        pattern = _lark().get_terminal(name).pattern
    except KeyError:
        return name
    return f"'{pattern.value}'" if pattern.type == "str" else name.lower()


def _describe_token(token: Token) -> str:
    if token.type == "$END":
        return "end of file"
    if token.type in ("NAME",):
        return f"name {str(token)!r}"
    return f"{str(token)!r}"


def _expected(names: set[str]) -> str:
    words = sorted({_describe_terminal(n) for n in names if not n.startswith("__IGNORE")})
    if len(words) > 8:
        words = words[:8] + ["..."]
    return ", ".join(words) if words else "something else"


@dataclass
class ParseResult:
    file: ast.RuleFile | None
    diagnostics: list[Diagnostic]


def _token_span(file: str, tok: Token) -> Span:
    line = tok.line or 1
    col = tok.column or 1
    end_line = tok.end_line or line
    end_col = (tok.end_column or col + 1) - 1
    return Span(file, line, col, end_line, max(end_col, col) if end_line == line else end_col)


def _syntax_diagnostic(file: str, text: str, err: UnexpectedInput) -> Diagnostic:
    if isinstance(err, UnexpectedCharacters):
        ch = text[err.pos_in_stream] if err.pos_in_stream < len(text) else ""
        span = Span.point(file, err.line, err.column)
        if ch == '"':
            return make("unterminated-string", span)
        return make("bad-character", span, found=ch)
    if isinstance(err, UnexpectedToken):
        tok: Token = err.token  # type: ignore[attr-defined]
        if tok.type == "$END":
            lines = text.splitlines() or [""]
            span = Span.point(file, len(lines), len(lines[-1]) + 1)
        else:
            span = _token_span(file, tok)
        return make("syntax-error", span, found=_describe_token(tok),
                    expected=_expected(set(err.expected)))
    lines = text.splitlines() or [""]
    span = Span.point(file, len(lines), len(lines[-1]) + 1)
    expected = getattr(err, "expected", None) or set()
    return make("syntax-error", span, found="end of file", expected=_expected(set(expected)))


def parse(text: str, file: str) -> ParseResult:
    """Parse one rule file; every syntax error is reported (up to a cap), none raised.

    Recovery is by line: after an error the offending line is blanked (its braces kept, so
    blocks stay balanced) and the file parsed again. Lark's token-skipping recovery reports
    every later token of a broken clause; rule files are line-structured, so this finds the
    next *real* mistake instead.
    """
    errors: list[Diagnostic] = []
    lines = text.split("\n")
    blanked: set[int] = set()
    while True:
        try:
            tree = _lark().parse("\n".join(lines))
        except (_GluedKeyword, UnexpectedInput) as err:
            diag, line, at_end = _error_at(file, text, err)
            if line in blanked:  # an artefact of the blanking, not a mistake of its own
                return ParseResult(None, errors)
            errors.append(diag)
            if at_end or not 0 < line <= len(lines) or len(errors) >= MAX_SYNTAX_ERRORS:
                return ParseResult(None, errors)
            blanked.add(line)
            lines[line - 1] = "".join(c if c in "{}" else " " for c in lines[line - 1])
            continue
        if errors:
            return ParseResult(None, errors)
        try:
            return ParseResult(_Build(file).transform(tree), [])
        except RecursionError:
            # Only absurdly nested expressions get here (the lowering caps depth far lower).
            return ParseResult(None, [make("expression-too-deep", Span.point(file, 1, 1),
                                           limit=MAX_EXPR_DEPTH)])


def _error_at(file: str, text: str,
              err: _GluedKeyword | UnexpectedInput) -> tuple[Diagnostic, int, bool]:
    """The diagnostic for a parse error, its line, and whether it is at the end of input."""
    if isinstance(err, _GluedKeyword):
        line = err.keyword.line or 0
        span = Span(file, line, err.keyword.column or 1, err.rest.end_line or line,
                    (err.rest.end_column or 2) - 1)
        return make("syntax-error", span, found=f"name {str(err)!r}",
                    expected="a keyword here; is it misspelt?"), line, False
    at_end = isinstance(err, UnexpectedEOF) or (
        isinstance(err, UnexpectedToken) and err.token.type == "$END")  # type: ignore[attr-defined]
    return _syntax_diagnostic(file, text, err), getattr(err, "line", 0), at_end


# =========================================================================== transformer


def _meta_span(file: str, meta: Meta) -> Span:
    if getattr(meta, "empty", True):
        return Span.point(file, 1, 1)
    return Span(file, meta.line, meta.column, meta.end_line, max(meta.end_column - 1, 1))


def _unquote(raw: str) -> str:
    body = raw[1:-1]
    out = []
    i = 0
    # Only the escapes a rule needs; anything else is kept as written.
    escapes = {"n": "\n", "t": "\t", '"': '"', "\\": "\\"}
    while i < len(body):
        if body[i] == "\\" and i + 1 < len(body):
            out.append(escapes.get(body[i + 1], body[i : i + 2]))
            i += 2
        else:
            out.append(body[i])
            i += 1
    return "".join(out)




@v_args(inline=True, meta=True)
class _Build(Transformer[Token, Any]):  # type: ignore[type-arg]
    """Lark tree -> `rulelang.language.ast`. One method per grammar rule (or alias)."""

    def __init__(self, file: str) -> None:
        super().__init__()
        self.file = file

    # ---- helpers
    def _span(self, meta: Meta) -> Span:
        return _meta_span(self.file, meta)

    def _ident(self, tok: Token) -> ast.Ident:
        return ast.Ident(str(tok), _token_span(self.file, tok))

    # ---- file level
    def start(self, meta: Meta, *items: Any) -> ast.RuleFile:
        imports = tuple(i for i in items if isinstance(i, ast.Import))
        units = tuple(i for i in items if isinstance(i, (ast.Interface, ast.Behaviour)))
        return ast.RuleFile(self.file, imports, units, self._span(meta))

    def import_stmt(self, meta: Meta, name: Token) -> ast.Import:
        return ast.Import(self._ident(name), self._span(meta))

    # ---- interfaces
    def interface(self, meta: Meta, name: Token, *items: Any) -> ast.Interface:
        sources = tuple(i for i in items if isinstance(i, ast.String))
        events: list[ast.EventDecl] = []
        commands: list[ast.CommandDecl] = []
        for item in items:
            if isinstance(item, tuple):
                events += [d for d in item if isinstance(d, ast.EventDecl)]
                commands += [d for d in item if isinstance(d, ast.CommandDecl)]
        props = tuple(i for i in items
                      if isinstance(i, (ast.NeverProp, ast.NeverSendProp, ast.LeadsToProp)))
        decls = [d for item in items if isinstance(item, tuple) for d in item]
        return ast.Interface(self._ident(name), sources, tuple(events), tuple(commands),
                             self._span(meta), props,
                             tuple(d for d in decls if isinstance(d, ast.MonitorDecl)),
                             tuple(d for d in decls if isinstance(d, ast.ElementKindDecl)))

    def messages_from(self, meta: Meta, path: Token) -> ast.String:
        return ast.String(_unquote(str(path)), _token_span(self.file, path))

    def module(self, meta: Meta, name: Token, *bindings: Any) -> tuple[Any, ...]:
        # The module name is stamped on its bindings here, where it is known.
        return tuple(dataclasses.replace(b, module=str(name)) for b in bindings)

    def event_decl(self, meta: Meta, name: Token, type_: Token, topic: Token,
                   qos: ast.QosDecl | None, about: tuple[ast.Ident, ...] | None,
                   where: ast.Expr | None,
                   valid: tuple[ast.ValidDecl, ...] | None) -> ast.EventDecl:
        return ast.EventDecl(self._ident(name), self._ident(type_), self._ident(topic), where, "",
                             self._span(meta), qos, valid or (), about or ())

    def about(self, meta: Meta, path: tuple[ast.Ident, ...]) -> tuple[ast.Ident, ...]:
        return path

    def valid(self, meta: Meta, *conds: ast.ValidDecl) -> tuple[ast.ValidDecl, ...]:
        return conds

    def valid_cond(self, meta: Meta, path: tuple[ast.Ident, ...], op: Token,
                   bound: ast.Number | ast.String | ast.Bool) -> ast.ValidDecl:
        return ast.ValidDecl(path, str(op), bound, self._span(meta))

    def command_decl(self, meta: Meta, name: Token, type_: Token, topic: Token,
                     qos: ast.QosDecl | None, motion: ast.MotionDecl | None,
                     selects: ast.Ident | None) -> ast.CommandDecl:
        return ast.CommandDecl(self._ident(name), self._ident(type_), self._ident(topic), "",
                               self._span(meta), qos, motion, selects)

    def motion(self, meta: Meta, role: Token, path: tuple[ast.Ident, ...] | None,
               range_: ast.ParamRange | None) -> ast.MotionDecl:
        return ast.MotionDecl(self._ident(role), path or (), self._span(meta), range_)

    def selects(self, meta: Meta, field: Token) -> ast.Ident:
        return self._ident(field)

    def monitor_decl(self, meta: Meta, name: Token, *answers: Token) -> ast.MonitorDecl:
        return ast.MonitorDecl(self._ident(name), tuple(self._ident(a) for a in answers), "",
                               self._span(meta))

    def element_kind(self, meta: Meta, *names: Token) -> ast.ElementKindDecl:
        return ast.ElementKindDecl(tuple(self._ident(n) for n in names), "", self._span(meta))

    def qos(self, meta: Meta, *items: Any) -> ast.QosDecl:
        # `qos NAME [settings]` or `qos settings`: the profile token, if any, comes first.
        profile = self._ident(items[0]) if items and isinstance(items[0], Token) else None
        settings = next((i for i in items if isinstance(i, tuple)), ())
        return ast.QosDecl(profile, settings, self._span(meta))

    def qos_settings(self, meta: Meta, *settings: ast.QosSetting) -> tuple[ast.QosSetting, ...]:
        return settings

    def qos_setting(self, meta: Meta, name: Token, value: Token) -> ast.QosSetting:
        return ast.QosSetting(self._ident(name), self._ident(value), self._span(meta))

    def where(self, meta: Meta, expr: ast.Expr) -> ast.Expr:
        return expr

    # ---- behaviours
    def behaviour(self, meta: Meta, kind: Token, name: Token, *members: Any) -> ast.Behaviour:
        single: dict[str, Any] = {}
        repeated: list[tuple[str, Span]] = []
        for key, value, span in (m for m in members if isinstance(m, _Single)):
            if key in single:
                repeated.append((key, span))
            else:
                single[key] = value

        def only(cls: type) -> tuple[Any, ...]:
            return tuple(m for m in members if isinstance(m, cls))

        return ast.Behaviour(
            kind="task" if str(kind) == "task" else "behaviour",
            name=self._ident(name),
            doc=single.get("doc", ""),
            activate=single.get("activate"),
            priority=single.get("priority"),
            deadline=single.get("deadline"),
            forever=single.get("forever", False),
            params=only(ast.ParamDecl),
            variables=only(ast.VarDecl),
            inputs=only(ast.InputDecl),
            states=only(ast.State),
            joins=only(ast.Join),
            properties=tuple(m for m in members
                             if isinstance(m, (ast.NeverProp, ast.NeverSendProp,
                                               ast.LeadsToProp))),
            span=self._span(meta),
            finally_actions=single.get("finally", ()),
            repeated=tuple(repeated),
            autostart=single.get("autostart"),
            interruptible=single.get("interruptible"),
            uninterruptible=single.get("uninterruptible", ()),
        )

    def autostart(self, meta: Meta) -> _Single:
        return _Single("autostart", self._span(meta), self._span(meta))

    def interruptible(self, meta: Meta, by: ast.Interruptible) -> _Single:
        value = dataclasses.replace(by, span=self._span(meta))
        return _Single("interruptible", value, self._span(meta))

    def by_priority(self, meta: Meta) -> ast.Interruptible:
        return ast.Interruptible(True, (), self._span(meta))

    def by_names(self, meta: Meta, *names: Token) -> ast.Interruptible:
        return ast.Interruptible(False, tuple(self._ident(n) for n in names), self._span(meta))

    def uninterruptible(self, meta: Meta, *names: Token) -> _Single:
        return _Single("uninterruptible", tuple(self._ident(n) for n in names),
                       self._span(meta))

    def doc(self, meta: Meta, text: Token) -> _Single:
        return _Single("doc", _unquote(str(text)), self._span(meta))

    def finally_block(self, meta: Meta, actions: tuple[ast.Action, ...]) -> _Single:
        return _Single("finally", actions, self._span(meta))

    def activate(self, meta: Meta, event: Token, guard: ast.Expr | None,
                 passing: tuple[ast.Arg, ...] | None) -> _Single:
        value = ast.Activate(self._ident(event), guard, passing or (), self._span(meta))
        return _Single("activate", value, self._span(meta))

    def passing(self, meta: Meta, *args: ast.Arg) -> tuple[ast.Arg, ...]:
        return args

    def priority_decl(self, meta: Meta, value: Token) -> _Single:
        return _Single("priority", int(value), self._span(meta))

    def deadline(self, meta: Meta, expr: ast.Expr) -> _Single:
        return _Single("deadline", expr, self._span(meta))

    def forever(self, meta: Meta) -> _Single:
        return _Single("forever", True, self._span(meta))

    def param(self, meta: Meta, name: Token, value: ast.Literal,
              range_: ast.ParamRange | None) -> ast.ParamDecl:
        return ast.ParamDecl(self._ident(name), value, self._span(meta), range_)

    def param_range(self, meta: Meta, low: ast.Literal, high: ast.Literal) -> ast.ParamRange:
        return ast.ParamRange(low, high, self._span(meta))

    def var_decl(self, meta: Meta, name: Token, value: ast.Literal) -> ast.VarDecl:
        return ast.VarDecl(self._ident(name), value, self._span(meta))

    def input_decl(self, meta: Meta, name: Token, type_: Token) -> ast.InputDecl:
        return ast.InputDecl(self._ident(name), self._ident(type_), self._span(meta))

    def state(self, meta: Meta, initial: Token | None, name: Token,
              body: tuple[tuple[ast.Action, ...], tuple[ast.OnClause, ...]] | None) -> ast.State:
        entry, clauses = body or ((), ())
        return ast.State(self._ident(name), initial is not None, entry, clauses, self._span(meta))

    def state_body(self, meta: Meta, *items: Any
                   ) -> tuple[tuple[ast.Action, ...], tuple[ast.OnClause, ...]]:
        entry: list[ast.Action] = []
        for item in items:
            if isinstance(item, _Entry):
                entry.extend(item.actions)
        return tuple(entry), tuple(i for i in items if isinstance(i, ast.OnClause))

    def entry(self, meta: Meta, actions: tuple[ast.Action, ...]) -> _Entry:
        return _Entry(actions)

    def on_clause(self, meta: Meta, trigger: ast.Trigger, guard: ast.Expr | None,
                  transfer: tuple[ast.Ident, ...] | _Stay, priority: int | None,
                  name: ast.Ident | None, actions: tuple[ast.Action, ...] | None) -> ast.OnClause:
        stay = isinstance(transfer, _Stay)
        return ast.OnClause(trigger, guard, () if stay else transfer,  # type: ignore[arg-type]
                            priority, name, actions or (), self._span(meta), stay=stay)

    def stay(self, meta: Meta) -> _Stay:
        return _Stay()

    def abort_clause(self, meta: Meta, clause: ast.OnClause) -> ast.OnClause:
        return dataclasses.replace(clause, abort=True, span=self._span(meta))

    def join(self, meta: Meta, sources: tuple[ast.Ident, ...], clause: ast.OnClause) -> ast.Join:
        return ast.Join(sources, clause, self._span(meta))

    def join_sources(self, meta: Meta, *names: Token) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(n) for n in names)

    def guard(self, meta: Meta, expr: ast.Expr) -> ast.Expr:
        return expr

    def clause_priority(self, meta: Meta, value: Token) -> int:
        return int(value)

    def clause_name(self, meta: Meta, name: Token) -> ast.Ident:
        return self._ident(name)

    def targets(self, meta: Meta, *targets: ast.Ident) -> tuple[ast.Ident, ...]:
        return targets

    def target(self, meta: Meta, name: Token) -> ast.Ident:
        return self._ident(name)

    def message_trigger(self, meta: Meta, event: Token) -> ast.MessageTrig:
        return ast.MessageTrig(self._ident(event), self._span(meta))

    def current_trigger(self, meta: Meta, event: Token) -> ast.MessageTrig:
        return ast.MessageTrig(self._ident(event), self._span(meta), current=True)

    def timeout_trigger(self, meta: Meta, timer: Token) -> ast.TimeoutTrig:
        return ast.TimeoutTrig(self._ident(timer), self._span(meta))

    def ended_trigger(self, meta: Meta, net: Token) -> ast.EndedTrig:
        return ast.EndedTrig(self._ident(net), self._span(meta))

    def immediate_trigger(self, meta: Meta) -> ast.ImmediateTrig:
        return ast.ImmediateTrig(self._span(meta))

    # ---- actions
    def action_block(self, meta: Meta, *actions: ast.Action) -> tuple[ast.Action, ...]:
        return actions

    def send(self, meta: Meta, command: Token,
             fields: tuple[ast.FieldValue, ...] | None) -> ast.Send:
        return ast.Send(self._ident(command), fields or (), self._span(meta))

    def field_values(self, meta: Meta, *fields: ast.FieldValue) -> tuple[ast.FieldValue, ...]:
        return fields

    def field_value(self, meta: Meta, path: tuple[ast.Ident, ...],
                    value: ast.Expr) -> ast.FieldValue:
        return ast.FieldValue(path, value, self._span(meta))

    def set_global(self, meta: Meta, name: Token, value: ast.Expr) -> ast.SetVar:
        return ast.SetVar(self._ident(name), value, self._span(meta))

    def start_timer(self, meta: Meta, timer: Token, seconds: ast.Expr) -> ast.StartTimer:
        return ast.StartTimer(self._ident(timer), seconds, self._span(meta))

    def cancel_timer(self, meta: Meta, timer: Token) -> ast.CancelTimer:
        return ast.CancelTimer(self._ident(timer), self._span(meta))

    def run(self, meta: Meta, net: Token, args: tuple[ast.Arg, ...] | None,
            mode: Token | None) -> ast.Run:
        return ast.Run(self._ident(net), args or (),
                       "serial" if mode is not None and str(mode) == "serial" else "parallel",
                       self._span(meta))

    def run_args(self, meta: Meta, *args: ast.Arg) -> tuple[ast.Arg, ...]:
        return args

    def kill(self, meta: Meta, net: Token) -> ast.Kill:
        return ast.Kill(self._ident(net), self._span(meta))

    def arg(self, meta: Meta, name: Token, value: ast.Expr) -> ast.Arg:
        return ast.Arg(self._ident(name), value, self._span(meta))

    def dotted(self, meta: Meta, *names: Token) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(n) for n in names)

    # ---- properties
    def property(self, meta: Meta, name: Token, body: Any) -> ast.PropertyDecl:
        # The body was built without its name; attach name and the whole span here.
        prop: ast.PropertyDecl = dataclasses.replace(body, name=self._ident(name),
                                                     span=self._span(meta))
        return prop

    def never(self, meta: Meta, formula: ast.StateFormula) -> ast.NeverProp:
        return ast.NeverProp(_NO_NAME, formula, self._span(meta))

    def never_send(self, meta: Meta, command: Token, after: tuple[ast.Ident, ...],
                   until: tuple[ast.Ident, ...]) -> ast.NeverSendProp:
        return ast.NeverSendProp(_NO_NAME, self._ident(command), after, until, self._span(meta))

    def leads_to(self, meta: Meta, after: Token, reach: Token, before: Token) -> ast.LeadsToProp:
        return ast.LeadsToProp(_NO_NAME, self._ident(after), self._ident(reach),
                               self._ident(before), self._span(meta))

    def name_list(self, meta: Meta, *names: Token) -> tuple[ast.Ident, ...]:
        return tuple(self._ident(n) for n in names)

    def sf_either(self, meta: Meta, left: ast.StateFormula,
                  right: ast.StateFormula) -> ast.SfOr:
        return ast.SfOr(left, right, self._span(meta))

    def sf_both(self, meta: Meta, left: ast.StateFormula, right: ast.StateFormula) -> ast.SfAnd:
        return ast.SfAnd(left, right, self._span(meta))

    def sf_negate(self, meta: Meta, operand: ast.StateFormula) -> ast.SfNot:
        return ast.SfNot(operand, self._span(meta))

    def sf_marked(self, meta: Meta, state: Token) -> ast.SfMarked:
        return ast.SfMarked(self._ident(state), self._span(meta))

    # ---- expressions
    def binary(self, meta: Meta, left: ast.Expr, op: Token, right: ast.Expr) -> ast.BinaryOp:
        return ast.BinaryOp(str(op), left, right, self._span(meta))

    def unary(self, meta: Meta, op: Token, operand: ast.Expr) -> ast.Expr:
        if str(op) == "+":
            return operand
        return ast.UnaryOp(str(op), operand, self._span(meta))

    def name_ref(self, meta: Meta, parts: tuple[ast.Ident, ...]) -> ast.Name:
        return ast.Name(parts, self._span(meta))

    def call(self, meta: Meta, fn: Token, args: tuple[ast.Expr, ...] | None) -> ast.CallExpr:
        return ast.CallExpr(self._ident(fn), args or (), self._span(meta))

    def call_args(self, meta: Meta, *args: ast.Expr) -> tuple[ast.Expr, ...]:
        return args

    def number(self, meta: Meta, tok: Token) -> ast.Number:
        text = str(tok)
        value: int | float = float(text) if any(c in text for c in ".eE") else int(text)
        return ast.Number(value, _token_span(self.file, tok))

    def string(self, meta: Meta, tok: Token) -> ast.String:
        return ast.String(_unquote(str(tok)), _token_span(self.file, tok))

    def true(self, meta: Meta, tok: Token) -> ast.Bool:
        return ast.Bool(True, _token_span(self.file, tok))

    def false(self, meta: Meta, tok: Token) -> ast.Bool:
        return ast.Bool(False, _token_span(self.file, tok))


_NO_NAME = ast.Ident("", Span.point("", 1, 1))


@dataclass(frozen=True, slots=True)
class _Single:
    """A behaviour member allowed once (doc, activate, priority, ...), before assembly."""

    key: str
    value: Any
    span: Span

    def __iter__(self) -> Any:
        return iter((self.key, self.value, self.span))


@dataclass(frozen=True, slots=True)
class _Stay:
    """`stay` in a clause, before the clause is assembled."""


@dataclass(frozen=True, slots=True)
class _Entry:
    actions: tuple[ast.Action, ...]
