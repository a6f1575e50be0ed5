"""Deployment bundles: atomic writes, validation, and reloading a running dispatcher over ROS 2."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import BIN, ROOT, security, start_dispatcher

from dispatcher.deploy.bundle import (
    BUNDLES,
    CURRENT,
    DeployError,
    bundle_dir,
    deploy,
    load_for_dispatch,
)

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"


def rulelang(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(BIN / "rulelang"), *map(str, args)], check=False,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def changed_nets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rule set with one rule changed (the crosswalk slows to 2 m/s, not 3), compiled."""
    work = tmp_path_factory.mktemp("changed")
    shutil.copytree(ROOT / "rules", work / "rules")
    rule = work / "rules" / "crosswalk.rl"
    text = rule.read_text()
    assert "param slow_speed = 3.0" in text
    rule.write_text(text.replace("param slow_speed = 3.0", "param slow_speed = 2.0"))
    out = rulelang("compile", work / "rules", "-o", work / "nets", "-q")
    assert out.returncode == 0, out.stderr
    return work / "nets"


def broken_copy(src: Path, dest: Path) -> Path:
    """A nets folder whose crosswalk file no longer matches the manifest (a bad transfer)."""
    shutil.copytree(src, dest)
    with open(dest / "crosswalk.pnml", "ab") as fh:
        fh.write(b"<!-- changed after compiling -->")
    return dest


# --------------------------------------------------------------------------- the bundle


