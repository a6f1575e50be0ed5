"""The pedestrian monitor and the crosswalk detector on real roads: a person counts only where
they have the right of way and are on or stepping onto the crossing — not waiting at the curb
of a crossing where pedestrians give way, nor at a red pedestrian signal — and a person on the
crossing in the ego's path always counts (the detector still fires on a car that drives at
them)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("libsumo", reason="the simulation extra (.[sim]) is not installed")

from dispatcher.sim.sumo.bridge import EGO, add_ego
from dispatcher.sim.sumo.detectors import Detectors
from dispatcher.sim.sumo.loop import run, sumo_args
from dispatcher.sim.sumo.mapmanager import MapManager
from dispatcher.sim.sumo.monitors import Monitors, pedestrian_at, pedestrians_have_priority
from dispatcher.sim.sumo.navigator import Navigator
from dispatcher.sim.sumo.network import read_network
from dispatcher.sim.sumo.world import load_world
from rulecore.car import PEDESTRIAN_READING

ROOT = Path(__file__).resolve().parent.parent
STREET = ROOT / "worlds" / "crosswalk"  # a street with a crossing and footpaths to it


def _street(tmp: Path, crossing: str, node_type: str = "priority") -> Path:
    """The crosswalk world's street with another crossing (and junction type) at C."""
    nodes = (STREET / "crosswalk.nod.xml").read_text().replace(
        'id="C" x="0" y="0" type="priority"', f'id="C" x="0" y="0" type="{node_type}"')
    (tmp / "s.nod.xml").write_text(nodes)
    (tmp / "s.edg.xml").write_text((STREET / "crosswalk.edg.xml").read_text())
    (tmp / "s.con.xml").write_text(f"<connections>{crossing}</connections>")
    (tmp / "world.yaml").write_text(
        "network: {nodes: s.nod.xml, edges: s.edg.xml, connections: s.con.xml}\n"
        "ego: {from: w_in, to: e_out, depart_pos: 5}\nuntil: 120\n")
    return tmp / "world.yaml"


GIVE_WAY = '<crossing node="C" edges="e_out e_in" priority="false"/>'
ZEBRA = '<crossing node="C" edges="e_out e_in" priority="true"/>'


class Street:
    """The ego on the street, its navigator, map, monitors and detectors, in libsumo."""

    def __init__(self, world_file: Path) -> None:
        import libsumo

        self.ts: Any = libsumo
        w = load_world(world_file)
        self.net = read_network(w.network)
        libsumo.start(sumo_args(w, 1))
        add_ego(libsumo, w)
        libsumo.simulationStep()
        route = self.net.route(w.ego_from, w.ego_to)
        libsumo.vehicle.setRoute(EGO, route)
        self.map = MapManager(self.net, route)
        self.crossing = next(e for e in self.map.elements if e.crossing)
        self.nav = Navigator(libsumo, EGO, self.map)
        self.nav.take_control()
        self.monitors = Monitors(self.map)
        self.monitors.request({"monitor": "pedestrians", "enable": True,
                               "element_id": self.crossing.id})
        self.detectors = Detectors(EGO, MapManager(self.net, route))
        self.readings: list[tuple[str, str, bool]] = []  # person's road, next edge, present

    def walker(self, speed: float | None = None) -> None:
        """Someone walking from the south footpath across to the north one."""
        self.ts.person.add("p", "foot_s", 12.0)
        self.ts.person.appendWalkingStage("p", ["foot_s", "foot_n"], 10.0)
        self.slow = speed

    def step(self) -> None:
        ts = self.ts
        self.nav.step(0.1)
        ts.simulationStep()
        t = float(ts.simulation.getTime())
        if EGO in ts.vehicle.getIDList():
            self.map.update(ts, EGO, t)
            self.detectors.step(ts, t)
            present = [f["present"] for topic, f in self.monitors.update(ts, EGO, t)
                       if topic == PEDESTRIAN_READING]
            if "p" in ts.person.getIDList():
                road = str(ts.person.getRoadID("p"))
                if road == self.crossing.crossing and getattr(self, "slow", None):
                    ts.person.setSpeed("p", self.slow)
                self.readings.append((road, str(ts.person.getNextEdge("p")), present[0]))

    def until(self, done: Callable[[], bool], steps: int = 1500) -> None:
        for _ in range(steps):
            if done():
                return
            self.step()
        raise AssertionError("the situation did not come about")

    def odometer(self) -> float:
        return float(self.ts.vehicle.getDistance(EGO))

    def waiting(self) -> list[bool]:
        """The monitor's answers while the person stood at the curb, heading onto it."""
        return [present for road, nxt, present in self.readings
                if road.startswith(":C_w") and nxt == self.crossing.crossing]

    def on_crossing(self) -> list[bool]:
        return [present for road, _, present in self.readings if road == self.crossing.crossing]


@pytest.fixture
def street(tmp_path: Path) -> Iterator[Callable[..., Street]]:
    import libsumo

    opened: list[Street] = []

    def start(crossing: str, node_type: str = "priority") -> Street:
        s = Street(_street(tmp_path, crossing, node_type))
        opened.append(s)
        return s

    yield start
    if opened:
        libsumo.close()


