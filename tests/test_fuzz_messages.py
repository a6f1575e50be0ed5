"""Malformed and unexpected messages through the engine, against a clean run of each scenario.

Every shipped scenario is played twice on virtual time: clean, and with junk mixed in (data
that is no message at all, messages on topics no net hears, messages whose filter fields are
missing or of the wrong type, impossible values, floods). The junk must not crash the engine, must be counted in
its stats, and must not change one decision: the commands sent and the transitions fired are
those of the clean run, at the same times.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.sim.scenario import Message, Result, Scenario, Simulation, load_scenario

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = {p.stem: p for p in sorted((ROOT / "scenarios").glob("*.yaml"))}
EXAMPLES = int(os.environ.get("RULELANG_FUZZ_EXAMPLES", "100"))
FUZZ = settings(max_examples=max(10, EXAMPLES // 2), deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow, HealthCheck.data_too_large])

# Data that is not a message (a host bug, a broken bridge): never a dict.
NOT_A_MESSAGE: list[Any] = [None, [], [{"data": True}], "data: true", 7, 2.5, True, b"\x00",
                            ("data", True)]
# Topics where every binding has a `where` filter on a field (docs/contracts.md): a message
# whose filter field is missing or has the wrong type matches no event.
FILTERED = {"/event_monitor/pedestrian": "present", "/event_monitor/merge": "safe",
            "/user_gui/manual_drive": "data", "/event_monitor/traffic_light": "color"}
WRONG_VALUES: list[Any] = [None, "true", "false", 1, 0, 1.0, [True], {"data": True}, ""]
UNHEARD = ["/nobody/listens", "/rulelang/status", "/local_nav/follow_path", "/", "",
           "/event_monitor/pedestrian/extra", "/" + "x" * 10_000]
COUNTERS = ("ignored_messages", "malformed_messages", "missing_field", "type_error",
            "invalid_values")


@pytest.fixture(scope="module")
def bundle() -> Bundle:
    b = load_bundle(ROOT / "generated_nets")
    assert not b.errors, b.errors
    return b


@pytest.fixture(scope="module")
def clean(bundle: Bundle) -> dict[str, Result]:
    # Whether each scenario passes is tests/test_simulate.py's business; here the clean run
    # is the baseline the junk runs must equal, expectations included.
    return {name: Simulation(bundle, load_scenario(path)).run()
            for name, path in SCENARIOS.items()}


def decisions(result: Result) -> list[tuple[Any, ...]]:
    """What the executive decided: every command and every firing, with its time."""
    out: list[tuple[Any, ...]] = []
    for r in result.records:
        if r["kind"] == "command":
            out.append(("command", round(r["t"], 6), r["net"], r["topic"], repr(r["data"])))
        elif r["kind"] == "fire":
            out.append(("fire", round(r["t"], 6), r["net"], r["transition"]))
    return out


# Filter fields of readings that name their element: the junk names one too, so that it is
# the filter field that is wrong, not the element id that is missing.
ABOUT = {"present", "safe", "color"}


def bad_filter_fields(field: str) -> list[dict[str, Any]]:
    """Missing, misspelt or of the wrong type: a reading's `present`/`safe` or a Bool's
    `data` as anything but a bool, a traffic light's `color` as anything but a string."""
    right = str if field == "color" else bool
    wrong = [v for v in WRONG_VALUES if not isinstance(v, right)]
    named = {"element_id": 5} if field in ABOUT else {}
    return [{}, {**named, "other": True}] + [{**named, field: v} for v in wrong] + [
        {**named, field: {"nested": "red"}},
        {**named, field.upper(): "red" if field == "color" else True}]


def with_junk(sc: Scenario, junk: list[Message]) -> Scenario:
    out = copy.deepcopy(sc)
    out.messages = out.messages + junk  # after the genuine ones at the same instant
    return out


def instants(sc: Scenario) -> list[float]:
    """Every instant a genuine message arrives, and a little after it (junk then sits
    between two genuine messages, where a net waits)."""
    times = sorted({m.at for m in sc.messages})
    return times + [t + 0.05 for t in times]


