"""The engine on nets built in Python: firing, receptivity, timers, sub-nets, owners, params."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pytest
from helpers_nets import EVENTS, ini, make_net, place, publish, trans
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.engine.executive import Drop, Effect, Engine, ParamError, Receptivity, Status
from dispatcher.engine.program import ProgramError
from rulecore.netmodel import (
    Binary,
    CancelTimer,
    Const,
    EndedTrigger,
    EventBinding,
    ImmediateTrigger,
    KillNet,
    MessageTrigger,
    Net,
    Param,
    Ref,
    RunNet,
    SetGlobal,
    StartTimer,
    TimeoutTrigger,
    Unary,
    Variable,
)

PED, MERGE = "/event_monitor/pedestrian", "/event_monitor/merge"


class Harness:
    """An engine on a virtual clock that records everything it emits."""

    def __init__(self, nets: Iterable[Net], params: dict[str, Any] | None = None) -> None:
        self.t = 0.0
        self.effects: list[Effect] = []
        self.statuses: list[Status] = []
        self.recept: list[Receptivity] = []
        self.drops: list[Drop] = []
        self.engine = Engine(nets, clock=lambda: self.t, on_effect=self.effects.append,
                             on_status=self.statuses.append, on_receptivity=self.recept.append,
                             params=params, on_drop=self.drops.append)

    def at(self, t: float) -> Engine:
        self.t = t
        self.engine.advance()
        return self.engine

    def send(self, t: float, topic: str, **data: Any) -> None:
        self.at(t).on_message(topic, data)

    def commands(self) -> list[tuple[float, str, dict[str, Any]]]:
        return [(round(e.time, 6), e.command, e.fields) for e in self.effects]

    def fired(self) -> list[str]:
        return [f"{s.net}.{s.transition}" for s in self.statuses if s.kind == "evolved"]

    def kinds(self, net: str) -> list[str]:
        return [s.kind for s in self.statuses if s.net == net]


def crosswalk() -> Net:
    return make_net(
        "crosswalk", ini("watch"),
        place("watch", publish("follow_path", data=9.0)),
        place("stop", publish("reduce_speed", data=0.0)),
        place("END", end=True),
        trans("pedestrian", "watch", "stop", MessageTrigger("pedestrian")),
        trans("no_pedestrian", "stop", "END", MessageTrigger("no_pedestrian")))


@pytest.fixture
def cw() -> Harness:
    return Harness([crosswalk()])


# --------------------------------------------------------------------------- basic firing


def test_a_run_sets_the_initial_marking_and_the_ini_timer_fires_after_300_ms(cw: Harness) -> None:
    ticket = cw.engine.request_run("crosswalk", owner="gui")
    assert ticket.instance == 1
    assert cw.engine.marking("crosswalk") == [("ini",)]
    cw.at(0.29)
    assert cw.engine.marking("crosswalk") == [("ini",)]
    cw.at(0.31)
    assert cw.engine.marking("crosswalk") == [("watch",)]
    assert cw.commands() == [(0.3, "follow_path", {"data": 9.0})]


def test_a_message_fires_only_enabled_transitions_that_listen_to_it(cw: Harness) -> None:
    cw.engine.request_run("crosswalk")
    cw.send(0.1, PED, data=True)  # still in ini: not receptive yet
    assert cw.engine.marking("crosswalk") == [("ini",)]
    cw.send(0.5, PED, data=False)  # watch does not listen to no_pedestrian
    assert cw.engine.marking("crosswalk") == [("watch",)]
    cw.send(0.6, PED, data=True)
    assert cw.engine.marking("crosswalk") == [("stop",)]
    assert cw.commands()[-1] == (0.6, "reduce_speed", {"data": 0.0})


def test_an_event_filter_splits_one_topic_into_two_events(cw: Harness) -> None:
    cw.engine.request_run("crosswalk")
    cw.send(0.5, PED, data=True)
    cw.send(0.7, PED, data=False)
    assert cw.engine.marking("crosswalk") == []
    assert cw.kinds("crosswalk")[-1] == "ended"
    trig = next(s.trigger for s in cw.statuses if s.transition == "no_pedestrian")
    assert trig == {"kind": "message", "event": "no_pedestrian", "topic": PED,
                    "data": {"data": False}}


def test_status_records_carry_time_transition_trigger_and_new_marking(cw: Harness) -> None:
    cw.engine.request_run("crosswalk", owner="gui", priority=3)
    cw.send(1.0, PED, data=True)
    evolved = [s for s in cw.statuses if s.kind == "evolved"]
    assert [(s.time, s.transition, s.marking) for s in evolved] == [
        (0.3, "ini_timeout", ("watch",)), (1.0, "pedestrian", ("stop",))]
    started = cw.statuses[0].to_json()
    assert started["status"] == "started" and started["owner"] == "gui"
    json.dumps([s.to_json() for s in cw.statuses])  # serialisable for the monitor


def test_conflicts_resolve_by_priority_then_declaration_order() -> None:
    net = make_net("race", ini("a"), place("a"), place("low"), place("high"), place("second"),
                   trans("first_declared", "a", "second", MessageTrigger("velocity")),
                   trans("low", "a", "low", MessageTrigger("velocity")),
                   trans("high", "a", "high", MessageTrigger("velocity"), priority=5),
                   forever=True)
    h = Harness([net])
    h.engine.request_run("race")
    h.send(1.0, "/local_nav/velocity", data=0.0)
    assert h.engine.marking("race") == [("high",)]
    net2 = make_net("race", ini("a"), place("a"), place("low"), place("second"),
                    trans("first_declared", "a", "second", MessageTrigger("velocity")),
                    trans("low", "a", "low", MessageTrigger("velocity")), forever=True)
    h2 = Harness([net2])
    h2.engine.request_run("race")
    h2.send(1.0, "/local_nav/velocity", data=0.0)
    assert h2.engine.marking("race") == [("second",)]


def test_a_transition_disabled_by_an_earlier_firing_of_the_same_message_is_skipped() -> None:
    # two parallel branches listen to one message; the first consumes the shared token
    net = make_net("share", ini("a"), place("a"), place("b"), place("c"),
                   trans("one", "a", "b", MessageTrigger("velocity")),
                   trans("two", "a", "c", MessageTrigger("velocity")),
                   trans("back", "b", "a", MessageTrigger("velocity")), forever=True)
    h = Harness([net])
    h.engine.request_run("share")
    h.send(1.0, "/local_nav/velocity", data=1.0)
    # `back` was not enabled before the message, so it does not fire on the same message
    assert h.engine.marking("share") == [("b",)]
    assert h.fired()[-1] == "share.one"


def test_a_guard_reads_the_triggering_message_and_the_latest_value_of_another_event() -> None:
    close = Binary("<", Ref("event", "velocity", ("data",)), Const(1.0))
    guard = Binary("and", Binary("==", Ref("event", "safe_merge", ("data",)), Const(True)), close)
    net = make_net("g", ini("wait"), place("wait"), place("go"),
                   trans("go", "wait", "go", MessageTrigger("safe_merge", guard)), forever=True)
    h = Harness([net])
    h.engine.request_run("g")
    h.send(1.0, MERGE, data=True)  # no velocity yet: guard false, counted
    assert h.engine.marking("g") == [("wait",)] and h.engine.stats["no_value"] == 1
    h.send(1.1, "/local_nav/velocity", data=5.0)
    h.send(1.2, MERGE, data=True)
    assert h.engine.marking("g") == [("wait",)]
    h.send(1.3, "/local_nav/velocity", data=0.2)
    h.send(1.4, MERGE, data=True)
    assert h.engine.marking("g") == [("go",)]


# --------------------------------------------------------------------------- follow-ups and timers


def test_an_immediate_transition_fires_as_soon_as_its_guard_holds_on_latest_values() -> None:
    slow = Binary("<", Ref("event", "velocity", ("data",)), Const(0.1))
    net = make_net("imm", ini("moving"), place("moving"), place("stopped", publish(
        "user_info", data="stopped")), trans("halt", "moving", "stopped", ImmediateTrigger(slow)),
        forever=True)
    h = Harness([net])
    h.engine.request_run("imm")
    h.send(0.1, "/local_nav/velocity", data=0.0)  # arrives while still in ini
    h.at(0.3)  # entering `moving`, the guard already holds: fires without another message
    assert h.engine.marking("imm") == [("stopped",)]
    assert h.commands() == [(0.3, "user_info", {"data": "stopped"})]


def test_an_immediate_transition_waiting_on_a_value_fires_when_the_value_arrives() -> None:
    slow = Binary("<", Ref("event", "velocity", ("data",)), Const(0.1))
    net = make_net("imm", ini("moving"), place("moving"), place("stopped"),
                   trans("halt", "moving", "stopped", ImmediateTrigger(slow)), forever=True)
    h = Harness([net])
    h.engine.request_run("imm")
    h.send(0.5, "/local_nav/velocity", data=4.0)
    assert h.engine.marking("imm") == [("moving",)]
    h.send(0.6, "/local_nav/velocity", data=0.0)
    assert h.engine.marking("imm") == [("stopped",)]


def current_merge_net() -> Net:
    """hold --(timer)--> wait, which waits for the *current* merge state to be safe."""
    return make_net("wait", ini("hold"), place("hold", StartTimer("hold", Const(1.0))),
                    place("wait"), place("go", publish("follow_path", data=3.0)),
                    place("END", end=True),
                    trans("held", "hold", "wait", TimeoutTrigger("hold")),
                    trans("safe", "wait", "go", MessageTrigger("safe_merge", current=True)),
                    trans("passed", "go", "END", MessageTrigger("velocity")))


def test_a_current_trigger_takes_a_state_reported_before_the_state_was_entered() -> None:
    h = Harness([current_merge_net()])
    h.engine.request_run("wait")
    h.send(0.8, MERGE, data=True)  # reported once, during the hold
    assert h.engine.marking("wait") == [("hold",)]
    h.at(1.31)
    assert h.engine.marking("wait") == [("go",)]
    assert h.commands() == [(1.3, "follow_path", {"data": 3.0})]
    (fired,) = [s for s in h.statuses if s.transition == "safe"]
    assert fired.trigger is not None and fired.trigger["current"] is True


def test_a_current_trigger_ignores_a_state_that_was_replaced_by_another() -> None:
    h = Harness([current_merge_net()])
    h.engine.request_run("wait")
    h.send(0.5, MERGE, data=True)
    h.send(0.8, MERGE, data=False)  # not safe any more: safe_merge is no longer current
    h.at(2.0)
    assert h.engine.marking("wait") == [("wait",)]
    h.send(3.0, MERGE, data=True)  # and a new report still fires it as a plain edge
    assert h.engine.marking("wait") == [("go",)]


def test_a_plain_message_trigger_does_not_take_an_earlier_report() -> None:
    net = current_merge_net()
    net = Net(**{**{f: getattr(net, f) for f in net.__dataclass_fields__},
                 "transitions": tuple(
                     t if t.name != "safe" else type(t)(t.id, t.name, t.inputs, t.outputs,
                                                        MessageTrigger("safe_merge"))
                     for t in net.transitions)})
    h = Harness([net])
    h.engine.request_run("wait")
    h.send(0.8, MERGE, data=True)
    h.at(2.0)
    assert h.engine.marking("wait") == [("wait",)]


def following_net() -> Net:
    elem = Variable("element", "message", message_type="rulelang_msgs/msg/RegulatoryElement",
                    kind="input", follows="next_element")
    events = tuple(e if e.name != "next_element" else EventBinding(
        e.name, e.topic, e.type, about=("id",)) for e in EVENTS.values())
    net = make_net("follow", ini("go"),
                   place("go", publish("reduce_speed", data=Ref("input", "element",
                                                                ("distance",)))),
                   place("again", publish("reduce_speed", data=Ref("input", "element",
                                                                   ("distance",)))),
                   trans("slow", "go", "again", MessageTrigger("velocity")),
                   variables=(elem,), forever=True)
    return Net(**{**{f: getattr(net, f) for f in net.__dataclass_fields__}, "events": events})


def test_an_input_that_follows_its_element_reads_the_latest_report_about_it() -> None:
    h = Harness([following_net()])
    h.engine.request_run("follow", args={"element": {"id": 7, "distance": 28.0}})
    h.at(0.5)
    h.send(1.0, "/map_manager/next_element", id=7, distance=20.0)
    h.send(1.5, "/map_manager/next_element", id=9, distance=3.0)  # another element
    h.send(2.0, "/local_nav/velocity", data=1.0)
    assert [c[2]["data"] for c in h.commands()] == [28.0, 20.0]


def own_merge_net(current: bool) -> Net:
    """Activated for `element`: waits (after a velocity report) for a safe merge of its own
    junction, matched as the compiler matches every reading `about` an element."""
    elem = Variable("element", "message", message_type="rulelang_msgs/msg/RegulatoryElement",
                    kind="input", follows="next_element")
    merge_t = "rulelang_msgs/msg/MergeReading"

    def about(e: EventBinding) -> EventBinding:
        if e.name == "next_element":
            return dataclasses.replace(e, about=("id",))
        if e.topic == MERGE:
            return dataclasses.replace(e, type=merge_t, about=("element_id",), where=Binary(
                "==", Ref("event", e.name, ("safe",)), Const(e.name == "safe_merge")))
        return e
    mine = Binary("==", Ref("event", "safe_merge", ("element_id",)),
                  Ref("input", "element", ("id",)))
    net = make_net("own", ini("hold"), place("hold"), place("wait"),
                   place("go", publish("follow_path", data=3.0)),
                   trans("held", "hold", "wait", MessageTrigger("velocity")),
                   trans("safe", "wait", "go", MessageTrigger("safe_merge", mine, current)),
                   variables=(elem,), forever=True)
    return dataclasses.replace(net, events=tuple(about(e) for e in EVENTS.values()))


@pytest.mark.parametrize("current", [False, True], ids=["edge", "current"])
def test_a_reading_about_another_element_neither_decides_nor_changes_this_ones_state(
        current: bool) -> None:
    """The guard of a trigger reads the message that arrived (a "safe" of junction 9 is not
    junction 7's even though 7's latest was "safe"), and the current state is kept per
    element (a "not safe" of junction 9 leaves junction 7's "safe" current)."""
    h = Harness([own_merge_net(current)])
    h.engine.request_run("own", args={"element": {"id": 7, "distance": 28.0}})
    h.send(0.5, MERGE, element_id=7, safe=True)     # 7 is safe, reported while holding
    h.send(0.6, MERGE, element_id=9, safe=False)    # the next junction is not
    h.send(1.0, "/local_nav/velocity", data=0.0)    # the hold is over
    if current:  # 7's "safe" is still its current state: go at once
        assert h.engine.marking("own") == [("go",)]
        return
    assert h.engine.marking("own") == [("wait",)]
    h.send(1.5, MERGE, element_id=9, safe=True)     # 9's safe: not ours
    assert h.engine.marking("own") == [("wait",)] and h.commands() == []
    h.send(2.0, MERGE, element_id=7, safe=True)
    assert h.engine.marking("own") == [("go",)]
    assert h.commands() == [(2.0, "follow_path", {"data": 3.0})]


def test_a_state_reference_reads_the_marking_of_the_running_sub_net() -> None:
    child = make_net("child", ini("busy"), place("busy"), place("free"),
                     place("END", end=True),
                     trans("relax", "busy", "free", MessageTrigger("velocity")),
                     trans("done", "free", "END", MessageTrigger("start_button")))
    busy = Ref("state", "child", ("busy",))
    parent = make_net("parent", ini("run"), place("run", RunNet("child")), place("out"),
                      trans("take_over", "run", "out",
                            MessageTrigger("front_car", Unary("not", busy)), KillNet("child")),
                      forever=True)
    h = Harness([child, parent])
    h.engine.request_run("parent")
    h.at(0.7)
    h.send(1.0, "/event_monitor/front_car_speed", data=2.0)
    assert h.engine.marking("parent") == [("run",)]  # the child is busy: held
    h.send(1.5, "/local_nav/velocity", data=0.0)
    h.send(2.0, "/event_monitor/front_car_speed", data=2.0)
    assert h.engine.marking("parent") == [("out",)] and h.engine.marking("child") == []


def test_a_timer_computed_to_zero_fires_in_the_same_step() -> None:
    """(A literal 0 is refused before the net runs; see the timing tests below.)"""
    zero = Binary("-", Const(1.0), Const(1.0))
    net = make_net("z", ini("a"), place("a", StartTimer("t", zero)), place("b"),
                   trans("t", "a", "b", TimeoutTrigger("t")), forever=True)
    h = Harness([net])
    h.engine.request_run("z")
    h.at(0.3)
    assert h.engine.marking("z") == [("b",)]
    assert h.engine.next_deadline() is None


def test_a_timer_started_in_a_place_is_cancelled_when_the_place_loses_its_token() -> None:
    net = make_net("c", ini("wait"), place("wait", StartTimer("late", Const(5.0))),
                   place("left"), place("timedout"),
                   trans("leave", "wait", "left", MessageTrigger("velocity")),
                   trans("late", ["wait"], "timedout", TimeoutTrigger("late")),
                   forever=True)
    h = Harness([net])
    h.engine.request_run("c")
    h.at(1.0)
    assert h.engine.next_deadline() == pytest.approx(5.3)
    h.send(2.0, "/local_nav/velocity", data=1.0)
    assert h.engine.next_deadline() is None
    h.at(10.0)
    assert h.engine.marking("c") == [("left",)]


def test_an_expiry_with_no_enabled_timeout_transition_is_dropped() -> None:
    net = make_net("d", ini("a"), place("a"), place("b"), place("c"),
                   trans("go", "a", "b", MessageTrigger("velocity"), StartTimer("x", Const(1.0))),
                   trans("x", "c", "a", TimeoutTrigger("x")), forever=True)
    h = Harness([net])
    h.engine.request_run("d")
    h.send(0.5, "/local_nav/velocity", data=1.0)
    h.at(2.0)
    assert h.engine.marking("d") == [("b",)]
    assert h.engine.stats["dropped_expiries"] == 1


def test_cancel_timer_and_set_global_actions() -> None:
    moving = Binary("==", Ref("global", "mode"), Const("go"))
    net = make_net("gl", ini("a"),
                   place("a", StartTimer("x", Const(1.0)), SetGlobal("mode", Const("go"))),
                   place("b"), place("c"),
                   trans("cancel", "a", "b", ImmediateTrigger(moving), CancelTimer("x")),
                   trans("x", "b", "c", TimeoutTrigger("x")),
                   variables=(Variable("mode", "string", "wait"),), forever=True)
    h = Harness([net])
    h.engine.request_run("gl")
    h.at(5.0)
    assert h.engine.marking("gl") == [("b",)]
    assert h.engine.instances()[0]["globals"] == {"mode": "go"}


def test_an_immediate_cycle_is_reported_as_a_livelock_not_looped_forever() -> None:
    net = make_net("loop", ini("a"), place("a"), place("b"),
                   trans("ab", "a", "b", ImmediateTrigger()),
                   trans("ba", "b", "a", ImmediateTrigger()), forever=True)
    h = Harness([net])
    h.engine.request_run("loop")
    h.at(0.5)
    assert h.engine.stats["livelocks"] == 1
    assert any(s.kind == "error" and "livelock" in s.detail for s in h.statuses)


# --------------------------------------------------------------------------- sub-nets


def parent_and_child(child_end_on: str = "velocity") -> list[Net]:
    child = make_net("child", ini("work"), place("work"), place("END", end=True),
                     trans("done", "work", "END", MessageTrigger(child_end_on)))
    parent = make_net("parent", ini("run"),
                      place("run", RunNet("child", (("speed", Const(3.0)),))),
                      place("after"),
                      trans("child_ended", "run", "after", EndedTrigger("child"),
                            publish("user_info", data="child ended")),
                      trans("stop_it", "run", "after", MessageTrigger("start_button"),
                            KillNet("child")),
                      forever=True)
    return [child, parent]


def test_a_sub_net_reaching_end_notifies_its_parent() -> None:
    h = Harness(parent_and_child())
    h.engine.request_run("parent")
    h.at(0.3)
    (child,) = [i for i in h.engine.instances() if i["net"] == "child"]
    assert child["parent"] == 1 and child["owner"] == "parent#1"
    h.at(0.6)
    h.send(1.0, "/local_nav/velocity", data=0.0)
    assert h.engine.marking("child") == []
    assert h.engine.marking("parent") == [("after",)]
    assert h.commands() == [(1.0, "user_info", {"data": "child ended"})]


def test_the_typed_view_of_the_running_instances_has_their_parent_marking_and_timers() -> None:
    from dispatcher.engine.instance import InstanceView, views

    h = Harness(parent_and_child())
    h.engine.request_run("parent")
    h.at(0.3)
    running = views(h.engine.instances())
    assert [type(i) for i in running] == [InstanceView, InstanceView]
    parent, child = running
    assert (parent.net, parent.parent, child.net, child.parent) == ("parent", None, "child", 1)
    assert child.owner == "parent#1" and child.marking == tuple(h.engine.marking("child")[0])
    assert child.timers == h.engine.instances()[1]["timers"]


def test_kill_net_stops_the_child_and_its_children() -> None:
    grandchild = make_net("grandchild", ini("x"), place("x"), forever=True)
    nets = parent_and_child()
    nets[0] = make_net("child", ini("work"), place("work", RunNet("grandchild")),
                       place("END", end=True),
                       trans("done", "work", "END", MessageTrigger("velocity")))
    h = Harness(nets + [grandchild])
    h.engine.request_run("parent")
    h.at(1.0)
    assert {i["net"] for i in h.engine.instances()} == {"parent", "child", "grandchild"}
    h.send(2.0, "/user_gui/start")
    assert [i["net"] for i in h.engine.instances()] == ["parent"]
    assert h.kinds("grandchild")[-1] == "killed" and h.kinds("child")[-1] == "killed"
    assert h.engine.marking("parent") == [("after",)]
    assert not any(c[1] == "user_info" for c in h.commands())  # a kill is no END


def cleaning_child() -> Net:
    """A behaviour whose `finally` switches something off (its END place's entry)."""
    return make_net("child", ini("work"), place("work", publish("reduce_speed", data=2.0)),
                    place("END", publish("user_info", data="child cleaned up"), end=True),
                    trans("done", "work", "END", MessageTrigger("velocity")))


@pytest.mark.parametrize("how", ["parent kill", "host kill", "parent killed", "parent ended"])
def test_finally_runs_however_the_child_is_stopped(how: str) -> None:
    nets = parent_and_child()
    nets[0] = cleaning_child()
    if how == "parent ended":  # the parent reaches its own END while the child still runs
        nets[1] = make_net("parent", ini("run"), place("run", RunNet("child")),
                           place("END", end=True),
                           trans("quit", "run", "END", MessageTrigger("start_button")))
    h = Harness(nets)
    h.engine.request_run("parent", owner="gui")
    h.at(1.0)
    assert h.engine.marking("child") == [("work",)]
    if how == "host kill":
        h.at(2.0).request_kill("child", owner="gui", priority=10)
    elif how == "parent killed":
        h.at(2.0).request_kill("parent", owner="gui")
    else:
        h.send(2.0, "/user_gui/start")
    assert h.engine.marking("child") == []
    assert (2.0, "user_info", {"data": "child cleaned up"}) in h.commands()
    assert h.kinds("child")[-1] == "killed"


def test_finally_runs_once_when_the_child_reaches_end_itself() -> None:
    nets = parent_and_child()
    nets[0] = cleaning_child()
    h = Harness(nets)
    h.engine.request_run("parent")
    h.send(1.0, "/local_nav/velocity", data=0.0)
    assert [c for c in h.commands() if c[1] == "user_info"] == [
        (1.0, "user_info", {"data": "child cleaned up"}), (1.0, "user_info", {"data": "child ended"})]


def test_an_interruption_kills_the_running_child_and_starts_the_next_in_one_step() -> None:
    """The selector's `A_interrupts_B`: kill B (its finally runs first), start A, one step."""
    b = cleaning_child()
    a = make_net("urgent", ini("act"), place("act", publish("reduce_speed", data=0.0)),
                 place("END", end=True),
                 trans("done", "act", "END", MessageTrigger("velocity")))
    selector = make_net("sel", ini("run_child"), place("run_child", RunNet("child")),
                        place("run_urgent", RunNet("urgent")),
                        trans("urgent_interrupts_child", "run_child", "run_urgent",
                              MessageTrigger("front_car"), KillNet("child")),
                        forever=True)
    h = Harness([b, a, selector])
    h.engine.request_run("sel")
    h.at(1.0)
    h.effects.clear()
    h.send(2.0, "/event_monitor/front_car_speed", data=3.0)
    assert h.engine.marking("child") == [] and h.engine.marking("urgent") == [("ini",)]
    assert [(e.command, e.net, e.time) for e in h.effects] == [("user_info", "child", 2.0)]
    kinds = [(s.kind, s.net) for s in h.statuses if s.time == 2.0]
    assert kinds.index(("killed", "child")) < kinds.index(("started", "urgent"))


def test_a_child_killed_from_outside_counts_as_ended_for_its_parent() -> None:
    """The selector must not wait for the deadline with nothing commanding the car: a kill
    request it did not make brings it back to its fallback at once."""
    h = Harness(parent_and_child())
    h.engine.request_run("parent", owner="gui")
    h.at(1.0).request_kill("child", owner="gui", priority=10)
    assert h.engine.marking("parent") == [("after",)]
    assert (1.0, "user_info", {"data": "child ended"}) in h.commands()


def test_a_child_killed_by_its_parent_is_not_reported_back_as_ended() -> None:
    h = Harness(parent_and_child())
    h.engine.request_run("parent")
    h.send(1.0, "/user_gui/start")  # stop_it: the parent kills the child itself
    assert h.engine.marking("parent") == [("after",)]
    assert not any(c[1] == "user_info" for c in h.commands())


def test_an_end_the_parent_cannot_take_yet_waits_for_it() -> None:
    child = make_net("child", ini("END"), place("END", end=True))
    parent = make_net("parent", ini("run"), place("run", RunNet("child")), place("busy"),
                      place("waiting"), place("done"),
                      trans("busy", "run", "busy", ImmediateTrigger()),
                      trans("free", "busy", "waiting", MessageTrigger("velocity")),
                      trans("ended", "waiting", "done", EndedTrigger("child")),
                      forever=True)
    h = Harness([child, parent])
    h.engine.request_run("parent")
    h.at(0.3)  # child runs, parent moves to `busy` immediately
    h.at(0.7)  # child ends while the parent is busy
    assert h.engine.marking("parent") == [("busy",)]
    h.send(1.0, "/local_nav/velocity", data=0.0)
    assert h.engine.marking("parent") == [("done",)]


def test_inputs_reach_the_child_and_a_missing_net_is_an_error_not_a_crash() -> None:
    speed = Ref("input", "speed")
    child = make_net("child", ini("go"), place("go", publish("follow_path", data=speed)),
                     variables=(Variable("speed", "float", kind="input"),), forever=True)
    parent = make_net("parent", ini("a"), place("a", RunNet("child", (("speed", Const(3.0)),)),
                                               RunNet("ghost")), forever=True)
    h = Harness([child, parent])
    h.engine.request_run("parent")
    h.at(1.0)
    assert h.commands() == [(0.6, "follow_path", {"data": 3.0})]
    assert h.engine.stats["run_errors"] == 1
    assert any(s.kind == "error" and "ghost" in s.net for s in h.statuses)


def test_a_sub_net_that_cannot_start_counts_as_ended_for_its_parent() -> None:
    parent = make_net("parent", ini("run"), place("run", RunNet("ghost")), place("done"),
                      trans("over", "run", "done", EndedTrigger("ghost")), forever=True)
    h = Harness([parent])
    h.engine.request_run("parent")
    h.at(0.3)
    assert h.engine.marking("parent") == [("done",)]
    assert any(s.kind == "error" and s.net == "ghost" for s in h.statuses)


# --------------------------------------------------------------------------- owners and modes


def forever_net(name: str) -> Net:
    return make_net(name, ini("a"), place("a"), place("END", end=True),
                    trans("end", "a", "END", MessageTrigger("start_button")))


def test_serial_runs_wait_for_the_owners_previous_run() -> None:
    h = Harness([forever_net("job")])
    first = h.engine.request_run("job", owner="gui", mode="serial")
    second = h.engine.request_run("job", owner="gui", mode="serial")
    other = h.engine.request_run("job", owner="other", mode="serial")
    assert first.instance == 1 and second.queued and other.instance == 2
    h.send(1.0, "/user_gui/start")  # both running instances end; the queued one starts
    assert [i["owner"] for i in h.engine.instances()] == ["gui"]
    assert h.kinds("job").count("queued") == 1


def test_parallel_runs_start_at_once() -> None:
    h = Harness([forever_net("job")])
    assert h.engine.request_run("job", owner="gui").instance == 1
    assert h.engine.request_run("job", owner="gui").instance == 2


def test_only_the_owner_or_a_higher_priority_may_kill() -> None:
    h = Harness([forever_net("job")])
    iid = h.engine.request_run("job", owner="gui", priority=5).instance
    assert h.engine.request_kill("job", owner="intruder", priority=5) == []
    assert h.kinds("job")[-1] == "refused"
    assert h.engine.request_kill("job", owner="intruder", priority=6) == [iid]
    iid2 = h.engine.request_run("job", owner="gui", priority=5).instance
    assert h.engine.request_kill(iid2 or 0, owner="gui") == [iid2]


def test_higher_priority_instances_react_first() -> None:
    nets = [make_net(n, ini("a"), place("a"), place("b", publish("user_info", data=n)),
                     trans("go", "a", "b", MessageTrigger("velocity")), forever=True)
            for n in ("low", "high")]
    h = Harness(nets)
    h.engine.request_run("low", priority=1)
    h.engine.request_run("high", priority=9)
    h.send(1.0, "/local_nav/velocity", data=1.0)
    assert [c[2]["data"] for c in h.commands()] == ["high", "low"]


# --------------------------------------------------------------------------- params


def param_net(name: str = "crosswalk", kind: str = "behaviour") -> Net:
    return make_net(name, ini("a"),
                    place("a", publish("follow_path", data=Ref("param", "speed"))),
                    params=(Param("speed", "float", 3.0),), kind=kind, forever=True)


def test_deployment_params_override_net_defaults() -> None:
    h = Harness([param_net()], params={"crosswalk": {"speed": 2}})
    h.engine.request_run("crosswalk")
    h.at(1.0)
    assert h.commands() == [(0.3, "follow_path", {"data": 2.0})]


def test_a_behaviour_param_override_also_reaches_the_selectors_copy() -> None:
    selector = make_net("selector", ini("a"), place("a", publish(
        "follow_path", data=Ref("param", "crosswalk.activation_distance"))),
        params=(Param("crosswalk.activation_distance", "float", 30.0),), kind="selector",
        forever=True)
    h = Harness([selector, param_net()], params={"crosswalk": {"activation_distance": 25}})
    h.engine.request_run("selector")
    h.at(1.0)
    assert h.commands() == [(0.3, "follow_path", {"data": 25.0})]
    explicit = {"crosswalk": {"activation_distance": 25},
                "selector": {"crosswalk.activation_distance": 40}}
    h2 = Harness([selector, param_net()], params=explicit)
    h2.engine.request_run("selector")
    h2.at(1.0)
    assert h2.commands()[0][2] == {"data": 40.0}


def test_a_parameter_outside_its_declared_range_is_refused_naming_where_it_was_set() -> None:
    ranged = dataclasses.replace(param_net(), params=(Param("speed", "float", 3.0,
                                                           range=(0.5, 10.0)),))
    assert Harness([ranged], params={"crosswalk": {"speed": 10.0}}).engine  # bounds included
    with pytest.raises(ParamError, match=r"crosswalk\.speed \(set by the deployment\): "
                                         r"12\.0 is outside its range 0\.5\.\.10"):
        Harness([ranged], params={"crosswalk": {"speed": 12}})
    with pytest.raises(ParamError, match="nan is outside"):
        Harness([ranged], params={"crosswalk": {"speed": float("nan")}})
    # A net whose own default is outside (a hand-written file) does not start either.
    odd = dataclasses.replace(param_net(), params=(Param("speed", "float", 30.0,
                                                        range=(0.5, 10.0)),))
    with pytest.raises(ParamError, match=r"the net's default"):
        Harness([odd])


@pytest.mark.parametrize("bad, fragment", [
    ({"crosswalk": {"sped": 1.0}}, "no parameter 'sped'"),
    ({"crosswalk": {"speed": "fast"}}, "is a float"),
    ({"crosswalk": 3}, "must be a mapping"),
])
def test_bad_params_are_a_clear_error(bad: dict[str, Any], fragment: str) -> None:
    with pytest.raises(ParamError, match=fragment):
        Harness([param_net()], params=bad)


# --------------------------------------------------------------------------- robustness


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.none(), st.integers(), st.text(max_size=5),
                 st.dictionaries(st.sampled_from(["data", "x", "pose"]),
                                 st.one_of(st.none(), st.booleans(), st.floats(allow_nan=True),
                                           st.text(max_size=3), st.lists(st.integers(),
                                                                         max_size=2)),
                                 max_size=3)))
