"""Faults with real processes over DDS on loopback: a car module killed and restarted in the
middle of a behaviour, the dispatcher SIGKILLed and restarted, a behaviour that never reaches
END, and a hostile bundle offered for reload while the car drives.

The dispatcher and the module processes are the real programs (`rulelang-dispatcher`,
`rulelang-simcar`), started with the ROS developer's fixtures (tests/conftest.py); this test
process plays the user and the map manager through its probe node, on wall-clock time.
Every wait polls for an observed effect; a message whose first copy may be lost to discovery
is repeated until its effect shows (only messages whose repetition changes nothing).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import ROOT, Inbox, Proc, security, sign, simcar_argv, start_dispatcher, wait_for

from dispatcher.log.mcaplog import Decoder, read_log

pytestmark = pytest.mark.ros

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
GOAL = {"header": {"frame_id": "map"}, "pose": {"position": {"x": 300.0, "y": 0.0, "z": 0.0}}}
CROSSWALK = {"kind": "crosswalk", "id": 8, "distance": 20.0,
             "position": {"x": 50.0, "y": 0.0, "z": 0.0}}
TOPICS = {"/rulelang/status": M + "NetStatus", "/rulelang/snapshot": M + "Snapshot",
          "/rulelang/reload_result": M + "ReloadResult",
          "/local_nav/follow_path": "std_msgs/msg/Float64",
          "/local_nav/max_speed": "std_msgs/msg/Float64",
          "/local_nav/stop_at": M + "StopAt", "/user_gui/error": "std_msgs/msg/String",
          "/local_nav/emergency_stop": "std_msgs/msg/Empty",
          "/map_manager/plan_route": "geometry_msgs/msg/PoseStamped"}


@dataclass
class Car:
    """This test's view of the car: the probe publishing, inboxes collecting, marks set at
    the start of the test so that earlier tests' messages do not count."""

    probe: Any
    boxes: dict[str, Inbox]
    since: dict[str, int]
    t0: int = 0

    def mark(self) -> None:
        self.since = {t: b.mark() for t, b in self.boxes.items()}
        self.t0 = time.time_ns()

    def got(self, topic: str) -> list[dict[str, Any]]:
        # A dispatcher stopped by the previous test may still have been heard after the
        # mark: stamped messages from before it do not count.
        return [m for m in self.boxes[topic].items[self.since[topic]:] if self._fresh(m)]

    def _fresh(self, m: dict[str, Any]) -> bool:
        stamp = m.get("stamp")
        return not isinstance(stamp, dict) or \
            stamp["sec"] * 10**9 + stamp["nanosec"] >= self.t0

    def wait(self, topic: str, pred: Callable[[dict[str, Any]], bool] = lambda m: True,
             timeout: float = 60.0, after: int = 0) -> dict[str, Any] | None:
        """The first message on `topic` (from the `after`-th since the mark) matching."""
        return self.boxes[topic].wait(lambda m: self._fresh(m) and pred(m), timeout,
                                      self.since[topic] + after)

    def _is(self, event: str, net: str,
            pred: Callable[[dict[str, Any]], bool]) -> Callable[[dict[str, Any]], bool]:
        return lambda m: m["event"] == event and m["net"] == net and pred(m)

    def status(self, event: str, net: str, timeout: float = 60.0,
               pred: Callable[[dict[str, Any]], bool] = lambda m: True) -> dict[str, Any] | None:
        return self.wait("/rulelang/status", self._is(event, net, pred), timeout)

    def seen(self, event: str, net: str,
             pred: Callable[[dict[str, Any]], bool] = lambda m: True) -> bool:
        """Whether such a status arrived already (no spinning: for `send_until`)."""
        return any(map(self._is(event, net, pred), self.got("/rulelang/status")))

    def running(self, timeout: float = 60.0,
                pred: Callable[[list[str]], bool] = lambda nets: True) -> list[str] | None:
        """The nets of the first snapshot since the mark whose net list satisfies `pred`
        (snapshots are latched and periodic: a late subscriber still gets one)."""
        snap = self.wait("/rulelang/snapshot",
                         lambda m: pred(sorted(i["net"] for i in m["instances"])), timeout)
        return None if snap is None else sorted(i["net"] for i in snap["instances"])

    def send_until(self, topic: str, type_: str,
                   data: dict[str, Any] | Callable[[], dict[str, Any]], done: Callable[[], bool],
                   timeout: float = 60.0, every: float = 1.0) -> bool:
        """Publish `data` and repeat it every `every` s until `done()`: the first copy can be
        lost while DDS matches a new subscription (or a dead one lingers). A callable `data`
        is called for every copy (a signed request must be fresh each time)."""
        publish = self.probe.publisher(topic, type_)
        end = time.monotonic() + timeout
        if not self.probe.wait_matched(topic, timeout):
            return False
        while time.monotonic() < end:
            publish(data() if callable(data) else data)
            if self.probe.spin_until(done, every):
                return True
        return False

    def marking(self, net: str) -> list[str] | None:
        """The marking the last status of `net` reported (None: none since the mark)."""
        last = [m for m in self.got("/rulelang/status") if m["net"] == net]
        return list(last[-1]["marking"]) if last else None

    def drive_to_a_crosswalk(self, element: dict[str, Any] = CROSSWALK) -> None:
        """A destination, the start button, then a crosswalk ahead: the crosswalk runs."""
        assert self.send_until("/user_gui/go_to_point", "geometry_msgs/msg/PoseStamped", GOAL,
                               lambda: bool(self.got("/map_manager/plan_route")))
        assert self.send_until("/user_gui/start", "std_msgs/msg/Empty", {},
                               lambda: bool(self.got("/local_nav/follow_path")))
        assert self.status("started", "selector") is not None
        assert self.send_until("/map_manager/next_element", M + "RegulatoryElement", element,
                               lambda: self.marking("crosswalk") is not None)


