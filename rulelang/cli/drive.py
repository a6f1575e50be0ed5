"""`rulelang drive NETS_DIR WORLD... [--seeds ...]`: closed-loop driving in SUMO, judged by
what happened on the road, beside SUMO's own driver and a car without the executive.

Prints the report table (a progress bar for batches), writes the report as JSON and each
executive run's MCAP log (opens in `rulelang replay`, `timeline`, `monitor`). Exit 0 when the
executive neither violated a rule nor collided, 1 when it did (or a world was rejected),
2 for usage or I/O errors. `--ros`: the executive's runs go over ROS 2 — the nets deployed as a
signed bundle (OUT/car), then per run the real `rulelang-dispatcher` on sim time (its log is
the run's log) and `rulelang-sumo-bridge` on a claimed loopback domain.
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


def _fresh_output(root: Path) -> Path:
    """A folder of its own for this run under `root`: named by the time, suffixed if taken."""
    import time

    stamp = time.strftime("%Y%m%d-%H%M%S")
    for n in range(1000):
        candidate = root / (stamp if n == 0 else f"{stamp}-{n}")
        if not candidate.exists():
            return candidate
    return root / f"{stamp}-{time.time_ns()}"


def register(sub: Any) -> None:
    p = sub.add_parser("drive", help="closed-loop driving in SUMO against two baselines",
                       description=__doc__.splitlines()[0])
    p.add_argument("nets_dir", type=Path, help="compiled nets (manifest.json + *.pnml)")
    p.add_argument("worlds", type=Path, nargs="+", help="world files (worlds/*/world.yaml) or their folders")
    p.add_argument("--seeds", default="1", help="seeds: 1-50, 1,2,7 or a count like 10 (1..10)")
    p.add_argument("-o", "--output", type=Path, default=None,
                   help="folder for report.json, the figures and the logs (default: a new "
                        "build/drive/YYYYmmdd-HHMMSS per run, so a run never meets an earlier "
                        "one's logs; a given folder must not hold logs already)")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (default: cores)")
    p.add_argument("--dask", default="", metavar="ADDRESS|local",
                   help="run the batch on a Dask cluster (a scheduler address, or local)")
    p.add_argument("--ros", action="store_true",
                   help="the executive over ROS 2: rulelang-dispatcher on sim time and the "
                   "SUMO bridge node, one run at a time (the baselines in-process)")
    p.add_argument("--params", type=Path, help="deployment YAML {net: {param: value}} for the "
                   "executive (as `rulelang deploy` and `simulate` take it)")
    p.add_argument("--no-log", action="store_true", help="do not write MCAP logs")
    p.add_argument("--figures", choices=("all", "first", "none"), default="all",
                   help="a figure per executive run (default), for each world's first seed "
                   "only, or none")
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


def _figures(rows: list[dict[str, Any]], folder: Path, which: str, nets: Path) -> int:
    """A figure per executive run (or each world's first seed); the samples they need are
    taken out of the rows (the JSON report stays small)."""
    from rulelang.tools.drivefig import render_drive_figure

    done: set[str] = set()
    count = 0
    for row in rows:
        samples = row.pop("samples", None)
        if which == "none" or row.get("mode") != "executive" or "error" in row \
                or (which == "first" and row["world"] in done):
            continue
        done.add(row["world"])
        folder.mkdir(parents=True, exist_ok=True)
        name = f"{row['situation']}-{Path(row['world']).name}-seed{row['seed']}.png"
        render_drive_figure({**row, "samples": samples}, folder / name.replace(" ", "_"), nets)
        row["figure"] = str(folder / name.replace(" ", "_"))
        count += 1
    return count


def _over_ros(tasks: list[Any], args: argparse.Namespace, out: Path,
              progress: Any) -> list[dict[str, Any]]:
    """The executive's runs over ROS 2 (dispatcher and bridge processes, one run at a time,
    on a claimed loopback domain), the baselines in-process; rows in the order of `tasks`."""
    from dispatcher.car.sumo_run import RosDrive
    from dispatcher.sim.sumo.batch import run_batch

    local = [i for i, t in enumerate(tasks) if t.mode != "executive"]
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    done = 0

    def finished(i: int, row: dict[str, Any]) -> None:
        nonlocal done
        rows[i] = row
        done += 1
        if progress is not None:
            progress(done, len(tasks))

    base = run_batch([tasks[i] for i in local], jobs=args.jobs)
    for i, row in zip(local, base, strict=True):
        finished(i, row)
    # The bundle the car would get: signed, with the deployment parameters.
    with RosDrive(args.nets_dir, out / "car", params_file=args.params) as drive:
        for i, t in enumerate(tasks):
            if t.mode == "executive":
                name = f"{Path(t.world).parent.name}-{Path(t.world).stem}-seed{t.seed}"
                finished(i, drive.run(t.world, t.seed, out / "ros" / name,
                                      log=Path(t.log_dir) if t.log_dir else None,
                                      samples=t.samples))
    return [r for r in rows if r is not None]


# The top-level modules the `.[sim]` extra installs (pyproject.toml).
_SIM_EXTRA = frozenset({"libsumo", "sumolib", "traci", "sumo", "dask", "distributed"})


def run(args: argparse.Namespace) -> int:
    from rulelang.cli.errors import fail, missing

    gone = missing([args.nets_dir, *args.worlds, args.params])
    if gone is not None:
        return gone
    try:
        from dispatcher.sim.sumo.batch import run_batch, tasks_for
        from dispatcher.sim.sumo.report import build_report, render_table
        from dispatcher.sim.sumo.world import load_world
    except ImportError as exc:
        # Only SUMO's and Dask's modules come with the extra; anything else missing means the
        # install itself is out of date (a venv set up before a dependency was added).
        top = (exc.name or "").split(".")[0]
        if top in _SIM_EXTRA:
            return fail(args, f"the simulation extra is needed ({exc.name} is missing): "
                        "pip install -e '.[sim]'")
        return fail(args, f"the installation is incomplete ({exc.name} is missing): "
                    "run `make setup` (or pip install -e '.[sim]') again")
    if args.ros and args.dask:
        return fail(args, "--ros runs the executive's runs one at a time on this machine; "
                    "it does not take --dask")
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError:
        return fail(args, f"--seeds {args.seeds!r}: expected 1-50, 1,2,7 or a count")
    if not (args.nets_dir / "manifest.json").is_file():
        return fail(args, f"{args.nets_dir}: no compiled nets (manifest.json) here; run "
                    f"`rulelang compile rules -o {args.nets_dir}`")
    notes = []
    for w in args.worlds:  # every world checked before any run starts: nothing half-done
        world = load_world(w)
        from dispatcher.sim.sumo.mapmanager import route_elements
        from dispatcher.sim.sumo.network import read_network

        net = read_network(world.network)
        if not route_elements(net, net.route(world.ego_from, world.ego_to)):
            from rulecore.messages import make

            notes.append(render(make("world-no-elements", world.spans.get("ego.to"))))
    for n in notes:
        print(n, file=sys.stderr)
    out = args.output if args.output is not None else _fresh_output(Path("build/drive"))
    log_root = None if args.no_log else out / "logs"
    if log_root is not None:
        taken = [p for p in log_root.glob("*") if p.is_dir()] if log_root.is_dir() else []
        if taken:
            return fail(args, f"{log_root}: holds logs of an earlier run; choose another "
                        "--output or remove it")
    params = None
    if args.params is not None:
        from rulelang.cli.simulate import _params

        try:
            params = _params(args.params)
        except ValueError as exc:
            return fail(args, str(exc))
    tasks = tasks_for([str(w) for w in args.worlds], seeds, str(args.nets_dir), log_root,
                      samples=args.figures != "none", params=params)
    progress = _bar if len(tasks) > 3 else None
    if args.ros:
        rows = _over_ros(tasks, args, out, progress)
    else:
        rows = run_batch(tasks, jobs=args.jobs, dask=args.dask, progress=progress)
    figures = _figures(rows, out / "figures", args.figures, args.nets_dir)
    report = build_report(rows)
    try:
        _write_json(out / "report.json", report)
    except OSError as exc:
        return fail(args, f"cannot write {out / 'report.json'}: {exc.strerror}")
    print(render_table(report))
    print(f"report: {out / 'report.json'}" + (f"; figures: {out / 'figures'}" if figures else ""))
    return 0 if report["passed"] else 1