def test_malformed_message_data_never_raises_and_decides_nothing(data: Any) -> None:
    h = Harness([crosswalk()])
    h.engine.request_run("crosswalk")
    h.at(0.5)
    h.engine.on_message(PED, data)
    sane = isinstance(data, dict) and not any(isinstance(v, float) and not math.isfinite(v)
                                              for v in data.values())
    expected = [("stop",)] if sane and data.get("data") is True else [("watch",)]
    assert h.engine.marking("crosswalk") == expected


def test_malformed_messages_are_counted_per_engine(cw: Harness) -> None:
    cw.engine.request_run("crosswalk")
    cw.at(0.5)
    cw.engine.on_message(PED, "not a dict")
    cw.engine.on_message(PED, {"data": "yes"})
    cw.engine.on_message(PED, {})
    s = cw.engine.stats
    assert (s["malformed_messages"], s["type_error"], s["missing_field"]) == (1, 2, 2)
    assert cw.engine.marking("crosswalk") == [("watch",)]


def test_a_field_that_cannot_be_computed_is_left_out_and_reported() -> None:
    net = make_net("f", ini("a"), place("a", publish("follow_path", data=Ref(
        "event", "velocity", ("data",)))), forever=True)
    h = Harness([net])
    h.engine.request_run("f")
    h.at(1.0)
    assert h.commands() == [(0.3, "follow_path", {})]
    assert h.engine.stats["field_errors"] == 1