@pytest.fixture
def car(probe: Any, inbox: Callable[[str, str], Inbox]) -> Car:
    boxes = {t: inbox(t, ty) for t, ty in TOPICS.items()}
    c = Car(probe, boxes, {})
    c.mark()
    return c


@pytest.fixture
def procs() -> Iterator[list[Proc]]:
    """Every process a test starts; whatever is still alive at the end is stopped."""
    started: list[Proc] = []
    yield started
    for p in reversed(started):
        try:
            p.stop()
        except (OSError, ValueError):
            pass


def monitors(workdir: Path, name: str, value: bool) -> list[str]:
    """An event-monitor module that reports `pedestrian: value` twice a second, for ten
    minutes of wall-clock time (it holds at 0 until the dispatcher listens)."""
    scenario = workdir / f"{name}.yaml"
    scenario.write_text(yaml.safe_dump({
        "name": name, "until": 600,
        "steps": [{"at": 0.0, "every": 0.5, "until": 600.0,
                   "topic": "/event_monitor/pedestrian",
                   "data": {"element_id": CROSSWALK["id"], "present": value}}]}))
    return simcar_argv(scenario, "--clock", "wall", "--modules", "event_monitor",
                       "--name", f"simcar_{name}", "--wait", "120")


def log_statuses(log: Path) -> tuple[list[dict[str, Any]], Any]:
    contents = read_log(log)
    dec = Decoder(contents.schemas)
    return [dec.decode(r.type, r.data) for r in contents.on("/rulelang/status")], contents


# --------------------------------------------------------------------------- a module dies


