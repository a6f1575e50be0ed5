"""Closed-loop driving against Eclipse SUMO: the bridge's modules on small hand-made worlds,
the detectors on both baselines, the in-process loop, `rulelang drive` and bad input."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import pytest

pytest.importorskip("libsumo", reason="the simulation extra (.[sim]) is not installed")

from dispatcher.sim.sumo.bridge import EGO, add_ego
from dispatcher.sim.sumo.loop import run, sumo_args
from dispatcher.sim.sumo.mapmanager import MapManager, element_id, route_elements, zone_edges
from dispatcher.sim.sumo.monitors import SIGNAL, Monitors, oncoming_lane
from dispatcher.sim.sumo.navigator import Navigator
from dispatcher.sim.sumo.network import read_network
from dispatcher.sim.sumo.world import World, WorldError, load_world
from rulecore.car import (
    ELEMENT_PASSED,
    LIGHT_READING,
    MERGE_READING,
    NEXT_ELEMENT,
    PEDESTRIAN_READING,
    SPEED_LIMIT,
)

ROOT = Path(__file__).resolve().parent.parent
WORLDS = ROOT / "worlds"
NETS = ROOT / "generated_nets"


def world(name: str) -> World:
    return load_world(WORLDS / name / "world.yaml")


class Sim:
    """One libsumo simulation of a world with the ego standing at its start, its route set."""

    def __init__(self, w: World, seed: int = 1) -> None:
        import libsumo

        self.ts: Any = libsumo
        self.world, self.net = w, read_network(w.network)
        libsumo.start(sumo_args(w, seed))
        add_ego(libsumo, w)
        libsumo.simulationStep()
        self.route = self.net.route(w.ego_from, w.ego_to)
        libsumo.vehicle.setRoute(EGO, self.route)
        self.map = MapManager(self.net, self.route)
        self.nav = Navigator(libsumo, EGO, self.map)
        self.nav.take_control()

    def step(self) -> float:
        self.nav.step(0.1)
        self.ts.simulationStep()
        return float(self.ts.simulation.getTime())


@pytest.fixture
def sim() -> Iterator[Any]:
    import libsumo

    opened: list[Sim] = []

    def start(name: str, seed: int = 1) -> Sim:
        s = Sim(world(name), seed)
        opened.append(s)
        return s

    yield start
    if opened:
        libsumo.close()


# --------------------------------------------------------------------------- map manager


@pytest.mark.parametrize(("name", "kinds"), [
    ("traffic_light", ["traffic_light"]), ("stop", ["stop"]), ("allway_stop", ["allway_stop"]),
    ("yield", ["yield"]), ("crosswalk", ["crosswalk"]), ("roundabout", ["roundabout"]),
    ("plain_road", [])])
def test_each_element_kind_is_found_on_the_route_with_a_stable_id(name: str,
                                                                  kinds: list[str]) -> None:
    w = world(name)
    net = read_network(w.network)
    elements = route_elements(net, net.route(w.ego_from, w.ego_to))
    assert [e.kind for e in elements] == kinds
    for e in elements:
        assert e.id == element_id(e.key) and 0 <= e.id < 2**31
    again = route_elements(net, net.route(w.ego_from, w.ego_to))
    assert [e.id for e in again] == [e.id for e in elements]


@pytest.mark.parametrize("name", ["traffic_light", "stop", "crosswalk"])
def test_next_element_is_reported_at_the_distance_to_its_stop_line(sim: Any, name: str) -> None:
    s = sim(name)
    ts = s.ts
    lane_end = ts.lane.getLength(ts.vehicle.getLaneID(EGO))
    reports = dict(s.map.update(ts, EGO, 0.1))
    nxt = reports[NEXT_ELEMENT]
    first = s.map.elements[0]
    assert nxt["kind"] == first.kind and nxt["id"] == first.id
    # A crossing over the road after the junction has its own line, where the ego's path
    # meets it (`beyond` the junction's stop line); every other element's line is the
    # junction's stop line, the end of the ego's lane.
    assert nxt["distance"] == pytest.approx(
        lane_end - ts.vehicle.getLanePosition(EGO) + first.beyond, abs=0.2)
    x, y = ts.lane.getShape(ts.vehicle.getLaneID(EGO))[-1]
    assert (nxt["position"]["x"], nxt["position"]["y"]) == pytest.approx(
        (x, y), abs=0.5 + first.beyond)


def test_an_element_is_passed_when_the_front_crosses_its_line(sim: Any) -> None:
    s = sim("traffic_light")
    s.nav.command("follow_path", {"data": 9.0})
    passed_at = entered_at = None
    for _ in range(600):
        t = s.step()
        topics = [topic for topic, _ in s.map.update(s.ts, EGO, t)]
        if ELEMENT_PASSED in topics and passed_at is None:
            passed_at = t
        if str(s.ts.vehicle.getRoadID(EGO)).startswith(":") and entered_at is None:
            entered_at = t
        if passed_at and entered_at:
            break
    assert passed_at is not None and passed_at == entered_at


def test_the_speed_limit_is_the_roads_and_the_navigator_keeps_it(sim: Any) -> None:
    # Told to go much faster than any road allows, the car drives at each road's limit: the
    # 50 km/h approach, the roundabout's 30 km/h ring; inside a junction (whose internal
    # lanes carry SUMO's curve speed) the limit reported is the road's it came from.
    s = sim("roundabout")
    s.nav.command("follow_path", {"data": 30.0})
    seen: dict[str, set[float]] = {}
    fastest: dict[str, float] = {}
    last_road_limit = 0.0
    for _ in range(600):
        t = s.step()
        if EGO not in s.ts.vehicle.getIDList():
            break
        road = str(s.ts.vehicle.getRoadID(EGO))
        limit = dict(s.map.update(s.ts, EGO, t))[SPEED_LIMIT]["data"]
        kind = "junction" if road.startswith(":") else road
        seen.setdefault(kind, set()).add(limit)
        fastest[kind] = max(fastest.get(kind, 0.0), float(s.ts.vehicle.getSpeed(EGO)))
        if road.startswith(":"):
            assert limit == last_road_limit
        else:
            last_road_limit = limit
    assert seen["w_in"] == {13.89} and seen["ring_ws"] == {8.33}
    assert fastest["w_in"] == pytest.approx(13.89, abs=0.01)
    assert fastest["ring_ws"] <= 8.33 + 1e-6


# --------------------------------------------------------------------------- monitors


def test_the_traffic_light_monitor_reports_the_colour_of_the_egos_link(sim: Any) -> None:
    s = sim("traffic_light")
    mon = Monitors(s.map)
    e = s.map.elements[0]
    mon.request({"monitor": "traffic_light", "enable": True, "element_id": e.id})
    seen = set()
    for _ in range(900):
        t = s.step()
        readings = [f for topic, f in mon.update(s.ts, EGO, t)
                    if topic == LIGHT_READING]
        tls, link, _dist, _ = s.ts.vehicle.getNextTLS(EGO)[0]
        truth = SIGNAL[s.ts.trafficlight.getRedYellowGreenState(tls)[link]]
        assert readings and readings[0]["color"] == truth and readings[0]["element_id"] == e.id
        seen.add(truth)
    assert {"red", "green", "amber"} <= seen
    mon.request({"monitor": "traffic_light", "enable": False, "element_id": e.id})
    assert not [f for topic, f in mon.update(s.ts, EGO, 0.0)
                if topic == LIGHT_READING]


def test_the_pedestrian_monitor_answers_as_the_crossing_is(sim: Any) -> None:
    s = sim("crosswalk")
    mon = Monitors(s.map)
    e = s.map.elements[0]
    mon.request({"monitor": "pedestrians", "enable": True, "element_id": e.id})
    answers = []
    for _ in range(600):
        t = s.step()
        reading = dict(mon.update(s.ts, EGO, t))[PEDESTRIAN_READING]
        assert reading["element_id"] == e.id
        answer = reading["present"]
        on = bool(s.ts.edge.getLastStepPersonIDs(e.crossing))
        if on:
            assert answer is True
        answers.append(answer)
    assert True in answers and False in answers


def test_the_merge_monitor_is_not_safe_while_a_car_with_priority_comes(sim: Any) -> None:
    s = sim("yield")
    mon = Monitors(s.map)
    e = s.map.elements[0]
    mon.request({"monitor": "merge", "enable": True, "element_id": e.id})
    s.nav.command("stop_at_line", {"element_id": e.id, "distance": 0.0})
    s.nav.command("follow_path", {"data": 9.0})
    s.nav.command("stop_at_line", {"element_id": e.id, "distance": 0.0})
    unsafe_with_foe = safe_without = 0
    for _ in range(450):
        t = s.step()
        reading = dict(mon.update(s.ts, EGO, t))[MERGE_READING]
        assert reading["element_id"] == e.id
        safe = reading["safe"]
        foes = [f for f in s.ts.vehicle.getJunctionFoes(EGO, 200.0) if f[7]]
        near = [f for f in foes if 0 < f[2] / max(s.ts.vehicle.getSpeed(f[0]), 0.1) < 2.0]
        if near:
            assert safe is False
            unsafe_with_foe += 1
        if not foes:
            assert safe is True
            safe_without += 1
    assert unsafe_with_foe and safe_without


def test_an_opposite_lane_is_an_overtaking_zone_only_where_the_network_allows_it() -> None:
    # worlds/opposite_lane: only B-C declares its lanes neighbours; the town's two-way
    # streets declare none, so passing there on the opposite lane is no zone.
    w = world("opposite_lane")
    net = read_network(w.network)
    route = net.route(w.ego_from, w.ego_to)
    assert route == ["ab", "bc", "cd"] and zone_edges(net, route) == [False, True, False]
    town = world("town")
    tnet = read_network(town.network)
    troute = tnet.route(town.ego_from, town.ego_to)
    assert [e for e, z in zip(troute, zone_edges(tnet, troute)) if z] == ["country"]


def test_the_oncoming_lane_monitor_gives_the_road_before_meeting_the_oncoming_car(
        sim: Any) -> None:
    s = sim("opposite_lane")
    ts = s.ts
    s.nav.command("follow_path", {"data": 13.89})
    seen_close = seen_by = False
    for _ in range(400):
        t = s.step()
        s.map.update(ts, EGO, t)
        if ts.vehicle.getRoadID(EGO) != "bc" or "oncoming_timed" not in ts.vehicle.getIDList():
            continue
        clear, free = oncoming_lane(ts, EGO, s.map)
        ego_front = ts.vehicle.getLanePosition(EGO)
        # the oncoming car's front along the ego's edge (the opposite lane runs the other way)
        its_front = ts.lane.getLength("cb_0") - ts.vehicle.getLanePosition("oncoming_timed")
        gap = its_front - ego_front
        closing = 13.89 + ts.vehicle.getSpeed("oncoming_timed")
        if gap > 0:
            assert free == pytest.approx(gap * 13.89 / closing, rel=1e-6)
            assert clear == (gap / closing >= 6.0)  # it meets the ego in 6 s or later
            seen_close |= not clear
        elif its_front + ts.vehicle.getLength("oncoming_timed") > \
                ego_front - ts.vehicle.getLength(EGO):
            assert (clear, free) == (False, 0.0)  # beside the ego
        else:
            assert (clear, free) == (True, 300.0)  # by, and nobody else coming
            seen_by = True
    assert seen_close and seen_by


# --------------------------------------------------------------------------- navigator

def test_switching_a_monitor_off_for_one_element_leaves_its_watch_of_another() -> None:
    """Readings name their element, so a monitor may watch the next junction too; the end of
    one behaviour (its `finally`) must not blind the monitor to the element the next watches."""
    mon = Monitors(cast(Any, None))
    mon.request({"monitor": "merge", "enable": True, "element_id": 7})
    mon.request({"monitor": "merge", "enable": True, "element_id": 8})
    mon.request({"monitor": "merge", "enable": False, "element_id": 7})
    assert [(w.monitor, w.element_id) for w in mon.watching.values()] == [("merge", 8)]



@pytest.mark.parametrize("name", ["traffic_light", "stop"])
def test_stop_at_line_stops_within_half_a_metre_of_the_line(sim: Any, name: str) -> None:
    s = sim(name)
    e = s.map.elements[0]
    s.nav.command("follow_path", {"data": 9.0})
    for _ in range(150):  # up to cruise speed first
        s.step()
    s.nav.command("stop_at_line", {"element_id": e.id, "distance": 99.0})
    for _ in range(600):
        s.step()
        if s.ts.vehicle.getSpeed(EGO) == 0.0:
            break
    d = s.map.distance_to(s.ts, EGO, e)
    assert s.ts.vehicle.getSpeed(EGO) == 0.0 and 0.0 <= d <= 0.5


# --------------------------------------------------------------------------- detectors


SMALL_WORLDS = ("traffic_light", "amber_light", "stop", "allway_stop", "yield", "crosswalk",
                "roundabout", "overtaking", "opposite_lane", "broken_down", "plain_road")

# Where the car without the executive does the wrong thing on its own (it follows its path at
# 9 m/s and nothing else): each detector that can catch it there is shown to.
NO_EXECUTIVE_EVIDENCE = [
    ("traffic_light", "red_light"), ("amber_light", "amber_light"), ("stop", "stop_sign"),
    ("allway_stop", "stop_sign"),
    ("stop", "failure_to_yield"), ("yield", "failure_to_yield"), ("yield", "collision"),
    ("crosswalk", "crosswalk"), ("roundabout", "failure_to_yield"), ("broken_down", "stuck")]
# Shown on a car commanded into it, because the car without the executive cannot by
# construction (docs/drive.md, "What each detector measures"): it never brakes beyond the
# comfortable deceleration (its speed mode keeps SUMO's limit; only emergency_stop lifts it),
# never changes lane (lane-change mode 0, and it commands none), and has no executive to
# report an error to the user.
COMMANDED_EVIDENCE = {
    "hard_braking": "test_the_hard_braking_detector_catches_an_emergency_stop",
    "illegal_overtaking": "test_the_overtaking_detector_catches_a_car_still_left_where_the_zone_ends",
    "user_error": "test_the_user_error_detector_catches_a_behaviour_killed_at_its_deadline",
    "not_arrived": "test_the_not_arrived_detector_catches_the_car_held_up_for_good",
    "element_missed": "test_an_element_the_executive_was_not_told_about_is_element_missed",
}


@pytest.fixture(scope="module")
def baselines() -> dict[tuple[str, str], Any]:
    out = {}
    for name in SMALL_WORLDS:
        for mode in ("sumo", "no_executive"):
            out[(name, mode)] = run(world(name), mode, 1, samples=False)  # type: ignore[arg-type]
    return out


def test_every_detector_is_shown_to_fire() -> None:
    from dispatcher.sim.sumo.detectors import VIOLATIONS

    shown = {kind for _, kind in NO_EXECUTIVE_EVIDENCE} | set(COMMANDED_EVIDENCE)
    assert shown == set(VIOLATIONS)
    assert all(name in globals() for name in COMMANDED_EVIDENCE.values())


@pytest.mark.parametrize(("name", "kind"), NO_EXECUTIVE_EVIDENCE)
def test_each_detector_catches_the_car_without_the_executive(
        baselines: dict[tuple[str, str], Any], name: str, kind: str) -> None:
    kinds = [v.kind for v in baselines[(name, "no_executive")].violations]
    assert kind in kinds


def test_the_amber_detector_judges_the_room_to_stop_not_the_colour(
        baselines: dict[tuple[str, str], Any]) -> None:
    # In amber_light the car without the executive crosses on amber with room to stop; it
    # is not a red-light violation, and in traffic_light (red) it is not an amber one.
    assert [v.kind for v in baselines[("amber_light", "no_executive")].violations] == [
        "amber_light"]
    assert "amber_light" not in [v.kind for v in
                                 baselines[("traffic_light", "no_executive")].violations]


@pytest.mark.parametrize("name", SMALL_WORLDS)
def test_no_detector_fires_on_sumos_own_driver(baselines: dict[tuple[str, str], Any],
                                               name: str) -> None:
    r = baselines[(name, "sumo")]
    assert r.arrived and r.violations == []


def test_the_not_arrived_detector_catches_the_car_held_up_for_good() -> None:
    # Behind the broken-down car, before SUMO gives up on the jam and teleports it.
    w = dataclasses.replace(world("broken_down"), until=300.0)
    r = run(w, "no_executive", 1, samples=False)
    assert not r.arrived and [v.kind for v in r.violations] == ["not_arrived"]
    assert run(w, "sumo", 1, samples=False).violations == []


def test_the_user_error_detector_catches_a_behaviour_killed_at_its_deadline() -> None:
    # A deployment whose stop behaviour has 3 s to reach END: the selector kills it at the
    # line and tells the user.
    r = run(world("stop"), "executive", 1, nets=NETS, samples=False,
            params={"stop": {"end_timeout": 3.0}})
    errors = [v for v in r.violations if v.kind == "user_error"]
    assert errors and "stop did not reach END" in errors[0].detail


def test_an_element_the_executive_was_not_told_about_is_element_missed(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The bug of issue 19: a map manager that never reports the crossing after the
    # junction. The detectors' own view of the route still has it: a failure of its own.
    from dispatcher.sim.sumo import mapmanager

    update = mapmanager.MapManager.update

    def without_crossings(self: Any, ts: Any, ego: str, t: float) -> Any:
        out = [(topic, f) for topic, f in update(self, ts, ego, t)
               if not (topic == NEXT_ELEMENT and f["kind"] == "crosswalk")]
        self.told -= {e.id for e in self.elements if e.kind == "crosswalk"}
        return out

    monkeypatch.setattr(mapmanager.MapManager, "update", without_crossings)
    r = run(world("crosswalk"), "executive", 1, nets=NETS, samples=False)
    assert [v.where for v in r.violations if v.kind == "element_missed"] == ["crosswalk::C_c0"]
    monkeypatch.undo()
    again = run(world("crosswalk"), "executive", 1, nets=NETS, samples=False)
    assert again.told == ["crosswalk::C_c0"] and not again.violations


def _drive(s: Any, steps: int) -> Any:
    from dispatcher.sim.sumo.detectors import Detectors

    det = getattr(s, "detectors", None) or Detectors(EGO, s.map)
    s.detectors = det
    for _ in range(steps):
        t = s.step()
        if EGO not in s.ts.vehicle.getIDList():
            break  # arrived
        s.map.update(s.ts, EGO, t)
        det.step(s.ts, t)
    return det


def test_the_hard_braking_detector_catches_an_emergency_stop(sim: Any) -> None:
    s = sim("plain_road")
    s.nav.command("follow_path", {"data": 9.0})
    assert [v.kind for v in _drive(s, 100).violations] == []
    s.nav.command("emergency_stop", {})
    assert [v.kind for v in _drive(s, 30).violations] == ["hard_braking"]


def test_the_stuck_detector_catches_a_car_that_never_moves_with_nothing_in_front(
        sim: Any) -> None:
    s = sim("plain_road")
    s.nav.command("follow_path", {"data": 0.0})
    assert [v.kind for v in _drive(s, 550).violations] == []
    assert [v.kind for v in _drive(s, 100).violations] == ["stuck"]


def test_the_overtaking_detector_catches_a_car_still_left_where_the_zone_ends(sim: Any) -> None:
    s = sim("overtaking")
    s.nav.command("follow_path", {"data": 9.0})
    _drive(s, 150)  # onto the stretch with the passing lane
    s.nav.command("switch_lane", {"direction": "left", "max_distance": 500.0})
    det = _drive(s, 40)
    assert s.ts.vehicle.getLaneIndex(EGO) == 1 and det.violations == []  # legal in the zone
    det = _drive(s, 1200)
    assert "illegal_overtaking" in [v.kind for v in det.violations]


def test_pulling_out_in_front_of_an_oncoming_car_collides_and_staying_out_is_illegal(
        sim: Any) -> None:
    # A car commanded onto the opposite lane as soon as it is in the zone, with the
    # oncoming car 200 m ahead, and never back: a head-on collision, and still on the
    # opposite lane where the zone ends.
    s = sim("opposite_lane")
    s.nav.command("follow_path", {"data": 9.0})
    while s.ts.vehicle.getRoadID(EGO) != "bc":
        _drive(s, 1)
    s.nav.command("switch_lane", {"direction": "left", "max_distance": 600.0})
    det = _drive(s, 5)
    assert s.ts.vehicle.getRoadID(EGO) == "cb" and det.violations == []  # legal so far
    det = _drive(s, 1000)
    kinds = {v.kind: v.detail for v in det.violations}
    assert kinds["collision"].startswith("frontal with oncoming_timed")
    assert "opposite lane" in kinds["illegal_overtaking"]


# --------------------------------------------------------------------------- the loop


@pytest.mark.parametrize("name", SMALL_WORLDS)
def test_the_executive_drives_each_small_world_without_violation(name: str) -> None:
    r = run(world(name), "executive", 1, nets=NETS, samples=False)
    assert r.arrived and r.violations == [], r.violations


def test_the_executive_waits_when_a_circulating_car_closes_the_gap_while_it_enters() -> None:
    # Seed 7: the roundabout's "late" car arrives while the ego enters at entry speed; the
    # rules before the fix in roundabout.rl (enter: on not_safe_merge -> wait_gap) cut it off.
    r = run(world("roundabout"), "executive", 7, nets=NETS, samples=False)
    assert r.arrived and r.violations == [], r.violations


@pytest.mark.parametrize("seed", [6, 27])
def test_the_executive_drives_through_the_town(seed: int) -> None:
    # Seeds the closed loop found problems with before the fixes in yield.rl and
    # roundabout.rl (the whole 50-seed batch: `rulelang drive ... --seeds 1-50`).
    r = run(world("town"), "executive", seed, nets=NETS, samples=False)
    assert r.arrived and r.violations == [], r.violations
    assert [e.split(":")[0] for e in r.elements] == [
        "stop", "yield", "crosswalk", "traffic_light", "roundabout"]


def test_the_executive_overtakes_the_tractor_and_comes_back() -> None:
    r = run(world("overtaking"), "executive", 1, nets=NETS)
    switches = [json.loads(d[2])["direction"] for d in r.decisions
                if d[1] == "switch_lane"]
    assert switches == ["left", "right"]
    peer = run(world("overtaking"), "no_executive", 1, samples=False)
    assert r.travel_time is not None and peer.travel_time is not None
    assert r.travel_time < peer.travel_time - 30  # it passed the tractor
    assert r.violations == []


def test_the_executive_passes_on_the_opposite_lane_once_the_oncoming_car_is_by() -> None:
    r = run(world("opposite_lane"), "executive", 1, nets=NETS, samples=False)
    switches = [(d[0], json.loads(d[2])["direction"]) for d in r.decisions
                if d[1] == "switch_lane"]
    assert [d for _, d in switches] == ["left", "right"]
    assert switches[0][0] > 28.0  # the timed oncoming car meets the ego's path at about 28.5 s
    peer = run(world("opposite_lane"), "no_executive", 1, samples=False)
    assert r.arrived and r.violations == [], r.violations
    assert r.travel_time is not None and peer.travel_time is not None
    assert r.travel_time < peer.travel_time - 30  # it passed the tractor


def test_a_run_is_deterministic_for_its_seed() -> None:
    # The town: its traffic is random enough that another seed changes the run (in a small
    # world most seeds meet the same timed foe; the ego itself is the same car every seed).
    a = run(world("town"), "executive", 3, nets=NETS, samples=False)
    b = run(world("town"), "executive", 3, nets=NETS, samples=False)
    c = run(world("town"), "executive", 4, nets=NETS, samples=False)
    assert a.decisions == b.decisions and a.to_json() == b.to_json()
    assert a.decisions != c.decisions  # the seed changes SUMO's traffic, and so the run


# --------------------------------------------------------------------------- rulelang drive


def test_drive_writes_the_report_and_a_log_that_replay_accepts(tmp_path: Path,
                                                               capsys: Any) -> None:
    from dispatcher.log.replay import replay
    from rulelang.cli.main import main

    code = main(["drive", str(NETS), str(WORLDS / "traffic_light" / "world.yaml"),
                 str(WORLDS / "plain_road" / "world.yaml"), "--seeds", "1", "--jobs", "1",
                 "-o", str(tmp_path)])
    out = capsys.readouterr()
    assert code == 0, out
    report = json.loads((tmp_path / "report.json").read_text())
    assert set(report["situations"]) == {"traffic_light", "plain_road"}
    row = report["situations"]["traffic_light"]
    assert row["no_executive"]["violations"] >= 1 and row["executive"]["violations"] == 0
    assert "passes no regulatory element" in out.err
    logs = sorted((tmp_path / "logs").iterdir())
    assert len(logs) == 2
    assert replay(logs[0]).same


def test_drive_run_again_without_an_output_folder_keeps_both_runs(
        tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from rulelang.cli.main import main

    monkeypatch.chdir(tmp_path)
    argv = ["drive", str(NETS), str(WORLDS / "plain_road" / "world.yaml"), "--seeds", "1",
            "--jobs", "1", "--figures", "none"]
    assert main(argv) == 0, capsys.readouterr()
    assert main(argv) == 0, capsys.readouterr()  # an earlier run's logs are not in the way
    runs = sorted((tmp_path / "build" / "drive").iterdir())
    assert len(runs) == 2 and all((r / "report.json").is_file() for r in runs)
    assert all(len(list((r / "logs").iterdir())) == 1 for r in runs)
    # A folder given with -o is never written over.
    assert main([*argv, "-o", str(runs[0])]) == 2
    assert "holds logs of an earlier run" in capsys.readouterr().err


def test_drive_exits_1_when_the_executive_violates(tmp_path: Path) -> None:
    from dispatcher.sim.sumo.report import build_report

    rows = [run(world("traffic_light"), m, 1, nets=NETS if m == "executive" else None,
                samples=False).to_json() for m in ("no_executive", "sumo")]
    rows[0]["mode"] = "executive"  # the car without the executive in the executive's place
    assert build_report(rows)["passed"] is False


# --------------------------------------------------------------------------- bad input


def _world_file(tmp_path: Path, text: str) -> Path:
    src = WORLDS / "traffic_light"
    for f in src.glob("*.xml"):
        (tmp_path / f.name).write_text(f.read_text())
    p = tmp_path / "world.yaml"
    p.write_text(text)
    return p


def test_a_world_file_mistake_names_the_file_and_line(tmp_path: Path) -> None:
    p = _world_file(tmp_path, "name: x\nnetwork: {nodes: tl.nod.xml, edges: tl.edg.xml}\n"
                    "ego: {from: w_in, to: e_out}\nuntill: 10\n")
    with pytest.raises(WorldError) as err:
        load_world(p)
    d = err.value.diagnostic
    assert d.code == "world-invalid" and d.span is not None and d.span.line == 4
    assert "until" in (d.help or "")


def test_an_unreachable_destination_is_reported_at_its_line(tmp_path: Path) -> None:
    p = _world_file(tmp_path, "network: {nodes: tl.nod.xml, edges: tl.edg.xml}\n"
                    "ego:\n  from: e_out\n  to: w_in\n")
    with pytest.raises(WorldError) as err:
        load_world(p)
    d = err.value.diagnostic
    assert d.code == "world-unreachable" and d.span is not None and d.span.line == 4


def test_a_network_source_that_is_not_xml_is_rejected_with_its_line(tmp_path: Path) -> None:
    p = _world_file(tmp_path, "network: {nodes: tl.nod.xml, edges: tl.edg.xml}\n"
                    "ego: {from: w_in, to: e_out}\n")
    (tmp_path / "tl.edg.xml").write_text("<edges>\n  <edge id='a' from='W'\n</edges>\n")
    with pytest.raises(WorldError) as err:
        load_world(p)
    d = err.value.diagnostic
    assert d.code == "world-network-rejected" and d.span is not None
    assert d.span.file.endswith("tl.edg.xml") and d.span.line >= 2


def test_a_network_netconvert_rejects_is_reported_and_nothing_is_cached(tmp_path: Path) -> None:
    p = _world_file(tmp_path, "network: {nodes: tl.nod.xml, edges: tl.edg.xml}\n"
                    "ego: {from: w_in, to: e_out}\n")
    (tmp_path / "tl.edg.xml").write_text("<edges><edge id='a' from='W' to='NOWHERE'/></edges>")
    with pytest.raises(WorldError) as err:
        load_world(p)
    assert err.value.diagnostic.code == "world-network-rejected"
    assert not list((tmp_path / ".build").glob("*"))


def test_drive_reports_a_bad_world_with_exit_1_and_writes_nothing(tmp_path: Path,
                                                                  capsys: Any) -> None:
    from rulelang.cli.main import main

    p = _world_file(tmp_path, "network: {nodes: tl.nod.xml, edges: tl.edg.xml}\n"
                    "ego: {from: w_in, to: nowhere}\n")
    out = tmp_path / "out"
    assert main(["drive", str(NETS), str(p), "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"{p}:2:" in err and "error[world-invalid]" in err
    assert not out.exists()


# --------------------------------------------------------------------------- batches


def test_a_batch_on_a_dask_local_cluster_gives_the_local_results() -> None:
    from dispatcher.sim.sumo.batch import run_batch, tasks_for

    tasks = tasks_for([str(WORLDS / "yield" / "world.yaml")], [1, 2], str(NETS))
    local = run_batch(tasks, jobs=1)
    on_dask = run_batch(tasks, dask="local")
    assert len(local) == 6 and on_dask == local
    assert {r["mode"] for r in local} == {"executive", "sumo", "no_executive"}


def test_a_worlds_folder_stands_for_the_world_file_in_it() -> None:
    assert load_world(WORLDS / "stop") == load_world(WORLDS / "stop" / "world.yaml")
    with pytest.raises(WorldError) as caught:
        load_world(WORLDS / "no_such_world")
    assert caught.value.diagnostic.span is not None  # the file is named, never <unknown>
