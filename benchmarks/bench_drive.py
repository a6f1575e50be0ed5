"""Closed-loop speed: simulated seconds per wall second for the town, in-process; prints one
JSON document.

    .venv/bin/python benchmarks/bench_drive.py [--seeds 3] [--batch 0]

Measured in one run on the same machine:
  - `in_process`: for each mode (executive, SUMO's driver, car without the executive) the
    simulated seconds of the town per wall second (goal >= 100 for the executive), and the
    executive's overhead as a ratio to SUMO's driver alone (the same simulation, no engine);
  - `batch` (with --batch N): the wall time of an N-seed batch of the town (3 runs per seed)
    on the local process pool, and per run.
  - `log` (with --log-rounds N): the executive with and without its MCAP log (the closed
    loop's log, as `rulelang drive` writes it), the same seeds interleaved, N rounds: the best
    wall and CPU seconds per seed and mode, summed, and their ratio (goal <= 1.3);
  - `over_ros` (unless --ros-seeds 0): the same for the executive over ROS 2 — the real
    rulelang-dispatcher on sim time and the SUMO bridge node in lock-step, on a claimed
    loopback domain: simulated seconds per wall second of the bridge's loop (the processes'
    start-up, measured apart, is not in it), and its ratio to the in-process executive of
    this run (the baseline).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dispatcher.sim.sumo.batch import run_batch, tasks_for
from dispatcher.sim.sumo.loop import MODES, run
from dispatcher.sim.sumo.world import load_world

GOAL = 100.0


def _over_ros(world_file: Path, nets: Path, seeds: int, until: float, offset: float,
              in_process: float) -> dict[str, object]:
    """The executive over ROS 2: simulated seconds per wall second of the bridge's loop."""
    import tempfile

    from dispatcher.car.sumo_run import RosDrive

    sim = wall = start_up = 0.0
    errors = []
    with tempfile.TemporaryDirectory(prefix="bench-drive-ros-") as tmp, \
            RosDrive(nets, Path(tmp) / "car") as drive:
        for seed in range(1, seeds + 1):
            t0 = time.perf_counter()
            row = drive.run(world_file, seed, Path(tmp) / f"seed{seed}", samples=False)
            total = time.perf_counter() - t0
            if "error" in row:
                errors.append(row["error"][-300:])
                continue
            sim += (row["travel_time"] or until) + offset  # as in-process below
            wall += row["wall_seconds"]
            start_up += total - row["wall_seconds"]
    rate = round(sim / wall, 1) if wall else None
    return {"executive": {"sim_seconds": round(sim, 1), "wall_seconds": round(wall, 3),
                          "sim_per_wall": rate,
                          "start_up_seconds_per_run": round(start_up / max(seeds, 1), 2)},
            "ratio_to_in_process": round(in_process / rate, 1) if rate else None,
            "seeds": seeds, "errors": errors}


def _log_cost(world: object, nets: Path, seeds: int, rounds: int) -> dict[str, object]:
    """The executive's run with its log against the same run without, interleaved."""
    import resource
    import tempfile

    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime

    best: dict[tuple[int, bool], tuple[float, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-drive-log-") as tmp:
        run(world, "executive", 1, nets=nets, samples=False,  # type: ignore[arg-type]
            log_dir=Path(tmp) / "warm")  # imports and caches, as any run after the first
        for k in range(rounds):
            for seed in range(1, seeds + 1):
                for logged in (False, True):
                    log = Path(tmp) / f"r{k}s{seed}" if logged else None
                    c, t0 = cpu(), time.perf_counter()
                    run(world, "executive", seed, nets=nets, samples=False,  # type: ignore[arg-type]
                        log_dir=log)
                    got = (time.perf_counter() - t0, cpu() - c)
                    have = best.get((seed, logged), (float("inf"), float("inf")))
                    best[(seed, logged)] = (min(have[0], got[0]), min(have[1], got[1]))
    sums = {logged: [sum(best[(s, logged)][i] for s in range(1, seeds + 1)) for i in (0, 1)]
            for logged in (False, True)}
    return {"baseline": "the same runs without the log, interleaved",
            "seeds": seeds, "rounds": rounds,
            "without_log_s": {"wall": round(sums[False][0], 3), "cpu": round(sums[False][1], 3)},
            "with_log_s": {"wall": round(sums[True][0], 3), "cpu": round(sums[True][1], 3)},
            "ratio_wall": round(sums[True][0] / sums[False][0], 3),
            "ratio_cpu": round(sums[True][1] / sums[False][1], 3), "goal_ratio": 1.3}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per mode for the rates")
    ap.add_argument("--batch", type=int, default=0, help="also time an N-seed batch")
    ap.add_argument("--ros-seeds", type=int, default=1, help="seeds over ROS 2 (0: none)")
    ap.add_argument("--log-rounds", type=int, default=0,
                    help="also compare runs with and without the MCAP log, N rounds")
    ap.add_argument("--only-log", action="store_true", help="only the log comparison")
    args = ap.parse_args()
    world_file = ROOT / "worlds" / "town" / "world.yaml"
    world = load_world(world_file)
    nets = ROOT / "generated_nets"
    if args.only_log:
        print(json.dumps({"world": str(world_file.relative_to(ROOT)),
                          "log": _log_cost(world, nets, args.seeds, max(args.log_rounds, 1))},
                         indent=1))
        return 0
    rates: dict[str, dict[str, float]] = {}
    for mode in MODES:
        sim = wall = 0.0
        for seed in range(1, args.seeds + 1):
            t0 = time.perf_counter()
            r = run(world, mode, seed, nets=nets, samples=False)
            wall += time.perf_counter() - t0
            sim += (r.travel_time or world.until) + world.start + 0.5
        rates[mode] = {"sim_seconds": round(sim, 1), "wall_seconds": round(wall, 3),
                       "sim_per_wall": round(sim / wall, 1)}
    out: dict[str, object] = {
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
        "world": str(world_file.relative_to(ROOT)), "seeds": args.seeds,
        "in_process": rates,
        "executive_overhead": round(rates["sumo"]["sim_per_wall"]
                                    / rates["executive"]["sim_per_wall"], 2),
        "goal_sim_per_wall": GOAL,
        "goal_met": rates["executive"]["sim_per_wall"] >= GOAL,
        "over_ros": _over_ros(world_file, nets, args.ros_seeds, world.until,
                              world.start + 0.5, rates["executive"]["sim_per_wall"])
        if args.ros_seeds else None,
    }
    if args.log_rounds:
        out["log"] = _log_cost(world, nets, args.seeds, args.log_rounds)
    if args.batch:
        tasks = tasks_for([str(world_file)], range(1, args.batch + 1), str(nets))
        t0 = time.perf_counter()
        rows = run_batch(tasks)
        wall = time.perf_counter() - t0
        out["batch"] = {"seeds": args.batch, "runs": len(rows), "wall_seconds": round(wall, 1),
                        "per_run_seconds": round(wall / max(len(rows), 1), 3),
                        "workers": os.cpu_count()}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
