"""`rulelang drive NETS_DIR WORLD... [--seeds ...]`: closed-loop driving in SUMO, judged by
what happened on the road, beside SUMO's own driver and a car without the executive.

Prints the report table (a progress bar for batches), writes the report as JSON and each
executive run's MCAP log (opens in `rulelang replay`, `timeline`, `monitor`). Exit 0 when the
executive neither violated a rule nor collided, 1 when it did (or a world was rejected),
2 for usage or I/O errors.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from rulecore.diagnostics import render


def register(sub: Any) -> None:
    p = sub.add_parser("drive", help="closed-loop driving in SUMO against two baselines",
                       description=__doc__.splitlines()[0])
    p.add_argument("nets_dir", type=Path, help="compiled nets (manifest.json + *.pnml)")
    p.add_argument("worlds", type=Path, nargs="+", help="world files (worlds/*/world.yaml)")
    p.add_argument("--seeds", default="1", help="seeds: 1-50, 1,2,7 or a count like 10 (1..10)")
    p.add_argument("-o", "--output", type=Path, default=Path("build/drive"),
                   help="folder for report.json and the logs (default build/drive)")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")
    p.add_argument("--dask", default="", metavar="ADDRESS|local",
                   help="run the batch on a Dask cluster (a scheduler address, or local)")
    p.add_argument("--ros", action="store_true",
                   help="over ROS 2 against rulelang-dispatcher (not available yet)")
    p.add_argument("--no-log", action="store_true", help="do not write MCAP logs")
    p.set_defaults(func=run)


def parse_seeds(text: str) -> list[int]:
    """'1-50', '3,5,8' or '10' (meaning 1..10)."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = part.split("-", 1)
            seeds += list(range(int(lo), int(hi) + 1))
        elif part:
            seeds.append(int(part))
    if len(seeds) == 1 and "," not in text and "-" not in text and seeds[0] > 1:
        seeds = list(range(1, seeds[0] + 1))
    if not seeds or any(s < 0 for s in seeds):
        raise ValueError(f"no seeds in {text!r}")
    return seeds


def _bar(done: int, total: int) -> None:
    width = 30
    filled = width * done // max(total, 1)
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs")
    if done == total:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    """Through a temporary file: never a half-written report."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, indent=1, sort_keys=True)
    os.replace(tmp, path)


def run(args: argparse.Namespace) -> int:
    try:
        from dispatcher.sim.sumo.batch import run_batch, tasks_for
        from dispatcher.sim.sumo.report import build_report, render_table
        from dispatcher.sim.sumo.world import WorldError, load_world
    except ImportError as exc:
        print(f"rulelang drive needs the simulation extra ({exc.name} is missing): "
              "pip install -e '.[sim]'", file=sys.stderr)
        return 2
    if args.ros:
        print("rulelang drive --ros: the ROS 2 mode is not implemented yet; run without --ros "
              "for the in-process closed loop", file=sys.stderr)
        return 2
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError:
        print(f"--seeds {args.seeds!r}: expected 1-50, 1,2,7 or a count", file=sys.stderr)
        return 2
    if not (args.nets_dir / "manifest.json").is_file():
        print(f"{args.nets_dir}: no compiled nets (manifest.json) here; run "
              f"`rulelang compile rules -o {args.nets_dir}`", file=sys.stderr)
        return 2
    notes = []
    for w in args.worlds:  # every world checked before any run starts: nothing half-done
        try:
            world = load_world(w)
        except WorldError as exc:
            print(render(exc.diagnostic), file=sys.stderr)
            return 1
        from dispatcher.sim.sumo.mapmanager import route_elements
        from dispatcher.sim.sumo.network import read_network

        net = read_network(world.network)
        if not route_elements(net, net.route(world.ego_from, world.ego_to)):
            from rulecore.messages import make

            notes.append(render(make("world-no-elements", world.spans.get("ego.to"))))
    for n in notes:
        print(n, file=sys.stderr)
    out = args.output
    log_root = None if args.no_log else out / "logs"
    if log_root is not None:
        taken = [p for p in log_root.glob("*") if p.is_dir()] if log_root.is_dir() else []
        if taken:
            print(f"{log_root}: holds logs of an earlier run; choose another --output or "
                  "remove it", file=sys.stderr)
            return 2
    tasks = tasks_for([str(w) for w in args.worlds], seeds, str(args.nets_dir), log_root)
    rows = run_batch(tasks, jobs=args.jobs, dask=args.dask,
                     progress=_bar if len(tasks) > 3 else None)
    report = build_report(rows)
    try:
        _write_json(out / "report.json", report)
    except OSError as exc:
        print(f"cannot write {out / 'report.json'}: {exc.strerror}", file=sys.stderr)
        return 2
    print(render_table(report))
    print(f"report: {out / 'report.json'}")
    return 0 if report["passed"] else 1
