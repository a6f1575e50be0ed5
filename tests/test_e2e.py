"""The whole system over real DDS: the dispatcher and the simulated car as separate processes.

Each paper scenario runs once (module fixtures) at RATE times real time on /clock, and several
tests look at the outcome. Waits poll; nothing assumes a fast machine.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import BIN, ROOT, Proc, simcar_argv, start_dispatcher, wait_for

from dispatcher.deploy.loader import load_bundle
from dispatcher.log.mcaplog import Decoder, read_log
from dispatcher.sim.scenario import Scenario, Simulation, load_scenario, subset

pytestmark = pytest.mark.ros

RATE = 4.0  # virtual seconds per real second
NETS = ROOT / "generated_nets"
SCENARIOS = ROOT / "scenarios"
PAPER = ("stop_intersection", "roundabout", "crosswalk_pedestrians")
# Played over ROS too: readings about another crosswalk or junction (the real
# PedestrianReading / MergeReading types over DDS) are ignored as on virtual time.
OVER_ROS = (*PAPER, "other_element_readings")
M = "rulelang_msgs/msg/"


@dataclass
class Run:
    scenario: Scenario
    workdir: Path
    log: Path
    report: dict[str, Any]
    dispatcher: Proc
    simcar_rc: int | None
    dispatcher_rc: int

    @property
    def commands(self) -> list[tuple[str, dict[str, Any]]]:
        """What the car received, in arrival order (DDS orders per topic, not across)."""
        return [(r["topic"], r["data"]) for r in self.report["received"]]

    @property
    def issued(self) -> list[tuple[str, dict[str, Any]]]:
        """What the dispatcher published, in the order it did (its log)."""
        return logged_commands(self.log)


def logged_commands(log_dir: Path) -> list[tuple[str, dict[str, Any]]]:
    """The commands of the run, up to the dispatcher's shutdown: what it sends as it stops
    (the nets' `finally` actions, the safe command) comes after the scenario."""
    log = read_log(log_dir)
    dec = Decoder(log.schemas)
    topics = load_bundle(NETS).command_topics()
    out = []
    for r in log.records:
        if r.topic == "/rulelang/lifecycle" and "deactivate" in dec.decode(r.type, r.data)["data"]:
            break
        if r.topic == "/rulelang/kill" and dec.decode(r.type, r.data)["owner"] == "lifecycle":
            break
        if r.topic in topics:
            out.append((r.topic, dec.decode(r.type, r.data)))
    return out


def per_topic(commands: list[tuple[str, dict[str, Any]]]) -> dict[str, list[dict[str, Any]]]:
    out: dict[str, list[dict[str, Any]]] = {}
    for topic, data in commands:
        out.setdefault(topic, []).append(data)
    return out


def run_scenario(workdir: Path, name: str, during: Any = None) -> Run:
    scenario = load_scenario(SCENARIOS / f"{name}.yaml")
    workdir.mkdir(parents=True, exist_ok=True)
    log = workdir / "log"
    extra: dict[str, Any] = {}
    if scenario.params:
        params = workdir / "params.yaml"
        params.write_text(yaml.safe_dump(scenario.params))
        extra["params"] = params
    disp = start_dispatcher(workdir, NETS, log, use_sim_time=True, **extra)
    report_path = workdir / "simcar.json"
    car = Proc("simcar", simcar_argv(SCENARIOS / f"{name}.yaml", "--rate", str(RATE),
                                     "--report", str(report_path)), workdir)
    try:
        if during is not None:
            during(disp, car)
        simcar_rc = car.wait(scenario.end / RATE + 90)
    finally:
        car.stop()
        disp_rc = disp.stop()
    assert report_path.exists(), f"the simulated car wrote no report:\n{car.err}"
    return Run(scenario, workdir, log, json.loads(report_path.read_text()), disp, simcar_rc,
               disp_rc)


def simulated_commands(scenario: Scenario) -> list[tuple[str, dict[str, Any]]]:
    """The same scenario on virtual time, no ROS: what the engine commands."""
    sim = Simulation(load_bundle(NETS), scenario)
    result = sim.run()
    assert result.passed, result.failures
    return [(e.topic, e.fields) for e in sim.effects]


def in_order(expected: list[tuple[str, dict[str, Any] | None]],
             got: list[tuple[str, dict[str, Any]]]) -> list[str]:
    """The expected commands as an ordered subsequence of what arrived; what is missing."""
    i = 0
    for topic, data in got:
        if i < len(expected) and topic == expected[i][0] and (
                expected[i][1] is None or subset(expected[i][1], data)):
            i += 1
    return [f"{t} {d}" for t, d in expected[i:]]


# --------------------------------------------------------------------------- runs


@pytest.fixture(scope="module")
def stop_run(tmp_path_factory: pytest.TempPathFactory, probe: Any, inbox: Any) -> Run:
    """The stop intersection, with a malformed message and bad requests sent mid-run."""
    dropped = inbox("/rulelang/dropped", M + "Dropped")
    since = dropped.mark()
    seen_subs: list[dict[str, str]] = []

    def during(disp: Proc, car: Proc) -> None:
        assert wait_for(lambda: "playing" in car.out or not car.alive(), 60), car.err
        # Garbage bytes on a topic the selector listens to, and requests it must refuse.
        probe.publisher("/map_manager/next_element", M + "RegulatoryElement")
        run = probe.publisher("/rulelang/run", M + "RunRequest")
        assert probe.wait_matched("/map_manager/next_element", 60)
        assert probe.wait_matched("/rulelang/run", 60)
        probe.publish_raw("/map_manager/next_element", M + "RegulatoryElement",
                          b"\x00\x01\x00\x00\xff\xff\xff\x7fgarbage")
        run({"net": "no_such_net", "owner": "test"})
        run({"net": "crosswalk", "owner": "test", "args_json": "{not json"})
        # Sample what the dispatcher subscribes to while the scenario plays.
        while car.alive():
            seen_subs.append(probe.node_subscriptions(disp.node_name))
            probe.spin_once(0.1)

    run = run_scenario(tmp_path_factory.mktemp("stop"), "stop_intersection", during)
    run.report["dropped"] = list(dropped.items[since:])
    run.report["subscriptions"] = seen_subs
    return run


@pytest.fixture(scope="module")
def paper_runs(stop_run: Run, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Run]:
    runs = {"stop_intersection": stop_run}
    for name in OVER_ROS[1:]:
        runs[name] = run_scenario(tmp_path_factory.mktemp(name), name)
    return runs


# --------------------------------------------------------------------------- the paper's scenarios


@pytest.mark.parametrize("name", OVER_ROS)
def test_a_scenario_over_ros_produces_the_expected_commands_in_order(paper_runs, name):
    run = paper_runs[name]
    assert run.simcar_rc == 0 and run.report["finished"], run.report["errors"]
    expected = [(e.topic, e.data) for e in sorted(run.scenario.expect, key=lambda e: e.at)]
    assert expected, "the scenario states expected commands"
    assert in_order(expected, run.issued) == []
    # ...and the car received exactly what was issued, each topic in issue order.
    assert per_topic(run.commands) == per_topic(run.issued)


@pytest.mark.parametrize("name", OVER_ROS)
def test_over_ros_the_commands_are_exactly_those_of_the_virtual_time_simulation(paper_runs,
                                                                                 name):
    run = paper_runs[name]
    sim = simulated_commands(run.scenario)
    got = run.issued
    assert [t for t, _ in got] == [t for t, _ in sim]
    assert all(subset(want, data) for (_, want), (_, data) in zip(sim, got, strict=True))


@pytest.mark.parametrize("name", OVER_ROS)
def test_no_forbidden_command_arrives_inside_the_scenarios_quiet_windows(paper_runs, name):
    run = paper_runs[name]
    assert run.scenario.expect_none, "the scenario states quiet windows"
    for window in run.scenario.expect_none:
        # A command allowed just before the window may arrive inside it (transport and
        # scheduling lag, at RATE x real time); one caused after the window cannot arrive
        # before its end. So only the start has slack, and never more than half the window:
        # every window, however short, is checked over at least half of it.
        span = window.end - window.start
        slack = min(1.0, span / 2)  # virtual seconds
        bad = [r for r in run.report["received"] if r["topic"] == window.topic
               and window.start + slack <= r["t"] <= window.end
               and (window.data is None or subset(window.data, r["data"]))]
        assert bad == [], f"{window.line}: {bad}"


def test_the_dispatcher_hears_every_topic_of_its_bundle_from_the_start(stop_run):
    """Subscribed when the bundle loads, not when a behaviour starts (no report right after a
    start is lost to discovery), and kept when the behaviours end."""
    samples = stop_run.report["subscriptions"]
    assert samples, "the graph was sampled"
    # /local_nav/velocity is bound only by the stop behaviour: heard before it ran...
    assert samples[0].get("/local_nav/velocity") == "std_msgs/msg/Float64"
    # ...and still after every behaviour ended (the last samples: the selector waiting).
    assert samples[-1]["/local_nav/velocity"] == "std_msgs/msg/Float64"
    assert samples[-1]["/map_manager/next_element"] == M + "RegulatoryElement"
    assert samples[-1]["/event_monitor/pedestrian"] == M + "PedestrianReading"


# --------------------------------------------------------------------------- bad input


def test_a_malformed_message_is_logged_and_dropped_and_the_run_goes_on(stop_run):
    reasons = [d["reason"] for d in stop_run.report["dropped"]]
    assert any("malformed rulelang_msgs/msg/RegulatoryElement" in r for r in reasons), reasons
    assert "dropped (/map_manager/next_element): malformed" in stop_run.dispatcher.err
    assert "Traceback" not in stop_run.dispatcher.err
    assert stop_run.dispatcher_rc == 0


def test_an_unknown_net_and_a_bad_request_are_logged_and_dropped(stop_run):
    reasons = [d["reason"] for d in stop_run.report["dropped"]]
    assert any("unknown net 'no_such_net'" in r for r in reasons), reasons
    assert any("args_json is not JSON" in r for r in reasons), reasons
    assert "unknown net 'no_such_net'" in stop_run.dispatcher.err


# --------------------------------------------------------------------------- the log


def test_the_log_opens_with_the_mcap_reader_and_lists_status_and_input_topics(stop_run):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = sorted(stop_run.log.glob("*.mcap"))
    assert len(files) == 1 and (stop_run.log / "metadata.yaml").is_file()
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        statuses = [m for _, ch, _, m in reader.iter_decoded_messages(topics=["/rulelang/status"])]
    assert topics["/rulelang/status"] == M + "NetStatus"
    for topic in ("/user_gui/go_to_point", "/map_manager/next_element", "/event_monitor/merge",
                  "/local_nav/velocity"):
        assert topic in topics
    assert topics["/local_nav/follow_path"] == "std_msgs/msg/Float64"  # commands too
    assert {(s.event, s.net) for s in statuses} >= {("started", "stop"), ("ended", "stop")}
    assert all(s.bundle_version for s in statuses)


def test_rulelang_replay_of_the_log_reproduces_the_same_command_sequence(paper_runs):
    for name, run in paper_runs.items():
        out = subprocess.run([str(BIN / "rulelang"), "replay", str(run.log), "--format", "json"], check=False,
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, f"{name}: {out.stdout[-2000:]}{out.stderr}"
        result = json.loads(out.stdout)
        # What the car got, then what the dispatcher sent as it shut down (the safe command).
        log = read_log(run.log)
        shutdown = sum(r.topic in load_bundle(NETS).command_topics()
                       for r in log.records) - len(run.issued)
        assert shutdown == 1, name
        assert result["same"] and result["commands"] == len(run.commands) + shutdown, name
        commands = [r for r in result["timeline"] if r["kind"] == "command"]
        assert [c["text"].split()[0] for c in commands][:len(run.issued)] == \
            [t for t, _ in run.issued]
        assert commands[-1]["text"].split()[0] == "/local_nav/emergency_stop"


def test_replay_of_the_log_cut_anywhere_still_finds_the_same_decisions(stop_run, tmp_path):
    """A crash can cut the log at any byte, even inside the outputs of one step."""
    from dispatcher.log.replay import replay

    data = next(stop_run.log.glob("*.mcap")).read_bytes()
    full = replay(stop_run.log)
    assert full.same and not full.truncated
    for k, cut in enumerate(range(len(data) // 3, len(data), max(1, len(data) // 40))):
        part = tmp_path / f"cut{k}" / "cut.mcap"
        part.parent.mkdir()
        part.write_bytes(data[:cut])
        result = replay(part)
        assert result.truncated and result.same, (cut, result.mismatches)
        assert result.recorded_commands == full.recorded_commands[: len(result.recorded_commands)]


def test_replay_notices_a_log_whose_decisions_differ_from_the_engines(stop_run, tmp_path):
    """Honesty check of the determinism check: change one logged command and it fails."""
    from dispatcher.log.mcaplog import LogWriter, encoder
    from dispatcher.log.replay import replay

    log = read_log(stop_run.log)
    dec = Decoder(log.schemas)
    to_float = encoder("std_msgs/msg/Float64")
    changed = False
    with LogWriter(tmp_path / "forged") as out:
        for r in log.records:
            payload = r.data
            if r.topic == "/local_nav/follow_path" and not changed \
                    and dec.decode(r.type, r.data)["data"] == 3.0:
                payload, changed = to_float({"data": 9.0}), True  # "proceeded at full speed"
            out.write(r.topic, r.type, payload, r.log_time_ns)
    assert changed
    result = replay(tmp_path / "forged")
    assert not result.same
    assert any("/local_nav/follow_path" in m for m in result.mismatches)
    cli = subprocess.run([str(BIN / "rulelang"), "replay", str(tmp_path / "forged"), "-q"],
                         check=False, capture_output=True, text=True, timeout=120)
    assert cli.returncode == 1 and "differ" in cli.stdout


# --------------------------------------------------------------------------- crashes


def test_a_module_killed_mid_scenario_leaves_the_dispatcher_running_and_the_deadline_fires(
        tmp_path, probe, inbox):
    """The event monitors run as their own process and are SIGKILLed before they report; the
    crosswalk never hears from them, the selector's END deadline (5 s here) kills it, tells the
    user and resumes. Then the dispatcher itself is SIGKILLed: its log reads up to the kill."""
    scenario = SCENARIOS / "selector_timeout.yaml"
    sc = load_scenario(scenario)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(sc.params))
    log = tmp_path / "log"
    status = inbox("/rulelang/status", M + "NetStatus")
    since = status.mark()
    disp = start_dispatcher(tmp_path, NETS, log, use_sim_time=True,
                            params=tmp_path / "params.yaml")
    main_car = Proc("car", simcar_argv(scenario, "--rate", str(RATE), "--report",
                                       str(tmp_path / "car.json"), "--modules",
                                       "map_manager,local_nav,localization,user_gui"), tmp_path)
    monitors = Proc("monitors", simcar_argv(scenario, "--clock", "follow", "--modules",
                                            "event_monitor", "--name", "simcar_monitors"),
                    tmp_path)
    try:
        started = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk", 90,
                              since)
        assert started is not None, disp.err
        assert monitors.alive()
        monitors.kill9()
        killed = status.wait(lambda m: m["event"] == "killed" and m["net"] == "crosswalk", 90,
                             since)
        assert killed is not None and "killed by selector" in killed["detail"]
        assert main_car.wait(sc.end / RATE + 60) == 0, main_car.err
        report = json.loads((tmp_path / "car.json").read_text())
        received = {r["topic"] for r in report["received"]}
        assert {"/local_nav/stop_at", "/user_gui/error"} <= received
        assert in_order([("/local_nav/stop_at", {"element_id": 9}),  # no confirmation: stop
                         ("/user_gui/error", None), ("/local_nav/follow_path", {"data": 9.0})],
                        logged_commands(log)) == []
        assert disp.alive()
        # Still serving: a new crosswalk ahead starts the behaviour again.
        ahead = probe.publisher("/map_manager/next_element", M + "RegulatoryElement")
        assert probe.wait_matched("/map_manager/next_element", 60)
        ahead({"kind": "crosswalk", "id": 10, "distance": 10.0})
        again = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk"
                            and m["instance"] != started["instance"], 30, since)
        assert again is not None
    finally:
        main_car.stop()
        monitors.stop()
        disp.kill9()  # a crash: no clean close of the log
    log_contents = read_log(log)
    assert log_contents.truncated
    dec = Decoder(log_contents.schemas)
    events = [dec.decode(r.type, r.data) for r in log_contents.on("/rulelang/status")]
    assert ("killed", "crosswalk") in {(e["event"], e["net"]) for e in events}
    assert events[-1]["net"] == "crosswalk" and events[-1]["event"] == "started"
    # The cut log still replays to the same decisions.
    out = subprocess.run([str(BIN / "rulelang"), "replay", str(log), "-q"], check=False,
                         capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "same decisions" in out.stdout



def test_the_timeline_of_the_real_log_with_its_dropped_input_draws_from_another_folder(
        stop_run, tmp_path):
    # The log holds the garbage bytes the node received (and dropped); timeline and monitor
    # read the same log as replay does, and find the nets through its config record.
    out = tmp_path / "stop.svg"
    done = subprocess.run([str(BIN / "rulelang"), "timeline", str(stop_run.log), "-o", str(out)],
                          check=False, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "warning" not in done.stderr, done.stderr
    assert "wait_safe_merge" in out.read_text()  # a state only the stop net's states give
