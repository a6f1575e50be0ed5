"""The map manager on maps the way users' maps come: every element ahead with its own id, line
and junction, each passed on its own; the kinds table (shipped, a world's own rules before it,
fallbacks while the nets handle no such kind); generated worlds with random traffic per seed
and a picked route; numeric edge ids; the world-* notes of what the map cannot say."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("libsumo", reason="the simulation extra (.[sim]) is not installed")

from dispatcher.deploy.bundle import load_for_dispatch
from dispatcher.sim.sumo.bridge import EGO, add_ego
from dispatcher.sim.sumo.kinds import default_table, handled_kinds, reported_kind
from dispatcher.sim.sumo.loop import longest_red, run, sumo_args
from dispatcher.sim.sumo.mapmanager import MapManager, route_elements, route_survey
from dispatcher.sim.sumo.navigator import Navigator
from dispatcher.sim.sumo.network import read_network
from dispatcher.sim.sumo.world import WorldError, load_world
from rulecore.car import ELEMENT_PASSED, NEXT_ELEMENT

ROOT = Path(__file__).resolve().parent.parent
WORLDS = ROOT / "worlds"
NETS = ROOT / "generated_nets"
GENERATED = ("gen_rand", "gen_grid", "gen_spider", "gen_right_before_left", "gen_priority",
             "gen_allway")


def elements(name: str) -> list[Any]:
    w = load_world(WORLDS / name)
    net = read_network(w.network)
    return route_elements(net, net.route(w.ego_from, w.ego_to), w.kinds)


@pytest.fixture
def grid() -> Iterator[Any]:
    """The ego on the generated grid city's route, standing, with its map and navigator."""
    import libsumo

    w = load_world(WORLDS / "gen_grid")
    net = read_network(w.network)
    libsumo.start(sumo_args(w, 1))
    add_ego(libsumo, w)
    libsumo.simulationStep()
    route = net.route(w.ego_from, w.ego_to)
    libsumo.vehicle.setRoute(EGO, route)
    mapman = MapManager(net, route, w.kinds)
    nav = Navigator(libsumo, EGO, mapman)
    nav.take_control()
    yield libsumo, mapman, nav
    libsumo.close()


# --------------------------------------------------------------------------- every element


def test_a_signal_and_its_crossings_are_each_an_element_of_one_junction() -> None:
    # On the grid city's route every signalised junction has a signal and guessed crossings:
    # each is an element of its own, with its own id, all naming the signal program as the
    # junction; the crossing over the road after the junction has its line past the stop line.
    els = elements("gen_grid")
    lights = [e for e in els if e.kind == "traffic_light"]
    assert lights
    for light in lights:
        same = [e for e in els if e.node == light.node]
        assert {e.junction for e in same} == {light.tls}
        exits = [e for e in same if e.kind == "crosswalk" and e.exit_side]
        assert exits and all(e.beyond > 0 for e in exits)
    assert len({e.id for e in els}) == len(els)


def test_every_element_within_the_horizon_is_reported_and_each_is_passed_at_its_own_line(
        grid: Any) -> None:
    ts, mapman, nav = grid
    nav.command("follow_path", {"data": 13.0})
    reported: dict[int, list[float]] = {}
    passed: dict[int, float] = {}  # element -> odometer when element_passed came
    at_line: dict[int, float] = {}  # element -> odometer + distance when last reported
    for _ in range(1500):
        nav.step(0.1)
        ts.simulationStep()
        if EGO not in ts.vehicle.getIDList():
            break
        t = float(ts.simulation.getTime())
        odo = float(ts.vehicle.getDistance(EGO))
        for topic, f in mapman.update(ts, EGO, t):
            if topic == NEXT_ELEMENT:
                reported.setdefault(f["id"], []).append(f["distance"])
                at_line[f["id"]] = odo + f["distance"]
            elif topic == ELEMENT_PASSED:
                passed[f["id"]] = odo
        first = min(mapman.elements, key=lambda e: e.route_index)
        if first.id in passed and len(passed) >= 6:
            break
    assert len(passed) >= 6
    for eid, odo in passed.items():
        # Passed where its own line is (within a step of driving at 13 m/s).
        assert odo == pytest.approx(at_line[eid], abs=1.5)
    # Several elements were reported in one cycle (the junction's and its crossings').
    lights = [e for e in mapman.elements if e.kind == "traffic_light" and e.id in passed]
    assert lights
    light = lights[0]
    partners = [e for e in mapman.elements if e.node == light.node and e.id != light.id]
    assert partners and all(e.id in reported for e in partners)
    # The exit-side crossing is passed after the signal, not with it.
    for e in partners:
        if e.exit_side:
            assert passed[e.id] > passed[light.id]


# --------------------------------------------------------------------------- kinds


def test_the_kinds_of_real_junctions_are_named_by_the_table() -> None:
    assert {e.kind for e in elements("gen_allway")} == {"allway_stop", "crosswalk"}
    assert {e.kind for e in elements("gen_right_before_left")} >= {"right_before_left"}
    assert "traffic_light" not in {e.kind for e in elements("level_crossing")}
    assert [e.kind for e in elements("level_crossing")] == ["level_crossing"]
    assert {e.kind for e in elements("gen_priority")} >= {"yield", "crosswalk"}


