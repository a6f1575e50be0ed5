"""The run timeline: traces and dispatcher logs read into one run, and the figure drawn."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from lxml import etree
from review_runs import NETS, SHORT_STOP, simulate, write_mcap, write_trace

from dispatcher.deploy.loader import load_bundle
from dispatcher.sim.scenario import Simulation, parse_scenario
from rulecore.netmodel import Net
from rulelang import cli
from rulelang.tools import timeline
from rulelang.tools.diagram import load_nets

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def nets() -> list[Net]:
    return load_nets([NETS]).nets


@pytest.fixture(scope="module")
def records() -> list[dict[str, Any]]:
    """A real simulation of the scenario against the shipped nets."""
    return simulate(SHORT_STOP)


@pytest.fixture(scope="module")
def trace(records: list[dict[str, Any]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_trace(records, tmp_path_factory.mktemp("trace") / "short.jsonl")


@pytest.fixture(scope="module")
def mcap_log(records: list[dict[str, Any]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_mcap(records, tmp_path_factory.mktemp("log") / "short")


def _segments(run: timeline.Run, nets: list[Net], net: str) -> list[tuple[float, str]]:
    tl = timeline.build_timeline(run, nets)
    return [(round(s.t0, 3), s.label) for s in tl.segments if s.net == net]


def test_a_trace_gives_each_nets_states_over_time(trace: Path, nets: list[Net]) -> None:
    run = timeline.read_run(trace, nets)
    assert run.name == "short stop"
    assert _segments(run, nets, "start") == [(0.0, "wait"), (1.0, "wait_start"),
                                             (2.0, "run_start")]
    # the selector stays in `select` (a behaviour starting and ending fires beside it): the
    # behaviours run beside it, each in its own row
    assert _segments(run, nets, "selector")[0] == (2.0, "select")
    assert {label for _, label in _segments(run, nets, "selector")} == {"select"}
    stop = _segments(run, nets, "stop")
    assert [label for _, label in stop] == [
        "stop", "wait_for_safety", "wait_safe_merge", "follow_path"]
    tl = timeline.build_timeline(run, nets)
    assert [s.end for s in tl.segments if s.net == "stop"][-1] == "ended"
    assert tl.nets == ["stop", "selector", "start"]  # behaviours above the selector and start


def test_events_are_named_by_the_bindings_and_grouped_by_module(trace: Path,
                                                                nets: list[Net]) -> None:
    tl = timeline.build_timeline(timeline.read_run(trace, nets), nets)
    merges = [e for e in tl.events if e.module == "event_monitor"]
    # two not-safe merges a second apart are one mark; the safe merge fired a transition
    assert [(e.label, e.count) for e in merges] == [("not_safe_merge", 2), ("safe_merge", 1)]
    assert [e.fired for e in merges] == [False, True]
    assert tl.modules == ["event_monitor", "local_nav", "map_manager", "user_gui"]


def test_the_commanded_speed_follows_the_commands(trace: Path, nets: list[Net]) -> None:
    tl = timeline.build_timeline(timeline.read_run(trace, nets), nets)
    speeds = [v for _, v in tl.speed]
    # start: follow path 9; stop: stop at the line (0); after a safe merge: 3; END: 9 again
    assert speeds[0] == 9.0 and 0.0 in speeds
    assert speeds[speeds.index(0.0):] == [0.0, 3.0, 9.0]
    assert tl.velocity == [(6.0, 0.0)]


def test_a_dispatcher_log_reads_as_the_same_run(trace: Path, mcap_log: Path,
                                                nets: list[Net]) -> None:
    from_trace = timeline.read_run(trace, nets)
    from_log = timeline.read_run(mcap_log, nets)
    assert from_log.kind == "log" and not from_log.truncated
    for net in ("start", "selector", "stop"):
        a = [(round(t, 3), label) for t, label in _segments(from_trace, nets, net)]
        b = _segments(from_log, nets, net)  # the log's times count from its first record
        assert a == b, net
    assert [c.command for c in from_log.commands] == [c.command for c in from_trace.commands]
    assert [m.events for m in from_log.messages] == [m.events for m in from_trace.messages]


def test_a_cut_log_is_drawn_up_to_the_cut(mcap_log: Path, nets: list[Net],
                                          tmp_path: Path) -> None:
    data = next(mcap_log.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    run = timeline.read_run(cut, nets)
    assert run.truncated and run.changes
    timeline.render_timeline(timeline.build_timeline(run, nets), tmp_path / "cut.png")


def test_the_figure_is_written_as_png_and_as_svg_with_its_labels(trace: Path, nets: list[Net],
                                                                 tmp_path: Path) -> None:
    tl = timeline.build_timeline(timeline.read_run(trace, nets), nets)
    timeline.render_timeline(tl, tmp_path / "t.png")
    assert (tmp_path / "t.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    timeline.render_timeline(tl, tmp_path / "t.svg")
    root = etree.parse(str(tmp_path / "t.svg"), etree.XMLParser(resolve_entities=False))
    text = " ".join("".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text"))
    for label in ("start", "selector", "stop", "select", "wait_safe_merge", "safe_merge",
                  "speed (m/s)"):
        assert label in text


def test_the_command_draws_a_trace(trace: Path, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plot.png"
    assert cli.main(["timeline", str(trace), "-o", str(out), "--nets", str(NETS)]) == 0
    assert out.is_file()
    assert "changes over 20.0 s" in capsys.readouterr().out


def test_a_broken_trace_is_a_clear_error_naming_the_line(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"kind": "message", "t": 1.0, "topic": "/a/b"}\n{"kind": "fire", t: 2}\n')
    assert cli.main(["timeline", str(bad), "-o", str(tmp_path / "p.png")]) == 1
    err = capsys.readouterr().err
    assert "bad.jsonl:2" in err and "Traceback" not in err
    bad.write_text('{"kind": "fire", "t": "soon", "net": "x", "marking": []}\n')
    assert cli.main(["timeline", str(bad), "-o", str(tmp_path / "p.png")]) == 1
    assert "'t' must be a number" in capsys.readouterr().err


def test_the_shipped_stop_scenario_figure_is_the_one_in_the_docs(tmp_path: Path) -> None:
    scenario = REPO / "scenarios" / "stop_intersection.yaml"
    result = Simulation(load_bundle(NETS), parse_scenario(yaml.safe_load(
        scenario.read_text()))).run()
    path = tmp_path / "stop.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in result.records))
    # the SVG is deterministic (fixed hash salt, no date): the docs' figure must be this run's
    drawn = tmp_path / "stop.svg"
    assert cli.main(["timeline", str(path), "-o", str(drawn), "--nets", str(NETS)]) == 0
    shipped = REPO / "docs" / "pictures" / "timeline-stop-intersection.svg"
    assert drawn.read_bytes() == shipped.read_bytes(), "rerun scripts/docs_pictures.py"


@pytest.fixture(scope="module")
def log_with_a_dropped_input(records: list[dict[str, Any]],
                             tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The run as the node logs it when a malformed message arrives at 5 s: the bytes as
    received on the input topic, then the drop report; the log names its bundle."""
    return write_mcap(records, tmp_path_factory.mktemp("dropped") / "run", bundle=NETS,
                      malformed_at=5.0)


