"""The monitor: playback steps, the live feed, the server, and the page in a real Chromium."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from review_runs import NETS, REPO, SHORT_STOP, simulate, status_of, write_mcap

from dispatcher.deploy.loader import load_bundle
from dispatcher.engine.records import status_fields
from dispatcher.sim.scenario import Simulation, parse_scenario
from rulecore.netmodel import Net
from rulelang.tools import monitor, timeline
from rulelang.tools.diagram import load_nets

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = REPO / "test-artifacts"


@pytest.fixture(scope="module")
def nets() -> list[Net]:
    return load_nets([NETS]).nets


@pytest.fixture(scope="module")
def views(nets: list[Net]) -> dict[str, monitor.NetView]:
    return monitor.net_views(nets)


@pytest.fixture(scope="module")
def records() -> list[dict[str, Any]]:
    return simulate(SHORT_STOP)


@pytest.fixture(scope="module")
def recorded_log(records: list[dict[str, Any]], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dispatcher log (MCAP, rosbag2 layout) of the run."""
    return write_mcap(records, tmp_path_factory.mktemp("log") / "short")


@pytest.fixture(scope="module")
def playback(recorded_log: Path, nets: list[Net],
             views: dict[str, monitor.NetView]) -> monitor.Playback:
    return monitor.Playback(timeline.read_run(recorded_log, nets), views)


def _changes_in(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in records if r["kind"] in ("fire", "status")]


def _marking_of(state: dict[str, Any], net: str) -> list[str] | None:
    found = [i["marking"] for i in state["instances"] if i["net"] == net]
    return found[0] if found else None


# --------------------------------------------------------------------------- playback


def test_each_step_is_one_change_of_the_log(playback: monitor.Playback,
                                            records: list[dict[str, Any]]) -> None:
    changes = _changes_in(records)
    assert playback.steps == len(changes)
    for k, rec in enumerate(changes, start=1):
        state = playback.state(k)
        assert state["change"]["net"] == rec["net"]
        if rec.get("status") in ("ended", "killed"):
            assert _marking_of(state, rec["net"]) is None
        else:
            assert _marking_of(state, rec["net"]) == rec["marking"]


def test_stepping_back_returns_the_earlier_state(playback: monitor.Playback) -> None:
    assert playback.state(0)["instances"] == []
    assert playback.state(7) == playback.state(7)
    assert playback.state(7)["instances"] != playback.state(8)["instances"] or \
        playback.state(7)["change"] != playback.state(8)["change"]
    assert playback.state(-3)["step"] == 0
    assert playback.state(10_000)["step"] == playback.steps


def test_jumping_to_a_time_lands_on_the_last_change_before_it(
        playback: monitor.Playback) -> None:
    step = playback.step_at(9.5)  # not-safe merges at 8 and 9 change nothing
    assert playback.time_of(step) <= 9.5 < playback.time_of(step + 1)
    state = playback.state(step, 9.5)
    assert state["t"] == 9.5
    assert _marking_of(state, "stop") == ["wait_safe_merge"]
    arrived = [i for i in state["items"] if i["kind"] == "message"]
    assert arrived[0]["events"] == ["not_safe_merge"] and arrived[0]["t"] == 9.0


def test_the_marking_is_given_as_diagram_ids_with_the_enabled_transitions(
        playback: monitor.Playback, views: dict[str, monitor.NetView]) -> None:
    state = playback.state(playback.step_at(9.5))
    stop = next(i for i in state["instances"] if i["net"] == "stop")
    assert stop["marked"] == ["stop.p.wait_safe_merge"]
    net = views["stop"].net
    expected = [t.id for t in net.transitions if t.inputs == ("stop.p.wait_safe_merge",)]
    assert stop["enabled"] == expected and expected
    assert "safe_merge" in views["stop"].labels[expected[0]]


def test_the_behaviour_history_lists_starts_and_ends(playback: monitor.Playback) -> None:
    history = playback.state(playback.steps)["history"]
    seen = [(h["net"], h["status"]) for h in reversed(history)]
    assert seen == [("start", "started"), ("selector", "started"), ("stop", "started"),
                    ("stop", "ended")]


# --------------------------------------------------------------------------- live


