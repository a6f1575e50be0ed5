"""The crash-resume soak: a real dispatcher SIGKILLed over and over in the middle of behaviours; every restart must resume to the state before the kill.

Not part of the test suite (`benchmarks/soak.py` is the steady-load soak; this one is its
periodic-kill extension, kept apart because its accounting is per restart). Each round, over
DDS on loopback, with the session's real keys (tests/conftest.py `Security`):

  1. a dispatcher starts beside the previous round's (unclosed) log and must resume from it
     (round 0 starts fresh, nothing running);
  2. this process runs a crosswalk behaviour with a signed request (a new element each round),
     drives it a random part of the way (no pedestrian: watch -> follow_path, or a pedestrian:
     -> stop) and reads the latched snapshot;
  3. after a random pause the dispatcher is SIGKILLed.

The next dispatcher's latched snapshot must show exactly the instances (net, id, marking) the
killed one showed last, and its config record must say `resumed`. The report (JSON on stdout)
counts kills, right resumes, wrong ones (with what differed), safe states, the restart times
and whether `rulelang replay` of the last log (which follows the whole chain of resumes)
makes every logged decision again. Exit 1 if any resume was wrong.

    .venv/bin/python benchmarks/soak_kills.py --rounds 20
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(1, str(ROOT / "tests"))

# The test suite's helpers: a claimed ROS_DOMAIN_ID, DDS on loopback, real keys and policy.
from conftest import Inbox, Proc, sign, start_dispatcher  # noqa: E402

M = "rulelang_msgs/msg/"
NETS = ROOT / "generated_nets"


def instances(snapshot: dict[str, Any]) -> list[tuple[str, int, list[str]]]:
    return sorted((i["net"], i["instance"], list(i["marking"])) for i in snapshot["instances"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="rulelang-soak-kills-"))
    params = work / "params.yaml"
    # Long timers, so the killed state is still the state at the restart.
    params.write_text("crosswalk: {confirm_timeout: 600.0, end_timeout: 600.0}\n")
    from dispatcher.ros.client import RosSession

    ros = RosSession("rulelang_soak_kills")
    status = Inbox(ros, "/rulelang/status", M + "NetStatus")
    snapshots = Inbox(ros, "/rulelang/snapshot", M + "Snapshot", latched=True)
    run = ros.publisher("/rulelang/run", M + "RunRequest")
    pedestrian = ros.publisher("/event_monitor/pedestrian", M + "PedestrianReading")
    out: dict[str, Any] = {"benchmark": "rulelang crash-resume soak", "rounds": args.rounds,
                           "seed": args.seed, "workdir": str(work), "kills": 0,
                           "resumed_right": 0, "wrong": [], "safe_states": 0,
                           "restart_s": []}
    expected: list[tuple[str, int, list[str]]] | None = None
    disp: Proc | None = None
    try:
        for k in range(args.rounds):
            n0 = snapshots.mark()
            t = time.monotonic()
            disp = start_dispatcher(work, NETS, work / "logs" / f"{k:03d}", name=f"d{k}",
                                    start="none", params=params, snapshot_period=0.5)
            if expected is not None:
                snap = snapshots.wait(lambda m: m["stamp"]["sec"] > 0 and json.loads(
                    m["stats_json"] or "{}").get("resumed_instances") is not None
                    or json.loads(m["stats_json"] or "{}").get("safe_state") == 1, 60, n0)
                out["restart_s"].append(round(time.monotonic() - t, 2))
                stats = json.loads(snap["stats_json"]) if snap else {}
                if snap is None or stats.get("safe_state"):
                    out["safe_states"] += snap is not None
                    out["wrong"].append({"round": k, "expected": expected,
                                         "got": "safe state" if snap else "no snapshot"})
                elif instances(snap) != expected:
                    out["wrong"].append({"round": k, "expected": expected,
                                         "got": instances(snap)})
                else:
                    out["resumed_right"] += 1
            # A new behaviour, driven a random part of the way.
            s0 = status.mark()
            assert ros.wait_matched("/rulelang/run", 60)
            run(sign("/rulelang/run", {"net": "crosswalk", "args_json": json.dumps(
                {"element": {"kind": "crosswalk", "id": 100 + k, "distance": 20.0,
                             "position": {"x": 50.0, "y": 1.0, "z": 0.0}}})}))
            started = status.wait(lambda m: m["event"] == "started"
                                  and m["net"] == "crosswalk", 30, s0)
            if started is not None and status.wait(
                    lambda m: m["instance"] == started["instance"]
                    and m["marking"] == ["watch_for_pedestrians"], 30, s0):
                choice = rng.choice(["watch", "clear", "pedestrian"])
                if choice != "watch":
                    ros.spin_until(lambda: ros.subscriber_count(
                        "/event_monitor/pedestrian") > 0, 10)
                    pedestrian({"element_id": 100 + k, "present": choice == "pedestrian"})
                    status.wait(lambda m: m["instance"] == started["instance"]
                                and m["marking"] != ["watch_for_pedestrians"], 10, s0)
            ros.spin_until(lambda: False, rng.uniform(0.6, 2.0))  # two snapshot periods at least
            n1 = snapshots.mark()
            snap = snapshots.wait(lambda m: True, 10, n1)
            expected = instances(snap) if snap else None
            disp.kill9()
            out["kills"] += 1
        disp = None
    finally:
        if disp is not None:
            disp.stop()
        ros.close()
    from dispatcher.log.replay import ReplayError, replay

    logs = sorted((work / "logs").iterdir())
    try:
        chain = replay(logs[-1])
        out["replay_of_the_chain"] = {"same": chain.same, "mismatches": chain.mismatches[:3],
                                      "commands": len(chain.recorded_commands)}
    except ReplayError as exc:
        out["replay_of_the_chain"] = {"same": False, "error": str(exc)}
    print(json.dumps(out, indent=2))
    return 0 if not out["wrong"] and out["replay_of_the_chain"].get("same") else 1


if __name__ == "__main__":
    sys.exit(main())
