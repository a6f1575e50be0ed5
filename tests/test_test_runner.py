"""`rulelang test`: every scenario played in parallel, the summary, JUnit XML, the exit code."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
from lxml import etree

from rulelang.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
NETS = ROOT / "generated_nets"
SHIPPED = sorted((ROOT / "scenarios").glob("*.yaml"))


@pytest.fixture
def suite(tmp_path: Path) -> Path:
    """A folder with two shipped scenarios, one failing and one that is no scenario."""
    folder = tmp_path / "scenarios"
    folder.mkdir()
    for name in ("stop_intersection.yaml", "speed_limit.yaml"):
        shutil.copy(ROOT / "scenarios" / name, folder / name)
    (folder / "fails.yaml").write_text(yaml.safe_dump({"name": "never follows", "steps": [
        {"expect": {"at": 1.0, "topic": "/local_nav/follow_path"}}]}))
    (folder / "broken.yaml").write_text("steps: [{at: -1, topic: /a}]\n")
    return folder


def junit(path: Path) -> etree._Element:
    return etree.parse(str(path)).getroot()


def test_every_shipped_scenario_passes_and_the_report_counts_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "junit.xml"
    assert main(["test", str(ROOT / "scenarios"), "--nets", str(NETS),
                 "--junit", str(report), "-j", "2"]) == 0
    out = capsys.readouterr().out
    assert f"{len(SHIPPED)} passed, 0 failed, 0 could not be played" in out
    root = junit(report)
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == (
        str(len(SHIPPED)), "0", "0")
    files = {c.get("file") for c in root.iter("testcase")}
    assert files == {str(ROOT / "scenarios" / p.name) for p in SHIPPED}


def test_a_failing_and_an_unplayable_scenario_fail_the_run_and_say_why(
        suite: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    report = tmp_path / "junit.xml"
    assert main(["test", str(suite), "--nets", str(NETS), "--junit", str(report)]) == 1
    out = capsys.readouterr().out
    assert "2 passed, 1 failed, 1 could not be played" in out
    assert "FAIL  never follows" in out and "it was never published" in out
    assert "ERROR broken" in out and "steps[0].at" in out
    cases = {c.get("name"): c for c in junit(report).iter("testcase")}
    (failure,) = cases["never follows"]
    assert failure.tag == "failure" and "never published" in (failure.text or "")
    (error,) = cases["broken"]
    assert error.tag == "error" and "steps[0].at" in (error.get("message") or "")
    assert len(cases["intersection with stop (paper 7.1.1)"]) == 0  # a pass has no children


def test_parallel_and_serial_runs_give_the_same_verdicts(
        suite: Path, capsys: pytest.CaptureFixture[str]) -> None:
    verdicts = []
    for jobs in ("1", "2"):
        main(["test", str(suite), "--nets", str(NETS), "-j", jobs])
        lines = capsys.readouterr().out.splitlines()
        verdicts.append(sorted(line.split("(")[0] for line in lines if line[:5].strip()
                               in ("ok", "FAIL", "ERROR")))
    assert verdicts[0] == verdicts[1] and len(verdicts[0]) == 4


def test_a_behaviours_own_scenario_beside_its_rule_is_played_on_the_fresh_rules(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rules = tmp_path / "rules"
    shutil.copytree(ROOT / "rules", rules)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    shutil.copy(ROOT / "scenarios" / "stop_intersection.yaml", rules / "stop.scenario.yaml")
    traces = tmp_path / "traces"
    assert main(["test", str(rules), "--traces", str(traces)]) == 0
    assert "1 passed, 0 failed" in capsys.readouterr().out
    assert (traces / "stop.scenario.jsonl").read_text().count('"kind": "fire"') > 5
    # The rules, not a generated folder: break the stop rule and the same scenario fails.
    stop = rules / "stop.rl"
    stop.write_text(stop.read_text().replace('next_element.kind == "stop"',
                                             'next_element.kind == "yield"'))
    assert main(["test", str(rules)]) == 1


def test_no_scenario_to_play_is_a_usage_error(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["test", str(tmp_path), "--nets", str(NETS)]) == 2
    assert "no scenarios found" in capsys.readouterr().err
    assert main(["test", str(tmp_path / "missing"), "--nets", str(NETS)]) == 2


def test_the_tutorials_scenario_passes_against_the_tutorials_rule(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import re

    text = (ROOT / "docs" / "tutorial.md").read_text()
    rules = tmp_path / "rules"
    shutil.copytree(ROOT / "rules", rules)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    rule = "".join(re.findall(r"```rulelang\n(.*?)```", text, flags=re.DOTALL))
    (rules / "school_zone.rl").write_text(rule)
    (scenario,) = re.findall(r"```yaml file=school_zone.scenario.yaml\n(.*?)```", text,
                             flags=re.DOTALL)
    (rules / "school_zone.scenario.yaml").write_text(scenario)
    assert main(["test", str(rules)]) == 0, capsys.readouterr().out
    assert "1 passed, 0 failed" in capsys.readouterr().out


def test_the_tutorials_level_crossing_scenario_passes_against_its_rules(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import re

    text = (ROOT / "docs" / "tutorial.md").read_text()
    rules = tmp_path / "rules"
    shutil.copytree(ROOT / "rules", rules)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    for name, body in re.findall(r"```(?:rulelang|yaml) file=(\S+)\n(.*?)```", text,
                                 flags=re.DOTALL):
        (rules / name).write_text(body)
    assert (rules / "level_crossing.scenario.yaml").is_file()
    code = main(["test", str(rules / "level_crossing.scenario.yaml"), "--rules", str(rules)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "1 passed, 0 failed" in out