def play_and_compare(bundle: Bundle, clean: Result, sc: Scenario, junk: list[Message]) -> Result:
    result = Simulation(bundle, with_junk(sc, junk)).run()
    assert result.failures == clean.failures
    assert decisions(result) == decisions(clean)
    stats, base = result.stats, clean.stats
    assert stats["messages"] == base["messages"] + len(junk)
    assert stats["matched_messages"] == base["matched_messages"], "junk matched an event"
    counted = sum(stats[k] - base[k] for k in COUNTERS)
    assert counted >= len(junk), f"only {counted} of {len(junk)} junk messages counted"
    return result


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_data_that_is_not_a_message_on_any_topic_changes_no_decision_and_is_counted(
        bundle: Bundle, clean: dict[str, Result], name: str) -> None:
    sc = load_scenario(SCENARIOS[name])
    topics = sorted({m.topic for m in sc.messages} | set(bundle.topic_types()))
    junk = [Message(t, topic, data) for t in instants(sc) for topic in topics  # type: ignore[arg-type]
            for data in NOT_A_MESSAGE]
    result = play_and_compare(bundle, clean[name], sc, junk)
    base = clean[name].stats
    # Each is either on a topic nobody hears at that moment or malformed: exactly one count.
    assert (result.stats["ignored_messages"] + result.stats["malformed_messages"]
            == base["ignored_messages"] + base["malformed_messages"] + len(junk))
    assert result.stats["malformed_messages"] > base["malformed_messages"]


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_messages_on_topics_no_net_hears_change_no_decision_and_are_counted(
        bundle: Bundle, clean: dict[str, Result], name: str) -> None:
    sc = load_scenario(SCENARIOS[name])
    junk = [Message(t, topic, {"data": True, "kind": "stop", "distance": 1.0})
            for t in instants(sc) for topic in UNHEARD]
    result = play_and_compare(bundle, clean[name], sc, junk)
    assert result.stats["ignored_messages"] == clean[name].stats["ignored_messages"] + len(junk)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_a_missing_or_wrongly_typed_filter_field_on_a_known_topic_changes_no_decision(
        bundle: Bundle, clean: dict[str, Result], name: str) -> None:
    sc = load_scenario(SCENARIOS[name])
    junk = [Message(t, topic, data) for t in instants(sc)
            for topic, field in FILTERED.items() for data in bad_filter_fields(field)]
    result = play_and_compare(bundle, clean[name], sc, junk)
    base = clean[name].stats
    assert result.stats["type_error"] > base["type_error"]
    assert result.stats["missing_field"] > base["missing_field"]


IMPOSSIBLE = [float("nan"), float("inf"), float("-inf")]


def impossible_copies(m: Message) -> list[dict[str, Any]]:
    """The message with each of its numbers in turn made NaN or infinite, and each
    distance or speed the interface declares `valid ... >= 0` made negative."""
    out: list[dict[str, Any]] = []

    def walk(node: Any, path: tuple[str, ...]) -> None:
        for key, value in node.items():
            if isinstance(value, dict):
                walk(value, (*path, key))
            elif isinstance(value, float) and not isinstance(value, bool):
                bad = IMPOSSIBLE + ([-1.0 - abs(value)] if not path and key in (
                    "distance", "data", "free_distance") and m.topic in RANGED else [])
                for v in bad:
                    data = copy.deepcopy(m.data)
                    box = data
                    for p in path:
                        box = box[p]
                    box[key] = v
                    out.append(data)

    walk(m.data, ())
    return out


RANGED = {"/map_manager/next_element", "/map_manager/overtaking_allowed_distance",
          "/map_manager/speed_limit",
          "/event_monitor/traffic_light", "/event_monitor/left_lane",
          "/event_monitor/front_car_speed", "/local_nav/velocity"}


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_impossible_copies_of_every_genuine_message_change_no_decision_and_are_counted(
        bundle: Bundle, clean: dict[str, Result], name: str) -> None:
    """NaN, infinities and negative distances or speeds, a little after each genuine
    message: refused (never a latest value, never a firing, never in a command)."""
    sc = load_scenario(SCENARIOS[name])
    junk = [Message(m.at + 0.01, m.topic, data, m.type) for m in sc.messages
            for data in impossible_copies(m)]
    assert junk or name == "start_manual_stop", "the scenario sends no numbers at all"
    result = play_and_compare(bundle, clean[name], sc, junk)
    heard = len(junk) - (result.stats["ignored_messages"] - clean[name].stats["ignored_messages"])
    assert result.stats["invalid_values"] - clean[name].stats["invalid_values"] == heard
    def dropped(r: Result) -> int:
        return sum(1 for rec in r.records if rec["kind"] == "dropped")

    assert dropped(result) - dropped(clean[name]) == heard


