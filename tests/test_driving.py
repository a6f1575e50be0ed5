"""Driving semantics (issue 11): preemption, `finally` however a behaviour ends, readings of
the own element only, live values, state monitors, manoeuvres, explicit starts — at the
language, compiler, checker (rulelang/analysis/driving.py) and shipped-rules levels. The
engine's side is in test_engine.py, the scenarios in scenarios/ (played by test_simulate.py).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from rulecore import netmodel as nm
from rulelang.analysis.checker import check_nets
from rulelang.analysis.driving import (
    element_matching,
    manoeuvre_aborts,
    motion_arbitrated,
    never_started,
)
from rulelang.analysis.system import check_system
from rulelang.compiler.compile import CompileResult, compile_paths
from rulelang.compiler.output import build_output
from rulelang.language import ast
from rulelang.language.parser import parse

ROOT = Path(__file__).parent.parent
RULES = ROOT / "rules"


@pytest.fixture(scope="module")
def shipped() -> CompileResult:
    result = compile_paths([RULES])
    assert result.ok
    return result


def net_of(result: CompileResult, name: str) -> nm.Net:
    return next(n for n in result.nets if n.name == name)


def with_rule(tmp_path: Path, name: str, text: str, *, keep: bool = True) -> CompileResult:
    """The shipped rules (or only the interface) plus one more file, compiled."""
    rules = tmp_path / "rules"
    if keep:
        shutil.copytree(RULES, rules)
    else:
        rules.mkdir()
        shutil.copy(RULES / "car.rl", rules / "car.rl")
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    (rules / f"{name}.rl").write_text(text)
    return compile_paths([rules])


def codes(result: CompileResult) -> list[str]:
    return sorted(d.code for d in result.diagnostics)


# --------------------------------------------------------------------------- the language


def test_the_new_members_and_clauses_parse_into_the_syntax_tree() -> None:
    text = '''behaviour b {
  autostart
  interruptible by priority
  uninterruptible in a, b
  initial state a {
    on current safe_merge -> b
    abort on left_lane when not left_lane.clear -> END as back
  }
  state b { on x -> END }
}
'''
    result = parse(text, "b.rl")
    assert result.file is not None, result.diagnostics
    (b,) = result.file.units
    assert isinstance(b, ast.Behaviour)
    assert b.autostart is not None and b.interruptible is not None
    assert b.interruptible.by_priority and [s.name for s in b.uninterruptible] == ["a", "b"]
    current, abort = b.states[0].clauses
    assert isinstance(current.trigger, ast.MessageTrig) and current.trigger.current
    assert not current.abort and abort.abort


def test_interruptible_by_names_and_an_event_about_a_field_parse() -> None:
    text = '''interface i {
  module m { event light : rulelang_msgs/msg/TrafficLight on /l about element_id where color == "red" }
}
behaviour b { interruptible by stop, traffic_light  state s { on light -> END } }
'''
    result = parse(text, "x.rl")
    assert result.file is not None, result.diagnostics
    iface, b = result.file.units
    assert isinstance(iface, ast.Interface) and isinstance(b, ast.Behaviour)
    assert [p.name for p in iface.events[0].about] == ["element_id"]
    assert iface.events[0].where is not None
    assert b.interruptible is not None and not b.interruptible.by_priority
    assert [n.name for n in b.interruptible.names] == ["stop", "traffic_light"]


# --------------------------------------------------------------------------- the compiler


def test_only_autostart_nets_are_started_by_the_manifest(shipped: CompileResult) -> None:
    manifest = json.loads(build_output(shipped)["manifest.json"])
    assert manifest["start"] == ["start"]
    assert net_of(shipped, "start").autostart


def test_a_sub_net_task_does_not_start_on_its_own(tmp_path: Path) -> None:
    result = with_rule(tmp_path, "blink", '''import car
task blink {
  initial state lit {
    entry { send user_info(data = "on") start timer t after 1.0 }
    on timeout t -> END
  }
}
''')
    assert result.ok, [str(d) for d in result.diagnostics]
    assert "blink" not in json.loads(build_output(result)["manifest.json"])["start"]


def test_autostart_on_a_behaviour_and_interrupting_a_task_are_errors(tmp_path: Path) -> None:
    result = with_rule(tmp_path, "bad", '''import car
behaviour bad {
  autostart
  activate on front_car when front_car.data < 1.0
  interruptible by nobody
  uninterruptible in nowhere
  initial state a { on velocity -> END }
}
''')
    assert {"autostart-on-behaviour", "interrupt-by-unknown", "unknown-state"} <= set(codes(result))


def test_a_more_urgent_activation_kills_an_interruptible_behaviour_and_runs_in_one_firing(
        shipped: CompileResult) -> None:
    selector = net_of(shipped, "selector")
    light = selector.transition(nm.transition_id("selector", "activate_traffic_light"))
    assert [selector.place(p).name for p in light.inputs + light.outputs] == ["select"] * 2
    kill, run = light.actions
    assert isinstance(kill, nm.KillNet) and kill.net == "overtaking"
    # ... unless overtaking is mid-manoeuvre: then it finishes (or aborts back) beside it
    assert {r.path[0] for r in nm.refs_in(kill.unless) if r.kind == "state"} == {
        "switch_left", "overtaking", "return_right"}
    assert isinstance(run, nm.RunNet) and run.net == "traffic_light"
    assert run.key == nm.Ref("event", "next_element", ("id",)) and run.deadline is not None
    assert light.priority == 70
    # every behaviour of higher priority interrupts overtaking; nothing interrupts the others
    killers = {t.name for t in selector.transitions
               if any(isinstance(a, nm.KillNet) for a in t.actions)}
    assert killers == {f"activate_{b}" for b in
                       ("level_crossing", "traffic_light", "stop", "roundabout", "crosswalk",
                        "yield")}
    # and overtaking does not start while one of them runs
    overtaking = selector.transition(nm.transition_id("selector", "activate_overtaking"))
    waits = {c.args[0].value for c in _calls(overtaking.trigger.guard) if c.fn == "running"}
    assert waits == {"level_crossing", "traffic_light", "stop", "roundabout", "crosswalk",
                     "yield", "overtaking"}


def _calls(expr: nm.Expr | None) -> list[nm.Call]:
    if isinstance(expr, nm.Call):
        return [expr] + [c for a in expr.args for c in _calls(a)]
    if isinstance(expr, nm.Unary):
        return _calls(expr.operand)
    if isinstance(expr, nm.Binary):
        return _calls(expr.left) + _calls(expr.right)
    return []


def test_interruptible_by_name_only_lets_the_named_behaviours_in(tmp_path: Path) -> None:
    result = with_rule(tmp_path, "school_zone", '''import car
behaviour school_zone {
  activate on next_element when next_element.kind == "school_zone" and next_element.distance < 50.0
  priority 45
  interruptible by crosswalk
  input element : rulelang_msgs/msg/RegulatoryElement
  initial state inside { on element_passed -> END }
}
''')
    assert result.ok, [str(d) for d in result.diagnostics]
    killers = {t.name for t in net_of(result, "selector").transitions
               if any(isinstance(a, nm.KillNet) and a.net == "school_zone" for a in t.actions)}
    assert killers == {"activate_crosswalk"}


def test_every_reading_about_an_element_is_matched_to_the_own_one(shipped: CompileResult) -> None:
    stop = net_of(shipped, "stop")
    crossed = stop.transition(nm.transition_id("stop", "crossed")).trigger
    assert crossed.guard == nm.Binary("==", nm.Ref("event", "element_passed", ("id",)),
                                      nm.Ref("input", "element", ("id",)))
    # the merge monitor's readings name their junction: matched as well, the current one too
    safe = stop.transition(nm.transition_id("stop", "wait_safe_merge_safe_merge")).trigger
    assert isinstance(safe, nm.MessageTrigger) and safe.current
    assert safe.guard == nm.Binary("==", nm.Ref("event", "safe_merge", ("element_id",)),
                                   nm.Ref("input", "element", ("id",)))
    crosswalk = net_of(shipped, "crosswalk")
    ped = crosswalk.transition(nm.transition_id("crosswalk", "follow_path_pedestrian")).trigger
    assert ped.guard == nm.Binary("==", nm.Ref("event", "pedestrian", ("element_id",)),
                                  nm.Ref("input", "element", ("id",)))
    # overtaking is activated for no element: its right-gap "safe" is not matched
    overtaking = net_of(shipped, "overtaking")
    passed = overtaking.transition(nm.transition_id("overtaking", "passed")).trigger
    assert passed.guard is None
    (element,) = [v for v in stop.variables if v.name == "element"]
    assert element.follows == "next_element"


def test_a_bad_about_field_is_an_error(tmp_path: Path) -> None:
    car = (RULES / "car.rl").read_text().replace(
        "map_manager/next_element about id", "map_manager/next_element about idd")
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    rules = tmp_path / "rules"
    rules.mkdir()
    (rules / "car.rl").write_text(car)
    (rules / "start.rl").write_text((RULES / "start.rl").read_text())
    assert "about-not-a-field" in codes(compile_paths([rules]))


# --------------------------------------------------------------------------- the checker


def test_the_shipped_nets_send_motion_only_through_the_arbitration(
        shipped: CompileResult) -> None:
    assert [d for n in shipped.nets for d in motion_arbitrated(n)] == []
    selector = net_of(shipped, "selector")
    assert {c.name: c.motion for c in selector.commands}["follow_path"] == "go"


def test_a_command_on_a_motion_topic_without_its_role_is_an_error(
        shipped: CompileResult) -> None:
    crosswalk = net_of(shipped, "crosswalk")
    stop = next(c for c in crosswalk.commands if c.name == "stop_at_line")
    sneaky = nm.CommandBinding("halt_here", stop.topic, stop.type, stop.module)
    (finding,) = motion_arbitrated(dataclasses.replace(
        crosswalk, commands=(*crosswalk.commands, sneaky)))
    assert finding.code == "motion-not-arbitrated" and "halt_here" in finding.message


def test_a_finally_that_sends_motion_is_warned_about(shipped: CompileResult) -> None:
    crosswalk = net_of(shipped, "crosswalk")
    follow = next(c for c in crosswalk.commands if c.name == "reduce_speed")
    places = tuple(dataclasses.replace(p, entry=(*p.entry, nm.Publish(
        follow.name, follow.topic, follow.type, ((("data",), nm.Const(9.0)),))))
        if p.end else p for p in crosswalk.places)
    (finding,) = motion_arbitrated(dataclasses.replace(crosswalk, places=places))
    assert finding.code == "finally-sends-motion" and finding.severity == "warning"


def test_a_deadline_that_does_not_tell_the_user_is_found_too(shipped: CompileResult) -> None:
    broken = [dataclasses.replace(n, transitions=tuple(
        dataclasses.replace(t, actions=()) if t.name == "yield_timeout" else t
        for t in n.transitions)) if n.kind == "selector" else n for n in shipped.nets]
    res = check_system(broken, ["start"], [])
    (finding,) = [v for v in res.violations if v.prop == "every_activation_ends_or_is_killed"]
    assert finding.behaviour == "yield" and "activate_yield" in finding.witness()[-1]


def test_a_net_that_nothing_starts_is_reported_on_a_bundle(shipped: CompileResult) -> None:
    start = net_of(shipped, "start")
    lonely = dataclasses.replace(start, name="lonely", autostart=False)
    (finding,) = never_started([*shipped.nets, lonely])
    assert (finding.code, finding.net) == ("net-never-started", "lonely")
    assert never_started(list(shipped.nets)) == []
    assert never_started([lonely]) == []  # one file alone cannot know who runs it


def test_a_reading_not_matched_to_the_own_element_is_an_error(shipped: CompileResult) -> None:
    light = net_of(shipped, "traffic_light")
    assert element_matching(light) == []
    unmatched = dataclasses.replace(light, transitions=tuple(
        dataclasses.replace(t, trigger=nm.MessageTrigger("green_light"))
        if t.name == "green" else t for t in light.transitions))
    (finding,) = element_matching(unmatched)
    assert (finding.code, finding.element) == ("element-not-matched", "traffic_light.t.green")


@pytest.mark.parametrize(("net", "transition", "event"), [
    ("crosswalk", "follow_path_pedestrian", "pedestrian"),
    ("crosswalk", "stop_no_pedestrian", "no_pedestrian"),
    ("stop", "wait_safe_merge_safe_merge", "safe_merge"),
    ("yield", "follow_path_not_safe_merge", "not_safe_merge"),
    ("roundabout", "gap_closed", "not_safe_merge"),
])
def test_a_pedestrian_or_merge_reading_not_matched_to_the_own_element_is_an_error(
        shipped: CompileResult, net: str, transition: str, event: str) -> None:
    """The monitors' readings name their crosswalk or junction (`about element_id`): a net
    deciding on one without matching it to its element is the checker's error, as for a
    light's colour."""
    behaviour = net_of(shipped, net)
    assert element_matching(behaviour) == []
    tid = nm.transition_id(net, transition)
    unmatched = dataclasses.replace(behaviour, transitions=tuple(
        dataclasses.replace(t, trigger=nm.MessageTrigger(event, None, t.trigger.current))
        if t.id == tid and isinstance(t.trigger, nm.MessageTrigger) else t
        for t in behaviour.transitions))
    (finding,) = element_matching(unmatched)
    assert (finding.code, finding.element) == ("element-not-matched", tid)


