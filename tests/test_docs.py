"""The documentation's examples are real: the tutorial's rule compiles and errs as shown."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from rulecore import netmodel as nm
from rulecore.diagnostics import SourceCache, render
from rulelang.compiler.compile import compile_paths

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"


def blocks(doc: Path, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", doc.read_text(), flags=re.DOTALL)


def file_blocks(doc: Path) -> dict[str, str]:
    """The examples that are whole rule files of their own: ```rulelang file=NAME.rl"""
    return dict(re.findall(r"```rulelang file=(\S+)\n(.*?)```", doc.read_text(),
                           flags=re.DOTALL))


@pytest.fixture
def rules(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "rules", tmp_path / "rules")
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    return tmp_path / "rules"


def test_the_tutorial_rule_compiles_into_the_selector(rules: Path) -> None:
    (rules / "school_zone.rl").write_text("".join(blocks(DOCS / "tutorial.md", "rulelang")))
    result = compile_paths([rules])
    assert result.ok, [str(d) for d in result.diagnostics]
    selector = next(n for n in result.nets if n.name == "selector")
    for name in ("activate_school_zone", "school_zone_ended", "school_zone_timeout"):
        selector.transition(nm.transition_id("selector", name))


def test_the_tutorials_sub_net_task_and_preempting_behaviour_compile_and_check_clean(
        rules: Path) -> None:
    from rulelang.analysis.checker import check_nets

    files = file_blocks(DOCS / "tutorial.md")
    assert set(files) == {"tell_user.rl", "level_crossing.rl"}
    for name, text in files.items():
        (rules / name).write_text(text)
    result = compile_paths([rules])
    assert result.ok, [str(d) for d in result.diagnostics]
    selector = next(n for n in result.nets if n.name == "selector")
    activate = selector.transition(nm.transition_id("selector", "activate_level_crossing"))
    (kill,) = [a for a in activate.actions if isinstance(a, nm.KillNet)]
    assert kill.net == "overtaking" and kill.unless is not None
    assert "tell_user" not in [n.name for n in result.nets if n.autostart]
    found = check_nets(list(result.nets)).diagnostics
    assert [str(d) for d in found if d.severity in ("error", "warning")] == []
    # written but run by no net, the sub-net task is reported
    (rules / "level_crossing.rl").unlink()
    alone = check_nets(list(compile_paths([rules]).nets)).diagnostics
    assert [(d.code, d.net) for d in alone if d.code == "net-never-started"] == [
        ("net-never-started", "tell_user")]


def test_the_tutorial_shows_the_error_the_compiler_really_prints(
        rules: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = "".join(blocks(DOCS / "tutorial.md", "rulelang")).replace(
        "on pedestrian -> stopped", "on pedestrain -> stopped")
    (rules / "school_zone.rl").write_text(text)
    monkeypatch.chdir(rules.parent)
    (diag,) = compile_paths([Path("rules")]).diagnostics
    shown = blocks(DOCS / "tutorial.md", "text")[-1].strip("\n")
    assert render(diag, SourceCache({"rules/school_zone.rl": text})) == shown


@pytest.mark.parametrize("block", blocks(DOCS / "language.md", "rulelang"))
def test_every_reference_example_parses_as_a_fragment(block: str) -> None:
    from rulelang.language.parser import parse

    text = block.replace("...", "")
    if not text.lstrip().startswith(("interface", "import", "behaviour", "task")):
        text = "behaviour b {\n" + text + "\n}\n"
    if text.count("{") > text.count("}"):
        text += "}\n" * (text.count("{") - text.count("}"))
    assert parse(text, "example.rl").diagnostics == []


def test_the_diagrams_in_the_docs_are_those_of_the_committed_nets(tmp_path: Path) -> None:
    from rulelang import cli

    assert cli.main(["diagram", str(ROOT / "generated_nets"), "-o", str(tmp_path)]) == 0
    shipped = sorted((DOCS / "pictures" / "diagrams").glob("*.svg"))
    assert shipped, "no diagrams under docs/pictures/diagrams"
    stale = [p.name for p in shipped if p.read_bytes() != (tmp_path / p.name).read_bytes()]
    assert stale == [], f"rerun scripts/docs_pictures.py: {stale} differ from the nets"


def test_the_readme_shows_the_error_the_compiler_really_prints(
        rules: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = (rules / "crosswalk.rl").read_text().replace("on pedestrian -> stop",
                                                         "on pedestrain -> stop", 1)
    (rules / "crosswalk.rl").write_text(text)
    monkeypatch.chdir(rules.parent)
    (diag,) = compile_paths([Path("rules")]).diagnostics
    readme = (ROOT / "README.md").read_text()
    shown = re.findall(r"```text\n(.*?)```", readme, flags=re.DOTALL)[-1].strip("\n")
    assert render(diag, SourceCache({"rules/crosswalk.rl": text})) == shown


def _table_rows(text: str, header: str) -> list[list[str]]:
    """The rows of the markdown table whose header line starts with `header`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_the_car_interface_in_contracts_md_is_the_one_in_car_rl() -> None:
    from rulelang.compiler.compile import compile_paths as compile_rules

    interface = compile_rules([ROOT / "rules"]).interface
    text = (DOCS / "contracts.md").read_text()
    events = {}
    for name, topic, type_, _ in _table_rows(text, "| event | topic"):
        for one in name.split(","):
            events[one.strip()] = (topic, type_)
    commands = {name: (topic, type_.split(" (")[0])
                for name, topic, type_ in _table_rows(text, "| command | topic")}
    assert events == {n: (e.topic, e.type) for n, e in interface.events.items()}
    assert commands == {n: (c.topic, c.type) for n, c in interface.commands.items()}