def test_a_log_holding_a_dropped_malformed_input_reads_as_the_same_run(
        log_with_a_dropped_input: Path, mcap_log: Path, nets: list[Net]) -> None:
    run = timeline.read_run(log_with_a_dropped_input, nets)
    clean = timeline.read_run(mcap_log, nets)
    assert run.undecodable == 1 and clean.undecodable == 0
    assert [(c.t, c.net, c.marking) for c in run.changes] == [
        (c.t, c.net, c.marking) for c in clean.changes]
    assert [m.topic for m in run.messages] == [m.topic for m in clean.messages]


def test_the_timeline_command_draws_a_log_holding_a_dropped_input_with_the_logs_nets(
        log_with_a_dropped_input: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)  # no ./generated_nets here: the nets come from the log
    out = tmp_path / "plot.svg"
    assert cli.main(["timeline", str(log_with_a_dropped_input), "-o", str(out)]) == 0
    captured = capsys.readouterr()
    assert "warning" not in captured.err, captured.err
    text = out.read_text()
    assert "safe_merge" in text  # an event name only the nets' bindings give


def test_without_nets_the_timeline_command_warns_that_it_names_no_events(
        mcap_log: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(["timeline", str(mcap_log), "-o", str(tmp_path / "plot.png")]) == 0
    err = capsys.readouterr().err
    assert "warning: no nets found" in err and "--nets" in err