def test_the_kinds_the_nets_handle_are_read_from_their_activations() -> None:
    loaded = load_for_dispatch(NETS)
    handled = handled_kinds(loaded.bundle.programs.values())
    rules = "".join(p.read_text() for p in (ROOT / "rules").glob("*.rl"))
    for kind in handled:
        assert f'next_element.kind == "{kind}"' in rules
    assert {"stop", "yield", "traffic_light", "crosswalk", "roundabout"} <= handled
    table = default_table()
    # An all-way stop goes to the nets as a stop while none of them handles allway_stop,
    # and as itself once one does (or when no nets are known).
    assert "allway_stop" in handled  # the stop behaviour takes both
    assert reported_kind("allway_stop", frozenset(handled - {"allway_stop"}),
                         table.fallbacks()) == "stop"
    assert reported_kind("allway_stop", frozenset({"allway_stop"}), table.fallbacks()) \
        == "allway_stop"
    assert reported_kind("allway_stop", None, table.fallbacks()) == "allway_stop"
    assert reported_kind("level_crossing", frozenset(handled), table.fallbacks()) \
        == "level_crossing"


def _world(tmp_path: Path, text: str) -> Path:
    for name in ("lc.nod.xml", "lc.edg.xml", "lc.rou.xml"):
        (tmp_path / name).write_text((WORLDS / "level_crossing" / name).read_text())
    (tmp_path / "world.yaml").write_text(text)
    return tmp_path / "world.yaml"


def test_a_worlds_kinds_rules_come_before_the_shipped_table(tmp_path: Path) -> None:
    w = load_world(_world(tmp_path, (
        "network: {nodes: lc.nod.xml, edges: lc.edg.xml}\nego: {from: w_in, to: e_out}\n"
        "kinds:\n  junctions:\n    - {kind: railway, junction_type: [rail_crossing],"
        " fallback: stop}\n")))
    net = read_network(w.network)
    route = net.route(w.ego_from, w.ego_to)
    assert [e.kind for e in route_elements(net, route, w.kinds)] == ["railway"]
    assert [e.reported for e in route_elements(net, route, w.kinds, frozenset({"stop"}))] \
        == ["stop"]


def test_a_bad_kinds_rule_is_reported_at_its_line(tmp_path: Path) -> None:
    path = _world(tmp_path, (
        "network: {nodes: lc.nod.xml, edges: lc.edg.xml}\nego: {from: w_in, to: e_out}\n"
        "kinds:\n  junctions:\n    - {kind: fine}\n    - {kind: bad, colour: red}\n"))
    with pytest.raises(WorldError) as err:
        load_world(path)
    d = err.value.diagnostic
    assert d.code == "world-invalid" and d.span is not None and d.span.line == 6
    assert "unknown condition 'colour'" in d.message


def test_an_element_kind_no_behaviour_handles_is_said_and_the_run_goes_on(
        tmp_path: Path) -> None:
    # The shipped rules handle level crossings: a world that calls its rail crossing a kind
    # of its own (no fallback) gets one no behaviour handles.
    world = load_world(_world(tmp_path, (
        "network: {nodes: lc.nod.xml, edges: lc.edg.xml}\ntraffic: lc.rou.xml\n"
        "ego: {from: w_in, to: e_out, depart_pos: 5}\nuntil: 120\n"
        "kinds:\n  junctions:\n    - {kind: railway, junction_type: [rail_crossing]}\n")))
    r = run(world, "executive", 1, nets=NETS, samples=False)
    assert r.arrived
    codes = [(d["code"], d["sumo_id"]) for d in r.diagnostics]
    assert codes == [("world-kind-unhandled", "X")]
    assert "railway" in r.diagnostics[0]["message"]
    assert "lc.nod.xml" not in r.diagnostics[0]["message"]  # the world file, not a source
    # Told about it all the same: no element_missed; nothing stopped it at the red barrier.
    assert r.told == ["railway:X"]
    assert [v.kind for v in r.violations] == ["red_light"]


def test_a_junction_sumo_leaves_unregulated_is_said_with_its_id() -> None:
    # netgenerate's spider centre (35 arms) is `unregulated`: no element, a note.
    w = load_world(WORLDS / "gen_allway")
    net = read_network(w.network)
    _, findings = route_survey(net, net.route(w.ego_from, w.ego_to), w.kinds)
    assert [(f.code, f.sumo_id, f.values["type"]) for f in findings] == [
        ("world-junction-unclassified", "A1", "unregulated")]


def test_a_signal_red_for_a_link_too_long_is_found_in_its_program() -> None:
    phases = [(28.0, "rG"), (5.0, "rG"), (3.0, "ry"), (30.0, "Gr")]
    assert longest_red(phases, 0) == 36.0 and longest_red(phases, 1) == 30.0
    assert longest_red([(10.0, "r"), (5.0, "G"), (20.0, "r")], 0) == 30.0  # across the cycle
    assert longest_red([(1000.0, "r")], 0) == 1000.0


