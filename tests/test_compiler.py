"""The compiler: the shipped rules' nets, pinned structure, determinism, the selector."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from rulecore import netmodel as nm
from rulecore.pnml import parse_document, read_pnml, validate
from rulelang.compiler.compile import CompileResult, compile_paths
from rulelang.compiler.output import build_output, compare_output, write_output

ROOT = Path(__file__).resolve().parent.parent
RULES = ROOT / "rules"


@pytest.fixture(scope="module")
def shipped() -> CompileResult:
    result = compile_paths([RULES])
    assert result.ok, [str(d) for d in result.diagnostics]
    return result


def _net(result: CompileResult, name: str) -> nm.Net:
    return next(n for n in result.nets if n.name == name)


def _trigger(t: nm.Transition) -> str:
    tr = t.trigger
    guarded = " when" if tr.guard is not None else ""
    if isinstance(tr, nm.MessageTrigger):
        return f"on {tr.event}{guarded}"
    if isinstance(tr, nm.TimeoutTrigger):
        return f"timeout {tr.timer}{guarded}"
    if isinstance(tr, nm.EndedTrigger):
        return f"end of {tr.net}{guarded}"
    return f"immediately{guarded}"


def structure(net: nm.Net) -> dict[str, tuple[list[str], list[str], str]]:
    name = {p.id: p.name for p in net.places}
    return {t.name: ([name[i] for i in t.inputs], [name[i] for i in t.outputs], _trigger(t))
            for t in net.transitions}


def entry_commands(net: nm.Net) -> dict[str, list[str]]:
    return {p.name: [a.command for a in p.entry if isinstance(a, nm.Publish)]
            for p in net.places if any(isinstance(a, nm.Publish) for a in p.entry)}


def test_the_shipped_behaviours_and_the_selector_are_compiled(shipped: CompileResult) -> None:
    assert sorted(n.name for n in shipped.nets) == [
        "crosswalk", "level_crossing", "overtaking", "roundabout", "selector", "start", "stop",
        "traffic_light", "yield"]
    kinds = {n.name: n.kind for n in shipped.nets}
    assert kinds["start"] == "task" and kinds["selector"] == "selector"
    assert {n.name for n in shipped.nets if n.forever} == {"start", "selector"}


def test_every_net_starts_in_its_initial_states_with_no_start_delay(
        shipped: CompileResult) -> None:
    """No `ini` wait (issue 11): the initial states are marked, and their entry actions run,
    in the step that starts the net."""
    first = {"crosswalk": "watch_for_pedestrians", "stop": "stop", "yield": "check_merge",
             "traffic_light": "check_traffic_light", "roundabout": "approach",
             "overtaking": "evaluate", "start": "wait", "selector": "select",
             "level_crossing": "check_crossing"}
    for net in shipped.nets:
        assert [p.name for p in net.initial_places] == [first[net.name]]
        assert all(p.name != "ini" for p in net.places)
        assert all(not isinstance(t.trigger, nm.TimeoutTrigger) or t.trigger.timer != "ini"
                   for t in net.transitions)


def test_the_crosswalk_net_is_the_papers_figure_6(shipped: CompileResult) -> None:
    net = _net(shipped, "crosswalk")
    # every pedestrian reading is matched to this crosswalk (`about element_id`): all guarded
    assert structure(net) == {
        "watch_for_pedestrians_no_pedestrian": (["watch_for_pedestrians"], ["follow_path"],
                                                "on no_pedestrian when"),
        "watch_for_pedestrians_pedestrian": (["watch_for_pedestrians"], ["stop"],
                                             "on pedestrian when"),
        "watch_for_pedestrians_timeout_confirm": (["watch_for_pedestrians"], ["stop"],
                                                  "timeout confirm"),
        "follow_path_pedestrian": (["follow_path"], ["stop"], "on pedestrian when"),
        "follow_path_pose": (["follow_path"], ["reduce_speed"], "on pose when"),
        "follow_path_element_passed": (["follow_path"], ["END"], "on element_passed when"),
        "reduce_speed_pedestrian": (["reduce_speed"], ["stop"], "on pedestrian when"),
        "reduce_speed_element_passed": (["reduce_speed"], ["END"], "on element_passed when"),
        "stop_no_pedestrian": (["stop"], ["reduce_speed"], "on no_pedestrian when"),
    }
    assert entry_commands(net) == {"watch_for_pedestrians": ["watch"],
                                   "reduce_speed": ["reduce_speed"], "stop": ["stop_at_line"],
                                   "END": ["watch"]}
    (off,) = net.end_places[0].entry
    assert isinstance(off, nm.Publish) and (("enable",), nm.Const(False)) in off.fields
    watch = net.place(nm.place_id("crosswalk", "watch_for_pedestrians"))
    assert nm.StartTimer("confirm", nm.Ref("param", "confirm_timeout")) in watch.entry
    close = net.transition(nm.transition_id("crosswalk", "follow_path_pose"))
    assert close.trigger.guard == nm.Binary(
        "<=", nm.Call("distance", (nm.Ref("event", "pose"), nm.Ref("input", "element",
                                                                 ("position",)))),
        nm.Ref("param", "close_distance"))


def test_the_stop_net_holds_a_full_stop_before_checking_the_merge(
        shipped: CompileResult) -> None:
    net = _net(shipped, "stop")
    assert structure(net) == {
        "stopped": (["stop"], ["wait_for_safety"], "on velocity when"),
        "rolled": (["wait_for_safety"], ["stop"], "on velocity when"),
        "wait_for_safety_timeout_safety": (["wait_for_safety"], ["wait_safe_merge"],
                                           "timeout safety"),
        "wait_safe_merge_safe_merge": (["wait_safe_merge"], ["follow_path"], "on safe_merge when"),
        "follow_path_not_safe_merge": (["follow_path"], ["stop_again"], "on not_safe_merge when"),
        "crossed": (["follow_path"], ["END"], "on element_passed when"),
        "stop_again_safe_merge": (["stop_again"], ["follow_path"], "on safe_merge when"),
        "crossed_while_stopping": (["stop_again"], ["END"], "on element_passed when"),
    }
    assert entry_commands(net) == {"stop": ["watch", "stop_at_line"],
                                   "follow_path": ["follow_path"], "stop_again": ["stop_at_line"],
                                   "END": ["watch"]}
    hold = net.place(nm.place_id("stop", "wait_for_safety"))
    assert hold.entry == (nm.StartTimer("safety", nm.Ref("param", "hold_time")),)
    assert {p.name: p.default for p in net.params}["hold_time"] == 1.0


def test_the_yield_net_stops_only_while_merging_is_unsafe(shipped: CompileResult) -> None:
    net = _net(shipped, "yield")
    assert structure(net) == {
        "check_merge_safe_merge": (["check_merge"], ["follow_path"], "on safe_merge when"),
        "check_merge_not_safe_merge": (["check_merge"], ["stop"], "on not_safe_merge when"),
        "check_merge_timeout_confirm": (["check_merge"], ["stop"], "timeout confirm"),
        "follow_path_not_safe_merge": (["follow_path"], ["stop"], "on not_safe_merge when"),
        "yield_close": (["follow_path"], ["slow"], "on next_element when"),
        "passed": (["follow_path"], ["END"], "on element_passed when"),
        "slow_not_safe_merge": (["slow"], ["stop"], "on not_safe_merge when"),
        "passed_slowly": (["slow"], ["END"], "on element_passed when"),
        "stop_safe_merge": (["stop"], ["slow"], "on safe_merge when"),
        "passed_while_stopping": (["stop"], ["END"], "on element_passed when"),
    }
    assert entry_commands(net) == {"check_merge": ["watch"], "slow": ["reduce_speed"],
                                   "stop": ["stop_at_line"], "END": ["watch"]}


def test_the_traffic_light_net_stops_unless_green_or_committed_on_amber(
        shipped: CompileResult) -> None:
    net = _net(shipped, "traffic_light")
    assert structure(net) == {
        # every reading is matched to this light (`about element_id`): all guarded
        "red": (["check_traffic_light"], ["stop"], "on red_light when"),
        "unknown": (["check_traffic_light"], ["stop"], "on unknown_light when"),
        "no_reading": (["check_traffic_light"], ["stop"], "timeout reading"),
        "green": (["check_traffic_light"], ["follow_path"], "on green_light when"),
        "check_traffic_light_amber_light": (["check_traffic_light"], ["amber"],
                                            "on amber_light when"),
        "safe_stop": (["amber"], ["stop"], "immediately when"),
        "not_safe_stop": (["amber"], ["follow_path"], "immediately when"),
        "no_speed": (["amber"], ["stop"], "timeout decide"),
        "green_again": (["stop"], ["follow_path"], "on green_light when"),
        "turned_red": (["follow_path"], ["stop"], "on red_light when"),
        "turned_amber": (["follow_path"], ["amber"], "on amber_light when"),
        "crossed": (["follow_path"], ["END"], "on element_passed when"),
    }
    assert entry_commands(net) == {"check_traffic_light": ["watch"], "stop": ["stop_at_line"],
                                   "follow_path": ["follow_path"], "END": ["watch"]}
    safe = net.transition(nm.transition_id("traffic_light", "safe_stop")).trigger.guard
    speed = nm.Ref("event", "velocity", ("data",))
    this_light = nm.Binary("==", nm.Ref("event", "amber_light", ("element_id",)),
                           nm.Ref("input", "element", ("id",)))
    assert safe == nm.Binary("and", this_light, nm.Binary(
        ">=", nm.Ref("event", "amber_light", ("distance",)), nm.Binary(
            "/", nm.Binary("*", speed, speed),
            nm.Binary("*", nm.Const(2.0), nm.Ref("param", "comfortable_decel")))))
    red = net.transition(nm.transition_id("traffic_light", "red")).trigger
    assert isinstance(red, nm.MessageTrigger) and red.current
    assert red.guard == nm.Binary("==", nm.Ref("event", "red_light", ("element_id",)),
                                  nm.Ref("input", "element", ("id",)))
    (element,) = [v for v in net.variables if v.name == "element"]
    assert element.follows == "next_element"
    unknown = net.event("unknown_light")
    assert unknown is not None and unknown.where is not None


def test_the_roundabout_net_yields_to_circulating_traffic(shipped: CompileResult) -> None:
    net = _net(shipped, "roundabout")
    assert structure(net) == {
        "near_line": (["approach"], ["yield_entry"], "on next_element when"),
        "yield_entry_safe_merge": (["yield_entry"], ["enter"], "on safe_merge when"),
        "yield_entry_not_safe_merge": (["yield_entry"], ["wait_gap"], "on not_safe_merge when"),
        "yield_entry_timeout_confirm": (["yield_entry"], ["wait_gap"], "timeout confirm"),
        "wait_gap_safe_merge": (["wait_gap"], ["enter"], "on safe_merge when"),
        "inside_while_waiting": (["wait_gap"], ["END"], "on element_passed when"),
        "gap_closed": (["enter"], ["wait_gap"], "on not_safe_merge when"),
        "inside": (["enter"], ["END"], "on element_passed when"),
    }
    assert entry_commands(net) == {"approach": ["reduce_speed", "watch"],
                                   "wait_gap": ["stop_at_line"], "enter": ["follow_path"],
                                   "END": ["watch"]}


def test_the_overtaking_net_is_the_papers_figure_9(shipped: CompileResult) -> None:
    net = _net(shipped, "overtaking")
    assert structure(net) == {
        "conditions_met": (["evaluate"], ["switch_left"], "immediately when"),
        "not_slower": (["evaluate"], ["END"], "on front_car when"),
        "gave_up": (["evaluate"], ["END"], "timeout give_up"),
        "switch_left_lane_switched": (["switch_left"], ["overtaking"], "on lane_switched when"),
        "abort": (["switch_left"], ["return_right"], "on left_lane when"),
        "zone_ending_while_switching": (["switch_left"], ["return_right"],
                                        "on overtaking_zone when"),
        "element_ahead_while_switching": (["switch_left"], ["return_right"],
                                          "on next_element when"),
        "passed": (["overtaking"], ["return_right"], "on safe_merge"),
        "lane_closing": (["overtaking"], ["return_right"], "on left_lane when"),
        "zone_ending": (["overtaking"], ["return_right"], "on overtaking_zone when"),
        "element_ahead": (["overtaking"], ["return_right"], "on next_element when"),
        "back": (["return_right"], ["END"], "on lane_switched when"),
    }
    met = net.transition(nm.transition_id("overtaking", "conditions_met")).trigger.guard
    assert {r.name for r in nm.refs_in(met) if r.kind == "event"} == {
        "left_lane", "front_car", "overtaking_zone"}
    assert net.activation is not None
    assert net.activation.trigger.event == "front_car"
    assert entry_commands(net)["END"] == ["watch", "watch"]
    assert {t.name for t in net.transitions if t.abort} == {
        "abort", "zone_ending_while_switching", "element_ahead_while_switching",
        "lane_closing", "zone_ending", "element_ahead"}
    assert (net.activation.interruptible, net.activation.atomic) == (
        "priority", ("switch_left", "overtaking", "return_right"))


def test_the_start_net_runs_the_selector_which_starts_the_default_behaviour(
        shipped: CompileResult) -> None:
    net = _net(shipped, "start")
    run = net.place(nm.place_id("start", "run_start"))
    assert nm.RunNet("selector", ()) in run.entry
    # the default behaviour is the selector's own request: start sends no motion of its own
    assert [a.command for a in run.entry if isinstance(a, nm.Publish)] == ["user_info"]
    select = _net(shipped, "selector").place(nm.place_id("selector", "select"))
    assert [a.command for a in select.entry if isinstance(a, nm.Publish)] == ["follow_path"]
    assert structure(net)["wait_go_to_point"] == (["wait"], ["wait_start"], "on go_to_point")
    assert structure(net)["wait_start_start_button"] == (["wait_start"], ["run_start"],
                                                         "on start_button")
    manual = net.transition(nm.transition_id("start", "run_start_manual_drive"))
    assert manual.actions == (nm.KillNet("selector"),)
    assert net.end_places == ()


def test_the_selector_is_generated_from_the_activations(shipped: CompileResult) -> None:
    net = _net(shipped, "selector")
    acts = [t for t in net.transitions if t.name.startswith("activate_")]
    # highest priority first, each with the behaviour's priority
    assert [(t.name, t.priority) for t in acts] == [
        ("activate_level_crossing", 75), ("activate_traffic_light", 70), ("activate_stop", 60),
        ("activate_roundabout", 55),
        ("activate_crosswalk", 50), ("activate_yield", 40), ("activate_overtaking", 10)]
    activate = net.transition(nm.transition_id("selector", "activate_stop"))
    stop = activate.trigger
    assert isinstance(stop, nm.MessageTrigger) and stop.event == "next_element"
    assert isinstance(stop.guard, nm.Binary) and stop.guard.op == "and"
    # the behaviour's own activation, its parameters named stop.PARAM ...
    own = stop.guard.left
    assert nm.Ref("param", "stop.activation_distance") in nm.refs_in(own)
    assert nm.Ref("event", "next_element", ("kind",)) in nm.refs_in(own)
    # ... and not while it runs for this element: one instance per element
    element = nm.Ref("event", "next_element", ("id",))
    assert stop.guard.right == nm.Unary("not", nm.Call("running_for", (
        nm.Const("stop"), element)))
    (run,) = [a for a in activate.actions if isinstance(a, nm.RunNet)]
    assert run == nm.RunNet("stop", (("element", nm.Ref("event", "next_element")),),
                            key=element, deadline=nm.Ref("param", "stop.end_timeout"))
    assert activate.inputs == activate.outputs and activate.internal
    timeout = net.transition(nm.transition_id("selector", "stop_timeout"))
    assert timeout.trigger == nm.EndedTrigger("stop", deadline=True)
    assert [a.command for a in timeout.actions if isinstance(a, nm.Publish)] == ["user_error"]
    # three transitions per behaviour, and the road's speed limit: linear in the behaviours
    assert len(net.transitions) == 3 * len(acts) + 1
    params = {p.name: p.default for p in net.params}
    assert params["stop.activation_distance"] == 30.0 and params["default_speed"] == 9.0


def test_a_new_rule_file_appears_in_the_selector_with_no_other_change(tmp_path: Path) -> None:
    rules = tmp_path / "rules"
    shutil.copytree(RULES, rules)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    (rules / "school_zone.rl").write_text('''import car
behaviour school_zone {
  activate on next_element when next_element.kind == "school_zone" and next_element.distance < 50.0
  priority 45
  input element : rulelang_msgs/msg/RegulatoryElement
  param school_speed = 8.0
  initial state inside {
    entry { send reduce_speed(data = school_speed) }
    on element_passed when element_passed.id == element.id -> END
  }
}
''')
    result = compile_paths([rules])
    assert result.ok, [str(d) for d in result.diagnostics]
    selector = _net(result, "selector")
    names = [t.name for t in selector.transitions]
    assert {"activate_school_zone", "school_zone_ended", "school_zone_timeout"} <= set(names)
    act = selector.transition(nm.transition_id("selector", "activate_school_zone"))
    assert act.priority == 45
    assert "school_zone.pnml" in build_output(result)


def test_fork_and_join_compile_to_one_transition_with_several_places(tmp_path: Path) -> None:
    (tmp_path / "car.rl").write_text((RULES / "car.rl").read_text().replace(
        'messages from "../interfaces"', f'messages from "{ROOT / "interfaces"}"'))
    (tmp_path / "both.rl").write_text('''import car
task both {
  initial state a { on start_button -> b, c }
  state b { on safe_merge -> b_done }
  state c { on pedestrian -> c_done }
  state b_done
  state c_done
  from b_done, c_done on immediately -> END
}
''')
    result = compile_paths([tmp_path / "both.rl"])
    assert result.ok, [str(d) for d in result.diagnostics]
    s = structure(_net(result, "both"))
    assert s["a_start_button"] == (["a"], ["b", "c"], "on start_button")
    assert s["b_done_c_done_immediately"] == (["b_done", "c_done"], ["END"], "immediately")


def test_every_output_file_validates_against_the_pnml_grammar(shipped: CompileResult) -> None:
    files = build_output(shipped)
    for name, data in files.items():
        if name.endswith(".pnml"):
            assert validate(parse_document(data)) == [], name


def test_the_pnml_reads_back_to_the_same_nets(shipped: CompileResult) -> None:
    files = build_output(shipped)
    for net in shipped.nets:
        (back,) = read_pnml(files[f"{net.name}.pnml"])
        assert back == net


def test_compiling_twice_gives_identical_bytes() -> None:
    first = build_output(compile_paths([RULES]))
    second = build_output(compile_paths([RULES]))
    assert first == second


def test_generated_nets_is_exactly_what_the_rules_compile_to(shipped: CompileResult) -> None:
    assert compare_output(build_output(shipped), ROOT / "generated_nets") == []


def test_the_check_names_a_stale_and_an_extra_file(shipped: CompileResult,
                                                   tmp_path: Path) -> None:
    files = build_output(shipped)
    write_output(files, tmp_path)
    assert compare_output(files, tmp_path) == []
    (tmp_path / "stop.pnml").write_bytes(b"<pnml/>")
    (tmp_path / "old.pnml").write_bytes(b"<pnml/>")
    (tmp_path / "yield.pnml").unlink()
    assert compare_output(files, tmp_path) == [
        (str(tmp_path / "old.pnml"), "no rule produces it any more"),
        (str(tmp_path / "stop.pnml"), "content differs"),
        (str(tmp_path / "yield.pnml"), "missing")]
    write_output(files, tmp_path)
    assert not (tmp_path / "old.pnml").exists()
    assert compare_output(files, tmp_path) == []


def test_the_manifest_lists_nets_hashes_and_every_topic(shipped: CompileResult) -> None:
    import hashlib
    import json

    files = build_output(shipped)
    manifest = json.loads(files["manifest.json"])
    assert manifest["start"] == ["start"]
    for entry in manifest["nets"]:
        assert entry["sha256"] == hashlib.sha256(files[entry["file"]]).hexdigest()
    topics = {e["topic"] for e in manifest["events"]}
    assert "event_monitor/pedestrian" in topics and "localization/pose" in topics
    assert {"name": "stop_at_line", "topic": "local_nav/stop_at",
            "type": "rulelang_msgs/msg/StopAt"} in manifest["commands"]


def test_a_bindings_qos_is_carried_into_the_net_and_reads_back(tmp_path: Path) -> None:
    (tmp_path / "car.rl").write_text(
        'interface car {\n  module m {\n'
        '    event seen : std_msgs/msg/Bool on /seen qos sensor_data(depth = 20)\n'
        '    event go : std_msgs/msg/Empty on /go\n'
        '    command say : std_msgs/msg/String on /say qos latched\n  }\n}\n')
    (tmp_path / "t.rl").write_text('import car\ntask t {\n  initial state a {\n'
                                   '    entry do send say(data = "hi")\n'
                                   '    on seen -> b\n  }\n  state b { on go -> END }\n}\n')
    result = compile_paths([tmp_path / "t.rl"])
    assert result.ok, [str(d) for d in result.diagnostics]
    net = _net(result, "t")
    seen, go = net.event("seen"), net.event("go")
    say = net.command("say")
    assert seen is not None and go is not None and say is not None
    assert seen.qos == nm.Qos("sensor_data", depth=20)
    assert seen.qos.resolved() == ("best_effort", "volatile", 20)
    assert go.qos is None
    assert say.qos is not None and say.qos.resolved() == ("reliable", "transient_local", 1)
    data = build_output(result)["t.pnml"]
    assert validate(parse_document(data)) == []
    assert read_pnml(data)[0] == net


@pytest.mark.parametrize("attrs", ['profile="fast"', 'reliability="sometimes"',
                                   'depth="0"', 'depth="99999999"', 'depth="x"'])
def test_a_net_file_with_a_bad_qos_is_refused_with_a_code(attrs: str) -> None:
    from rulecore.pnml import PnmlError
    from rulecore.pnml_write import render_pnml

    net = nm.Net("n", "task", (nm.Place("n.p.a", "a", initial=True),), (),
                 events=(nm.EventBinding("e", "/e", "std_msgs/msg/Bool",
                                         qos=nm.Qos("sensor_data")),))
    data = render_pnml(net).replace(b'profile="sensor_data"', attrs.encode())
    with pytest.raises(PnmlError) as err:
        read_pnml(data)
    assert err.value.code == "pnml-ext"


def test_the_interfaces_valid_ranges_are_carried_into_the_nets_and_read_back(
        shipped: CompileResult) -> None:
    stop, selector = _net(shipped, "stop"), _net(shipped, "selector")
    element = selector.event("next_element")  # the selector's activations read it
    velocity = stop.event("velocity")
    assert element is not None and velocity is not None
    assert element.ranges == (nm.FieldRange(("distance",), ">=", 0.0),
                              nm.FieldRange(("distance",), "<=", 1000.0))
    assert velocity.ranges == (nm.FieldRange(("data",), ">=", 0.0),
                               nm.FieldRange(("data",), "<=", 100.0))
    passed = stop.event("element_passed")
    assert passed is not None and passed.ranges == ()  # behind the car once passed
    outputs = build_output(shipped)
    assert b'<rl:valid path="distance" op="&gt;=" bound="0.0"/>' in outputs["selector.pnml"]
    assert read_pnml(outputs["selector.pnml"])[0] == selector
    assert read_pnml(outputs["stop.pnml"])[0] == stop


@pytest.mark.parametrize("attrs", ['op="=="', 'bound="inf"', 'bound="nan"', 'path=""',
                                   'bound="x"'])
def test_a_net_file_with_a_bad_valid_range_is_refused_with_a_code(attrs: str) -> None:
    from rulecore.pnml import PnmlError
    from rulecore.pnml_write import render_pnml

    net = nm.Net("n", "task", (nm.Place("n.p.a", "a", initial=True),), (),
                 events=(nm.EventBinding("e", "/e", "std_msgs/msg/Float64",
                                         ranges=(nm.FieldRange(("data",), "<", 5.0),)),))
    data = render_pnml(net)
    key = attrs.split("=")[0]
    old = {"op": b'op="&lt;"', "bound": b'bound="5.0"', "path": b'path="data"'}[key]
    assert old in data
    with pytest.raises(PnmlError) as err:
        read_pnml(data.replace(old, attrs.replace('"==', '"==').encode()))
    assert err.value.code == "pnml-ext"


def test_the_manifest_records_which_net_runs_which(shipped: CompileResult) -> None:
    import json

    manifest = json.loads(build_output(shipped)["manifest.json"])
    runs = {e["name"]: e["runs"] for e in manifest["nets"]}
    assert runs["start"] == ["selector"]
    assert set(runs["selector"]) == {"crosswalk", "level_crossing", "overtaking", "roundabout",
                                     "stop", "traffic_light", "yield"}
    assert runs["stop"] == []


def test_every_rulelang_payload_validates_against_the_extension_grammar(
        shipped: CompileResult) -> None:
    from rulecore.pnml import validate_extension

    files = build_output(shipped)
    nets = [name for name in files if name.endswith(".pnml")]
    assert len(nets) == len(list(RULES.glob("*.rl")))  # every unit and the selector (car.rl is no net)
    for name in nets:
        doc = parse_document(files[name])
        assert validate(doc) == [] and validate_extension(doc) == [], name


@pytest.mark.parametrize(("old", "new"), [
    (b'<rl:qos profile="sensor_data"', b'<rl:qos colour="red" profile="sensor_data"'),
    (b"<rl:source file=", b"<rl:source fyle="),
    (b'<rl:place end="false">', b'<rl:place>'),
])
def test_the_extension_grammar_refuses_what_the_vocabulary_does_not_have(
        shipped: CompileResult, old: bytes, new: bytes) -> None:
    from rulecore.pnml import validate_extension

    data = build_output(shipped)["crosswalk.pnml"]
    assert old in data
    assert validate_extension(parse_document(data.replace(old, new, 1))) != []


def test_a_parameter_range_reaches_the_net_the_selector_copy_and_the_pnml(
        tmp_path: Path) -> None:
    result = compile_paths([RULES])
    overtaking = {p.name: p for p in _net(result, "overtaking").params}
    assert overtaking["desired_speed"].range == (1.0, 40.0)
    # The selector's copy of an activation parameter keeps the range: the checker proves
    # the activations disjoint over it, the dispatcher enforces it on the copy too.
    selector = {p.name: p for p in _net(result, "selector").params}
    assert selector["overtaking.desired_speed"].range == (1.0, 40.0)
    assert selector["default_speed"].range == (0.5, 40.0)  # every parameter has a range
    write_output(build_output(result), tmp_path / "nets")
    for name in ("overtaking", "selector"):
        data = (tmp_path / "nets" / f"{name}.pnml").read_bytes()
        validate(parse_document(data))  # the ISO grammar and the rl: extension grammar
        (net,) = read_pnml(data)
        assert net.params == _net(result, name).params
    manifest = json.loads((tmp_path / "nets" / "manifest.json").read_text())
    entry = next(n for n in manifest["nets"] if n["name"] == "overtaking")
    assert {"name": "desired_speed", "type": "float", "default": 9.0,
            "range": [1.0, 40.0]} in entry["params"]


def test_the_declared_kinds_and_monitors_reach_the_manifest_and_the_nets(
        shipped: CompileResult) -> None:
    files = build_output(shipped)
    manifest = json.loads(files["manifest.json"])
    assert {"traffic_light", "level_crossing", "allway_stop"} <= set(manifest["element_kinds"])
    monitors = {m["name"]: m["answers"] for m in manifest["monitors"]}
    assert monitors["pedestrians"] == ["pedestrian", "no_pedestrian"]
    watch = _net(shipped, "crosswalk").command("watch")
    assert watch is not None and watch.selects == ("monitor",)
    assert set(watch.choices) == set(monitors)
    # The PNML keeps them, so the dispatcher has them without the rules.
    (back,) = read_pnml(files["crosswalk.pnml"])
    assert back.command("watch") == watch


def test_a_computed_monitor_name_can_be_judged_at_run_time(shipped: CompileResult) -> None:
    watch = _net(shipped, "crosswalk").command("watch")
    assert watch is not None
    assert nm.unknown_choice(watch, {("monitor",): "pedestrians"}) is None
    why = nm.unknown_choice(watch, {("monitor",): "level_crosing"})
    assert why is not None and "level_crosing" in why
    assert nm.unknown_choice(_net(shipped, "stop").command("stop_at_line"),  # type: ignore[arg-type]
                             {("distance",): 3.0}) is None


def _compile_task(tmp_path: Path, body: str) -> CompileResult:
    rules = tmp_path / "rules"
    rules.mkdir()
    shutil.copy(RULES / "car.rl", rules / "car.rl")
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    (rules / "t.rl").write_text(f"import car\ntask t {{\n  autostart\n{body}\n}}\n")
    return compile_paths([rules / "t.rl"])


def test_stay_compiles_to_an_internal_transition_that_pnml_and_the_checker_keep(
        tmp_path: Path) -> None:
    from rulelang.analysis.checker import check_nets

    result = _compile_task(tmp_path, """  initial state s {
    entry { start timer limit after 5.0 }
    on velocity stay { send user_info(data = "slow") }
    on timeout limit -> END
  }""")
    assert result.ok, [str(d) for d in result.diagnostics]
    net = _net(result, "t")
    stay = net.transition("t.t.s_velocity")
    assert (stay.inputs, stay.outputs, stay.internal) == (("t.p.s",), ("t.p.s",), True)
    assert not net.transition("t.t.s_timeout_limit").internal
    (back,) = read_pnml(build_output(result)["t.pnml"])
    assert back == net
    assert [d.code for d in check_nets([net]).diagnostics] == []


def test_stay_in_a_join_is_an_error(tmp_path: Path) -> None:
    result = _compile_task(tmp_path, """  initial state a { on velocity -> b }
  state b { on velocity -> END }
  from a, b on pose stay""")
    assert [d.code for d in result.diagnostics if d.severity == "error"] == ["stay-in-join"]


def test_the_start_tasks_new_goal_stays_in_its_state(shipped: CompileResult) -> None:
    new_goal = _net(shipped, "start").transition("start.t.new_goal")
    assert new_goal.internal and new_goal.inputs == new_goal.outputs == ("start.p.wait_start",)


@pytest.mark.parametrize("transfer, holds", [("stay", True), ("-> s", False)])
def test_the_checker_knows_an_internal_transition_does_not_rerun_the_entry(
        tmp_path: Path, transfer: str, holds: bool) -> None:
    from rulelang.analysis.checker import check_nets

    result = _compile_task(tmp_path, f"""  initial state s {{
    entry {{ send reduce_speed(data = 2.0) }}
    on pedestrian {transfer}
    on stop_button -> END
  }}
  property quiet: never send reduce_speed after pedestrian until no_pedestrian""")
    assert result.ok, [str(d) for d in result.diagnostics]
    found = [d.code for d in check_nets([_net(result, "t")]).diagnostics]
    assert ("property-violated" not in found) is holds


def test_run_time_tools_read_the_declarations_back_from_the_manifest(
        shipped: CompileResult, tmp_path: Path) -> None:
    from rulecore.manifest import read_manifest

    write_output(build_output(shipped), tmp_path)
    manifest = read_manifest(tmp_path)
    assert set(manifest.element_kinds) == set(shipped.interface.element_kinds)
    assert manifest.monitors["traffic_light"] == [
        "red_light", "amber_light", "green_light", "unknown_light"]


def test_a_net_file_naming_an_undeclared_monitor_is_refused_by_the_checker(
        shipped: CompileResult) -> None:
    import dataclasses

    from rulelang.analysis.checker import check_nets

    crosswalk = _net(shipped, "crosswalk")
    wrong = nm.Publish("watch", "event_monitor/request", "rulelang_msgs/msg/MonitorRequest",
                       ((("monitor",), nm.Const("pedestrain")), (("enable",), nm.Const(True))))
    places = tuple(dataclasses.replace(p, entry=(wrong,)) if p.initial else p
                   for p in crosswalk.places)
    found = [d for d in check_nets([dataclasses.replace(crosswalk, places=places)]).diagnostics
             if d.code == "unknown-monitor"]
    assert len(found) == 1 and found[0].help == "did you mean 'pedestrians'?"
    assert [d for d in check_nets([crosswalk]).diagnostics if d.code == "unknown-monitor"] == []
