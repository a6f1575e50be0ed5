"""The language server, over a real LSP session: `rulelang lsp` spawned, JSON-RPC on stdio
(pygls's client), a copy of the shipped rules opened and edited as an editor would."""

from __future__ import annotations

import asyncio
import shutil
import sys
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import pytest
from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 60.0  # s: generous, the machine may be busy; nothing here measures speed


@pytest.fixture
def rules(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "rules", tmp_path / "rules")
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    return tmp_path / "rules"


class Session:
    """A client talking to a spawned `rulelang lsp`; diagnostics collected by uri."""

    def __init__(self, client: LanguageClient) -> None:
        self.client = client
        self.diagnostics: dict[str, list[lsp.Diagnostic]] = {}
        self.arrived = asyncio.Condition()
        self.versions: dict[str, int] = {}

    async def open(self, path: Path) -> str:
        uri = path.resolve().as_uri()
        self.versions[uri] = 1
        self.client.text_document_did_open(lsp.DidOpenTextDocumentParams(
            lsp.TextDocumentItem(uri, "rulelang", 1, path.read_text())))
        await self.wait_for(uri, lambda _: True)
        return uri

    async def change(self, uri: str, text: str) -> None:
        self.versions[uri] += 1
        self.diagnostics.pop(uri, None)
        self.client.text_document_did_change(lsp.DidChangeTextDocumentParams(
            lsp.VersionedTextDocumentIdentifier(self.versions[uri], uri),
            [lsp.TextDocumentContentChangeWholeDocument(text)]))

    async def wait_for(self, uri: str, ok: Callable[[list[lsp.Diagnostic]], bool]
                       ) -> list[lsp.Diagnostic]:
        async def arrived() -> list[lsp.Diagnostic]:
            async with self.arrived:
                await self.arrived.wait_for(
                    lambda: uri in self.diagnostics and ok(self.diagnostics[uri]))
                return self.diagnostics[uri]
        return await asyncio.wait_for(arrived(), TIMEOUT)


def run_session(rules: Path, body: Callable[[Session], Awaitable[Any]]) -> Any:
    async def main() -> Any:
        client = LanguageClient("rulelang-test", "1")
        session = Session(client)

        @client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
        async def published(params: lsp.PublishDiagnosticsParams) -> None:
            async with session.arrived:
                session.diagnostics[params.uri] = params.diagnostics
                session.arrived.notify_all()

        # The venv's command, whatever PATH says (make runs the tests without the venv on it).
        rulelang = str(Path(sys.executable).parent / "rulelang")
        await client.start_io(rulelang, "lsp", cwd=str(rules.parent))
        await asyncio.wait_for(client.initialize_async(lsp.InitializeParams(
            capabilities=lsp.ClientCapabilities(), root_uri=rules.parent.as_uri())), TIMEOUT)
        client.initialized(lsp.InitializedParams())
        try:
            return await body(session)
        finally:
            await asyncio.wait_for(client.shutdown_async(None), TIMEOUT)
            client.exit(None)
            await client.stop()

    return asyncio.run(main())


def position(path: Path, line_has: str, word: str) -> lsp.Position:
    for i, line in enumerate(path.read_text().splitlines()):
        if line_has in line:
            return lsp.Position(i, line.index(word, line.index(line_has)) + 1)
    raise AssertionError(f"{line_has!r} not in {path}")


def doc(uri: str) -> lsp.TextDocumentIdentifier:
    return lsp.TextDocumentIdentifier(uri)


def test_a_clean_rule_gets_no_diagnostics_and_a_mistake_gets_its_code_and_help(
        rules: Path) -> None:
    crosswalk = rules / "crosswalk.rl"

    async def body(s: Session) -> None:
        uri = await s.open(crosswalk)
        assert list(s.diagnostics[uri]) == []
        typo = crosswalk.read_text().replace("on pedestrian -> stop", "on pedestrain -> stop", 1)
        await s.change(uri, typo)
        (d,) = await s.wait_for(uri, lambda ds: bool(ds))
        assert (d.code, d.severity) == ("unknown-event", lsp.DiagnosticSeverity.Error)
        assert "help: did you mean 'pedestrian'?" in d.message
        line = typo.splitlines()[d.range.start.line]
        assert line[d.range.start.character:d.range.end.character] == "pedestrain"
        # The did-you-mean is a quick fix that puts the right name there.
        actions = await s.client.text_document_code_action_async(lsp.CodeActionParams(
            doc(uri), d.range, lsp.CodeActionContext([d])))
        (fix,) = actions or []
        assert isinstance(fix, lsp.CodeAction) and fix.edit is not None
        assert fix.edit.changes is not None
        assert list(fix.edit.changes[uri]) == [lsp.TextEdit(d.range, "pedestrian")]
        # The checker's findings come too: a state with no way out is a deadlock.
        await s.change(uri, crosswalk.read_text().replace(
            "    on no_pedestrian -> reduce_speed\n", ""))
        found = await s.wait_for(uri, lambda ds: bool(ds))
        assert "deadlock" in {str(d.code) for d in found}

    run_session(rules, body)