ROOT = Path(__file__).resolve().parent.parent
ELEMENT = "/map_manager/next_element"
AT_100 = {"x": 100.0, "y": 0.0, "z": 0.0}


@pytest.fixture(scope="module")
def shipped() -> Bundle:
    bundle = load_bundle(ROOT / "generated_nets")
    assert not bundle.errors, [str(d) for d in bundle.errors]
    return bundle


def selector_running(bundle: Bundle) -> Harness:
    """The shipped selector, waiting in `select` (what the start net leaves running)."""
    h = Harness(bundle.programs.values())
    h.engine.request_run("selector", owner="test")
    h.at(1.0)
    assert h.engine.marking("selector") == [("select",)]
    return h


@pytest.mark.parametrize(("distance", "position", "why"), [
    (float("-inf"), AT_100, "distance is -inf, not a finite number"),
    (float("inf"), AT_100, "distance is inf, not a finite number"),
    (float("nan"), AT_100, "distance is nan, not a finite number"),
    (-3.0, AT_100, "distance = -3.0 is outside `valid distance >= 0` of next_element"),
    (20.0, {"x": float("nan"), "y": 0.0, "z": 0.0}, "position.x is nan, not a finite number"),
])
def test_an_impossible_stop_sign_neither_activates_nor_reaches_the_car(
        shipped: Bundle, distance: float, position: dict[str, float], why: str) -> None:
    """The issue's case: `distance = -inf` used to start the stop behaviour and was sent to
    the car as the distance to stop at."""
    h = selector_running(shipped)
    h.send(2.0, ELEMENT, kind="stop", id=7, distance=distance, position=position)
    h.at(3.0)
    assert h.engine.marking("selector") == [("select",)]
    assert h.engine.marking("stop") == []
    assert [c for _, c, _ in h.commands()] == ["follow_path"]  # only the selector's default
    assert [(d.topic, d.reason, d.events, d.time) for d in h.drops] == [
        (ELEMENT, why, ("next_element",), 2.0)]
    assert h.engine.stats["invalid_values"] == 1
    # The next sound report is taken as usual: the bad one left no trace.
    h.send(4.0, ELEMENT, kind="stop", id=7, distance=20.0, position=AT_100)
    h.at(5.0)
    stops = [f for _, c, f in h.commands() if c == "stop_at_line"]
    assert stops == [{"element_id": 7, "distance": 20.0, "position": AT_100}]


