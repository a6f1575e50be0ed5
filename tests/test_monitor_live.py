"""The monitor's live source: a real dispatcher process, the monitor process following it
over DDS on loopback, and the page's state read over HTTP."""

from __future__ import annotations

import json
import re
import subprocess
import urllib.request
from pathlib import Path
from typing import Any

import pytest
import reaper
from conftest import BIN, ROOT, ros_child_env, sign, start_dispatcher, wait_for

M = "rulelang_msgs/msg/"
ELEMENT = {"kind": "crosswalk", "id": 4, "distance": 20.0,
           "position": {"x": 10.0, "y": 0.0, "z": 0.0}}


def _state(port: int) -> dict[str, Any]:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/state", timeout=5) as r:
        return json.loads(r.read())  # type: ignore[no-any-return]


def _running(state: dict[str, Any]) -> dict[str, list[str]]:
    """net -> marked place names, whatever the shape of the instance list."""
    out: dict[str, list[str]] = {}
    for inst in state.get("instances", []):
        # place ids (`crosswalk.p.stop`) or names, as the status records carry them
        out[inst["net"]] = [m.rsplit(".p.", 1)[-1] for m in inst.get("marking", [])]
    return out


@pytest.mark.ros
def test_the_live_monitor_follows_a_running_dispatcher_and_joins_late(
        tmp_path: Path, probe: Any) -> None:
    disp = start_dispatcher(tmp_path, ROOT / "generated_nets", tmp_path / "log",
                            start="none", snapshot_period=0.5)
    monitor = None
    try:
        run = probe.publisher("/rulelang/run", M + "RunRequest")
        # This dispatcher's own subscription, not a match left from an earlier test's one.
        assert probe.spin_until(lambda: "/rulelang/run" in probe.node_subscriptions(
            disp.node_name), 60)
        assert probe.wait_matched("/rulelang/run", 60)
        # The crosswalk starts before the monitor exists: the snapshot must tell it.
        run(sign("/rulelang/run", {"net": "crosswalk",
                                   "args_json": json.dumps({"element": ELEMENT})}))
        monitor = reaper.track(subprocess.Popen(
            [*reaper.pdeathsig_prefix(), str(BIN / "rulelang"), "monitor", "--live", "--port",
             "0", "--nets", str(ROOT / "generated_nets")],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ros_child_env(),
            start_new_session=True))
        assert monitor.stdout is not None
        line = monitor.stdout.readline()
        found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert found, line
        port = int(found.group(1))
        # It started before the monitor: only the latched snapshot can tell of it (it is
        # watching, or already stopped if the monitors' 2 s confirmation timed out).
        assert wait_for(lambda: _running(_state(port)).get("crosswalk") in (
            ["watch_for_pedestrians"], ["stop"]), 60), json.dumps(_state(port))[:2000]
        # A change after joining arrives as a status record: no pedestrian moves it on
        # (to follow_path from watching, to reduce_speed from stop).
        ped = probe.publisher("/event_monitor/pedestrian", M + "PedestrianReading")
        assert probe.wait_matched("/event_monitor/pedestrian", 60)
        ped({"element_id": ELEMENT["id"], "present": False})
        assert wait_for(lambda: _running(_state(port)).get("crosswalk") in (
            ["follow_path"], ["reduce_speed"]), 60), json.dumps(_state(port))[:2000]
        probe.publisher("/rulelang/kill", M + "KillRequest")(
            sign("/rulelang/kill", {"net": "crosswalk"}))
        assert wait_for(lambda: "crosswalk" not in _running(_state(port)), 60), _state(port)
    finally:
        if monitor is not None:
            monitor.terminate()
            try:
                monitor.wait(10)
            except subprocess.TimeoutExpired:
                monitor.kill()
        disp.stop()
        # The probe is shared by the session: take in what it was sent meanwhile, so that
        # these status records do not land in the next test's window.
        probe.spin_until(lambda: False, 1.0)