def test_the_network_says_whether_pedestrians_have_priority_on_a_crossing(
        tmp_path: Path) -> None:
    def net(name: str, crossing: str, node_type: str = "priority") -> Any:
        (tmp_path / name).mkdir()
        return read_network(load_world(_street(tmp_path / name, crossing, node_type)).network)

    give_way, zebra = net("a", GIVE_WAY), net("b", ZEBRA)
    signal = net("c", ZEBRA, "traffic_light")
    assert give_way.crossing_priority == {":C_c0": False} and not give_way.crossing_signal[":C_c0"]
    assert zebra.crossing_priority == {":C_c0": True} and not zebra.crossing_signal[":C_c0"]
    assert signal.crossing_priority == {":C_c0": True}
    assert {tls for tls, _ in signal.crossing_signal[":C_c0"]} == {"C"}  # its link(s) in C's program


def test_a_person_waiting_at_a_give_way_crossing_is_not_crossing(street: Any) -> None:
    # The ego comes at 9 m/s; someone reaches the curb when it is ~40 m away, and (as
    # pedestrians must there) waits for it: the monitor says no one is crossing, and the car
    # that drives on commits no violation. Once it is by, they cross: then they count.
    s = street(GIVE_WAY)
    s.nav.command("follow_path", {"data": 9.0})
    s.until(lambda: s.odometer() >= 150.0)
    s.walker()
    s.until(lambda: any(s.on_crossing()))
    assert s.waiting() and not any(s.waiting())
    assert pedestrians_have_priority(s.ts, s.net, s.crossing.crossing) is False
    assert all(s.on_crossing())
    assert [v.kind for v in s.detectors.violations] == []


def test_a_car_driving_at_a_person_on_a_give_way_crossing_is_still_caught(street: Any) -> None:
    # Where pedestrians must give way, one already on the crossing (in the ego's lane: they
    # walk slowly) still counts: the car commanded through at 9 m/s, which obeys nothing
    # (speed mode 39: no right of way), violates the crosswalk rule.
    s = street(GIVE_WAY)
    s.nav.command("follow_path", {"data": 9.0})
    s.until(lambda: s.odometer() >= 160.0)
    s.nav.command("follow_path", {"data": 0.0})  # stands ~20 m before the crossing
    s.until(lambda: float(s.ts.vehicle.getSpeed(EGO)) == 0.0)
    s.walker(speed=0.2)
    s.until(lambda: any(s.on_crossing()))
    s.nav.command("follow_path", {"data": 9.0})
    s.until(lambda: s.crossing.id in s.map.passed or bool(s.detectors.violations), 600)
    s.until(lambda: bool(s.detectors.violations), 100)
    assert [v.kind for v in s.detectors.violations] == ["crosswalk"]


def _signal_states(s: Street, pedestrians: str) -> str:
    """The junction's signal state with the car links green and the crossing's links
    `pedestrians` (r or G)."""
    links = {i for _, i in s.net.crossing_signal[s.crossing.crossing]}
    state = str(s.ts.trafficlight.getRedYellowGreenState("C"))
    return "".join(pedestrians if i in links else "G" for i in range(len(state)))


def test_a_person_waiting_at_a_red_pedestrian_signal_is_not_crossing(street: Any) -> None:
    # A signalised crossing, the car links green and the pedestrians' red: someone waits at
    # the curb and is not crossing; the car passes on its green without a violation. Then
    # the pedestrians get green: the same person, still at the curb and heading onto the
    # crossing, is stepping onto it (the rule: turning vehicles yield to pedestrians
    # crossing on green).
    s = street(ZEBRA, "traffic_light")
    s.ts.trafficlight.setRedYellowGreenState("C", _signal_states(s, "r"))
    s.nav.command("follow_path", {"data": 9.0})
    s.walker()
    s.until(lambda: len(s.waiting()) >= 20)
    assert not any(s.waiting())
    s.until(lambda: s.crossing.id in s.map.passed)
    for _ in range(30):
        s.step()
    assert [v.kind for v in s.detectors.violations] == []
    s.ts.trafficlight.setRedYellowGreenState("C", _signal_states(s, "G"))
    assert pedestrian_at(s.ts, s.net, s.crossing.crossing) is (
        str(s.ts.person.getNextEdge("p")) == s.crossing.crossing)
    s.until(lambda: any(s.on_crossing()))
    assert all(s.on_crossing())


@pytest.mark.parametrize("crossing", [GIVE_WAY, ZEBRA])
def test_sumos_driver_is_clean_at_each_kind_of_crossing(tmp_path: Path, crossing: str) -> None:
    # SUMO's own driver, the reference, past random pedestrians (the crosswalk world's
    # traffic) at a crossing with and without pedestrian priority: no violation.
    world_file = _street(tmp_path, crossing)
    (tmp_path / "r.rou.xml").write_text((STREET / "crosswalk.rou.xml").read_text())
    world_file.write_text(world_file.read_text() + "traffic: r.rou.xml\n")
    for seed in (1, 2, 3):
        r = run(load_world(world_file), "sumo", seed, samples=False)
        assert r.arrived and r.violations == []