def test_a_module_killed_and_restarted_mid_behaviour_resumes_it_where_it_stood(
        tmp_path: Path, car: Car, procs: list[Proc]) -> None:
    """The event monitors report a pedestrian, the crosswalk stops the car; the monitors'
    process is SIGKILLed: the crosswalk keeps the car stopped (it never guesses); a new
    monitors process reports the crosswalk clear: the crosswalk slows down, ends at the
    crosswalk, and the default behaviour resumes."""
    log = tmp_path / "log"
    disp = start_dispatcher(tmp_path, NETS, log)
    procs.append(disp)
    first = Proc("monitors_a", monitors(tmp_path, "monitors_a", True), tmp_path)
    procs.append(first)
    car.drive_to_a_crosswalk()
    stop = car.wait("/local_nav/stop_at", lambda m: m["element_id"] == 8)
    assert stop is not None, disp.err
    assert car.status("evolved", "crosswalk", pred=lambda m: m["marking"] == ["stop"])
    assert wait_for(lambda: "playing" in first.out, 30), first.err

    first.kill9()
    killed_at = len(car.got("/rulelang/status"))
    # Without its monitors the crosswalk holds the stop: nothing moves the car on.
    car.probe.spin_until(lambda: False, 3.0)
    assert disp.alive()
    assert car.marking("crosswalk") == ["stop"]
    assert car.got("/rulelang/status")[killed_at:] == []
    assert car.got("/local_nav/max_speed") == []

    second = Proc("monitors_b", monitors(tmp_path, "monitors_b", False), tmp_path)
    procs.append(second)
    slow = car.wait("/local_nav/max_speed", lambda m: m["data"] == 3.0, timeout=90)
    assert slow is not None, second.err
    assert car.status("evolved", "crosswalk", pred=lambda m: m["marking"] == ["reduce_speed"])
    follow_before = len(car.got("/local_nav/follow_path"))
    assert car.send_until("/map_manager/element_passed", M + "RegulatoryElement",
                          {**CROSSWALK, "distance": 0.0}, lambda: car.seen("ended", "crosswalk"))
    assert car.wait("/local_nav/follow_path", lambda m: m["data"] == 9.0,
                    after=follow_before) is not None
    assert disp.alive()
    second.stop()
    assert disp.stop() == 0
    assert "Traceback" not in disp.err
    # The log tells the story in order: reports of both processes, the stop held between.
    statuses, contents = log_statuses(log)
    crosswalk = [(s["event"], tuple(s["marking"])) for s in statuses if s["net"] == "crosswalk"]
    assert ("evolved", ("stop",)) in crosswalk and ("evolved", ("reduce_speed",)) in crosswalk
    assert crosswalk.index(("evolved", ("stop",))) < crosswalk.index(
        ("evolved", ("reduce_speed",)))
    assert crosswalk[-1][0] == "ended"
    reports = [json.dumps(Decoder(contents.schemas).decode(r.type, r.data))
               for r in contents.on("/event_monitor/pedestrian")]
    assert any('"present": true' in r for r in reports)
    assert any('"present": false' in r for r in reports)


# --------------------------------------------------------------------------- the dispatcher dies