def test_the_live_feed_follows_a_running_engine(views: dict[str, monitor.NetView]) -> None:
    """Status records as the node publishes them, straight from a running engine."""
    clock = {"t": 0.0}
    feed = monitor.LiveFeed(views, clock=lambda: clock["t"])

    def on_record(rec: dict[str, Any]) -> None:
        clock["t"] = rec.get("t", clock["t"])
        if rec["kind"] in ("fire", "status"):
            feed.status(status_fields(status_of(rec), "v1"))
        elif rec["kind"] == "message":
            feed.message(rec["topic"], rec["type"], rec["data"])

    sim = Simulation(load_bundle(NETS), parse_scenario({**SHORT_STOP, "until": 9.5}),
                     on_record=on_record)
    sim.run()
    state = feed.state()
    (engine_marking,) = sim.engine.marking("stop")
    assert _marking_of(state, "stop") == list(engine_marking) == ["wait_safe_merge"]
    assert _marking_of(state, "start") == ["run_start"]
    assert state["items"][0]["topic"] == "/event_monitor/merge"


def test_a_late_joiner_starts_from_the_snapshot(views: dict[str, monitor.NetView]) -> None:
    feed = monitor.LiveFeed(views, clock=lambda: 50.0)
    feed.snapshot({"bundle_version": "v1", "instances": [
        {"event": "running", "instance": 1, "net": "start", "owner": "", "parent": 0,
         "marking": ["run_start"]},
        {"event": "running", "instance": 3, "net": "stop", "owner": "selector#2", "parent": 2,
         "marking": ["wait_safe_merge"]}]})
    state = feed.state()
    assert _marking_of(state, "stop") == ["wait_safe_merge"]
    assert next(i for i in state["instances"] if i["net"] == "stop")["enabled"]
    feed.status({"event": "ended", "instance": 3, "net": "stop", "marking": ["END"]})
    assert _marking_of(feed.state(), "stop") is None


# --------------------------------------------------------------------------- the server


@pytest.fixture
def server(playback: monitor.Playback, views: dict[str, monitor.NetView]
           ) -> Iterator[str]:
    srv = monitor.make_server(monitor.Source(playback=playback), views, port=0,
                              title="short stop")
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_interval": 0.05},
                              daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{srv.server_port}"
    finally:
        srv.shutdown()
        srv.server_close()
        thread.join(5)


def _get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status, r.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def test_the_server_listens_on_loopback_only_by_default(playback: monitor.Playback,
                                                        views: dict[str, monitor.NetView]
                                                        ) -> None:
    srv = monitor.make_server(monitor.Source(playback=playback), views, port=0)
    try:
        assert srv.server_address[0] == "127.0.0.1"
    finally:
        srv.server_close()


def test_the_page_holds_every_nets_diagram_and_the_api_answers(server: str,
                                                              nets: list[Net]) -> None:
    status, body = _get(server + "/")
    assert status == 200
    page = body.decode()
    for net in nets:
        assert f'id="panel-{net.name}"' in page
        assert f'id="{net.places[0].id}"' in page
    status, body = _get(server + "/api/state?step=3")
    assert status == 200 and json.loads(body)["step"] == 3
    status, body = _get(server + "/api/state?step=soon")
    assert status == 400 and "not a number" in json.loads(body)["error"]
    assert _get(server + "/api/state?t=nan")[0] == 400
    assert _get(server + "/../../etc/passwd")[0] == 404
    assert _get(server + "/static/monitor.js")[0] == 200


