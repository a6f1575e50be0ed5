"""Concurrent behaviours and the arbitration of their motion commands: the pure arbiter, and
the shipped selector running one behaviour instance per element (dispatcher/engine/arbiter.py,
rulelang/compiler/selector.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.engine.arbiter import Arbiter, Request
from dispatcher.engine.executive import Effect, Engine, Status

ROOT = Path(__file__).parent.parent
NEXT, PASSED = "/map_manager/next_element", "/map_manager/element_passed"
LIGHT, PED, POSE = "/event_monitor/traffic_light", "/event_monitor/pedestrian", \
    "/localization/pose"
MOTION = ("follow_path", "reduce_speed", "stop_at_line", "emergency_stop")


def _live(r: Request) -> tuple[float, dict[str, Any]]:
    return r.value, r.fields


def _sent(arbiter: Arbiter) -> list[tuple[str, float, int]]:
    return [(d.request.role, d.request.value, d.request.instance)
            for d in arbiter.decide(_live)]


# --------------------------------------------------------------------------- the arbiter


def test_the_nearest_stop_wins_whatever_order_the_stops_came_in() -> None:
    a = Arbiter()
    a.request(1, "go", "follow_path", "/f", "F", {"data": 13.9}, 13.9)
    assert _sent(a) == [("go", 13.9, 1)]
    a.request(2, "stop", "stop_at_line", "/s", "S", {"distance": 40.0}, 40.0)
    a.request(3, "stop", "stop_at_line", "/s", "S", {"distance": 25.0}, 25.0)
    assert _sent(a) == [("stop", 25.0, 3)]
    # the nearer one releases: the farther stop is sent, never a go in between
    a.request(3, "go", "follow_path", "/f", "F", {"data": 9.0}, 9.0)
    assert _sent(a) == [("stop", 40.0, 2)]
    a.withdraw(2)
    assert _sent(a) == [("go", 9.0, 3)]


def test_a_cap_holds_under_a_lower_go_and_is_cleared_when_it_is_withdrawn() -> None:
    a = Arbiter()
    a.request(1, "go", "follow_path", "/f", "F", {"data": 13.9}, 13.9)
    a.request(2, "cap", "reduce_speed", "/c", "C", {"data": 3.0}, 3.0)
    assert _sent(a) == [("go", 13.9, 1), ("cap", 3.0, 2)]
    a.request(3, "go", "follow_path", "/f", "F", {"data": 9.0}, 9.0)
    # the lowest go changes: follow_path clears the navigator's cap, so the cap is re-sent
    assert _sent(a) == [("go", 9.0, 3), ("cap", 3.0, 2)]
    a.withdraw(2)
    assert _sent(a) == [("go", 9.0, 3)]
    assert _sent(a) == []  # nothing changed: nothing sent


def test_a_halt_overrides_every_stop_and_speed_until_it_is_withdrawn() -> None:
    a = Arbiter()
    a.request(1, "go", "follow_path", "/f", "F", {"data": 13.9}, 13.9)
    a.request(2, "stop", "stop_at_line", "/s", "S", {"distance": 5.0}, 5.0)
    a.request(3, "halt", "emergency_stop", "/e", "E", {}, 0.0)
    assert _sent(a) == [("halt", 0.0, 3)]
    a.withdraw(3)
    assert _sent(a) == [("go", 13.9, 1), ("stop", 5.0, 2)]


# --------------------------------------------------------------------------- shipped rules


class Car:
    """The shipped bundle on a virtual clock, driven to the point where the selector runs."""

    def __init__(self, bundle: Bundle) -> None:
        self.t = 0.0
        self.effects: list[Effect] = []
        self.statuses: list[Status] = []
        self.engine = Engine(bundle.programs.values(), clock=lambda: self.t,
                             on_effect=self.effects.append, on_status=self.statuses.append)
        self.engine.start_default(bundle.start)
        self.send(0.5, "/user_gui/go_to_point", pose={})
        self.send(1.0, "/user_gui/start")

    def send(self, t: float, topic: str, **data: Any) -> None:
        self.t = t
        self.engine.advance()
        self.engine.on_message(topic, data)

    def element(self, t: float, kind: str, id_: int, distance: float) -> None:
        self.send(t, NEXT, kind=kind, id=id_, distance=distance,
                  position={"x": float(id_), "y": 0.0, "z": 0.0})

    def motion(self, after: float = 0.0) -> list[tuple[str, Any]]:
        return [(e.command, e.fields.get("element_id", e.fields.get("data")))
                for e in self.effects if e.command in MOTION and e.time > after]

    def running(self, net: str) -> int:
        return len(self.engine.marking(net))


@pytest.fixture(scope="module")
def bundle() -> Bundle:
    b = load_bundle(ROOT / "generated_nets")
    assert not [d for d in b.diagnostics if d.severity == "error"], b.diagnostics
    return b


def test_a_signal_and_its_crosswalk_at_one_stop_line_run_at_once(bundle: Bundle) -> None:
    car = Car(bundle)
    car.element(3.0, "traffic_light", 1, 30.0)
    car.element(3.0, "crosswalk", 2, 30.0)
    assert car.running("traffic_light") == 1 and car.running("crosswalk") == 1
    car.send(3.5, LIGHT, element_id=1, color="red", distance=30.0)
    car.send(3.6, PED, element_id=2, present=False)
    # the crosswalk slows near its line; the red light's stop stays in force
    car.send(4.0, POSE, header={}, pose={"position": {"x": 2.0, "y": 5.0, "z": 0.0}})
    assert car.motion(3.0) == [("stop_at_line", 1)]
    car.send(9.0, LIGHT, element_id=1, color="green", distance=1.0)
    # green: the light goes at 9 m/s, the crosswalk still caps at 3
    assert car.motion(8.9) == [("reduce_speed", 3.0)]
    car.send(10.0, PASSED, kind="traffic_light", id=1, distance=0.0,
             position={"x": 1.0, "y": 0.0, "z": 0.0})
    assert car.running("traffic_light") == 0 and car.running("crosswalk") == 1
    assert car.motion(9.9) == []  # the crosswalk's cap was already the decision


def test_two_crosswalks_each_get_their_own_instance_and_the_nearer_stop_wins(
        bundle: Bundle) -> None:
    car = Car(bundle)
    car.element(3.0, "crosswalk", 5, 28.0)
    car.element(3.0, "crosswalk", 6, 20.0)
    car.element(3.1, "crosswalk", 6, 19.0)  # a later report starts no second instance
    assert car.running("crosswalk") == 2
    car.send(3.5, PED, element_id=5, present=True)
    car.send(3.6, PED, element_id=6, present=True)
    assert car.motion(3.0) == [("stop_at_line", 5), ("stop_at_line", 6)]
    # the nearer crossing clears: its stop is withdrawn, the farther one's is in force again
    car.send(5.0, PED, element_id=6, present=False)
    assert car.motion(4.9) == [("stop_at_line", 5)]


def test_a_behaviour_that_ends_does_not_release_another_behaviours_stop(
        bundle: Bundle) -> None:
    car = Car(bundle)
    car.element(3.0, "crosswalk", 5, 28.0)
    car.element(3.0, "traffic_light", 7, 35.0)
    car.send(3.2, PED, element_id=5, present=True)
    car.send(3.3, LIGHT, element_id=7, color="green", distance=35.0)
    assert car.motion(3.0) == [("stop_at_line", 5)]
    car.send(6.0, PASSED, kind="traffic_light", id=7, distance=0.0,
             position={"x": 7.0, "y": 0.0, "z": 0.0})
    assert car.running("traffic_light") == 0
    assert car.motion(5.9) == []  # the crosswalk's stop holds
    car.send(7.0, PED, element_id=5, present=False)
    assert car.motion(6.9) == [("reduce_speed", 3.0)]


def test_a_deadline_kills_one_instance_and_the_others_go_on(bundle: Bundle) -> None:
    car = Car(bundle)
    car.element(3.0, "crosswalk", 5, 28.0)
    car.element(50.0, "crosswalk", 6, 28.0)
    deadline = bundle.programs["crosswalk"].defaults["end_timeout"]
    assert isinstance(deadline, float)
    car.t = 3.0 + deadline + 0.1
    car.engine.advance()
    assert car.running("crosswalk") == 1
    killed = [s for s in car.statuses if s.kind == "killed" and s.net == "crosswalk"]
    assert len(killed) == 1 and "deadline" in killed[0].detail and "selector" in killed[0].detail
    errors = [e for e in car.effects if e.command == "user_error"]
    assert errors and "crosswalk" in errors[-1].fields["data"]


def test_a_reading_about_one_element_evaluates_no_guard_of_the_instances_for_the_others(
        bundle: Bundle) -> None:
    car = Car(bundle)
    for i in range(1, 201):
        car.element(3.0, "crosswalk", i, 28.0)
        car.send(3.0, PED, element_id=i, present=True)  # each waits in `stop` for its own
    assert car.running("crosswalk") == 200
    before = car.engine.stats["guards_evaluated"]
    car.send(4.0, PED, element_id=7, present=False)
    # only element 7's crosswalk is offered the reading (and the selector hears nothing)
    assert car.engine.stats["guards_evaluated"] - before == 1
    assert ("reduce_speed",) in car.engine.marking("crosswalk")


# --------------------------------------------------------------------------- the envelope


def test_an_implausible_speed_limit_or_distance_is_dropped_and_never_followed(
        bundle: Bundle) -> None:
    car = Car(bundle)
    before = car.engine.stats["invalid_values"]
    car.send(2.0, "/map_manager/speed_limit", data=1e308)
    car.element(2.5, "crosswalk", 5, 1e308)
    assert car.engine.stats["invalid_values"] - before == 2
    assert car.motion(1.5) == [] and car.running("crosswalk") == 0


def test_a_speed_above_the_vehicles_maximum_is_brought_into_the_envelope(
        bundle: Bundle) -> None:
    car = Car(bundle)
    car.send(2.0, "/map_manager/speed_limit", data=45.0)  # a plausible map value, too fast
    assert car.motion(1.5) == [("follow_path", 40.0)]
    assert car.engine.stats["envelope"] == 1
    assert any("outside its envelope 0..40" in s.detail for s in car.statuses)


def test_a_deployment_cannot_set_the_default_speed_outside_its_range(bundle: Bundle) -> None:
    from dispatcher.engine.program import ParamError

    for bad in (50.0, -5.0):
        with pytest.raises(ParamError, match="default_speed"):
            Engine(bundle.programs.values(), clock=lambda: 0.0,
                   params={"selector": {"default_speed": bad}})
