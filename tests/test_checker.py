"""The checker: each analysis on hand-written nets (code, witness, location), properties,
bindings, guards, the command line and its output formats."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from rulecore.diagnostics import Diagnostic
from rulecore.netmodel import (
    Binary,
    Call,
    CommandBinding,
    Const,
    EndedTrigger,
    EventBinding,
    ImmediateTrigger,
    LeadsTo,
    Marked,
    MessageTrigger,
    Net,
    Never,
    NeverSendAfter,
    Param,
    Place,
    Publish,
    Ref,
    SourceRef,
    StartTimer,
    StateAnd,
    TimeoutTrigger,
    Transition,
)
from rulecore.pnml import read_pnml
from rulelang.analysis.checker import CheckResult, check_nets
from rulelang.analysis.guards import Answer, Cond, Context, may_both_hold, solve
from rulelang.cli.main import main

NETS = Path(__file__).parent / "nets"
ROOT = Path(__file__).parent.parent


def check_fixture(name: str) -> CheckResult:
    return check_nets(read_pnml((NETS / f"{name}.pnml").read_bytes()))


def only(result: CheckResult, code: str) -> list[Diagnostic]:
    return [d for d in result.diagnostics if d.code == code]


def codes(result: CheckResult) -> list[str]:
    return sorted(d.code for d in result.diagnostics)


# --------------------------------------------------------------------------- the analyses


def test_a_deadlock_is_reported_at_the_stuck_place_with_its_firing_sequence() -> None:
    result = check_fixture("deadlock")
    assert codes(result) == ["deadlock"]
    (d,) = result.diagnostics
    assert d.severity == "error"
    assert (d.net, d.element, d.span) == ("deadlock", "stuck", None)
    assert d.witness == ("begin", "wrong_turn")
    assert "{stuck}" in d.message


def test_a_second_token_in_a_place_is_reported_with_the_shortest_sequence() -> None:
    result = check_fixture("two_tokens")
    # `finish` can also fire while `right` is still marked: a token left behind at END.
    assert codes(result) == ["not-1-safe", "tokens-at-end"]
    (d,) = only(result, "not-1-safe")
    assert (d.net, d.element) == ("two_tokens", "right_done")
    assert d.witness == ("fork", "left_done", "right_done")
    assert "'joined'" in d.message


def test_an_unreachable_place_and_a_dead_transition_are_named_by_id() -> None:
    result = check_fixture("unreachable")
    assert codes(result) == ["dead-transition", "unreachable-place"]
    assert only(result, "dead-transition")[0].element == "never"
    assert only(result, "unreachable-place")[0].element == "orphan"
    assert all(d.witness is None for d in result.diagnostics)


def test_a_loop_that_cannot_reach_end_is_no_termination_not_a_deadlock() -> None:
    result = check_fixture("loop")
    assert codes(result) == ["no-termination"]
    (d,) = result.diagnostics
    assert (d.element, d.witness) == ("a", ("enter_loop",))
    assert d.notes == ("2 reachable markings cannot get there",)


def test_a_clean_net_has_no_findings() -> None:
    result = check_fixture("clean")
    assert result.diagnostics == []
    (stats,) = result.stats
    assert (stats.places, stats.transitions, stats.reachable_markings) == (7, 6, 7)


def test_a_plain_net_without_end_is_checked_for_everything_but_termination() -> None:
    result = check_fixture("no_end")
    assert codes(result) == ["no-end-place"]
    assert result.diagnostics[0].severity == "note" and not result.has_errors


def test_only_an_unresolved_choice_on_one_event_is_a_conflict() -> None:
    result = check_fixture("conflict")
    # `speed >= limit` and `speed < 10.0`: disjoint at the default limit 10, not for a
    # deployment that sets it lower, so the solver reports them with that witness.
    d, by_param = only(result, "conflict")
    assert "'slow_if_far' and 'stop_if_near'" in by_param.message
    (values,) = [n for n in by_param.notes if n.startswith("both guards hold for")]
    assert "(default 10.0)" in values
    assert d.severity == "warning" and not result.has_errors
    assert "'brake' and 'swerve'" in d.message
    assert d.span is not None and (d.span.file, d.span.line, d.span.col) == \
        ("rules/conflict.rl", 4, 5)
    assert d.witness == ()
    assert d.notes == ("'brake' is at rules/conflict.rl:3:5",
                       "both guards hold for: pedestrian.data = true")


# --------------------------------------------------------------------------- nets in Python


def src(line: int) -> SourceRef:
    return SourceRef("rules/demo.rl", line, 3)


BOOL = "std_msgs/msg/Bool"
PED = EventBinding("pedestrian", "/event_monitor/pedestrian", BOOL,
                   Binary("==", Ref("event", "pedestrian", ("data",)), Const(True)))
NOPED = EventBinding("no_pedestrian", "/event_monitor/pedestrian", BOOL,
                     Binary("==", Ref("event", "no_pedestrian", ("data",)), Const(False)))
GO = CommandBinding("go", "/local_nav/max_speed", "std_msgs/msg/Float64")
STOP = CommandBinding("halt", "/local_nav/emergency_stop", "std_msgs/msg/Empty")


def crossing(*, broken: bool = False, properties: tuple = ()) -> Net:  # type: ignore[type-arg]
    """watch --no_pedestrian--> going (sends go) --pedestrian--> stopped (sends halt)
    --no_pedestrian--> going; going --timeout--> END. Broken: pedestrian leads to going."""
    go = Publish("go", GO.topic, GO.type, ((("data",), Const(3.0)),))
    halt = Publish("halt", STOP.topic, STOP.type)
    places = (Place("watch", "watch", initial=True, source=src(1)),
              Place("going", "going", entry=(go, StartTimer("t", Const(1.0))), source=src(2)),
              Place("stopped", "stopped", entry=(halt,), source=src(3)),
              Place("END", "END", end=True))
    after_ped = "going" if broken else "stopped"
    ts = (Transition("clear", "clear", ("watch",), ("going",), MessageTrigger("no_pedestrian"),
                     source=src(4)),
          Transition("ped", "ped", ("going",), (after_ped,), MessageTrigger("pedestrian"),
                     source=src(5)),
          Transition("resume", "resume", ("stopped",), ("going",),
                     MessageTrigger("no_pedestrian"), source=src(6)),
          Transition("done", "done", ("going",), ("END",), TimeoutTrigger("t"), source=src(7)))
    return Net("crossing", "behaviour", places, ts, events=(PED, NOPED), commands=(GO, STOP),
               properties=properties, source=src(1))


def test_a_correct_net_passes_its_declared_properties() -> None:
    props = (Never("not_both", StateAnd(Marked("going"), Marked("stopped")), src(10)),
             NeverSendAfter("no_go_after_ped", "go", ("pedestrian",), ("no_pedestrian",),
                            src(11)),
             LeadsTo("ped_stops", "pedestrian", "event", "stopped", "END", src(12)))
    result = check_nets([crossing(properties=props)])
    assert [d for d in result.diagnostics if d.severity != "note"] == []


def test_a_never_send_after_violation_has_a_counterexample() -> None:
    prop = NeverSendAfter("no_go_after_ped", "go", ("pedestrian",), ("no_pedestrian",), src(11))
    result = check_nets([crossing(broken=True, properties=(prop,))])
    (d,) = only(result, "property-violated")
    assert d.span is not None and d.span.line == 11
    assert d.witness == ("clear", "ped")
    assert "'no_go_after_ped'" in d.message and "'ped' publishes 'go'" in d.message


def test_a_leads_to_violation_shows_the_firing_that_skips_the_goal() -> None:
    prop = LeadsTo("ped_stops", "pedestrian", "event", "stopped", "END", src(12))
    (d,) = only(check_nets([crossing(broken=True, properties=(prop,))]), "property-violated")
    assert d.witness == ("clear", "ped", "done")
    assert "marks 'END'" in d.message


def test_a_never_violation_names_the_marking() -> None:
    prop = Never("never_going", Marked("going"), src(10))
    (d,) = only(check_nets([crossing(properties=(prop,))]), "property-violated")
    assert d.witness == ("clear",) and "{going}" in d.message


def test_a_property_over_an_unknown_place_is_an_error() -> None:
    prop = Never("typo", Marked("stoped"), src(10))
    (d,) = only(check_nets([crossing(properties=(prop,))]), "property-unknown")
    assert "'stoped'" in d.message


def test_a_forever_net_that_cannot_return_home_is_reported() -> None:
    places = (Place("ini", "ini", initial=True), Place("wait", "wait"), Place("busy", "busy"),
              Place("lost", "lost"))
    imm = MessageTrigger("pedestrian")
    ts = (Transition("start", "start", ("ini",), ("wait",), imm),
          Transition("work", "work", ("wait",), ("busy",), imm),
          Transition("back", "back", ("busy",), ("wait",), imm),
          Transition("escape", "escape", ("busy",), ("lost",), imm),
          Transition("spin", "spin", ("lost",), ("lost",), imm))
    net = Net("latent", "task", places, ts, forever=True, events=(PED,))
    result = check_nets([net])
    assert codes(result) == ["conflict", "no-home-marking"]  # back/escape: an open choice
    (d,) = only(result, "no-home-marking")
    assert d.element == "lost"
    assert d.witness == ("start", "work", "escape") and "{wait}" in d.message


def test_timers_and_sub_net_calls_are_checked_structurally() -> None:
    places = (Place("a", "a", initial=True, entry=(StartTimer("unused", Const(1.0)),)),
              Place("END", "END", end=True))
    ts = (Transition("t", "t", ("a",), ("END",), EndedTrigger("child")),)
    result = check_nets([Net("n", "behaviour", places, ts)])
    assert {"timer-without-timeout", "ended-never-run"} <= set(codes(result))


# --------------------------------------------------------------------------- bindings


def binding_net(events: tuple[EventBinding, ...], guard: object = None,
                publish: Publish | None = None,
                commands: tuple[CommandBinding, ...] = ()) -> Net:
    places = (Place("a", "a", initial=True, source=src(1)), Place("END", "END", end=True))
    trig = MessageTrigger(events[0].name if events else "ghost", guard)  # type: ignore[arg-type]
    ts = (Transition("t", "t", ("a",), ("END",), trig,
                     actions=(publish,) if publish else (), source=src(2)),)
    return Net("b", "behaviour", places, ts, events=events, commands=commands)


def test_bad_topic_and_type_names_are_binding_errors() -> None:
    ev = EventBinding("e", "/bad topic/2x", "std_msgs/Bool", source=src(5))
    messages = [d.message for d in only(check_nets([binding_net((ev,))]), "binding")]
    assert any("not a valid ROS 2 topic name" in m for m in messages)
    assert any("package/msg/Type" in m for m in messages)


@pytest.mark.parametrize("topic", ["/a/b", "~/private", "/x_1/{ns}/y", "rel/name"])
def test_valid_topic_names_pass(topic: str) -> None:
    from rulecore.bindings import topic_problem

    assert topic_problem(topic) is None


@pytest.mark.parametrize("topic", ["", "/a/", "/a//b", "/1a", "/a b", "/a/~b", "~x"])
def test_invalid_topic_names_fail(topic: str) -> None:
    from rulecore.bindings import topic_problem

    assert topic_problem(topic) is not None


def test_a_missing_field_of_a_real_message_type_is_a_binding_error() -> None:
    ev = EventBinding("e", "/e", BOOL)
    guard = Binary("==", Ref("event", "e", ("value",)), Const(True))
    (d,) = only(check_nets([binding_net((ev,), guard)]), "binding")
    assert "std_msgs/msg/Bool has no field 'value'" in d.message
    assert d.span is not None and d.span.line == 2


def test_an_incompatible_field_value_is_a_binding_error() -> None:
    ev = EventBinding("e", "/e", BOOL)
    cmd = CommandBinding("speed", "/speed", "std_msgs/msg/Float64")
    pub = Publish("speed", "/speed", "std_msgs/msg/Float64", ((("data",), Const("fast")),))
    (d,) = only(check_nets([binding_net((ev,), publish=pub, commands=(cmd,))]), "binding")
    assert "field data is a float" in d.message


def test_nested_fields_of_real_types_resolve() -> None:
    ev = EventBinding("pose", "/pose", "geometry_msgs/msg/PoseStamped")
    guard = Binary("<", Ref("event", "pose", ("pose", "position", "x")), Const(3.0))
    assert only(check_nets([binding_net((ev,), guard)]), "binding") == []


def test_comparing_a_bool_field_with_a_number_is_a_binding_error() -> None:
    ev = EventBinding("e", "/e", BOOL)
    guard = Binary("<", Ref("event", "e", ("data",)), Const(3))
    assert only(check_nets([binding_net((ev,), guard)]), "binding")


def test_an_uninstalled_message_package_is_a_note_not_an_error() -> None:
    ev = EventBinding("e", "/e", "no_such_pkg_xyz/msg/Thing")
    guard = Binary("==", Ref("event", "e", ("anything",)), Const(1))
    result = check_nets([binding_net((ev,), guard)])
    assert only(result, "binding") == []
    (note,) = only(result, "binding-unchecked")
    assert note.severity == "note" and "'no_such_pkg_xyz'" in note.message


def test_the_projects_own_messages_are_checked_with_the_compilers_schemas(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from rulecore.bindings import MessageTypes
    from rulecore.schemas import Schemas

    ev = EventBinding("e", "/e", "rulelang_msgs/msg/RegulatoryElement")
    guard = Binary("==", Ref("event", "e", ("kind_of_thing",)), Const("stop"))
    # Nets alone: the installed prefix (AMENT_PREFIX_PATH) holds the package's .msg files.
    (d,) = only(check_nets([binding_net((ev,), guard)]), "binding")
    assert "RegulatoryElement has no field 'kind_of_thing'" in d.message
    # No prefix: the folder the interface names (what the compiler registered) is enough.
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    assert only(check_nets([binding_net((ev,), guard)]), "binding-unchecked")
    schemas = Schemas()
    schemas.add_package_dir(Path(__file__).resolve().parent.parent / "interfaces")
    (d,) = only(check_nets([binding_net((ev,), guard)], types=MessageTypes(schemas)), "binding")
    assert "has no field 'kind_of_thing'" in d.message


def test_triggers_without_bindings_and_unused_declarations_are_reported() -> None:
    unused_ev = EventBinding("spare", "/spare", BOOL)
    unused_cmd = CommandBinding("idle", "/idle", "std_msgs/msg/Empty")
    net = binding_net((), commands=(unused_cmd,))
    net = Net(net.name, net.kind, net.places, net.transitions, events=(unused_ev,),
              commands=net.commands)
    result = check_nets([net])
    assert {"unbound-event", "unused-event", "unused-command"} <= set(codes(result))
    assert only(result, "unbound-event")[0].severity == "error"
    assert only(result, "unused-event")[0].severity == "warning"


# --------------------------------------------------------------------------- guards


def ctx(**params: float) -> Context:
    return Context(topics={"pedestrian": "/p", "no_pedestrian": "/p", "e": "/e"},
                   types={f"param:{k}": "float" for k in params}, defaults=dict(params))


X = Ref("event", "e", ("data",))
LIMIT = Ref("param", "limit")


@pytest.mark.parametrize(("a", "b", "overlap"), [
    (Binary("<", X, Const(10.0)), Binary(">=", X, Const(10.0)), False),
    (Binary("<", X, Const(10.0)), Binary(">", X, Const(5.0)), True),
    (Binary("==", X, Const("red")), Binary("==", X, Const("green")), False),
    (Binary("==", X, Const("red")), Binary("!=", X, Const("green")), True),
    (Binary(">=", X, Binary("*", X, X)), Binary("<", X, Binary("*", X, X)), False),
    (Binary("and", Binary(">", X, Const(1.0)), Binary("<", X, Const(2.0))),
     Binary("or", Binary("<=", X, Const(1.0)), Binary(">=", X, Const(2.0))), False),
    # Arithmetic is decided, not assumed: x + 1 < 0 and x > 0 cannot both hold.
    (Binary("<", Binary("+", X, Const(1.0)), Const(0.0)), Binary(">", X, Const(0.0)), False),
    # A parameter ranges over every value: x < limit and x > 20 hold together for limit > 20.
    (Binary("<", X, LIMIT), Binary(">", X, Const(20.0)), True),
    (Binary("<", X, LIMIT), Binary(">=", X, LIMIT), False),
    (Binary("<", Call("distance", (X, X)), Const(0.0)), Const(True), False),
    (Binary("<", Call("sqrt", (X,)), Const(0.0)), Const(True), False),
])
def test_guard_overlap_is_decided_by_the_solver(a: Binary, b: Binary, overlap: bool) -> None:
    assert may_both_hold([Cond(a, "e"), Cond(b, "e")], ctx(limit=10.0)) is overlap


def test_an_overlap_comes_with_a_witness_assignment() -> None:
    answer = solve([Cond(Binary("<", X, LIMIT), "e"), Cond(Binary(">", X, Const(20.0)), "e")],
                   ctx(limit=10.0))
    assert answer.sat and answer.proved
    values = dict(w.split(" = ", 1) for w in answer.witness)
    x, limit = float(values["e.data"]), float(values["limit"].split(" (")[0])
    assert 20.0 < x < limit and "(default 10.0)" in values["limit"]


def test_declared_parameter_ranges_narrow_what_the_solver_considers() -> None:
    ranged = dataclasses.replace(ctx(limit=10.0), param_ranges=(Binary("<=", LIMIT,
                                                                      Const(15.0)),))
    assert not may_both_hold([Cond(Binary("<", X, LIMIT), "e"),
                              Cond(Binary(">", X, Const(20.0)), "e")], ranged)


def test_declared_field_ranges_narrow_what_the_solver_considers() -> None:
    dist = Ref("event", "e", ("distance",))
    ranged = dataclasses.replace(ctx(), field_ranges={"e": (Binary(">=", dist, Const(0.0)),)})
    guard = [Cond(Binary("<", dist, Const(-1.0)), "e")]
    assert may_both_hold(guard, ctx()) and not may_both_hold(guard, ranged)


def test_events_on_one_topic_read_one_message() -> None:
    where_true = Binary("==", Ref("event", "pedestrian", ("data",)), Const(True))
    where_false = Binary("==", Ref("event", "no_pedestrian", ("data",)), Const(False))
    assert not may_both_hold([Cond(where_true, "pedestrian"), Cond(where_false, "no_pedestrian")],
                             ctx())
    # Latest values of two events are two messages: both filters can hold.
    assert may_both_hold([Cond(where_true), Cond(where_false)], ctx())


def test_a_contradictory_guard_on_the_only_way_to_end_is_reported() -> None:
    speed = Ref("event", "velocity", ("data",))
    vel = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64")
    guard = Binary("and", Binary(">", speed, Const(5.0)), Binary("<", speed, Const(3.0)))
    places = (Place("a", "a", initial=True, source=src(1)), Place("END", "END", end=True))
    ts = (Transition("go", "go", ("a",), ("END",), MessageTrigger("velocity", guard),
                     source=src(2)),)
    result = check_nets([Net("n", "behaviour", places, ts, events=(vel,))])
    (d,) = only(result, "guard-never-true")
    assert d.severity == "error" and d.element == "go" and d.span is not None
    assert "deadlock" in codes(result) and "dead-transition" not in codes(result)


def test_a_conflict_names_values_for_which_both_guards_hold() -> None:
    speed = Ref("event", "velocity", ("data",))
    vel = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64")
    places = (Place("a", "a", initial=True), Place("END", "END", end=True))
    ts = (Transition("slow", "slow", ("a",), ("END",),
                     MessageTrigger("velocity", Binary("<", speed, Const(5.0)))),
          Transition("stop", "stop", ("a",), ("END",),
                     MessageTrigger("velocity", Binary("<", speed, Ref("param", "lim")))))
    net = Net("n", "behaviour", places, ts, events=(vel,),
              params=(Param("lim", "float", 1.0),))
    (d,) = only(check_nets([net]), "conflict")
    assert any(n.startswith("both guards hold for: ") and "velocity.data = " in n
               for n in d.notes)


def test_a_guard_a_parameter_range_makes_impossible_is_never_true() -> None:
    speed = Ref("event", "velocity", ("data",))
    vel = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64")
    guard = Binary("and", Binary("<", speed, Ref("param", "lim")), Binary(">", speed,
                                                                         Const(20.0)))
    places = (Place("a", "a", initial=True), Place("END", "END", end=True))
    ts = (Transition("go", "go", ("a",), ("END",), MessageTrigger("velocity", guard)),
          Transition("out", "out", ("a",), ("END",), TimeoutTrigger("t")))
    free = Net("n", "behaviour", places, ts, events=(vel,),
               params=(Param("lim", "float", 10.0),))
    ranged = dataclasses.replace(free, params=(Param("lim", "float", 10.0, range=(0.0, 15.0)),))
    assert not only(check_nets([free]), "guard-never-true")  # a deployment may set lim = 30
    (d,) = only(check_nets([ranged]), "guard-never-true")
    assert d.element == "go"


def _with_band(tmp_path: Path, band: str) -> Path:
    """The shipped rules plus a copy of overtaking whose activation also needs `band`."""
    rules = tmp_path / "rules"
    shutil.copytree(ROOT / "rules", rules)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    text = (rules / "overtaking.rl").read_text()
    old = "activate on front_car when front_car.data < desired_speed - min_speed_gain"
    assert old in text, "overtaking.rl changed shape; update this test"
    text = text.replace("behaviour overtaking {", "behaviour overtaking_fast {").replace(
        old, old.replace("when ", f"when {band} and "))
    (rules / "overtaking_fast.rl").write_text(text)
    return rules


def _unranged(net: Net) -> Net:
    return dataclasses.replace(net, params=tuple(dataclasses.replace(p, range=None)
                                                 for p in net.params))


def test_parameter_ranges_decide_activations_that_read_parameters(tmp_path: Path) -> None:
    from rulelang.compiler.compile import compile_paths

    nets = compile_paths([_with_band(tmp_path, "front_car.data >= 60.0")]).nets
    # desired_speed in 1..40, min_speed_gain in 0.5..10: overtaking starts below 39.5 m/s,
    # the copy at 60 m/s or more (a car ahead is at most 100 m/s: car.rl's valid range):
    # disjoint, proven over the ranges.
    assert not only(check_nets(nets), "conflict")
    # Without the ranges a deployment could set desired_speed above 60: both may fire.
    (d,) = only(check_nets([_unranged(n) for n in nets]), "conflict")
    assert "overtaking.desired_speed = " in " ".join(d.notes)


def test_an_overlap_that_remains_within_the_ranges_is_reported_with_values_inside_them(
        tmp_path: Path) -> None:
    from rulelang.compiler.compile import compile_paths

    nets = compile_paths([_with_band(tmp_path, "front_car.data >= 30.0")]).nets
    (d,) = only(check_nets(nets), "conflict")
    (note,) = [n for n in d.notes if n.startswith("both guards hold for: ")]
    values = {k: float(v.split(" (")[0])
              for k, v in (w.split(" = ") for w in note.removeprefix(
                  "both guards hold for: ").split(", "))}
    desired, gain = values["overtaking.desired_speed"], values["overtaking.min_speed_gain"]
    assert 1.0 <= desired <= 40.0 and 0.5 <= gain <= 10.0
    assert 30.0 <= values["front_car.data"] < desired - gain


# --------------------------------------------------------------------------- command line


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    code = main(["check", *args])
    return code, capsys.readouterr().out


def test_exit_codes_follow_errors_warnings_and_usage(capsys: pytest.CaptureFixture[str],
                                                      tmp_path: Path) -> None:
    assert run_cli(capsys, str(NETS / "clean.pnml"))[0] == 0
    assert run_cli(capsys, str(NETS / "conflict.pnml"))[0] == 0  # warnings only
    assert run_cli(capsys, str(NETS / "deadlock.pnml"))[0] == 1
    assert run_cli(capsys, str(tmp_path / "missing.pnml"))[0] == 2
    assert run_cli(capsys, str(tmp_path))[0] == 2  # an empty folder
    with pytest.raises(SystemExit) as exc:
        main(["check", "--max-markings", "zero", str(NETS / "clean.pnml")])
    assert exc.value.code == 2


def test_text_output_is_ruff_like_with_witness(capsys: pytest.CaptureFixture[str]) -> None:
    code, out = run_cli(capsys, str(NETS / "deadlock.pnml"))
    assert code == 1
    assert "deadlock:stuck: error[deadlock]" in out
    assert "= witness: begin -> wrong_turn" in out
    assert out.rstrip().endswith("1 error, 0 warnings")


def test_json_output_lists_findings_and_optional_stats(capsys: pytest.CaptureFixture[str]) -> None:
    _, out = run_cli(capsys, "--format", "json", str(NETS / "two_tokens.pnml"))
    finding, _at_end = json.loads(out)
    assert {"code", "severity", "net", "message", "location", "witness"} <= set(finding)
    assert finding["location"] == {"file": "nets/two_tokens.pnml", "net": "two_tokens",
                                   "element": "right_done"}
    assert finding["witness"] == ["fork", "left_done", "right_done"]
    _, out = run_cli(capsys, "--format", "json", "--stats", str(NETS / "clean.pnml"),
                     str(NETS / "loop.pnml"))
    body = json.loads(out)
    assert [s["net"] for s in body["stats"]] == ["clean", "loop"]
    assert body["stats"][1]["reachable_markings"] == 4
    assert set(body["stats"][0]) == {"net", "places", "transitions", "reachable_markings",
                                     "edges", "seconds", "reduced_markings",
                                     "reduced_seconds"}


def test_sarif_output_is_a_2_1_0_log(capsys: pytest.CaptureFixture[str]) -> None:
    _, out = run_cli(capsys, "--format", "sarif", str(NETS / "conflict.pnml"),
                     str(NETS / "loop.pnml"))
    log = json.loads(out)
    assert log["version"] == "2.1.0"
    (run,) = log["runs"]
    rules = [r["id"] for r in run["tool"]["driver"]["rules"]]
    for result in run["results"]:
        assert rules[result["ruleIndex"]] == result["ruleId"]
        assert result["level"] in ("error", "warning", "note")
    by_rule = {r["ruleId"]: r for r in reversed(run["results"])}  # the first of each code
    region = by_rule["conflict"]["locations"][0]["physicalLocation"]["region"]
    assert (region["startLine"], region["startColumn"]) == (4, 5)
    loop = by_rule["no-termination"]
    assert loop["locations"][0]["logicalLocations"][0]["fullyQualifiedName"] == "loop/a"
    assert loop["properties"]["witness"] == ["enter_loop"]


@pytest.mark.parametrize(("content", "what"), [
    (b"<pnml xmlns='http://www.pnml.org/version-2009/grammar/pnml'><net", "not well-formed"),
    (b"just some text", "not well-formed"),
    (b"<html><body/></html>", "not PNML"),
    (b"<?xml version='1.0'?><!DOCTYPE x [<!ENTITY a 'b'>]><x>&a;</x>", "DTD"),
])
def test_unreadable_files_are_findings_not_tracebacks(
        capsys: pytest.CaptureFixture[str], tmp_path: Path, content: bytes, what: str) -> None:
    path = tmp_path / "bad.pnml"
    path.write_bytes(content)
    code, out = run_cli(capsys, str(path))
    assert code == 1 and "error[unreadable-net]" in out and what in out
    assert "Traceback" not in out


def test_an_unsupported_net_type_is_a_finding(capsys: pytest.CaptureFixture[str],
                                              tmp_path: Path) -> None:
    text = (NETS / "clean.pnml").read_text().replace(
        "grammar/ptnet", "grammar/symmetricnet")
    (tmp_path / "coloured.pnml").write_text(text)
    code, out = run_cli(capsys, str(tmp_path / "coloured.pnml"))
    assert code == 1 and "error[unreadable-net]" in out


def test_the_marking_limit_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    # The reduced spaces obey the limit too: at 2 markings they decide nothing either.
    code, out = run_cli(capsys, "--max-markings", "2", str(NETS / "clean.pnml"))
    assert code == 1 and "error[state-space-limit]" in out


# --------------------------------------------------------------------------- shipped rules

def test_the_shipped_rules_and_nets_pass(capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    assert run_cli(capsys, "rules")[0] == 0
    assert run_cli(capsys, "generated_nets")[0] == 0


def test_a_broken_crosswalk_fails_its_declared_properties_with_counterexamples(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for name in ("car.rl", "crosswalk.rl"):
        shutil.copy(ROOT / "rules" / name, tmp_path / name)
    rule = tmp_path / "crosswalk.rl"
    text = rule.read_text()
    # While following the path, a pedestrian now only slows the car down.
    broken = text.replace("state follow_path {\n    on pedestrian -> stop",
                          "state follow_path {\n    on pedestrian -> reduce_speed")
    assert broken != text, "the crosswalk rule changed shape; update this test"
    rule.write_text(broken)
    code, out = run_cli(capsys, "--format", "json", str(tmp_path))
    assert code == 1
    failed = {f["message"].split("'")[1]: f for f in json.loads(out)
              if f["code"] == "property-violated"}
    assert {"stops_for_pedestrians", "pedestrian_means_stop"} <= set(failed)
    witness = failed["stops_for_pedestrians"]["witness"]
    assert witness[-1] == "follow_path_pedestrian"
    assert failed["stops_for_pedestrians"]["location"]["file"].endswith("crosswalk.rl")


def test_a_cycle_of_unguarded_immediate_transitions_is_a_livelock() -> None:
    imm = ImmediateTrigger()
    places = (Place("a", "a", initial=True), Place("b", "b"), Place("c", "c"),
              Place("END", "END", end=True))
    ts = (Transition("enter", "enter", ("a",), ("b",), MessageTrigger("pedestrian")),
          Transition("spin", "spin", ("b",), ("c",), imm),
          Transition("spin_back", "spin_back", ("c",), ("b",), imm),
          Transition("leave", "leave", ("c",), ("END",), MessageTrigger("pedestrian")))
    net = Net("n", "behaviour", places, ts, events=(PED,))
    (d,) = only(check_nets([net]), "immediate-livelock")
    assert d.element == "b"
    assert d.witness == ("enter", "spin", "spin_back")
    assert "spin -> spin_back" in d.message


def test_a_transition_preempted_by_an_unguarded_immediate_one_is_shadowed() -> None:
    places = (Place("a", "a", initial=True), Place("b", "b"), Place("END", "END", end=True))
    ts = (Transition("now", "now", ("a",), ("b",), ImmediateTrigger()),
          Transition("later", "later", ("a",), ("END",), MessageTrigger("pedestrian")),
          Transition("done", "done", ("b",), ("END",), MessageTrigger("pedestrian")))
    result = check_nets([Net("n", "behaviour", places, ts, events=(PED,))])
    (d,) = only(result, "shadowed-transition")
    assert d.element == "later" and d.severity == "warning"


# --------------------------------------------------------------------------- issue 15: no wrong or silent answers


def three_state_branches(k: int) -> Net:
    """ini -fork-> a_i -> b_i -> c_i (k branches), c_1..c_k -join-> END: 3^k + 2 markings."""
    places = [Place("ini", "ini", initial=True), Place("END", "END", end=True)]
    places += [Place(f"{x}{i}", f"{x}{i}") for i in range(k) for x in "abc"]
    imm = ImmediateTrigger()
    ts = [Transition("fork", "fork", ("ini",), tuple(f"a{i}" for i in range(k)), imm),
          Transition("join", "join", tuple(f"c{i}" for i in range(k)), ("END",), imm)]
    ts += [Transition(f"{x}{i}", f"{x}{i}", (f"{s}{i}",), (f"{d}{i}",), imm)
           for i in range(k) for x, s, d in (("s", "a", "b"), ("u", "b", "c"))]
    return Net(f"branches{k}", "plain", tuple(places), tuple(ts))


def test_a_capped_exploration_reports_no_deadlock_where_a_transition_is_enabled() -> None:
    result = check_nets([three_state_branches(6)], max_markings=100, reduction=False)
    assert "deadlock" not in codes(result)
    (limit,) = only(result, "state-space-limit")
    assert "termination" in limit.notes[0]
    # Universal findings are not decided on the explored part either.
    assert not {"dead-transition", "unreachable-place", "no-termination"} & set(codes(result))


def test_a_capped_exploration_still_reports_a_deadlock_it_reached() -> None:
    net = three_state_branches(6)
    stuck = Transition("jam", "jam", ("ini",), ("a0",), ImmediateTrigger())  # a0 only: stuck
    net = Net(net.name, net.kind, net.places, (stuck, *net.transitions))
    (d,) = only(check_nets([net], max_markings=50), "deadlock")
    assert d.witness is not None and d.witness[-1] != "fork"


def test_the_cli_marking_limit_on_parallel_branches_is_no_false_deadlock(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from rulecore.pnml_write import render_pnml

    path = tmp_path / "branches.pnml"
    path.write_bytes(render_pnml(three_state_branches(5)))
    code, out = run_cli(capsys, "--max-markings", "100", "--format", "json", str(path))
    assert code == 0  # no false deadlock, and the reduced spaces decide the rest
    assert [f["code"] for f in json.loads(out)] == ["state-space-reduced"]


def test_skipped_conflict_analysis_is_said_in_the_output() -> None:
    net = crossing()
    other = Transition("ped2", "ped2", ("going",), ("stopped",), MessageTrigger("pedestrian"),
                       source=src(8))
    net = Net(net.name, net.kind, net.places, (*net.transitions, other), events=net.events,
              commands=net.commands, source=net.source)
    assert only(check_nets([net]), "conflict")
    result = check_nets([net], max_conflict_states=2)
    assert not only(result, "conflict")
    (note,) = only(result, "conflicts-unchecked")
    assert note.severity == "note" and "not checked" in note.message


def test_one_topic_bound_with_two_message_types_is_a_binding_error() -> None:
    a = EventBinding("e", "/shared", BOOL, source=src(5))
    b = EventBinding("f", "/shared", "std_msgs/msg/Float64", source=src(6))
    result = check_nets([binding_net((a,)), binding_net((b,))])
    (d,) = [d for d in only(result, "binding") if "/shared" in d.message]
    assert d.span is not None and d.span.line == 6
    assert "std_msgs/msg/Bool" in d.message and "std_msgs/msg/Float64" in d.message
    same = check_nets([binding_net((a,)), binding_net((EventBinding("g", "/shared", BOOL),))])
    assert not [d for d in only(same, "binding") if "/shared" in d.message]


def test_tokens_left_behind_at_end_are_reported() -> None:
    imm = MessageTrigger("pedestrian")
    places = (Place("a", "a", initial=True, source=src(1)), Place("left", "left", source=src(2)),
              Place("right", "right", source=src(3)), Place("END", "END", end=True))
    ts = (Transition("fork", "fork", ("a",), ("left", "right"), imm),
          Transition("finish", "finish", ("left",), ("END",), imm),
          Transition("other", "other", ("right",), ("END",), imm))
    result = check_nets([Net("forked", "behaviour", places, ts, events=(PED,))])
    (d,) = only(result, "tokens-at-end")
    assert d.severity == "error" and d.element == "right"
    assert d.witness == ("fork", "finish") and "right" in d.message


def test_property_messages_use_state_names_not_place_ids() -> None:
    base = crossing(broken=True)
    places = tuple(Place(f"crossing.p.{p.name}", p.name, p.initial, p.end, p.entry, p.source)
                   for p in base.places)
    ts = tuple(Transition(t.id, t.name, tuple(f"crossing.p.{i}" for i in t.inputs),
                          tuple(f"crossing.p.{o}" for o in t.outputs), t.trigger, t.actions,
                          t.priority, t.source) for t in base.transitions)
    prop = LeadsTo("ped_stops", "pedestrian", "event", "crossing.p.stopped", "crossing.p.END",
                   src(12))
    net = Net(base.name, base.kind, places, ts, events=base.events, commands=base.commands,
              properties=(prop,))
    (d,) = only(check_nets([net]), "property-violated")
    assert "'stopped'" in d.message and "'END'" in d.message and "crossing.p." not in d.message


def test_rules_and_their_nets_checked_together_report_each_finding_once(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for name in ("car.rl", "crosswalk.rl"):
        shutil.copy(ROOT / "rules" / name, tmp_path / name)
    rule = tmp_path / "crosswalk.rl"
    rule.write_text(rule.read_text().replace(
        "state follow_path {\n    on pedestrian -> stop",
        "state follow_path {\n    on pedestrian -> reduce_speed"))
    out_dir = tmp_path / "nets"
    assert main(["compile", str(tmp_path), "-o", str(out_dir)]) in (0, 1)
    capsys.readouterr()
    _, alone = run_cli(capsys, "--format", "json", str(tmp_path))
    _, together = run_cli(capsys, "--format", "json", str(tmp_path), str(out_dir))
    assert sorted(f["message"] for f in json.loads(together)) == \
        sorted(f["message"] for f in json.loads(alone))


def test_a_stale_net_beside_its_rule_is_reported(capsys: pytest.CaptureFixture[str],
                                                 tmp_path: Path) -> None:
    for name in ("car.rl", "crosswalk.rl"):
        shutil.copy(ROOT / "rules" / name, tmp_path / name)
    out_dir = tmp_path / "nets"
    main(["compile", str(tmp_path), "-o", str(out_dir)])
    rule = tmp_path / "crosswalk.rl"
    rule.write_text(rule.read_text().replace("priority 50", "priority 51"))
    capsys.readouterr()
    code, out = run_cli(capsys, "--format", "json", str(tmp_path), str(out_dir))
    assert "generated-stale" in [f["code"] for f in json.loads(out)] and code == 1


def test_sarif_steps_point_at_the_fired_transitions_and_rules_are_described(
        capsys: pytest.CaptureFixture[str]) -> None:
    prop = NeverSendAfter("no_go_after_ped", "go", ("pedestrian",), ("no_pedestrian",), src(11))
    from rulelang.analysis.sarif import build_sarif

    net = crossing(broken=True, properties=(prop,))
    log = build_sarif(check_nets([net]).diagnostics, {}, [net])
    (run,) = log["runs"]
    (result,) = [r for r in run["results"] if r["ruleId"] == "property-violated"]
    steps = result["codeFlows"][0]["threadFlows"][0]["locations"]
    lines = [s["location"]["physicalLocation"]["region"]["startLine"] for s in steps]
    assert lines == [4, 5]  # 'clear' at line 4, 'ped' at line 5; the finding is at line 11
    for rule in run["tool"]["driver"]["rules"]:
        assert rule["fullDescription"]["text"]
        assert rule["helpUri"].startswith("file://") and rule["helpUri"].endswith(
            "checker.md#what-is-checked")


@pytest.mark.parametrize(("a", "b"), [
    (Binary("==", X, Const("stop")), Binary("==", X, Const("yield"))),
    (Binary("and", Binary(">=", X, Const(1000.0)), Binary("<", X, Const(2000.0))),
     Binary("and", Binary(">=", X, Const(2000.0)), Binary("<", X, Const(3000.0)))),
    (Binary("==", X, Const(5.0)), Binary(">", X, Const(5.0))),
])
def test_the_fast_path_agrees_with_the_solver(a: Binary, b: Binary) -> None:
    from rulelang.analysis.guards import quick_disjoint

    conds = [Cond(a, "e"), Cond(b, "e")]
    assert quick_disjoint(conds, ctx())
    assert solve(conds, ctx(), fast=False) == solve(conds, ctx()) == \
        Answer(sat=False, proved=True)
    assert not quick_disjoint([Cond(a, "e"), Cond(Binary("!=", X, Const(0.5)), "e")], ctx())


def test_the_interfaces_valid_ranges_reach_the_solver() -> None:
    from rulecore.netmodel import FieldRange

    speed = Ref("event", "velocity", ("data",))
    plain = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64")
    ranged = EventBinding("velocity", "/local_nav/velocity", "std_msgs/msg/Float64",
                          ranges=(FieldRange(("data",), ">=", 0.0),))
    places = (Place("a", "a", initial=True), Place("END", "END", end=True))
    ts = (Transition("back", "back", ("a",), ("END",),
                     MessageTrigger("velocity", Binary("<", speed, Const(-1.0)))),)
    assert not only(check_nets([Net("n", "behaviour", places, ts, events=(plain,))]),
                    "guard-never-true")
    (d,) = only(check_nets([Net("n", "behaviour", places, ts, events=(ranged,))]),
                "guard-never-true")
    assert d.element == "back"


def test_a_net_file_whose_duration_is_zero_is_an_error_of_the_checker(tmp_path: Path) -> None:
    """A net written by another tool (or edited by hand) is checked like a compiled one."""
    from rulecore.netmodel import (
        Const,
        Param,
        Place,
        Ref,
        StartTimer,
        TimeoutTrigger,
        Transition,
    )

    places = (Place("n.p.a", "a", initial=True, entry=(StartTimer("t", Const(0.0)),
                                                      StartTimer("u", Ref("param", "w")))),
              Place("n.p.END", "END", end=True))
    net = Net("n", "behaviour", places, (
        Transition("n.t.t", "t", ("n.p.a",), ("n.p.END",), TimeoutTrigger("t")),
        Transition("n.t.u", "u", ("n.p.a",), ("n.p.END",), TimeoutTrigger("u"))),
        params=(Param("w", "float", -2.0),))
    found = [d for d in check_nets([net]).diagnostics if d.code == "duration-not-positive"]
    assert [d.message for d in found] == [
        "timer 't' waits 0 s (a number): a duration must be a positive number of seconds",
        "timer 'u' waits -2 s (the default of parameter 'w'): a duration must be a positive "
        "number of seconds"]


def test_deadlock_and_termination_beyond_the_marking_limit_are_decided_by_the_reduction(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from rulecore.pnml_write import render_pnml

    net = three_state_branches(13)  # 3^13 + 2 = 1,594,325 markings
    result = check_nets([net], max_markings=1000)
    # Everything is decided on reduced spaces: a note, not an error.
    assert codes(result) == ["state-space-reduced"]
    (limit,) = result.diagnostics
    assert limit.severity == "note"
    assert any("decided on the reduced state space" in n for n in limit.notes)
    (stats,) = result.stats
    assert stats.reduced_markings is not None and stats.reduced_markings < 100
    # A deadlock planted in one branch is found beyond the limit all the same.
    jam = Transition("jam", "jam", ("b0",), ("x",), ImmediateTrigger())
    broken = Net(net.name, net.kind, (*net.places, Place("x", "x")), (*net.transitions, jam))
    found = check_nets([broken], max_markings=1000)
    assert "deadlock" in codes(found)
    off = check_nets([broken], max_markings=1000, reduction=False)
    assert "deadlock" not in codes(off) and off.stats[0].reduced_markings is None
    path = tmp_path / "b.pnml"
    path.write_bytes(render_pnml(broken))
    code, out = run_cli(capsys, "--max-markings", "1000", "--no-reduction", "--stats", str(path))
    assert code == 1 and "error[deadlock]" not in out


# --------------------------------------------------------------------------- pruned vs exhaustive


def _exhaustive_guards(net: Net, ctx_: Context) -> frozenset[int]:
    from rulelang.analysis.guards import conditions

    return frozenset(i for i, t in enumerate(net.transitions)
                     if not solve(conditions(net, t), ctx_, fast=False).sat)


def _same_as_exhaustive(nets: list[Net]) -> int:
    """Asserts the pruned guard and conflict analyses agree with the exhaustive ones on every
    net; returns how many candidate pairs there were."""
    from rulelang.analysis.checker import _At, candidate_pairs, unsatisfiable_guards
    from rulelang.analysis.guards import context_for

    pairs = 0
    for net in nets:
        c = context_for(net)
        never, _ = unsatisfiable_guards(net, c, _At(net))
        assert never == _exhaustive_guards(net, c), net.name
        pruned = candidate_pairs(net, c)
        assert pruned == candidate_pairs(net, c, prune=False), net.name
        pairs += len(pruned)
    return pairs


def test_the_pruned_checker_finds_what_the_exhaustive_one_finds_on_the_shipped_rules() -> None:
    from rulelang.compiler.compile import compile_paths

    _same_as_exhaustive(compile_paths([ROOT / "rules"]).nets)


def test_the_pruned_checker_finds_what_the_exhaustive_one_finds_on_a_generated_rulebook(
        tmp_path: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_scale
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    from rulelang.compiler.compile import compile_paths

    bench_scale.write_rule_set(tmp_path / "rules", 20)
    _same_as_exhaustive(compile_paths([tmp_path / "rules"]).nets)


LATEST = Ref("event", "w", ("data",))  # another event's latest value, under its filter
FILTERS = (Binary(">", LATEST, Const(100.0)),
           Binary("and", Binary(">", LATEST, Const(1.0)), Binary("<", LATEST, Const(0.0))))


def _activations(guards: list[Binary | None], where: Binary | None = None) -> Net:
    """A selector-like net: one place, one event, a transition per guard; `w`'s latest value
    (with the filter `where`) and parameters p0..p3 in 0..50 and p4 without a range."""
    ev = EventBinding("e", "/e", "custom/msg/E")
    other = EventBinding("w", "/w", "custom/msg/W", where=where)
    places = (Place("idle", "idle", initial=True), Place("END", "END", end=True))
    ts = tuple(Transition(f"t{i}", f"t{i}", ("idle",), ("END",), MessageTrigger("e", g))
               for i, g in enumerate(guards))
    params = tuple(Param(f"p{i}", "float", 10.0, range=(0.0, 50.0)) for i in range(4))
    params += (Param("p4", "float", 10.0),)
    return Net("sel", "behaviour", places, ts, events=(ev, other), params=params)


KIND = Ref("event", "e", ("kind",))
DIST = Ref("event", "e", ("distance",))


def _random_guard(rng: object) -> Binary | None:
    import random

    assert isinstance(rng, random.Random)
    atoms: list[Binary] = []
    for _ in range(rng.randint(0, 3)):
        pick = rng.random()
        if pick < 0.4:
            atoms.append(Binary(rng.choice(["==", "!="]), KIND,
                                Const(rng.choice(["stop", "yield", "light"]))))
        elif pick < 0.7:
            atoms.append(Binary(rng.choice(["<", "<=", ">", ">=", "=="]), DIST,
                                Const(float(rng.randint(-2, 60)))))
        elif pick < 0.8:
            atoms.append(Binary(rng.choice(["<", "<=", ">", ">="]), DIST,
                                Ref("param", f"p{rng.randint(0, 4)}")))
        elif pick < 0.9:
            atoms.append(Binary(rng.choice(["<", "<=", ">="]), LATEST,
                                rng.choice([Ref("param", "p4"), Ref("param", "p1"),
                                            Const(float(rng.randint(-5, 150)))])))
        else:
            atoms.append(Binary("or", Binary("<", DIST, Const(5.0)),
                                Binary("==", KIND, Const("stop"))))
    if not atoms:
        return None
    out = atoms[0]
    for a in atoms[1:]:
        out = Binary("and", out, a)
    return out


@pytest.mark.parametrize("seed", range(12))
def test_the_pruned_checker_finds_what_the_exhaustive_one_finds_on_random_guards(
        seed: int) -> None:
    # Guards over one message (its kind and distance), constants and ranged parameters: the
    # bounds decide most, the solver the rest, the answers are the solver's on every one.
    import random

    rng = random.Random(seed)
    _same_as_exhaustive([_activations([_random_guard(rng) for _ in range(14)],
                                      FILTERS[seed % 2] if seed % 3 else None)])


def test_the_bounds_decide_without_the_solver_and_agree_with_it() -> None:
    from rulelang.analysis.guards import quick_decide

    decided = 0
    for seed in range(300):
        import random

        rng = random.Random(seed)
        net = _activations([_random_guard(rng), _random_guard(rng)],
                           FILTERS[seed % 2] if seed % 3 else None)
        from rulelang.analysis.guards import conditions, context_for

        c = context_for(net)
        conds = conditions(net, net.transitions[0]) + conditions(net, net.transitions[1])
        verdict = quick_decide(conds, c)
        if verdict is not None:
            decided += 1
            assert verdict == solve(conds, c, fast=False).sat, conds
    assert decided > 150  # most pairs need no solver


def test_dead_transitions_unreachable_places_and_conflicts_beyond_the_limit_are_found() -> None:
    # Parallel branches, then two transitions on one event from one place (a conflict the
    # explored part never reaches), a transition that needs a place nothing marks (dead) and
    # that place (unreachable): the partial exploration finds what the full one finds.
    base = three_state_branches(8)
    ev = EventBinding("go", "/go", "std_msgs/msg/Empty")
    places = [p if p.id != "END" else Place("x", "x") for p in base.places]
    places += [Place("END", "END", end=True), Place("ghost", "ghost")]
    ts = [t if t.name != "join" else Transition("join", "join", t.inputs, ("x",), t.trigger)
          for t in base.transitions]
    ts += [Transition("left", "left", ("x",), ("END",), MessageTrigger("go")),
           Transition("right", "right", ("x",), ("END",), MessageTrigger("go")),
           Transition("never", "never", ("ghost", "x"), ("END",), MessageTrigger("go"))]
    net = Net("late", "behaviour", tuple(places), tuple(ts), events=(ev,))

    def found(result: CheckResult) -> set[tuple[str, str | None]]:
        return {(d.code, d.element) for d in result.diagnostics
                if d.code in ("conflict", "dead-transition", "unreachable-place")}

    full, part = check_nets([net]), check_nets([net], max_markings=200)
    assert found(full) == found(part) == {("conflict", "right"), ("dead-transition", "never"),
                                          ("unreachable-place", "ghost")}
    # What is left undecided is named: the branches are unguarded immediate transitions, and
    # whether they shadow another speaks of every marking.
    (limit,) = only(part, "state-space-limit")
    assert limit.notes[0].startswith("not decided on a partial state space: shadowed")
    assert any("dead transitions, unreachable places and conflicts were decided" in n
               for n in limit.notes)
    (conflict,) = only(part, "conflict")
    assert conflict.witness is not None and conflict.witness[-1] == "join"


def test_a_home_marking_beyond_the_limit_is_left_undecided_and_says_why() -> None:
    base = three_state_branches(8)
    loop = Transition("again", "again", ("END",), ("ini",), ImmediateTrigger())
    places = [p if p.id != "END" else Place("END", "done") for p in base.places]
    net = Net("loop", "behaviour", tuple(places), (*base.transitions, loop), forever=True)
    result = check_nets([net], max_markings=200)
    (limit,) = only(result, "state-space-limit")
    assert "home marking" in limit.notes[0] and "every reachable marking" in limit.notes[0]
    assert "dead transitions" not in limit.notes[0]  # those the reduced searches decided


def test_a_second_token_and_tokens_at_end_beyond_the_limit_are_found() -> None:
    # The explored part never reaches them: a reduced search does, with a witness.
    base = three_state_branches(8)
    double = Transition("double", "double", ("c0",), ("b1",), ImmediateTrigger())
    early = Transition("early", "early", ("c7",), ("END",), ImmediateTrigger())
    for extra, code in ((double, "not-1-safe"), (early, "tokens-at-end")):
        net = Net(base.name, base.kind, base.places, (*base.transitions, extra))
        full = only(check_nets([net]), code)
        part = only(check_nets([net], max_markings=100), code)
        assert full and part, code
        assert part[0].element == full[0].element
        assert part[0].witness is not None and net.transitions[0].name == part[0].witness[0]
