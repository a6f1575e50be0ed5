"""The parser: rule text to typed AST, and syntax errors as diagnostics."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rulelang.language import ast
from rulelang.language.parser import parse

RULES = Path(__file__).resolve().parent.parent / "rules"


def _walk(node: object) -> list[object]:
    out = [node]
    if dataclasses.is_dataclass(node):
        for f in dataclasses.fields(node):
            out += _walk(getattr(node, f.name))
    elif isinstance(node, tuple):
        for item in node:
            out += _walk(item)
    return out


@pytest.mark.parametrize("path", sorted(RULES.glob("*.rl")), ids=lambda p: p.name)
def test_every_shipped_rule_parses_to_an_ast_without_lark_objects(path: Path) -> None:
    result = parse(path.read_text(), str(path))
    assert result.diagnostics == []
    assert result.file is not None
    nodes = _walk(result.file)
    assert not [n for n in nodes if type(n).__module__.startswith("lark")]
    assert all(n.span.line >= 1 for n in nodes if hasattr(n, "span"))  # type: ignore[attr-defined]


def test_ast_nodes_are_frozen_and_slotted() -> None:
    result = parse("behaviour b { state s }", "b.rl")
    assert result.file is not None
    b = result.file.units[0]
    assert isinstance(b, ast.Behaviour)
    with pytest.raises(dataclasses.FrozenInstanceError):
        b.doc = "x"  # type: ignore[misc]
    assert not hasattr(b, "__dict__")


def test_a_state_clause_records_trigger_guard_targets_and_actions() -> None:
    text = """behaviour b {
  state s {
    on velocity when velocity.data <= 0.1 -> t, u priority 2 as halted { start timer x after 1.5 }
  }
}"""
    result = parse(text, "b.rl")
    assert result.file is not None
    (state,) = result.file.units[0].states  # type: ignore[union-attr]
    (clause,) = state.clauses
    assert isinstance(clause.trigger, ast.MessageTrig)
    assert clause.trigger.event.name == "velocity"
    assert isinstance(clause.guard, ast.BinaryOp) and clause.guard.op == "<="
    assert [t.name for t in clause.targets] == ["t", "u"]
    assert clause.priority == 2 and clause.name is not None and clause.name.name == "halted"
    (action,) = clause.actions
    assert isinstance(action, ast.StartTimer) and action.timer.name == "x"
    assert clause.trigger.event.span.line == 3 and clause.trigger.event.span.col == 8


def test_operator_precedence_binds_comparison_tighter_than_and() -> None:
    result = parse("behaviour b { state s { on e when a + 2 * 3 < 4 and not c -> END } }", "b.rl")
    assert result.file is not None
    guard = result.file.units[0].states[0].clauses[0].guard  # type: ignore[union-attr]
    assert isinstance(guard, ast.BinaryOp) and guard.op == "and"
    cmp_ = guard.left
    assert isinstance(cmp_, ast.BinaryOp) and cmp_.op == "<"
    assert isinstance(cmp_.left, ast.BinaryOp) and cmp_.left.op == "+"
    assert isinstance(cmp_.left.right, ast.BinaryOp) and cmp_.left.right.op == "*"
    assert isinstance(guard.right, ast.UnaryOp) and guard.right.op == "not"


def test_a_missing_arrow_is_a_syntax_error_that_names_what_was_expected() -> None:
    result = parse("behaviour b {\n  state s {\n    on e END\n  }\n}\n", "b.rl")
    assert result.file is None
    (d,) = result.diagnostics
    assert d.code == "syntax-error"
    assert (d.span.line, d.span.col) == (3, 10)  # type: ignore[union-attr]
    assert "'->'" in (d.help or "")


def test_syntax_errors_on_several_lines_are_all_reported() -> None:
    text = "behaviour b {\n  state s {\n    on e END\n  }\n  param = 3\n  state t\n}\n"
    result = parse(text, "b.rl")
    assert [d.code for d in result.diagnostics] == ["syntax-error", "syntax-error"]
    assert [d.span.line for d in result.diagnostics] == [3, 5]  # type: ignore[union-attr]


def test_an_unterminated_string_is_reported_at_its_quote() -> None:
    result = parse('behaviour b {\n  doc "never closed\n}\n', "b.rl")
    (d,) = result.diagnostics
    assert d.code == "unterminated-string"
    assert (d.span.line, d.span.col) == (2, 7)  # type: ignore[union-attr]


def test_a_stray_character_is_a_bad_character_error() -> None:
    result = parse("behaviour b { state s { on e when a @ b -> END } }", "b.rl")
    (d,) = result.diagnostics
    assert d.code == "bad-character" and "@" in d.message


def test_an_empty_file_parses_to_nothing() -> None:
    result = parse("# only a comment\n", "x.rl")
    assert result.diagnostics == [] and result.file is not None
    assert result.file.units == ()


def test_a_parameter_may_declare_its_range_after_the_default() -> None:
    text = """behaviour b {
  param stop_distance = 30.0 in 5..60
  param gain = 0.5 in -1.5..2.5
  param tries = 3
}"""
    result = parse(text, "b.rl")
    assert result.file is not None and not result.diagnostics
    first, second, plain = result.file.units[0].params  # type: ignore[union-attr]
    assert first.range is not None and (first.range.low.value, first.range.high.value) == (5, 60)
    assert second.range is not None
    assert (second.range.low.value, second.range.high.value) == (-1.5, 2.5)
    assert plain.range is None
    assert (first.range.span.line, first.range.span.col) == (2, 30)