def test_a_negative_speed_never_counts_as_stopped(shipped: Bundle) -> None:
    h = selector_running(shipped)
    h.send(2.0, ELEMENT, kind="stop", id=7, distance=20.0, position=AT_100)
    h.send(3.0, "/local_nav/velocity", data=-0.5)
    h.send(3.1, "/local_nav/velocity", data=float("nan"))
    h.at(5.0)
    assert h.engine.marking("stop") == [("stop",)]
    assert [d.reason for d in h.drops] == [
        "data = -0.5 is outside `valid data >= 0` of velocity",
        "data is nan, not a finite number"]
    h.send(6.0, "/local_nav/velocity", data=0.0)
    assert h.engine.marking("stop") == [("wait_for_safety",)]


def test_a_range_refuses_the_message_only_for_the_event_that_declares_it() -> None:
    from rulecore.netmodel import EventBinding, FieldRange

    ranged = EventBinding("close", "/d", "std_msgs/msg/Float64",
                          ranges=(FieldRange(("data",), "<", 10.0),))
    free = EventBinding("any", "/d", "std_msgs/msg/Float64")
    net = dataclasses.replace(make_net(
        "r", ini("a"), place("a"), place("b"), place("c"),
        trans("near", "a", "b", MessageTrigger("close")),
        trans("anything", "a", "c", MessageTrigger("any"), priority=-1),
        events=()), events=(ranged, free))
    h = Harness([net])
    h.engine.request_run("r")
    h.send(1.0, "/d", data=12.0)
    assert h.engine.marking("r") == [("c",)]
    assert [d.events for d in h.drops] == [("close",)]