def test_a_manoeuvre_state_that_ignores_an_abort_is_flagged(shipped: CompileResult) -> None:
    overtaking = net_of(shipped, "overtaking")
    assert manoeuvre_aborts(overtaking) == []
    before_fix = dataclasses.replace(overtaking, transitions=tuple(
        t for t in overtaking.transitions if t.name != "zone_ending_while_switching"))
    (finding,) = manoeuvre_aborts(before_fix)
    assert finding.code == "manoeuvre-ignores-abort"
    assert finding.element == "overtaking.p.switch_left" and "overtaking_zone" in finding.message


def test_the_checker_is_clean_on_the_shipped_rules(shipped: CompileResult) -> None:
    result = check_nets(list(shipped.nets))
    assert [str(d) for d in result.diagnostics if d.severity in ("error", "warning")] == []


def test_an_immediate_guard_reading_another_lights_reading_is_not_matched(
        shipped: CompileResult) -> None:
    light = net_of(shipped, "traffic_light")
    speed = nm.Ref("event", "velocity", ("data",))
    bare = nm.Binary(">=", nm.Ref("event", "amber_light", ("distance",)), speed)
    unmatched = dataclasses.replace(light, transitions=tuple(
        dataclasses.replace(t, trigger=nm.ImmediateTrigger(bare))
        if t.name == "safe_stop" else t for t in light.transitions))
    (finding,) = element_matching(unmatched)
    assert (finding.code, finding.element) == ("element-not-matched", "traffic_light.t.safe_stop")


def test_a_command_sending_the_latest_report_of_any_element_is_flagged(tmp_path: Path) -> None:
    result = with_rule(tmp_path, "stale", '''import car
behaviour stale {
  activate on next_element when next_element.kind == "school_zone" and next_element.distance <= 30.0
  input element : rulelang_msgs/msg/RegulatoryElement
  initial state stop {
    entry { send stop_at_line(element_id = element.id, distance = next_element.distance) }
    on element_passed -> END
  }
}
''')
    assert result.ok, [str(d) for d in result.diagnostics]
    (finding,) = [d for d in element_matching(net_of(result, "stale"))]
    assert (finding.code, finding.severity) == ("command-reads-any-element", "warning")
    assert "element.distance" in (finding.help or "")
