"""The language server on pygls: documents in, diagnostics out; hover, definition, completion,
symbols and rename answered from the last analysis (`rulelang.lsp.features`).

An edit schedules an analysis (compile + check) a moment later, so typing is not slowed by
compiles of half-written lines; analyses run one at a time in one worker thread (the
solver is not shared between threads) and only the newest edit's result is published.
Requests never compile: they read the last analysis of a document that parsed, and the
editor's current text.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from lsprotocol import types as lsp
from pygls.lsp.server import LanguageServer

from rulecore.diagnostics import Diagnostic, Span
from rulelang import __version__
from rulelang.compiler.inputs import RULE_SUFFIX
from rulelang.lsp import features
from rulelang.lsp.documents import Analysis, analyse

DEBOUNCE_SECONDS = 0.25
_SEVERITY = {"error": lsp.DiagnosticSeverity.Error, "warning": lsp.DiagnosticSeverity.Warning,
             "note": lsp.DiagnosticSeverity.Information}
_COMPLETION_KIND = {"event": lsp.CompletionItemKind.Event,
                    "field": lsp.CompletionItemKind.Field,
                    "state": lsp.CompletionItemKind.EnumMember,
                    "command": lsp.CompletionItemKind.Function,
                    "param": lsp.CompletionItemKind.Constant,
                    "variable": lsp.CompletionItemKind.Variable,
                    "input": lsp.CompletionItemKind.Variable,
                    "monitor": lsp.CompletionItemKind.Value,
                    "kind": lsp.CompletionItemKind.Value,
                    "keyword": lsp.CompletionItemKind.Keyword}
_SYMBOL_KIND = {"behaviour": lsp.SymbolKind.Class, "task": lsp.SymbolKind.Class,
                "interface": lsp.SymbolKind.Interface, "state": lsp.SymbolKind.EnumMember,
                "param": lsp.SymbolKind.Constant, "property": lsp.SymbolKind.Boolean,
                "event": lsp.SymbolKind.Event, "command": lsp.SymbolKind.Function}


class RuleServer:
    """The server's state and its handlers (bound methods, registered in `build_server`):
    the pygls server it answers through is `ls`."""

    def __init__(self, ls: LanguageServer) -> None:
        self.ls = ls
        self.analyses: dict[str, Analysis] = {}  # uri -> the last analysis that parsed
        self.pending: dict[str, asyncio.Task[None]] = {}
        self.published: dict[str, set[str]] = {}  # document uri -> uris it published to
        self.worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rulelang-lsp")


def to_range(span: Span) -> lsp.Range:
    """A compiler span (1-based, end column included) as an LSP range (0-based, end
    excluded)."""
    return lsp.Range(lsp.Position(span.line - 1, span.col - 1),
                     lsp.Position(span.end_line - 1, max(span.end_col, span.col)))


def to_diagnostic(d: Diagnostic) -> lsp.Diagnostic:
    """The compiler's diagnostic with its code, and its help and notes below the message."""
    span = d.span or Span.point("", 1, 1)
    extra = ([f"help: {d.help}"] if d.help else []) + [f"note: {n}" for n in d.notes]
    return lsp.Diagnostic(to_range(span), "\n".join([d.message, *extra]),
                          severity=_SEVERITY.get(d.severity, lsp.DiagnosticSeverity.Error),
                          code=d.code, source="rulelang")


def _uri(path: Path) -> str:
    return path.resolve().as_uri()


def _path(uri: str) -> Path:
    from pygls.uris import to_fs_path

    return Path(to_fs_path(uri) or uri)


# --------------------------------------------------------------------------- documents


def _open_texts(st: RuleServer) -> dict[Path, str]:
    docs = st.ls.workspace.text_documents.items()
    return {_path(uri).resolve(): doc.source for uri, doc in docs if uri.endswith(RULE_SUFFIX)}


async def _analyse_later(st: RuleServer, uri: str, delay: float) -> None:
    await asyncio.sleep(delay)
    doc = st.ls.workspace.get_text_document(uri)
    text = doc.source
    an = await asyncio.get_running_loop().run_in_executor(
        st.worker, analyse, _path(uri), text, _open_texts(st))
    if st.ls.workspace.get_text_document(uri).source != text:
        return  # edited meanwhile: the newer analysis publishes
    if an.tree is not None or uri not in st.analyses:
        st.analyses[uri] = an
    else:  # keep the names of the last text that parsed, with the new findings
        st.analyses[uri].diagnostics = an.diagnostics
    _publish(st, uri, an)


def _publish(st: RuleServer, uri: str, an: Analysis) -> None:
    targets = {_uri(p): [to_diagnostic(d) for d in ds] for p, ds in an.diagnostics.items()}
    targets.setdefault(uri, [])
    for stale in st.published.get(uri, set()) - set(targets):
        targets[stale] = []  # a file with findings before, none now
    for target, diags in targets.items():
        st.ls.text_document_publish_diagnostics(lsp.PublishDiagnosticsParams(target, diags))
    st.published[uri] = {t for t, d in targets.items() if d}


def schedule(st: RuleServer, uri: str, delay: float = DEBOUNCE_SECONDS) -> None:
    old = st.pending.pop(uri, None)
    if old is not None:
        old.cancel()
    st.pending[uri] = asyncio.ensure_future(_analyse_later(st, uri, delay))


def did_open(st: RuleServer, params: lsp.DidOpenTextDocumentParams) -> None:
    schedule(st, params.text_document.uri, 0.0)


def did_change(st: RuleServer, params: lsp.DidChangeTextDocumentParams) -> None:
    schedule(st, params.text_document.uri)
    # A change to an interface changes what every open rule means.
    for other in list(st.analyses):
        if other != params.text_document.uri:
            schedule(st, other)