def test_a_command_value_that_overflows_is_left_out_not_sent() -> None:
    net = make_net("o", ini("a"), place("a", publish("follow_path", data=Binary(
        "*", Ref("param", "speed"), Const(10.0)))), forever=True,
        params=(Param("speed", "float", 1e308),))
    h = Harness([net])
    h.engine.request_run("o")
    h.at(1.0)
    assert h.commands() == [(0.3, "follow_path", {})]
    assert h.engine.stats["field_errors"] == 1
    assert any("could not be computed" in s.detail for s in h.statuses if s.kind == "error")


def test_a_duration_a_parameter_makes_zero_or_less_is_refused_naming_value_and_origin(
        shipped: Bundle) -> None:
    with pytest.raises(ParamError) as err:
        Engine(shipped.programs.values(), clock=lambda: 0.0,
               params={"stop": {"end_timeout": -5}})
    text = str(err.value)
    assert "net 'selector': the deadline of 'stop' waits -5 s (parameter stop.end_timeout = " \
        "-5.0, set by the deployment as stop.end_timeout)" in text
    assert "net 'stop': the deadline waits -5 s" in text
    zero_default = make_net("z", ini("a"), place("a", StartTimer("t", Ref("param", "wait"))),
                            trans("t", "a", "END", TimeoutTrigger("t")), place("END", end=True),
                            params=(Param("wait", "float", 0.0),))
    with pytest.raises(ParamError, match=r"parameter wait = 0.0, the net's default"):
        Engine([zero_default], clock=lambda: 0.0)
    Engine([zero_default], clock=lambda: 0.0, params={"z": {"wait": 2.0}})  # fixed by a deployment