def test_hover_tells_an_events_type_a_parameters_range_and_a_states_transitions(
        rules: Path) -> None:
    crosswalk = rules / "crosswalk.rl"

    async def body(s: Session) -> list[str]:
        uri = await s.open(crosswalk)
        out = []
        for line_has, word in (("on pedestrian -> stop", "pedestrian"),
                               ("send reduce_speed(data = slow_speed)", "slow_speed"),
                               ("on pedestrian -> stop", "stop")):
            h = await s.client.text_document_hover_async(lsp.HoverParams(
                doc(uri), position(crosswalk, line_has, word)))
            assert h is not None and isinstance(h.contents, lsp.MarkupContent)
            out.append(h.contents.value)
        return out

    event, param, state = run_session(rules, body)
    assert "rulelang_msgs/msg/PedestrianReading" in event and "`present` (bool)" in event
    assert "`3.0`" in param and "range `0.5..10`" in param
    assert "on no_pedestrian -> reduce_speed" in state


def test_go_to_definition_reaches_states_the_interface_and_imports(rules: Path) -> None:
    crosswalk = rules / "crosswalk.rl"

    async def body(s: Session) -> list[list[lsp.Location]]:
        uri = await s.open(crosswalk)
        out = []
        for line_has, word in (("on pedestrian -> stop", "stop"),
                               ("on pedestrian -> stop", "pedestrian"),
                               ("send reduce_speed(data", "reduce_speed"),
                               ("import car", "car"),
                               ('monitor = "pedestrians", enable = true', "pedestrians")):
            found = await s.client.text_document_definition_async(lsp.DefinitionParams(
                doc(uri), position(crosswalk, line_has, word)))
            assert isinstance(found, list)
            out.append(found)
        return out

    state, event, command, imported, monitor = run_session(rules, body)
    car = (rules / "car.rl").resolve().as_uri()
    lines = crosswalk.read_text().splitlines()
    assert "state stop {" in lines[state[0].range.start.line]
    assert event[0].uri == car and command[0].uri == car
    car_lines = (rules / "car.rl").read_text().splitlines()
    assert car_lines[event[0].range.start.line].strip().startswith("event pedestrian :")
    assert car_lines[command[0].range.start.line].strip().startswith("command reduce_speed :")
    assert imported[0].uri == car
    assert car_lines[monitor[0].range.start.line].strip().startswith(
        "monitor pedestrians answers")


def test_completion_offers_fields_commands_states_and_events(rules: Path) -> None:
    crosswalk = rules / "crosswalk.rl"
    text = crosswalk.read_text()
    typing = text.replace("    on element_passed -> END\n  }\n\n  state reduce_speed",
                          "    on element_passed -> END\n    on element.\n  }\n\n"
                          "  state reduce_speed", 1)
    line = typing.splitlines().index("    on element.")

    async def body(s: Session) -> list[set[str]]:
        uri = await s.open(crosswalk)
        await s.change(uri, typing)  # half-written: the names come from the last analysis
        out = []
        for pos in (lsp.Position(line, len("    on element.")),):
            got = await s.client.text_document_completion_async(lsp.CompletionParams(
                doc(uri), pos))
            assert isinstance(got, lsp.CompletionList)
            out.append({i.label for i in got.items})
        for before in ("    entry { send ", "    on pedestrian -> ", "    on "):
            await s.change(uri, typing.replace("    on element.", before))
            got = await s.client.text_document_completion_async(lsp.CompletionParams(
                doc(uri), lsp.Position(line, len(before))))
            assert isinstance(got, lsp.CompletionList)
            out.append({i.label for i in got.items})
        return out

    fields, commands, states, events = run_session(rules, body)
    assert {"kind", "id", "distance", "position"} <= fields
    assert {"stop_at_line", "watch", "reduce_speed"} <= commands and "pedestrian" not in commands
    assert {"watch_for_pedestrians", "stop", "END"} <= states
    assert {"pedestrian", "no_pedestrian", "element_passed"} <= events


def test_symbols_and_the_rename_of_a_state_everywhere_it_is_named(rules: Path) -> None:
    crosswalk = rules / "crosswalk.rl"

    async def body(s: Session) -> tuple[Any, Any]:
        uri = await s.open(crosswalk)
        symbols = await s.client.text_document_document_symbol_async(
            lsp.DocumentSymbolParams(doc(uri)))
        edit = await s.client.text_document_rename_async(lsp.RenameParams(
            doc(uri), position(crosswalk, "state reduce_speed", "reduce_speed"), "slow_down"))
        return symbols, edit

    symbols, edit = run_session(rules, body)
    (behaviour,) = symbols
    assert behaviour.name == "crosswalk"
    assert {"watch_for_pedestrians", "follow_path", "reduce_speed", "stop"} <= {
        c.name for c in behaviour.children if c.kind == lsp.SymbolKind.EnumMember}
    (edits,) = edit.changes.values()
    lines = crosswalk.read_text().splitlines()
    for e in sorted(edits, key=lambda e: (e.range.start.line, e.range.start.character),
                    reverse=True):
        row = lines[e.range.start.line]
        assert row[e.range.start.character:e.range.end.character] == "reduce_speed"
        lines[e.range.start.line] = (row[:e.range.start.character] + e.new_text
                                     + row[e.range.end.character:])
    renamed = "\n".join(lines) + "\n"
    # The command of the same name is left alone; the renamed rule still compiles clean.
    assert "send reduce_speed(data = slow_speed)" in renamed and "state slow_down" in renamed
    assert "never stop and slow_down" in renamed
    crosswalk.write_text(renamed)
    from rulelang.compiler.compile import compile_paths

    result = compile_paths([rules])
    assert result.ok, [str(d) for d in result.diagnostics]