def test_a_flood_on_one_topic_changes_no_decision_and_every_message_is_counted(
        bundle: Bundle, clean: dict[str, Result]) -> None:
    """100,000 junk messages on the pedestrian topic while the crosswalk watches it (and
    20,000 non-messages on the pose topic) in one stretch of two seconds."""
    name = "crosswalk_pedestrians"
    sc = load_scenario(SCENARIOS[name])
    start = min(m.at for m in sc.messages if m.topic == "/event_monitor/pedestrian")
    junk = bad_filter_fields("present")
    flood = [Message(start + 0.01 + i * 2e-5, "/event_monitor/pedestrian",
                     junk[i % len(junk)]) for i in range(100_000)]
    flood += [Message(start + 0.01 + i * 1e-4, "/localization/pose", None)  # type: ignore[arg-type]
              for i in range(20_000)]
    result = play_and_compare(bundle, clean[name], sc, flood)
    # All of it was heard (the crosswalk listened), none dropped as unheard.
    assert result.stats["ignored_messages"] == clean[name].stats["ignored_messages"]
    assert result.stats["malformed_messages"] == clean[name].stats["malformed_messages"] + 20_000


JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                    lambda inner: st.lists(inner, max_size=3)
                    | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)


@st.composite
def junk_message(draw: st.DrawFn, topics: list[str]) -> tuple[str, Any]:
    kind = draw(st.sampled_from(["not-a-message", "bad-filter", "unheard"]))
    if kind == "not-a-message":
        return draw(st.sampled_from(topics)), draw(JSON.filter(lambda v: not isinstance(v, dict)))
    if kind == "bad-filter":
        topic = draw(st.sampled_from(sorted(FILTERED)))
        field = FILTERED[topic]
        wrong = JSON.filter(lambda v: not isinstance(v, str if field == "color" else bool))
        data = draw(st.dictionaries(st.text(max_size=6).filter(lambda k: k != field), JSON,
                                    max_size=3))
        if draw(st.booleans()):
            data[field] = draw(wrong)
        return topic, data
    topic = draw(st.sampled_from(UNHEARD) | st.text(max_size=20).map(lambda s: "/zz/" + s))
    return topic, draw(JSON)


@FUZZ
@given(st.data())
def test_random_junk_at_random_times_changes_no_decision(
        bundle: Bundle, clean: dict[str, Result], data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(sorted(SCENARIOS)))
    sc = load_scenario(SCENARIOS[name])
    topics = sorted(bundle.topic_types())
    junk = [Message(data.draw(st.floats(0.0, sc.end)), *data.draw(junk_message(topics)))
            for _ in range(data.draw(st.integers(1, 40)))]
    play_and_compare(bundle, clean[name], sc, junk)


@pytest.mark.parametrize(("name", "topic"), [
    ("traffic_light", "/local_nav/velocity"),
    pytest.param("stop_intersection", "/user_gui/go_to_point", marks=pytest.mark.xfail(
        strict=True, reason="by design the engine refuses only messages that lack a field a "
        "filter or guard reads; go_to_point has no guard, so a junk one still fires "
        "`plan_route` (with the missing fields left out and counted). Over ROS a typed "
        "subscription cannot deliver such a message; the simulator's scenarios rely on "
        "partial data being accepted")),
])
def test_a_message_missing_the_fields_its_nets_read_changes_no_decision(
        bundle: Bundle, clean: dict[str, Result], name: str, topic: str) -> None:
    sc = load_scenario(SCENARIOS[name])
    junk = [Message(t, topic, {}) for t in instants(sc)]
    play_and_compare(bundle, clean[name], sc, junk)