def test_a_dispatcher_sigkilled_mid_behaviour_and_restarted_comes_back_with_the_start_net(
        tmp_path: Path, car: Car, procs: list[Proc]) -> None:
    log1, log2 = tmp_path / "log1", tmp_path / "log2"
    first = start_dispatcher(tmp_path, NETS, log1, name="dispatcher1")
    procs.append(first)
    car.drive_to_a_crosswalk()
    assert car.status("started", "crosswalk") is not None
    # Quiet for a moment (the crosswalk waits for its monitors), then the crash.
    car.probe.spin_until(lambda: False, 1.0)
    before = [(m["event"], m["net"], m["instance"]) for m in car.got("/rulelang/status")]
    first.kill9()
    killed = time.time_ns()

    # The log up to the kill is readable and ends with every status the probe saw (the
    # probe may have missed the first ones, sent before it had discovered the dispatcher).
    statuses, contents = log_statuses(log1)
    assert contents.truncated, "a SIGKILLed writer cannot have closed its log"
    logged = [(s["event"], s["net"], s["instance"]) for s in statuses]
    assert len(before) >= 3 and logged[len(logged) - len(before):] == before
    assert ("started", "crosswalk") in {(e, n) for e, n, _ in logged}

    car.mark()
    # resume:=false: the start-fresh path (the default resume is tests/test_failsafe.py's).
    second = start_dispatcher(tmp_path, NETS, log2, name="dispatcher2", resume=False)
    procs.append(second)
    # Back with the start net only: the selector and the crosswalk died with the old process.
    assert car.running(pred=lambda nets: nets == ["start"]) == ["start"], second.err
    # The restart is recorded: a new log that opens with the configuration and the start
    # net's run, all after the last record of the old one.
    statuses2, contents2 = log_statuses(log2)
    assert [(s["event"], s["net"]) for s in statuses2][:1] == [("started", "start")]
    config = [r for r in contents2.records if r.topic == "/rulelang/config"]
    runs = [Decoder(contents2.schemas).decode(r.type, r.data)
            for r in contents2.on("/rulelang/run")]
    assert config and runs[0]["net"] == "start" and runs[0]["owner"] == "dispatcher"
    (first_config,) = [json.loads(Decoder(contents2.schemas).decode(r.type, r.data)["data"])
                       for r in config]
    assert first_config["restarted_after_crash"] == str(log1.resolve())
    assert min(r.log_time_ns for r in contents2.records) > max(
        r.log_time_ns for r in contents.records)
    assert min(r.log_time_ns for r in contents2.records) >= killed - 10**9
    # And it drives again.
    car.mark()
    car.drive_to_a_crosswalk()
    assert car.status("started", "crosswalk") is not None
    assert second.stop() == 0 and "Traceback" not in second.err


# --------------------------------------------------------------------------- a behaviour hangs


def hostile_bundle(directory: Path) -> Path:
    """A copy of the nets whose crosswalk file is a billion-laughs document (manifest hash
    updated, as someone who can write the folder would)."""
    import hashlib
    import shutil

    shutil.copytree(NETS, directory)
    laughs = (b'<?xml version="1.0"?>\n<!DOCTYPE pnml [<!ENTITY a "ha">'
              b'<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">'
              b'<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">]>\n<pnml>&c;</pnml>\n')
    (directory / "crosswalk.pnml").write_bytes(laughs)
    manifest = json.loads((directory / "manifest.json").read_text())
    for entry in manifest["nets"]:
        if entry["name"] == "crosswalk":
            entry["sha256"] = hashlib.sha256(laughs).hexdigest()
    (directory / "manifest.json").write_text(json.dumps(manifest))
    return directory


