"""Names by ROS 2 conventions: two dispatchers in two namespaces on one domain never hear each
other (car topics are relative in rules/car.rl, the control plane is `rulelang/...` in the
node's namespace), and remapping a relative car topic still works."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from conftest import ROOT, Proc, dispatcher_argv, simcar_argv, wait_for

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
ELEMENT = {"kind": "crosswalk", "id": 4, "distance": 20.0,
           "position": {"x": 50.0, "y": 1.0, "z": 0.0}}


def car(workdir: Path, ns: str, *remaps: str) -> Proc:
    (workdir / "params.yaml").write_text("crosswalk: {confirm_timeout: 600.0}\n")
    # Unsigned requests from the probe (insecure_dev_mode): this is about names, not trust.
    argv = [*dispatcher_argv(NETS, workdir / f"log{ns.replace('/', '_')}", start="[]",
                             params=workdir / "params.yaml", insecure_dev_mode=True),
            "-r", f"__ns:={ns}"]
    for r in remaps:
        argv += ["-r", r]
    proc = Proc(ns.strip("/"), argv, workdir)
    if not wait_for(lambda: "running bundle" in proc.out or not proc.alive(), 60):
        proc.stop()
        raise AssertionError(proc.err)
    return proc


@pytest.fixture(scope="module")
def two_cars(tmp_path_factory: pytest.TempPathFactory) -> Any:
    w1, w2 = tmp_path_factory.mktemp("car1"), tmp_path_factory.mktemp("car2")
    car1 = car(w1, "/car1")
    car2 = car(w2, "/car2", "event_monitor/pedestrian:=/shared/pedestrian")
    yield car1, car2
    car1.stop()
    car2.stop()


def run_crosswalk(probe: Any, inbox: Any, ns: str) -> dict[str, Any]:
    status = inbox(f"{ns}/rulelang/status", M + "NetStatus")
    s0 = status.mark()
    run = probe.publisher(f"{ns}/rulelang/run", M + "RunRequest")
    assert probe.wait_matched(f"{ns}/rulelang/run", 60)
    run({"net": "crosswalk", "owner": "names", "args_json": json.dumps({"element": ELEMENT})})
    started = status.wait(lambda m: m["event"] == "started", 30, s0)
    assert started is not None
    return started


@pytest.mark.ros
def test_two_dispatchers_in_two_namespaces_never_hear_each_other(two_cars, probe, inbox):
    car1_status = inbox("/car1/rulelang/status", M + "NetStatus")
    car2_status = inbox("/car2/rulelang/status", M + "NetStatus")
    requests1 = inbox("/car1/event_monitor/request", M + "MonitorRequest")
    requests2 = inbox("/car2/event_monitor/request", M + "MonitorRequest")
    root_requests = inbox("/event_monitor/request", M + "MonitorRequest")
    r0 = root_requests.mark()
    run_crosswalk(probe, inbox, "/car1")
    # The run request went to car1 alone; its command went to car1's monitor alone.
    assert requests1.wait(lambda m: m["monitor"] == "pedestrians" and m["enable"], 30)
    assert not car2_status.items and not requests2.items
    c2 = car2_status.mark()
    run_crosswalk(probe, inbox, "/car2")
    assert requests2.wait(lambda m: m["monitor"] == "pedestrians", 30)
    # A pedestrian report for car1 moves car1's net, not car2's.
    c1 = car1_status.mark()
    c2 = car2_status.mark()
    ped1 = probe.publisher("/car1/event_monitor/pedestrian", M + "PedestrianReading")
    assert probe.wait_matched("/car1/event_monitor/pedestrian", 30)
    ped1({"element_id": ELEMENT["id"], "present": False})
    assert car1_status.wait(lambda m: m["marking"] == ["follow_path"], 30, c1)
    probe.spin_until(lambda: False, 1.0)
    assert not [m for m in car2_status.items[c2:] if m["event"] == "evolved"]
    assert root_requests.items[r0:] == []  # nothing of either car leaked to the root


@pytest.mark.ros
def test_a_remapped_relative_car_topic_is_heard_where_it_was_remapped(two_cars, probe, inbox):
    car2 = two_cars[1]
    subs = probe.node_subscriptions("rulelang_dispatcher", "/car2")
    assert probe.spin_until(lambda: "/shared/pedestrian" in probe.node_subscriptions(
        "rulelang_dispatcher", "/car2"), 30), subs
    assert "/car2/event_monitor/pedestrian" not in probe.node_subscriptions(
        "rulelang_dispatcher", "/car2")
    # A fresh crosswalk on car2, waiting for its pedestrian monitor.
    kill = probe.publisher("/car2/rulelang/kill", M + "KillRequest")
    assert probe.wait_matched("/car2/rulelang/kill", 30)
    status = inbox("/car2/rulelang/status", M + "NetStatus")
    k0 = status.mark()
    kill({"net": "crosswalk", "owner": "names"})
    assert status.wait(lambda m: m["event"] == "killed" and m["net"] == "crosswalk", 30, k0)
    run_crosswalk(probe, inbox, "/car2")
    status = inbox("/car2/rulelang/status", M + "NetStatus")
    s0 = status.mark()
    shared = probe.publisher("/shared/pedestrian", M + "PedestrianReading")
    assert probe.wait_matched("/shared/pedestrian", 30)
    shared({"element_id": ELEMENT["id"], "present": False})
    assert status.wait(lambda m: m["marking"] == ["follow_path"], 30, s0), car2.err


# --------------------------------------------------------------------------- with the simulated car

PAIR_SCENARIO = ROOT / "scenarios" / "crosswalk_pedestrians.yaml"
PAIR_RATE = 4.0


def simulated(scenario_path: Path) -> dict[str, list[dict[str, Any]]]:
    """What the engine commands on virtual time for the scenario, per topic (no ROS)."""
    from dispatcher.deploy.loader import load_bundle
    from dispatcher.sim.scenario import Simulation, load_scenario

    sim = Simulation(load_bundle(NETS), load_scenario(scenario_path))
    assert sim.run().passed
    out: dict[str, list[dict[str, Any]]] = {}
    for e in sim.effects:
        out.setdefault(e.topic, []).append(e.fields)
    return out


def pair(workdir: Path, ns: str) -> tuple[Proc, Proc]:
    """A dispatcher and a simulated car in namespace `ns`, the car's /clock remapped into it
    (two clock masters on one /clock would drive each other's time)."""
    ros = ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
    disp = Proc(f"dispatcher_{ns.strip('/')}", [*dispatcher_argv(NETS, workdir / "log", use_sim_time=True,
                                                     insecure_dev_mode=True), *ros], workdir)
    if not wait_for(lambda: "running bundle" in disp.out or not disp.alive(), 60):
        disp.stop()
        raise AssertionError(disp.err)
    car = Proc(f"simcar_{ns.strip('/')}", simcar_argv(PAIR_SCENARIO, "--rate", str(PAIR_RATE), "--report",
                                          str(workdir / "report.json"), "--ros-args", *ros),
               workdir)
    return disp, car


@pytest.mark.ros
def test_two_dispatcher_and_simulated_car_pairs_in_two_namespaces_drive_apart(
        tmp_path: Path, probe: Any, inbox: Any) -> None:
    """Each pair plays the crosswalk scenario in its own namespace at once: each car gets
    exactly the commands of the virtual-time run (one dispatcher's worth: no cross-talk), and
    nothing reaches the root namespace's car topics."""
    leaked = inbox("/local_nav/follow_path", "std_msgs/msg/Float64")
    l0 = leaked.mark()
    procs: list[Proc] = []
    try:
        for ns in ("/pair1", "/pair2"):
            (tmp_path / ns.strip("/")).mkdir()
            procs += pair(tmp_path / ns.strip("/"), ns)
        cars = procs[1::2]
        for car_proc in cars:
            car_proc.wait(26 / PAIR_RATE + 90)
        rcs = [c.stop() for c in cars]
    finally:
        for p in procs:
            p.stop()
    want = simulated(PAIR_SCENARIO)
    assert want, "the scenario commands something"
    for ns, rc in zip(("pair1", "pair2"), rcs, strict=True):
        report = json.loads((tmp_path / ns / "report.json").read_text())
        assert rc == 0 and report["finished"], (ns, report["errors"])
        got: dict[str, list[dict[str, Any]]] = {}
        for r in report["received"]:
            got.setdefault(r["topic"], []).append(r["data"])
        assert sorted(got) == sorted(want), ns
        for topic, sent in want.items():
            assert len(got[topic]) == len(sent), (ns, topic, got[topic])
    probe.spin_until(lambda: False, 0.5)
    assert leaked.items[l0:] == []