def test_a_net_file_with_a_literal_duration_of_zero_is_refused_before_it_runs() -> None:
    net = make_net("z", ini("a"), place("a", StartTimer("t", Const(0.0))),
                   trans("t", "a", "END", TimeoutTrigger("t")), place("END", end=True))
    with pytest.raises(ProgramError, match=r"timer 't' waits 0 s \(the number in z.p.a\)"):
        Engine([net], clock=lambda: 0.0)


def test_a_duration_computed_to_zero_or_less_at_run_time_is_reported_and_expires_at_once() -> None:
    net = make_net("c", ini("a"), place("a", StartTimer("t", Binary(
        "-", Ref("event", "velocity", ("data",)), Const(5.0)))),
        place("b"), trans("go", "ini", "a", MessageTrigger("velocity")),
        trans("t", "a", "b", TimeoutTrigger("t")), forever=True)
    h = Harness([dataclasses.replace(net, transitions=tuple(
        t for t in net.transitions if t.name != "ini_timeout"))])
    h.engine.request_run("c")
    h.send(1.0, "/local_nav/velocity", data=2.0)
    assert h.engine.marking("c") == [("b",)]
    assert [s.detail for s in h.statuses if s.kind == "error"] == [
        "timer 't': -3.0 s is not a positive duration; it expires at once"]


