"""Scenarios on virtual time against the compiled rules (generated_nets/), and the CLI."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.sim.scenario import Result, ScenarioError, Simulation, load_scenario, parse_scenario
from rulelang.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
NETS = ROOT / "generated_nets"
SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


@pytest.fixture(scope="module")
def bundle() -> Bundle:
    b = load_bundle(NETS)
    assert not b.diagnostics, b.diagnostics
    return b


def play(bundle: Bundle, doc: dict[str, Any] | str, **kw: Any) -> Result:
    sc = parse_scenario(doc) if isinstance(doc, dict) else load_scenario(doc)
    return Simulation(bundle, sc, **kw).run()


def expectations(result: Result) -> list[dict[str, Any]]:
    return [r for r in result.records if r["kind"] == "expect"]


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_holds_against_the_compiled_rules(bundle: Bundle, path: Path) -> None:
    result = play(bundle, str(path))
    assert result.passed, "\n".join(result.failures)
    checked = expectations(result)
    assert len(checked) >= 6 and all(r["ok"] for r in checked)
    assert {r["what"] for r in checked} >= {"marking", "command"}


def test_the_papers_scenarios_and_the_extra_ones_are_all_there() -> None:
    assert {p.stem for p in SCENARIOS} >= {"stop_intersection", "roundabout",
                                           "crosswalk_pedestrians", "traffic_light",
                                           "overtaking", "selector_timeout"}


def test_a_wrong_expected_time_fails_with_a_report_naming_the_step(bundle: Bundle) -> None:
    path = ROOT / "scenarios" / "stop_intersection.yaml"
    doc = yaml.safe_load(path.read_text())
    index = next(i for i, s in enumerate(doc["steps"])
                 if s.get("expect", {}).get("data") == {"data": 3.0})
    doc["steps"][index]["expect"]["at"] = 31.0
    result = play(bundle, doc)
    assert not result.passed
    (failure,) = result.failures
    assert failure.startswith(f"steps[{index}] at 31 s: expected /local_nav/follow_path")
    assert "nearest on that topic: {'data': 3.0} at 32 s by stop" in failure


def test_a_wrong_marking_is_reported_with_the_actual_marking(bundle: Bundle) -> None:
    doc = yaml.safe_load((ROOT / "scenarios" / "crosswalk_pedestrians.yaml").read_text())
    doc["steps"].append({"expect_marking": {"at": 14.5, "net": "crosswalk",
                                            "marked": ["reduce_speed"]}})
    result = play(bundle, doc)
    step = len(doc["steps"]) - 1
    assert result.failures == [(f"steps[{step}] at 14.5 s: crosswalk should have marked "
                                "['reduce_speed']; it has [stop]")]


def test_the_selector_deadline_kills_the_behaviour_and_tells_the_user(bundle: Bundle) -> None:
    result = play(bundle, str(ROOT / "scenarios" / "selector_timeout.yaml"))
    killed = [r for r in result.records if r["kind"] == "status" and r["status"] == "killed"]
    assert [(r["net"], r["t"]) for r in killed] == [("crosswalk", 9.0)]
    errors = [r for r in result.records if r["kind"] == "command" and r["command"] == "user_error"]
    assert len(errors) == 1 and "crosswalk" in errors[0]["data"]["data"]
    assert errors[0]["net"] == "selector" and errors[0]["t"] == 9.0


def test_without_the_override_the_deadline_is_the_rules_default(bundle: Bundle) -> None:
    doc = yaml.safe_load((ROOT / "scenarios" / "selector_timeout.yaml").read_text())
    doc.pop("params")
    doc["until"] = 100
    result = play(bundle, doc)
    errors = [r["t"] for r in result.records if r.get("command") == "user_error"]
    assert errors == [4.0 + 90.0]


def test_reactions_play_the_car_and_are_marked_in_the_trace(bundle: Bundle) -> None:
    result = play(bundle, str(ROOT / "scenarios" / "stop_intersection.yaml"))
    reacted = [r for r in result.records if r["kind"] == "message" and r["origin"] == "reaction"]
    assert [(r["t"], r["topic"], r["data"]) for r in reacted] == [
        (pytest.approx(22.0), "/local_nav/velocity", {"data": 0.0})]


def test_the_simulation_is_deterministic(bundle: Bundle) -> None:
    path = str(ROOT / "scenarios" / "roundabout.yaml")
    assert play(bundle, path).records == play(bundle, path).records


def test_after_red_then_green_the_car_is_told_to_go_again(bundle: Bundle) -> None:
    doc = {"until": 12, "steps": [
        {"at": 0.5, "topic": "/user_gui/go_to_point", "data": {"pose": {}}},
        {"at": 1.0, "topic": "/user_gui/start"},
        {"at": 3.0, "topic": "/map_manager/next_element",
         "data": {"kind": "traffic_light", "id": 1, "distance": 30.0,
                  "position": {"x": 1.0, "y": 0.0, "z": 0.0}}},
        {"at": 4.0, "topic": "/event_monitor/traffic_light",
         "data": {"element_id": 1, "color": "red", "distance": 20.0}},
        {"at": 8.0, "topic": "/event_monitor/traffic_light",
         "data": {"element_id": 1, "color": "green", "distance": 1.0}},
    ]}
    result = play(bundle, doc)
    moves = [(r["t"], r["command"], r["net"]) for r in result.records
             if r["kind"] == "command" and r["command"] in ("follow_path", "reduce_speed")
             and r["t"] > 3.0]
    assert moves == [(8.0, "follow_path", "traffic_light")]


# --------------------------------------------------------------------------- scenario format


@pytest.mark.parametrize("doc, fragment", [
    ({"steps": [{"at": -1, "topic": "/a"}]}, "steps[0].at: -1 is less than the minimum of 0"),
    ({"steps": [{"at": "soon", "topic": "/a"}]}, "steps[0].at: 'soon' is not of type 'number'"),
    ({"steps": [{"at": 1, "topic": "a"}]}, "steps[0].topic: 'a' does not match '^/' (an "
                                           "absolute topic name"),
    ({"steps": [{"at": 1}]}, "steps[0]: 'topic' is a required property"),
    ({"steps": [{"at": 1, "topic": "/a", "data": 3}]}, "steps[0].data: 3 is not of type"),
    ({"steps": [{"at": 0, "every": 0, "until": 1, "topic": "/a"}]}, "steps[0].every: 0 is less"),
    ({"steps": [{"at": 0, "every": 1e-6, "until": 1e3, "topic": "/a"}]}, "the limit is"),
    ({"steps": [{"expect_marking": {"at": 1}}]},
     "steps[0].expect_marking: 'net' is a required property"),
    ({"steps": [{"expect": {"at": 1, "topic": "/a", "witin": 2}}]}, "'witin' was unexpected"),
    ({"stpes": []}, "('stpes' was unexpected)"),
    ({"reactions": [{"after": 1}]}, "reactions[0]: 'when' is a required property"),
    ([1, 2], "the scenario: [1, 2] is not of type 'object'"),
])
def test_a_bad_scenario_is_a_clear_error(doc: Any, fragment: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(doc)
    assert fragment in str(err.value)


def test_every_shipped_scenario_is_valid_under_the_documented_schema() -> None:
    import jsonschema

    schema = json.loads((ROOT / "dispatcher" / "sim" / "scenario.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    for path in sorted((ROOT / "scenarios").glob("*.yaml")):
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)


def test_a_yaml_1_1_on_key_still_names_a_reactions_trigger() -> None:
    sc = parse_scenario(yaml.safe_load("reactions:\n  - on: {topic: /a}\n    publish: {topic: /b}\n"))
    assert sc.reactions[0].topic == "/a"


def test_a_scenario_that_is_not_yaml_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("steps: [unclosed\n")
    with pytest.raises(ScenarioError, match="not valid YAML"):
        load_scenario(bad)


def test_repeated_steps_expand_to_evenly_spaced_messages() -> None:
    sc = parse_scenario({"steps": [{"at": 1.0, "every": 0.5, "until": 2.0, "topic": "/a"}]})
    assert [m.at for m in sc.messages] == [1.0, 1.5, 2.0]


# --------------------------------------------------------------------------- CLI


def test_simulate_prints_a_timeline_and_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["simulate", str(NETS), str(ROOT / "scenarios" / "crosswalk_pedestrians.yaml")])
    out = capsys.readouterr().out
    assert code == 0
    assert "   14.000  fire  crosswalk#3 follow_path_pedestrian (pedestrian) -> stop" in out
    assert "   14.000  cmd   stop_at_line /local_nav/stop_at" in out
    assert out.rstrip().endswith("passed")


def test_simulate_jsonl_is_one_json_record_per_line(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.jsonl"
    code = main(["simulate", str(NETS), str(ROOT / "scenarios" / "overtaking.yaml"),
                 "--format", "jsonl", "-o", str(trace)])
    assert code == 0
    records = [json.loads(line) for line in trace.read_text().splitlines()]
    kinds = {r["kind"] for r in records}
    assert kinds == {"scenario", "message", "fire", "command", "status", "receptivity",
                     "expect", "result"}
    assert records[0]["kind"] == "scenario" and records[-1]["kind"] == "result"
    times = [r["t"] for r in records[:-1]]
    assert times == sorted(times)
    assert all(set(r) >= {"kind", "t"} for r in records)


def test_simulate_jsonl_is_strict_json_with_non_finite_numbers_as_strings(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    trace = tmp_path / "trace.jsonl"
    main(["simulate", str(NETS), str(ROOT / "scenarios" / "impossible_values.yaml"),
          "--format", "jsonl", "-o", str(trace)])

    def refuse(token: str) -> float:
        raise AssertionError(f"bare {token} in the trace: not JSON")

    records = [json.loads(line, parse_constant=refuse)
               for line in trace.read_text().splitlines()]
    sent = [r["data"] for r in records if r["kind"] == "message"]
    assert {"distance": "NaN", "id": 7, "kind": "stop",
            "position": {"x": 100.0, "y": 0.0, "z": 0.0}} in sent
    assert any(d.get("distance") == "-Infinity" for d in sent)
    assert any(d.get("distance") == "Infinity" for d in sent)


def test_simulate_reports_failures_and_exits_1(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    sc = tmp_path / "fails.yaml"
    sc.write_text(yaml.safe_dump({"name": "fails", "steps": [
        {"expect": {"at": 1.0, "topic": "/local_nav/follow_path"}}]}))
    assert main(["simulate", str(NETS), str(sc), "--quiet"]) == 1
    out = capsys.readouterr().out
    assert "fails: FAILED (1)" in out and "it was never published" in out


def test_simulate_quiet_still_writes_the_whole_trace_to_the_output_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run.jsonl"
    sc = ROOT / "scenarios" / "stop_intersection.yaml"
    assert main(["simulate", str(NETS), str(sc), "--quiet", "--format", "jsonl",
                 "-o", str(out)]) == 0
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert records[0]["kind"] == "scenario"
    assert any(r["kind"] == "fire" and r["net"] == "stop" for r in records)
    assert capsys.readouterr().out.strip() == "intersection with stop (paper 7.1.1): passed"


def test_simulate_rejects_a_bad_scenario_or_params_with_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = tmp_path / "bad.yaml"
    sc.write_text("steps: 3\n")
    assert main(["simulate", str(NETS), str(sc)]) == 2
    assert "error[scenario-invalid]" in capsys.readouterr().err
    params = tmp_path / "params.yaml"
    params.write_text("crosswalk: {activation_distanse: 25}\n")
    ok = ROOT / "scenarios" / "crosswalk_pedestrians.yaml"
    assert main(["simulate", str(NETS), str(ok), "--params", str(params)]) == 2
    err = capsys.readouterr().err
    assert "net 'crosswalk' has no parameter 'activation_distanse'" in err
    assert "Traceback" not in err


def test_simulate_refuses_a_duration_set_to_zero_naming_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    params = tmp_path / "params.yaml"
    params.write_text("stop: {hold_time: -0.5}\n")
    ok = ROOT / "scenarios" / "stop_intersection.yaml"
    assert main(["simulate", str(NETS), str(ok), "--params", str(params)]) == 2
    err = capsys.readouterr().err
    assert "timer 'safety' waits -0.5 s (parameter hold_time = -0.5, set by the deployment " \
        "as stop.hold_time)" in err


def test_a_deployment_params_file_changes_the_behaviour(tmp_path: Path, bundle: Bundle) -> None:
    # with the crosswalk activating only within 10 m, the report at 28 m starts nothing
    params = {"crosswalk": {"activation_distance": 10.0}}
    result = play(bundle, str(ROOT / "scenarios" / "crosswalk_pedestrians.yaml"), params=params)
    assert not result.passed
    assert not any(r["kind"] == "status" and r["net"] == "crosswalk" for r in result.records)


# --------------------------------------------------------------------------- boundaries
# Issue 11, point 5: every shipped activation and threshold is decided at its bound as the
# traffic rule says it ("a stop sign at 30 m" starts the stop behaviour). Each case is played
# at the bound and just past it, on the shipped nets; the bound is read from the net's
# parameter, not written here, so a changed default is tested at its new value.

START = [{"at": 0.5, "topic": "/user_gui/go_to_point",
          "data": {"header": {"frame_id": "map"},
                   "pose": {"position": {"x": 300.0, "y": 0.0, "z": 0.0}}}},
         {"at": 1.0, "topic": "/user_gui/start"}]
AT_50 = {"x": 50.0, "y": 0.0, "z": 0.0}
EPS_M = 0.01  # just past a bound


def drive(bundle: Bundle, *steps: dict[str, Any]) -> Result:
    return play(bundle, {"name": "boundary", "until": 15, "steps": START + list(steps)})


def default(bundle: Bundle, net: str, param: str) -> float:
    value = bundle.programs[net].defaults[param]
    assert isinstance(value, float)
    return value


def element(kind: str, distance: float, id_: int = 9) -> dict[str, Any]:
    return {"at": 3.0, "topic": "/map_manager/next_element",
            "data": {"kind": kind, "id": id_, "distance": distance, "position": AT_50}}


@pytest.mark.parametrize("kind", ["crosswalk", "stop", "yield", "roundabout", "traffic_light"])
@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_an_element_exactly_at_the_activation_distance_activates_just_past_it_does_not(
        bundle: Bundle, kind: str, past: bool) -> None:
    bound = default(bundle, kind, "activation_distance")
    result = drive(bundle, element(kind, bound + (EPS_M if past else 0.0)),
                   {"expect_marking": {"at": 3.0, "net": kind, "running": not past}})
    assert result.passed, result.failures


@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_a_car_ahead_exactly_min_speed_gain_slower_is_not_overtaken(
        bundle: Bundle, past: bool) -> None:
    """The one exclusive activation: a risky manoeuvre starts only beyond its bound."""
    bound = default(bundle, "overtaking", "desired_speed") - default(
        bundle, "overtaking", "min_speed_gain")
    result = drive(bundle, {"at": 3.0, "topic": "/event_monitor/front_car_speed",
                            "data": {"data": bound - (EPS_M if past else 0.0)}},
                   {"expect_marking": {"at": 3.0, "net": "overtaking", "running": past}})
    assert result.passed, result.failures


def marked(net: str, at: float, state: str) -> dict[str, Any]:
    return {"expect_marking": {"at": at, "net": net, "marking": [state]}}


@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_the_crosswalk_slows_down_from_exactly_its_close_distance(
        bundle: Bundle, past: bool) -> None:
    bound = default(bundle, "crosswalk", "close_distance")
    x = AT_50["x"] - bound - (EPS_M if past else 0.0)
    result = drive(bundle, element("crosswalk", 25.0),
                   {"at": 4.0, "topic": "/event_monitor/pedestrian",
                    "data": {"element_id": 9, "present": False}},
                   {"at": 5.0, "topic": "/localization/pose", "data": {
                       "header": {"frame_id": "map"},
                       "pose": {"position": {"x": x, "y": 0.0, "z": 0.0}}}},
                   marked("crosswalk", 5.0, "follow_path" if past else "reduce_speed"))
    assert result.passed, result.failures


@pytest.mark.parametrize(("kind", "param", "before", "after", "setup"), [
    ("yield", "close_distance", "follow_path", "slow",
     [{"at": 4.0, "topic": "/event_monitor/merge", "data": {"element_id": 9, "safe": True}}]),
    ("roundabout", "entry_distance", "approach", "yield_entry", []),
])
@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_the_line_thresholds_hold_at_their_bound(
        bundle: Bundle, kind: str, param: str, before: str, after: str,
        setup: list[dict[str, Any]], past: bool) -> None:
    bound = default(bundle, kind, param)
    near = element(kind, bound + (EPS_M if past else 0.0))
    near["at"] = 5.0
    result = drive(bundle, element(kind, 25.0), *setup, near,
                   marked(kind, 5.0, before if past else after))
    assert result.passed, result.failures


@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_a_speed_exactly_at_stopped_speed_is_a_full_stop(bundle: Bundle, past: bool) -> None:
    bound = default(bundle, "stop", "stopped_speed")
    result = drive(bundle, element("stop", 20.0),
                   {"at": 5.0, "topic": "/local_nav/velocity",
                    "data": {"data": bound + (0.001 if past else 0.0)}},
                   marked("stop", 5.0, "stop" if past else "wait_for_safety"))
    assert result.passed, result.failures


@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_amber_with_exactly_the_room_to_stop_stops(bundle: Bundle, past: bool) -> None:
    speed = 12.0
    room = speed * speed / (2.0 * default(bundle, "traffic_light", "comfortable_decel"))
    result = drive(bundle, element("traffic_light", 35.0),
                   {"at": 4.0, "topic": "/local_nav/velocity", "data": {"data": speed}},
                   {"at": 4.5, "topic": "/event_monitor/traffic_light",
                    "data": {"element_id": 9, "color": "amber",
                             "distance": room - (EPS_M if past else 0.0)}},
                   marked("traffic_light", 4.5, "follow_path" if past else "stop"))
    assert result.passed, result.failures


@pytest.mark.parametrize("past", [False, True], ids=["at", "past"])
def test_overtaking_heads_back_at_exactly_the_return_margin(bundle: Bundle, past: bool) -> None:
    ot = "overtaking"
    margin = default(bundle, ot, "return_margin")
    result = drive(
        bundle,
        {"at": 3.0, "topic": "/event_monitor/front_car_speed", "data": {"data": 4.0}},
        {"at": 3.5, "topic": "/map_manager/overtaking_allowed_distance",
         "data": {"data": default(bundle, ot, "min_zone_distance")}},
        {"at": 4.0, "topic": "/event_monitor/left_lane",
         "data": {"clear": True, "free_distance": default(bundle, ot, "min_free_distance")}},
        marked(ot, 4.0, "switch_left"),  # both "at least" bounds are met exactly
        {"at": 5.0, "topic": "/local_nav/lane_switched", "data": {"data": "left"}},
        {"at": 6.0, "topic": "/map_manager/overtaking_allowed_distance",
         "data": {"data": margin + (EPS_M if past else 0.0)}},
        marked(ot, 6.0, "overtaking" if past else "return_right"))
    assert result.passed, result.failures


# --------------------------------------------------------------------------- internal transitions

WATCHDOG = """import car
task watchdog {{
  autostart
  initial state slow {{
    entry {{
      send reduce_speed(data = 2.0)
      start timer limit after 5.0
    }}
    on velocity {transfer} {{ send user_info(data = "still slow") }}
    on timeout limit -> END
  }}
}}
"""


def watchdog(tmp_path: Path, transfer: str) -> Bundle:
    """A task that slows the car on entry and reacts to every speed reading, with the
    reaction either internal (`stay`) or a self-loop (`-> slow`)."""
    from rulelang.compiler.compile import compile_paths
    from rulelang.compiler.output import build_output, write_output

    rules = tmp_path / transfer.replace(" ", "_").replace(">", "").replace("-", "") / "rules"
    rules.mkdir(parents=True)
    (rules / "car.rl").write_text((ROOT / "rules" / "car.rl").read_text())
    (rules.parent / "interfaces").symlink_to(ROOT / "interfaces")
    (rules / "watchdog.rl").write_text(WATCHDOG.format(transfer=transfer))
    result = compile_paths([rules / "watchdog.rl"])
    assert result.ok, [str(d) for d in result.diagnostics]
    write_output(build_output(result), rules.parent / "nets")
    return load_bundle(rules.parent / "nets")


READINGS = {"until": 12, "steps": [
    {"at": t, "topic": "/local_nav/velocity", "data": {"data": 2.0}} for t in (1.0, 2.0, 3.0, 4.0)]}


def _commands(result: Result, command: str) -> list[float]:
    return [r["t"] for r in result.records if r["kind"] == "command" and r["command"] == command]


def _ended(result: Result) -> list[float]:
    return [r["t"] for r in result.records if r["kind"] == "status" and r["net"] == "watchdog"
            and r["status"] == "ended"]


def test_an_internal_transition_neither_reruns_the_entry_nor_restarts_its_timers(
        tmp_path: Path) -> None:
    result = play(watchdog(tmp_path, "stay"), READINGS)
    assert _commands(result, "user_info") == [1.0, 2.0, 3.0, 4.0]  # its own actions run
    assert _commands(result, "reduce_speed") == [0.0]  # the entry ran once, at the start
    assert _ended(result) == [5.0]  # the entry's timer ran on through every reading


def test_a_self_loop_leaves_and_reenters_its_state(tmp_path: Path) -> None:
    result = play(watchdog(tmp_path, "-> slow"), READINGS)
    assert _commands(result, "user_info") == [1.0, 2.0, 3.0, 4.0]
    assert _commands(result, "reduce_speed") == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert _ended(result) == [9.0]  # restarted by the last re-entry
