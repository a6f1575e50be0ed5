"""Fuzzing the parser and compiler: any text gives diagnostics, never another exception."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rulecore.diagnostics import Diagnostic, SourceCache, render_all
from rulelang.compiler.compile import compile_paths
from rulelang.language.parser import parse

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = {p.name: p.read_text() for p in sorted((ROOT / "rules").glob("*.rl"))}
EXAMPLES = int(os.environ.get("RULELANG_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=5000, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# Pieces of the language, so that mutations often stay close to valid rules.
TOKENS = ["state", "on", "->", "END", "{", "}", "(", ")", "when", "and", "or", "not", "==",
          "<", "send", "start", "timer", "after", "run", "kill", "entry", "param", "=",
          "initial", "behaviour", "task", "import", "car", "priority", "1", "2.5", '"x"',
          "pedestrian", "velocity.data", "element.id", "timeout", "end", "of", ",", ".",
          "\n", " ", "#", "as", "from", "property", "never", "reach", "before", "-"]


@pytest.fixture(scope="module")
def rules(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("fuzz")
    shutil.copytree(ROOT / "rules", root / "rules")
    (root / "interfaces").symlink_to(ROOT / "interfaces")
    return root / "rules"


def check(rules: Path, name: str, text: str) -> list[Diagnostic]:
    (rules / name).write_text(text, encoding="utf-8")
    try:
        result = compile_paths([rules / name])
    finally:
        (rules / name).write_text(SHIPPED.get(name, ""), encoding="utf-8")
    # Rendering must not fail either: it is what the user sees.
    render_all(result.diagnostics, SourceCache({k: v for k, v in result.sources.items()}))
    for d in result.diagnostics:
        assert d.code and d.message
        if d.span is not None:
            assert d.span.line >= 1 and d.span.col >= 1
    return result.diagnostics


@FUZZ
@given(st.text(max_size=400))
def test_arbitrary_text_gives_diagnostics_not_exceptions(text: str) -> None:
    result = parse(text, "fuzz.rl")
    assert result.file is not None or result.diagnostics


@FUZZ
@given(st.lists(st.sampled_from(TOKENS), max_size=80))
def test_token_soup_gives_diagnostics_not_exceptions(rules: Path, tokens: list[str]) -> None:
    check(rules, "soup.rl", "import car\nbehaviour soup {\n" + " ".join(tokens) + "\n}\n")


@st.composite
def mutated_rule(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(sorted(n for n in SHIPPED if n != "car.rl")))
    text = SHIPPED[name]
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(text)))
        j = min(len(text), i + draw(st.integers(0, 12)))
        kind = draw(st.sampled_from(["delete", "insert", "replace", "duplicate"]))
        if kind == "delete":
            text = text[:i] + text[j:]
        elif kind == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif kind == "replace":
            text = text[:i] + draw(st.text(max_size=6)) + text[j:]
        else:
            text = text[:i] + text[i:j] + text[i:]
    return name, text


@FUZZ
@given(mutated_rule())
def test_mutated_shipped_rules_give_diagnostics_not_exceptions(
        rules: Path, case: tuple[str, str]) -> None:
    name, text = case
    check(rules, name, text)


@FUZZ
@given(st.integers(0, 10_000))
def test_a_mutated_interface_never_crashes_the_rules_that_import_it(
        rules: Path, seed: int) -> None:
    text = SHIPPED["car.rl"]
    i = seed % len(text)
    check(rules, "car.rl", text[:i] + text[i + 1 + seed % 7:])


@pytest.mark.parametrize("guard", ["not " * 3000 + "true", " + ".join(["1"] * 200) + " > 0",
                                   "-" * 3000 + "1 > 0"], ids=["not", "plus", "minus"])
def test_deep_nesting_is_a_diagnostic_not_a_recursion_error(rules: Path, guard: str) -> None:
    diags = check(rules, "deep.rl", f"import car\ntask deep {{ forever\n  state s {{ on pose "
                                    f"when {guard} -> s }}\n}}\n")
    assert [d.code for d in diags] == ["expression-too-deep"]