def test_a_net_using_an_undeclared_name_is_refused_before_it_runs() -> None:
    bad = make_net("bad", ini("a"), place("a", publish("follow_path", data=Ref("param", "nope"))),
                   forever=True)
    with pytest.raises(ProgramError, match="parameter 'nope'"):
        Engine([bad], clock=lambda: 0.0)


# --------------------------------------------------------------------------- receptivity and cost


def test_receptivity_reports_subscriptions_listening_topics_and_monitors(cw: Harness) -> None:
    cw.engine.request_run("crosswalk")
    assert PED in cw.engine.subscriptions() and cw.engine.receptive_topics() == set()
    cw.at(0.5)
    assert cw.engine.receptive_topics() == {PED} and cw.engine.monitors() == {"pedestrian"}
    assert cw.recept[-1].monitors_on == ("pedestrian",)
    cw.send(1.0, PED, data=True)
    cw.send(2.0, PED, data=False)
    assert cw.engine.subscriptions() == {} and cw.engine.monitors() == set()
    assert PED in cw.recept[-1].unsubscribe and cw.recept[-1].monitors_off == ("pedestrian",)


def test_messages_on_topics_no_running_net_binds_are_ignored(cw: Harness) -> None:
    cw.engine.on_message(PED, {"data": True})
    assert cw.engine.stats["ignored_messages"] == 1


def test_idle_instances_are_never_visited_by_an_event() -> None:
    guard = Binary(">=", Ref("event", "velocity", ("data",)), Const(0.0))
    busy = make_net("busy", ini("a"), place("a"), place("b"),
                    trans("go", "a", "b", MessageTrigger("velocity", guard)),
                    trans("back", "b", "a", MessageTrigger("velocity", guard)), forever=True)
    # idle nets bind the same topic with guards, but nothing enabled listens to it
    idle = make_net("idle", ini("a"), place("a"), place("b"), place("c"),
                    trans("go", "b", "c", MessageTrigger("velocity", guard)), forever=True)
    h = Harness([busy, idle])
    h.engine.request_run("busy")
    for _ in range(100):
        h.engine.request_run("idle")
    h.at(1.0)
    before = h.engine.stats["guards_evaluated"]
    for k in range(10):
        h.engine.on_message("/local_nav/velocity", {"data": float(k)})
    assert h.engine.stats["guards_evaluated"] - before == 10
    assert h.engine.stats["fired"] == 101 + 10


