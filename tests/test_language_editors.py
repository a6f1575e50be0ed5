"""The editor files stay in step with the language: every keyword of the grammar is
highlighted by the TextMate grammar (VS Code) and the Vim syntax (Neovim), and the patterns
are valid regular expressions that colour a real rule file."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TM = ROOT / "editors" / "vscode" / "syntaxes" / "rulelang.tmLanguage.json"
VIM = ROOT / "editors" / "nvim" / "syntax" / "rulelang.vim"


def grammar_keywords() -> set[str]:
    text = (ROOT / "rulelang" / "language" / "grammar.lark").read_text()
    code = "\n".join(line.split("//")[0] for line in text.splitlines())
    return {w for w in re.findall(r'"([a-z]+)"', code)} | {"behaviour", "task", "initial",
                                                           "serial", "parallel", "END"}


def patterns(node: Any) -> list[str]:
    out: list[str] = []
    if isinstance(node, dict):
        out += [node[k] for k in ("match", "begin", "end") if isinstance(node.get(k), str)]
        for value in node.values():
            out += patterns(value)
    elif isinstance(node, list):
        for value in node:
            out += patterns(value)
    return out


def test_every_grammar_keyword_is_highlighted_in_vscode_and_neovim() -> None:
    compiled = [re.compile(p) for p in patterns(json.loads(TM.read_text()))]
    vim_words = set(re.findall(r"\w+", " ".join(
        line for line in VIM.read_text().splitlines() if line.startswith("syntax keyword"))))
    for word in sorted(grammar_keywords()):
        assert any(p.search(f" {word} x ") for p in compiled), f"{word!r}: no TextMate scope"
        assert word in vim_words, f"{word!r}: not in the Vim syntax"


def test_the_textmate_grammar_scopes_a_shipped_rule() -> None:
    grammar = json.loads(TM.read_text())
    text = (ROOT / "rules" / "crosswalk.rl").read_text()
    state = re.compile(grammar["repository"]["state"]["match"])
    assert {m.group(3) for m in state.finditer(text)} == {
        "watch_for_pedestrians", "follow_path", "reduce_speed", "stop"}
    kinds = re.compile(grammar["repository"]["type"]["match"])
    assert "rulelang_msgs/msg/RegulatoryElement" in {m.group(0) for m in kinds.finditer(text)}