def test_a_behaviour_that_never_ends_is_killed_on_its_deadline_and_driving_goes_on(
        tmp_path: Path, car: Car, procs: list[Proc]) -> None:
    """A pedestrian stays on the crosswalk forever, so the crosswalk never reaches END. The
    selector's deadline (5 s here) kills it, the user gets the error, the car follows the
    path again. Meanwhile a hostile bundle is offered for reload: refused, nothing changes."""
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"crosswalk": {"end_timeout": 5.0}}))
    disp = start_dispatcher(tmp_path, NETS, tmp_path / "log", params=params)
    procs.append(disp)
    car.drive_to_a_crosswalk()
    started = car.status("started", "crosswalk")
    assert started is not None
    assert car.send_until("/event_monitor/pedestrian", M + "PedestrianReading",
                          {"element_id": CROSSWALK["id"], "present": True},
                          lambda: car.marking("crosswalk") == ["stop"])
    assert car.wait("/local_nav/stop_at", lambda m: m["element_id"] == 8) is not None
    follow_before = len(car.got("/local_nav/follow_path"))

    reload_id = "faults-hostile"
    # Signed by the trusted key (an insider's mistake, or a stolen key): the loader's own
    # checks still refuse the file.
    from dispatcher.deploy.bundle import deploy
    from dispatcher.deploy.signing import load_private

    hostile = security().bundles / "hostile"
    deploy(hostile_bundle(tmp_path / "hostile"), hostile, check=False,
           key=load_private(security().bundle_key_file))
    assert car.send_until("/rulelang/reload", M + "ReloadRequest",
                          lambda: sign("/rulelang/reload", {"path": str(hostile),
                                                            "request_id": reload_id}),
                          lambda: any(r["request_id"] == reload_id
                                      for r in car.got("/rulelang/reload_result")))
    (answer,) = [r for r in car.got("/rulelang/reload_result") if r["request_id"] == reload_id]
    assert not answer["accepted"]
    assert any("crosswalk.pnml" in e and "pnml-dtd" in e for e in answer["errors"]), answer
    assert answer["bundle_version"] == answer["previous_version"]

    killed = car.status("killed", "crosswalk", timeout=60)
    assert killed is not None and "selector" in killed["detail"], killed
    error = car.wait("/user_gui/error")
    assert error is not None and error["data"], "the user is told"
    resumed = car.wait("/local_nav/follow_path", lambda m: m["data"] == 9.0, after=follow_before)
    assert resumed is not None
    # The selector took the kill at the deadline (its firing is reported just after it).
    assert car.wait("/rulelang/status", lambda m: m["net"] == "selector"
                    and m["event"] == "evolved" and m["marking"] == ["select"]
                    and m["transition"].endswith("crosswalk_timeout")) is not None
    # The pedestrian leaves after all: too late, the crosswalk is gone, nothing restarts it.
    statuses_before = len(car.got("/rulelang/status"))
    car.probe.publisher("/event_monitor/pedestrian", M + "PedestrianReading")(
        {"element_id": CROSSWALK["id"], "present": False})
    car.probe.spin_until(lambda: False, 1.0)
    assert not [m for m in car.got("/rulelang/status")[statuses_before:]
                if m["net"] == "crosswalk"]
    # Still serving, with the nets it had: a new crosswalk ahead starts the behaviour again.
    assert car.send_until("/map_manager/next_element", M + "RegulatoryElement",
                          {**CROSSWALK, "id": 9},
                          lambda: car.seen("started", "crosswalk",
                                           lambda m: m["instance"] != started["instance"]))
    assert disp.stop() == 0 and "Traceback" not in disp.err


# --------------------------------------------------------------------------- the selector is killed


def test_an_authorised_kill_of_the_selector_stops_the_car_and_tells_the_user(
        tmp_path: Path, car: Car, procs: list[Proc]) -> None:
    """An operator's signed kill request for the selector while the crosswalk runs: the
    crosswalk's `finally` runs, the start task hears the selector's END and goes to its safe
    state (an emergency stop, an error saying why) instead of leaving the car with the last
    command of a behaviour nobody runs; the start button drives again with a new selector."""
    disp = start_dispatcher(tmp_path, NETS, tmp_path / "log")
    procs.append(disp)
    car.drive_to_a_crosswalk()
    first = car.status("started", "selector")
    assert first is not None
    kill = car.probe.publisher("/rulelang/kill", M + "KillRequest")
    assert car.probe.wait_matched("/rulelang/kill", 30)
    kill(sign("/rulelang/kill", {"net": "selector"}, "admin"))
    assert car.status("killed", "selector", timeout=30) is not None, disp.err
    assert car.status("killed", "crosswalk", timeout=30) is not None
    assert car.status("evolved", "start", pred=lambda m: m["marking"] == ["selector_lost"],
                      timeout=30) is not None, disp.err
    assert car.wait("/local_nav/emergency_stop", timeout=30) is not None
    error = car.wait("/user_gui/error", lambda m: "selector" in m["data"], timeout=30)
    assert error is not None
    assert car.running(pred=lambda nets: nets == ["start"], timeout=30) == ["start"]
    follow_before = len(car.got("/local_nav/follow_path"))
    assert car.send_until("/user_gui/start", "std_msgs/msg/Empty", {},
                          lambda: len(car.got("/local_nav/follow_path")) > follow_before)
    again = car.status("started", "selector", pred=lambda m: m["instance"] != first["instance"])
    assert again is not None
    assert disp.alive()