def did_save(st: RuleServer, params: lsp.DidSaveTextDocumentParams) -> None:
    schedule(st, params.text_document.uri, 0.0)


def did_close(st: RuleServer, params: lsp.DidCloseTextDocumentParams) -> None:
    uri = params.text_document.uri
    task = st.pending.pop(uri, None)
    if task is not None:
        task.cancel()
    st.analyses.pop(uri, None)


# --------------------------------------------------------------------------- requests


def _position(params: Any) -> tuple[str, int, int]:
    pos: lsp.Position = params.position
    return params.text_document.uri, pos.line + 1, pos.character + 1


def hover(st: RuleServer, params: lsp.HoverParams) -> lsp.Hover | None:
    uri, line, col = _position(params)
    an = st.analyses.get(uri)
    text = None if an is None else features.hover(an, line, col)
    if text is None:
        return None
    return lsp.Hover(lsp.MarkupContent(lsp.MarkupKind.Markdown, text))


def definition(st: RuleServer, params: lsp.DefinitionParams) -> list[lsp.Location]:
    uri, line, col = _position(params)
    an = st.analyses.get(uri)
    if an is None:
        return []
    return [lsp.Location(_uri(loc.path), to_range(loc.span))
            for loc in features.definition(an, line, col)]


def completion(st: RuleServer, params: lsp.CompletionParams) -> lsp.CompletionList:
    uri, line, col = _position(params)
    an = st.analyses.get(uri)
    if an is None:
        return lsp.CompletionList(is_incomplete=False, items=[])
    text = st.ls.workspace.get_text_document(uri).source
    items = [lsp.CompletionItem(c.label, kind=_COMPLETION_KIND.get(c.kind),
                                detail=c.detail or c.kind)
             for c in features.completion(an, text, line, col)]
    return lsp.CompletionList(is_incomplete=False, items=items)


def code_action(st: RuleServer, params: lsp.CodeActionParams) -> list[lsp.CodeAction]:
    """A quick fix per diagnostic whose help proposes a name (`did you mean 'pedestrian'?`):
    replace what the diagnostic points at with it."""
    uri = params.text_document.uri
    out = []
    for d in params.context.diagnostics:
        if d.source != "rulelang":
            continue
        fix = features.quick_fix(d.message)
        if fix is None:
            continue
        edit = lsp.WorkspaceEdit(changes={uri: [lsp.TextEdit(d.range, fix)]})
        out.append(lsp.CodeAction(f"Change to '{fix}'", kind=lsp.CodeActionKind.QuickFix,
                                  diagnostics=[d], edit=edit, is_preferred=True))
    return out


def _symbol(s: features.Symbol) -> lsp.DocumentSymbol:
    return lsp.DocumentSymbol(s.name, _SYMBOL_KIND.get(s.kind, lsp.SymbolKind.Variable),
                              to_range(s.span), to_range(s.selection), detail=s.detail or None,
                              children=[_symbol(c) for c in s.children])


def document_symbol(st: RuleServer, params: lsp.DocumentSymbolParams
                    ) -> list[lsp.DocumentSymbol]:
    an = st.analyses.get(params.text_document.uri)
    return [] if an is None else [_symbol(s) for s in features.symbols(an)]


def rename(st: RuleServer, params: lsp.RenameParams) -> lsp.WorkspaceEdit | None:
    uri, line, col = _position(params)
    an = st.analyses.get(uri)
    if an is None:
        return None
    try:
        spans = features.rename_state(an, line, col, params.new_name)
    except features.RenameError as exc:
        raise ValueError(str(exc)) from None  # pygls answers it as the request's error
    return lsp.WorkspaceEdit(changes={uri: [lsp.TextEdit(to_range(s), params.new_name)
                                            for s in spans]})


# --------------------------------------------------------------------------- wiring


def build_server() -> LanguageServer:
    """The pygls server with every feature registered (calls, not decorators: the handlers
    stay plain typed functions of the state and the request)."""
    ls = LanguageServer("rulelang", __version__)
    state = RuleServer(ls)
    ls.feature(lsp.TEXT_DOCUMENT_DID_OPEN)(_bound(did_open, state))
    ls.feature(lsp.TEXT_DOCUMENT_DID_CHANGE)(_bound(did_change, state))
    ls.feature(lsp.TEXT_DOCUMENT_DID_SAVE)(_bound(did_save, state))
    ls.feature(lsp.TEXT_DOCUMENT_DID_CLOSE)(_bound(did_close, state))
    ls.feature(lsp.TEXT_DOCUMENT_HOVER)(_bound(hover, state))
    ls.feature(lsp.TEXT_DOCUMENT_DEFINITION)(_bound(definition, state))
    ls.feature(lsp.TEXT_DOCUMENT_COMPLETION,
               lsp.CompletionOptions(trigger_characters=[".", " ", '"', ">"]))(
        _bound(completion, state))
    ls.feature(lsp.TEXT_DOCUMENT_DOCUMENT_SYMBOL)(_bound(document_symbol, state))
    ls.feature(lsp.TEXT_DOCUMENT_RENAME)(_bound(rename, state))
    ls.feature(lsp.TEXT_DOCUMENT_CODE_ACTION, lsp.CodeActionOptions(
        code_action_kinds=[lsp.CodeActionKind.QuickFix]))(_bound(code_action, state))
    return ls


def _bound(handler: Callable[[RuleServer, Any], Any], state: RuleServer
           ) -> Callable[[Any], Any]:
    """`handler` with the state given: pygls passes only the request's params (a first
    parameter named `ls` would get its own server instead)."""
    def call(params: Any) -> Any:
        return handler(state, params)
    return call


def main() -> None:
    build_server().start_io()