def test_deploy_writes_a_versioned_bundle_and_points_current_at_it(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("crosswalk: {slow_speed: 2.5}\n")
    done = deploy(NETS, tmp_path / "car", params)
    link = tmp_path / "car" / CURRENT
    assert link.is_symlink() and os.readlink(link) == f"{BUNDLES}/{done.version}"
    files = sorted(p.name for p in done.directory.iterdir())
    assert "manifest.json" in files and "params.yaml" in files and "bundle.json" in files
    assert len([f for f in files if f.endswith(".pnml")]) == len(
        json.loads((NETS / "manifest.json").read_text())["nets"])
    info = json.loads((done.directory / "bundle.json").read_text())
    assert info["version"] == done.version and info["compiler"].startswith("rulelang ")
    assert set(info["files"]) == {f for f in files if f != "bundle.json"}
    loaded = load_for_dispatch(tmp_path / "car")
    assert loaded.errors == [] and loaded.version == done.version
    assert loaded.params == {"crosswalk": {"slow_speed": 2.5}}


def test_the_same_bundle_twice_keeps_its_version_and_a_change_makes_a_new_one(tmp_path,
                                                                               changed_nets):
    first = deploy(NETS, tmp_path / "car")
    again = deploy(NETS, tmp_path / "car")
    assert again.unchanged and again.version == first.version
    changed = deploy(changed_nets, tmp_path / "car")
    assert not changed.unchanged and changed.previous == first.version
    assert changed.version != first.version
    assert bundle_dir(tmp_path / "car") == changed.directory.resolve()


def test_a_bundle_with_a_broken_net_is_refused_and_nothing_changes(tmp_path):
    target = tmp_path / "car"
    good = deploy(NETS, target)
    before = sorted(p.name for p in (target / BUNDLES).iterdir())
    with pytest.raises(DeployError, match=r"crosswalk\.pnml.*(not the one the manifest|rejected)"):
        deploy(broken_copy(NETS, tmp_path / "broken"), target)
    assert os.readlink(target / CURRENT) == f"{BUNDLES}/{good.version}"
    assert sorted(p.name for p in (target / BUNDLES).iterdir()) == before


def test_parameters_that_do_not_fit_the_nets_are_refused(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("crosswalk: {no_such_param: 1}\n")
    with pytest.raises(DeployError, match="no_such_param"):
        deploy(NETS, tmp_path / "car", params)
    assert not (tmp_path / "car" / CURRENT).exists()


def test_a_parameter_outside_its_declared_range_is_refused_at_deploy(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("overtaking: {desired_speed: 45.0}\n")  # rules/overtaking.rl: 1..40
    with pytest.raises(DeployError, match=r"overtaking\.desired_speed \(set by the deployment"
                                          r"\): 45\.0 is outside its range 1\.\.40"):
        deploy(NETS, tmp_path / "car", params)
    assert not (tmp_path / "car" / CURRENT).exists()
    # ... and a bundle whose parameters were edited after deploy does not load either.
    params.write_text("overtaking: {desired_speed: 40.0}\n")
    deploy(NETS, tmp_path / "car", params)
    loaded = load_for_dispatch(tmp_path / "car", params_given={"stop": {"hold_time": 99}})
    assert any("stop.hold_time (set by the deployment): 99.0 is outside its range 0.1..60"
               in e for e in loaded.errors)


@pytest.mark.parametrize(("yaml_text", "named"), [
    ("stop: {hold_time: 0}\n", "timer 'safety' waits 0 s (parameter hold_time = 0.0"),
    ("crosswalk: {end_timeout: -1}\n", "the deadline of 'crosswalk' waits -1 s"),
])
def test_a_duration_set_to_zero_or_less_is_refused_naming_it(tmp_path, yaml_text, named):
    params = tmp_path / "p.yaml"
    params.write_text(yaml_text)
    with pytest.raises(DeployError, match=re.escape(named)):
        deploy(NETS, tmp_path / "car", params)
    assert not (tmp_path / "car" / CURRENT).exists()


def test_a_write_that_fails_half_way_leaves_no_bundle_and_the_old_one_current(tmp_path):
    target = tmp_path / "car"
    good = deploy(NETS, target)
    half = tmp_path / "half"
    shutil.copytree(NETS, half)
    (half / "stop.pnml").unlink()  # the copy into the bundle fails on this file
    params = tmp_path / "p.yaml"  # (other parameters: a new version, so it is written)
    params.write_text("stop: {hold_time: 2.0}\n")
    with pytest.raises(DeployError, match="cannot write the bundle"):
        deploy(half, target, params, check=False)
    assert os.readlink(target / CURRENT) == f"{BUNDLES}/{good.version}"
    assert [p.name for p in (target / BUNDLES).iterdir()] == [good.version]  # no .tmp left


def test_a_dispatcher_reading_while_bundles_are_deployed_never_sees_a_half_written_one(
        tmp_path, changed_nets):
    target = tmp_path / "car"
    deploy(NETS, target)
    problems: list[Any] = []
    seen: list[str] = []  # the version of every complete read
    stop = threading.Event()
    nets = len(load_for_dispatch(NETS).bundle.programs)

    def reader() -> None:
        while not stop.is_set():
            loaded = load_for_dispatch(target)
            if loaded.errors or len(loaded.bundle.programs) < nets:
                problems.append(loaded.errors)
            seen.append(loaded.version)

    thread = threading.Thread(target=reader)
    thread.start()
    deployed = []
    try:
        for i in range(12):  # alternate: every deploy rewrites current, new versions each time
            params = tmp_path / f"p{i}.yaml"
            params.write_text(yaml.safe_dump({"crosswalk": {"slow_speed": 1.0 + i / 2}}))
            reads = len(seen)
            deployed.append(deploy(changed_nets if i % 2 else NETS, target, params).version)
            # the reader reads on while deploys follow each other: wait for one more read
            deadline = time.monotonic() + 30
            while len(seen) <= reads and time.monotonic() < deadline:
                time.sleep(0.001)
    finally:
        stop.set()
        thread.join()
    assert problems == []
    # the reader really ran throughout: it read between every two deploys, and what it read
    # were the versions being deployed
    assert len(seen) >= 12 and len(set(seen) & set(deployed)) >= 6, (len(seen), set(seen))


def test_the_deploy_command_reports_success_and_refusal_without_a_traceback(tmp_path):
    ok = rulelang("deploy", NETS, tmp_path / "car")
    assert ok.returncode == 0 and "is current in" in ok.stdout
    bad = rulelang("deploy", broken_copy(NETS, tmp_path / "broken"), tmp_path / "car")
    assert bad.returncode == 1 and "refused" in bad.stderr and "Traceback" not in bad.stderr
    missing = rulelang("deploy", tmp_path / "nothing", tmp_path / "car")
    assert missing.returncode == 2 and "nothing: error[io-error] no such file" in missing.stderr
    (tmp_path / "empty").mkdir()
    empty = rulelang("deploy", tmp_path / "empty", tmp_path / "car")
    assert empty.returncode == 1 and "not a compiled nets folder" in empty.stderr


# --------------------------------------------------------------------------- a running dispatcher


@pytest.mark.ros
def test_a_deploy_reaches_a_running_dispatcher_and_a_broken_one_is_refused(
        tmp_path, changed_nets, probe, inbox):
    sec = security()
    target = sec.bundles / f"car-{tmp_path.name}"
    key = ["--key", str(sec.bundle_key_file)]
    from dispatcher.deploy.signing import load_private

    v1 = deploy(NETS, target, key=load_private(sec.bundle_key_file)).version
    status = inbox("/rulelang/status", M + "NetStatus")
    speeds = inbox("/local_nav/max_speed", "std_msgs/msg/Float64")
    results = inbox("/rulelang/reload_result", M + "ReloadResult")
    snapshots = inbox("/rulelang/snapshot", M + "Snapshot")
    s0, sp0, sn0 = status.mark(), speeds.mark(), snapshots.mark()
    disp = start_dispatcher(tmp_path, target, tmp_path / "log")
    pubs = {t: probe.publisher(t, ty) for t, ty in (
        ("/user_gui/go_to_point", "geometry_msgs/msg/PoseStamped"),
        ("/user_gui/start", "std_msgs/msg/Empty"),
        ("/map_manager/next_element", M + "RegulatoryElement"),
        ("/map_manager/element_passed", M + "RegulatoryElement"),
        ("/event_monitor/pedestrian", M + "PedestrianReading"),
        ("/localization/pose", "geometry_msgs/msg/PoseStamped"))}

    def send(topic: str, data: dict[str, Any]) -> None:
        assert probe.wait_matched(topic, 60), f"the dispatcher does not listen to {topic}"
        pubs[topic](data)

    def crosswalk(element_id: int, since: int) -> dict[str, Any]:
        """Bring a crosswalk behaviour to follow_path; its `started` status."""
        send("/map_manager/next_element", {"kind": "crosswalk", "id": element_id,
                                           "distance": 20.0, "position": {"x": 50.0}})
        started = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk",
                              60, since)
        assert started is not None, disp.err
        send("/event_monitor/pedestrian", {"element_id": element_id, "present": False})
        assert status.wait(lambda m: m["instance"] == started["instance"] and
                           m["marking"] == ["follow_path"], 60, since)
        return started

    def slow_down(since: int) -> float:
        send("/localization/pose", {"pose": {"position": {"x": 45.0}}})
        got = speeds.wait(lambda m: True, 60, since)
        assert got is not None
        return float(got["data"])

    try:
        # The snapshot is latched: it reaches us even if we matched after the start-up.
        assert snapshots.wait(lambda m: any(i["net"] == "start" and i["marking"] == ["wait"]
                                            for i in m["instances"]), 60, sn0), disp.err
        send("/user_gui/go_to_point", {"pose": {"position": {"x": 300.0}}})
        assert status.wait(lambda m: m["net"] == "start" and m["marking"] == ["wait_start"],
                           60, s0)
        send("/user_gui/start", {})
        assert status.wait(lambda m: m["net"] == "selector" and m["marking"] == ["select"],
                           60, s0)
        first = crosswalk(1, s0)
        assert first["bundle_version"] == v1

        # The changed rule set arrives while the first crosswalk is still running.
        out = rulelang("deploy", changed_nets, target, "--reload", *key)
        assert out.returncode == 0, out.stdout + out.stderr
        v2 = load_for_dispatch(target).version
        assert f"runs bundle {v2}" in out.stdout
        # The running instance finishes on its version: still 3 m/s.
        assert slow_down(sp0) == 3.0
        send("/map_manager/element_passed", {"kind": "crosswalk", "id": 1})
        assert status.wait(lambda m: m["instance"] == first["instance"] and
                           m["event"] == "ended", 60, s0)
        # The next behaviour runs the new rules.
        s1, sp1 = status.mark(), speeds.mark()
        second = crosswalk(2, s1)
        assert second["bundle_version"] == v2
        assert slow_down(sp1) == 2.0
        send("/map_manager/element_passed", {"kind": "crosswalk", "id": 2})

        # A bundle with a broken net is refused; the old one stays active.
        r0 = results.mark()
        bad = rulelang("deploy", broken_copy(changed_nets, tmp_path / "broken"), target,
                       "--no-check", "--reload", *key)
        assert bad.returncode == 1 and "refused" in bad.stderr, bad.stdout + bad.stderr
        answer = results.wait(lambda m: not m["accepted"], 30, r0)
        assert answer is not None and answer["bundle_version"] == v2
        assert any("crosswalk.pnml" in e for e in answer["errors"])
        assert "refused" in disp.err
        s2, sp2 = status.mark(), speeds.mark()
        third = crosswalk(3, s2)
        assert third["bundle_version"] == v2
        assert slow_down(sp2) == 2.0
    finally:
        disp.stop()
