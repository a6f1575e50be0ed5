"""The road's lanes: the navigator keeps the ego on a lane that continues its route (SUMO's best
lanes), changing early with gap acceptance and saying so (lane_switched); a lane the executive
commanded holds until it commands the way back; the overtaking detector leaves a lane the route
needs alone and SUMO's driver clean on turn lanes."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("libsumo", reason="the simulation extra (.[sim]) is not installed")

from dispatcher.sim.sumo.bridge import EGO, add_ego
from dispatcher.sim.sumo.loop import run, sumo_args
from dispatcher.sim.sumo.mapmanager import MapManager
from dispatcher.sim.sumo.navigator import Navigator
from dispatcher.sim.sumo.network import read_network
from dispatcher.sim.sumo.world import load_world
from rulecore.car import LANE_SWITCHED

WORLDS = Path(__file__).resolve().parent.parent / "worlds"


@pytest.mark.parametrize("name", ["gen_grid", "gen_spider", "gen_priority"])
def test_the_car_without_the_executive_no_longer_stands_at_the_end_of_a_lane(
        name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # The car without the executive only follows its path; on these networks its route
    # needs lanes it does not start in. Without the navigator's lane keeping it stands at
    # the end of a lane that does not go on until SUMO teleports it (stuck).
    w = load_world(WORLDS / name)
    kept = run(w, "no_executive", 1, samples=False)
    assert kept.arrived and "stuck" not in [v.kind for v in kept.violations]
    monkeypatch.setattr(Navigator, "keep_route_lane", lambda self: None)
    left = run(w, "no_executive", 1, samples=False)
    assert "stuck" in [v.kind for v in left.violations]


def test_the_navigator_says_each_lane_change_it_makes_for_the_route() -> None:
    import libsumo

    w = load_world(WORLDS / "gen_grid")
    net = read_network(w.network)
    libsumo.start(sumo_args(w, 1))
    try:
        add_ego(libsumo, w)
        libsumo.simulationStep()
        route = net.route(w.ego_from, w.ego_to)
        libsumo.vehicle.setRoute(EGO, route)
        nav = Navigator(libsumo, EGO, MapManager(net, route))
        nav.take_control()
        nav.command("follow_path", {"data": 13.0})
        said: list[tuple[str, int]] = []
        lanes = [int(libsumo.vehicle.getLaneIndex(EGO))]
        for _ in range(3000):
            for topic, f in nav.step(0.1):
                if topic == LANE_SWITCHED:
                    said.append((f["data"], int(libsumo.vehicle.getLaneIndex(EGO))))
            libsumo.simulationStep()
            if EGO not in libsumo.vehicle.getIDList():
                break
            road = str(libsumo.vehicle.getRoadID(EGO))
            if not road.startswith(":"):
                lanes.append(int(libsumo.vehicle.getLaneIndex(EGO)))
        assert EGO not in libsumo.vehicle.getIDList()  # arrived
        assert said and {d for d, _ in said} <= {"left", "right"}
        changes = sum(1 for a, b in itertools.pairwise(lanes) if a != b)
        assert changes >= len(said)
    finally:
        libsumo.close()


def test_a_commanded_lane_holds_until_the_executive_commands_the_way_back(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import libsumo

    calls: list[str] = []
    keep = Navigator.keep_route_lane

    def spy(self: Any) -> None:
        calls.append("hold" if self.hold else "free")
        keep(self)

    monkeypatch.setattr(Navigator, "keep_route_lane", spy)
    w = load_world(WORLDS / "overtaking")
    net = read_network(w.network)
    libsumo.start(sumo_args(w, 1))
    try:
        add_ego(libsumo, w)
        libsumo.simulationStep()
        route = net.route(w.ego_from, w.ego_to)
        libsumo.vehicle.setRoute(EGO, route)
        nav = Navigator(libsumo, EGO, MapManager(net, route))
        nav.take_control()
        nav.command("follow_path", {"data": 9.0})
        while libsumo.vehicle.getRoadID(EGO) != "bc":
            nav.step(0.1)
            libsumo.simulationStep()
        nav.command("switch_lane", {"direction": "left"})
        events = []
        for _ in range(100):
            events += [f["data"] for t, f in nav.step(0.1) if t == LANE_SWITCHED]
            libsumo.simulationStep()
        assert events == ["left"] and nav.hold and calls[-1] == "hold"
        nav.command("switch_lane", {"direction": "right"})
        for _ in range(60):
            events += [f["data"] for t, f in nav.step(0.1) if t == LANE_SWITCHED]
            libsumo.simulationStep()
        assert events == ["left", "right"] and not nav.hold and calls[-1] == "free"
        assert int(libsumo.vehicle.getLaneIndex(EGO)) == 0
    finally:
        libsumo.close()


def test_sumos_driver_on_turn_lanes_is_no_illegal_overtaker() -> None:
    # The grid city's left-turn lanes: SUMO's driver takes them where its route turns, and
    # drives on in the left of two lanes that both go on; neither is overtaking.
    for seed in (1, 2):
        r = run(load_world(WORLDS / "gen_grid"), "sumo", seed, samples=False)
        assert r.arrived and "illegal_overtaking" not in [v.kind for v in r.violations]


def test_the_lane_a_route_needs_is_the_one_leading_into_a_lane_of_its_own() -> None:
    # At the overtaking world's lane drop both lanes go on into the one lane after it: the
    # left one is not needed (the existing detector test still catches a car left there).
    import libsumo

    from dispatcher.sim.sumo.detectors import lane_needed

    w = load_world(WORLDS / "overtaking")
    net = read_network(w.network)
    libsumo.start(sumo_args(w, 1))
    try:
        add_ego(libsumo, w, edges=net.route(w.ego_from, w.ego_to))
        for _ in range(500):
            libsumo.simulationStep()
            if libsumo.vehicle.getRoadID(EGO) == "bc":
                break
        assert libsumo.vehicle.getRoadID(EGO) == "bc"
        assert lane_needed(libsumo, EGO, 0) and not lane_needed(libsumo, EGO, 1)
    finally:
        libsumo.close()