# --------------------------------------------------------------------------- worlds


@pytest.mark.parametrize("name", GENERATED)
def test_each_generated_world_builds_picks_a_long_route_and_varies_its_traffic(
        name: str) -> None:
    w = load_world(WORLDS / name)
    again = load_world(WORLDS / name)
    assert (again.network, again.ego_from, again.ego_to) == (w.network, w.ego_from, w.ego_to)
    net = read_network(w.network)
    route = net.route(w.ego_from, w.ego_to)
    assert sum(net.sumo.getEdge(e).getLength() for e in route) >= 700
    assert len({e.kind for e in route_elements(net, route, w.kinds)}) >= 2
    one, two = w.traffic_files(1), w.traffic_files(2)
    assert len(one) == 2 and one == w.traffic_files(1)  # cars and pedestrians, cached
    assert [p.read_bytes() for p in one] != [p.read_bytes() for p in two]
    cars = one[0].read_text()
    people = one[1].read_text()
    assert "<vehicle" in cars and "<person" in people


def test_a_generated_world_in_a_folder_of_its_own_is_built_there(tmp_path: Path) -> None:
    (tmp_path / "world.yaml").write_text(
        "network: {generate: {grid: true, grid.number: 3, grid.length: 100,"
        " default-junction-type: right_before_left}}\n"
        "ego: {pick: {candidates: 50, min_length: 100}}\nuntil: 200\n")
    w = load_world(tmp_path)
    assert w.network.parent == tmp_path / ".build" and w.network.is_file()
    assert {e.kind for e in elements_of(w)} == {"right_before_left"}


def elements_of(w: Any) -> list[Any]:
    net = read_network(w.network)
    return route_elements(net, net.route(w.ego_from, w.ego_to), w.kinds)


def test_numeric_edge_ids_are_taken_as_spelt_and_a_float_is_told_to_quote(
        tmp_path: Path) -> None:
    gen = (WORLDS / "gen_rand" / "world.yaml").read_text().split("traffic:")[0]
    (tmp_path / "world.yaml").write_text(gen + "ego: {from: -24, to: -1045}\n")
    w = load_world(tmp_path)
    assert (w.ego_from, w.ego_to) == ("-24", "-1045")
    (tmp_path / "world.yaml").write_text(gen + "ego: {from: -24.5, to: -1045}\n")
    with pytest.raises(WorldError) as err:
        load_world(tmp_path)
    assert err.value.diagnostic.help == 'quote the id as the network spells it: from: "-24.5"'


def test_a_netgenerate_option_it_rejects_is_reported_at_the_generate_section(
        tmp_path: Path) -> None:
    (tmp_path / "world.yaml").write_text(
        "network:\n  generate: {grid: true, grid.number: -3}\nego: {from: a, to: b}\n")
    with pytest.raises(WorldError) as err:
        load_world(tmp_path)
    d = err.value.diagnostic
    assert d.code == "world-network-rejected" and d.span is not None and d.span.line == 2
    assert not list((tmp_path / ".build").glob("*.net.xml"))


def test_an_unexpected_error_in_one_run_is_that_runs_error_row(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from dispatcher.sim.sumo import batch

    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("a bug")

    monkeypatch.setattr(batch, "run", broken)
    row = batch.run_task(batch.Task(str(WORLDS / "stop"), "sumo", 1, str(NETS)))
    assert row["error"].startswith("internal error RuntimeError: a bug")
    assert (row["world"], row["mode"], row["seed"]) == (str(WORLDS / "stop"), "sumo", 1)


def test_a_left_turn_on_a_green_without_priority_in_front_of_oncoming_traffic_is_caught() -> None:
    # SUMO's getJunctionFoes lists no foes at signals; the detector finds the links with
    # priority over the ego's green `g` from the junction's logic and the paths' crossing.
    w = load_world(WORLDS / "left_turn")
    for seed in (1, 2):
        blind = run(w, "no_executive", seed, samples=False)
        assert [(v.kind, v.where) for v in blind.violations] == [
            ("failure_to_yield", "traffic_light:C")]
        assert run(w, "sumo", seed, samples=False).violations == []


def test_the_stop_lines_of_one_joined_signal_program_are_each_an_element_of_it(
        tmp_path: Path) -> None:
    # netgenerate --tls.join: one signal program for the junctions of a small grid; the
    # route crosses several of its stop lines, each an element of its own (a junction the
    # route passes twice is another element), all with the program as their junction.
    (tmp_path / "world.yaml").write_text(
        "network:\n  generate: {grid: true, grid.number: 3, grid.length: 60,"
        " default-junction-type: traffic_light, tls.join: true, tls.join-dist: 100}\n"
        "ego: {pick: {candidates: 50, min_length: 100}}\n")
    lights = [e for e in elements_of(load_world(tmp_path)) if e.kind == "traffic_light"]
    assert len(lights) >= 3 and len({e.node for e in lights}) >= 3
    assert len({e.junction for e in lights}) == 1 and lights[0].junction == lights[0].tls
    assert len({e.id for e in lights}) == len(lights)