def _serve(argv: list[str], cwd: Path) -> tuple[subprocess.Popen[str], int]:
    """`rulelang monitor` started in `cwd`; its port, read from its first line."""
    proc = subprocess.Popen([str(Path(sys.executable).parent / "rulelang"), "monitor", *argv,
                             "--port", "0"], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
    if not found:
        proc.kill()
        pytest.fail(f"no address in {line!r}; stderr: {proc.communicate(timeout=10)[1]}")
    return proc, int(found.group(1))


def _stop(proc: subprocess.Popen[str]) -> str:
    proc.terminate()
    try:
        return proc.communicate(timeout=10)[1]
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()[1]


def test_the_monitor_run_from_another_folder_draws_the_nets_its_log_names(
        records: list[dict[str, Any]], nets: list[Net], tmp_path: Path) -> None:
    # The node's log names the bundle it ran; a malformed input it dropped is in the log too.
    log = write_mcap(records, tmp_path / "run", bundle=NETS, malformed_at=5.0)
    proc, port = _serve([str(log)], tmp_path)
    try:
        status, body = _get(f"http://127.0.0.1:{port}/")
        assert status == 200
        for net in nets:
            assert f'id="panel-{net.name}"' in body.decode()
        status, body = _get(f"http://127.0.0.1:{port}/api/state?step=3")
        assert status == 200 and json.loads(body)["instances"]
    finally:
        err = _stop(proc)
    assert "warning" not in err, err


def test_the_monitor_says_so_when_it_finds_no_nets_to_draw(
        records: list[dict[str, Any]], tmp_path: Path) -> None:
    log = write_mcap(records, tmp_path / "run")  # names no bundle; no ./generated_nets here
    proc, _ = _serve([str(log)], tmp_path)
    err = _stop(proc)
    assert "warning: no nets found" in err and "--nets" in err


# --------------------------------------------------------------------------- in Chromium


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).is_file():
        pytest.skip("Debian's chromium is not installed (scripts/install_apt.sh installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=FLAGS)
        yield b
        b.close()


def _marked(page: Any, net: str) -> list[str]:
    return list(page.eval_on_selector_all(
        f'[id="panel-{net}"] g.place.marked', "els => els.map(e => e.id)"))


@pytest.mark.browser
def test_stepping_through_a_recorded_log_in_chromium_moves_the_marking(
        server: str, browser: Any, records: list[dict[str, Any]]) -> None:
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.goto(server + "/")
    page.wait_for_selector("body[data-step='0']")
    changes = _changes_in(records)
    waiting = next(k for k, rec in enumerate(changes, start=1)
                   if rec["net"] == "stop" and rec.get("marking") == ["wait_safe_merge"])
    for k, rec in enumerate(changes, start=1):
        page.click("#forward")
        page.wait_for_selector(f"body[data-step='{k}']")
        if rec.get("status") in ("ended", "killed"):
            assert page.locator(f'[id="tab-{rec["net"]}"]').count() == 0
            continue
        # the page shows the net that changed, with exactly the places the log says
        assert page.locator(f'[id="tab-{rec["net"]}"].active').count() == 1
        assert _marked(page, rec["net"]) == [f"{rec['net']}.p.{m}" for m in rec["marking"]]
        if k == waiting:  # the stop net waits for a safe merge: show it, as in the paper
            ARTIFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "monitor-playback.png"))
            assert page.locator('[id="panel-stop"] g.transition.enabled').count() >= 1
    # one step back undoes the last change; jumping to a time shows the state then
    page.click("#back")
    page.wait_for_selector(f"body[data-step='{len(changes) - 1}']")
    page.fill("#jumpt", "9.5")
    page.click("#jump button")
    # the time label is not enough: it was already past 0 before the jump was answered
    page.wait_for_selector("body[data-shown='?t=9.5']")
    assert page.locator("#time").inner_text() == "9.500"
    assert _marked(page, "stop") == ["stop.p.wait_safe_merge"]
    assert "not_safe_merge" in page.locator("#items li.message").first.inner_text()
    page.close()


@pytest.mark.browser
def test_play_runs_the_log_at_a_faster_pace_to_its_end(server: str, browser: Any,
                                                        playback: monitor.Playback) -> None:
    page = browser.new_page()
    page.goto(server + "/")
    page.wait_for_selector("body[data-step='0']")
    page.select_option("#speed", "50")
    page.click("#play")
    # 20 s of run at 50x: well under 5 s of wall time
    page.wait_for_selector(f"body[data-step='{playback.steps}']", timeout=15_000)
    assert page.locator("#play").inner_text().endswith("play")  # stopped at the end
    page.close()


def test_chromium_comes_from_the_project_set_up() -> None:
    script = (REPO / "scripts" / "install_apt.sh").read_text()
    assert "chromium" in script
    assert shutil.which("playwright") is None or "playwright install" not in script