def test_swap_gives_new_runs_the_new_version_while_running_ones_keep_theirs() -> None:
    old = param_net("job")
    new = make_net("job", ini("a"), place("a", publish("follow_path", data=7.0)), forever=True)
    h = Harness([old])
    h.engine.request_run("job")
    h.engine.swap([new])
    h.engine.request_run("job")
    h.at(1.0)
    assert sorted(c[2]["data"] for c in h.commands()) == [3.0, 7.0]


def test_the_engine_and_simulator_import_no_ros() -> None:
    code = ("import sys, dispatcher.engine.executive, dispatcher.deploy.loader, dispatcher.sim.scenario, "
            "dispatcher.engine.expr, rulelang.cli.simulate; "
            "tops = {m.split('.')[0] for m in sys.modules}; "
            "print(sorted(t for t in tops if t.startswith(('rclpy', 'rcl_', 'rmw', 'rosidl')) "
            "or t in ('std_msgs', 'geometry_msgs', 'rulelang_msgs')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False,
                         cwd=Path(__file__).resolve().parents[1], timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


# --------------------------------------------------------------------------- against a reference


def reference_run(places: int, ts: list[tuple[frozenset[int], frozenset[int], str, int]],
                  messages: list[str]) -> tuple[set[int], list[int]]:
    """The contract's rule 4 written the naive way: scan every transition on every message."""
    marking, fired = {0}, []
    for event in messages:
        before = [i for i, (ins, _, ev, _) in enumerate(ts) if ev == event and ins <= marking]
        for i in sorted(before, key=lambda i: (-ts[i][3], i)):
            ins, outs, _, _ = ts[i]
            if ins <= marking:
                marking = (marking - ins) | outs
                fired.append(i)
    return marking, fired


@settings(max_examples=80, deadline=None)
@given(st.integers(2, 6).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.frozensets(st.integers(0, n - 1), min_size=1, max_size=2),
                       st.frozensets(st.integers(0, n - 1), max_size=2),
                       st.sampled_from(["pedestrian", "no_pedestrian", "velocity"]),
                       st.integers(0, 2)), min_size=1, max_size=8),
    st.lists(st.sampled_from(["pedestrian", "no_pedestrian", "velocity"]), max_size=12))))
def test_the_indexed_engine_fires_exactly_what_a_naive_scan_fires(case: Any) -> None:
    n, ts, messages = case
    names = [f"p{i}" for i in range(n)]
    net = make_net("rand", [place(names[0], initial=True)] + [place(p) for p in names[1:]],
                   [trans(f"t{i}", [names[p] for p in sorted(ins)], [names[p] for p in sorted(outs)],
                          MessageTrigger(ev), priority=prio)
                    for i, (ins, outs, ev, prio) in enumerate(ts)], forever=True)
    h = Harness([net])
    h.engine.request_run("rand")
    payload = {"pedestrian": (PED, True), "no_pedestrian": (PED, False),
               "velocity": ("/local_nav/velocity", 1.0)}
    for k, ev in enumerate(messages):
        topic, value = payload[ev]
        h.send(1.0 + k, topic, data=value)
    want_marking, want_fired = reference_run(n, ts, messages)
    got = h.engine.marking("rand")
    assert got == [tuple(names[i] for i in sorted(want_marking))] or (not want_marking and
                                                                       got == [()])
    assert h.fired() == [f"rand.t{i}" for i in want_fired]


def test_receptivity_is_announced_after_a_timer_that_expired_before_an_ignored_message(
        cw: Harness) -> None:
    cw.engine.request_run("crosswalk")
    cw.t = 0.5
    cw.engine.on_message("/nobody/listens", {})  # expires the ini timer first
    assert cw.recept[-1].listen_on == (PED,)


def test_the_selector_killed_from_outside_leaves_the_car_stopped_and_the_user_told(
        shipped: Bundle) -> None:
    """An authorised kill request for the selector, mid-behaviour: the behaviour is killed
    first (its `finally` switches its monitor off), the start task hears the selector's END
    and goes to its safe state — an emergency stop and an error for the user, not the last
    command of a behaviour nobody runs any more — and the start button drives again."""
    h = Harness(shipped.programs.values())
    h.engine.request_run("start", owner="dispatcher")
    h.send(1.0, "/user_gui/go_to_point", header={"frame_id": "map"},
           pose={"position": {"x": 900.0, "y": 0.0, "z": 0.0}})
    h.send(2.0, "/user_gui/start")
    h.send(3.0, ELEMENT, kind="stop", id=7, distance=20.0, position=AT_100)
    assert h.engine.marking("stop") == [("stop",)]
    before = len(h.commands())
    assert h.at(4.0).request_kill("selector", owner="operator", priority=100)
    assert h.engine.marking("selector") == [] and h.engine.marking("stop") == []
    assert h.engine.marking("start") == [("selector_lost",)]
    after = [(c, f) for _, c, f in h.commands()[before:]]
    assert [c for c, _ in after] == ["watch", "emergency_stop", "user_error"]
    assert after[0][1]["enable"] is False and after[0][1]["element_id"] == 7
    assert "selector" in after[2][1]["data"]
    h.send(5.0, "/user_gui/start")
    assert h.engine.marking("start") == [("run_start",)]
    assert h.engine.marking("selector") == [("select",)]
    assert (5.0, "follow_path", {"data": 9.0}) in h.commands()


def test_a_selector_that_cannot_start_leaves_the_car_stopped() -> None:
    """The same safe state when the start task's run of the selector fails (no such net)."""
    bundle = load_bundle(ROOT / "generated_nets")
    h = Harness([p for n, p in bundle.programs.items() if n != "selector"])
    h.engine.request_run("start")
    h.send(1.0, "/user_gui/go_to_point", header={"frame_id": "map"},
           pose={"position": {"x": 900.0, "y": 0.0, "z": 0.0}})
    h.send(2.0, "/user_gui/start")
    assert h.engine.marking("start") == [("selector_lost",)]
    assert [c for _, c, _ in h.commands()][-2:] == ["emergency_stop", "user_error"]
