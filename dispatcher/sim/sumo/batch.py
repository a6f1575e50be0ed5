"""Batches of runs (worlds x seeds x modes): a local process pool by default (one libsumo
simulation per worker process), or an existing Dask cluster (`dask.distributed`: a scheduler
address, or "local" for a LocalCluster); never a job system of our own."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dispatcher.sim.sumo.loop import MODES, Mode, RunError, RunResult, run
from dispatcher.sim.sumo.world import WorldError, load_world


@dataclass(frozen=True)
class Task:
    world: str  # path of the world file
    mode: Mode
    seed: int
    nets: str
    log_dir: str = ""  # the executive's MCAP log ("" for none)
    samples: bool = False  # keep the run's samples (for its figure)
    params: dict[str, dict[str, Any]] | None = None  # deployment overrides for the executive


def tasks_for(worlds: Iterable[str], seeds: Iterable[int], nets: str,
              log_root: Path | None = None, samples: bool = False,
              params: dict[str, dict[str, Any]] | None = None) -> list[Task]:
    out = []
    for w in worlds:
        for s in seeds:
            for m in MODES:
                log = ""
                if log_root is not None and m == "executive":
                    log = str(log_root / f"{Path(w).parent.name}-{Path(w).stem}-seed{s}")
                out.append(Task(w, m, s, nets, log, samples and m == "executive", params))
    return out


def run_task(task: Task) -> dict[str, Any]:
    """One run in this process; JSON-able (what crosses to the pool or the cluster)."""
    try:
        world = load_world(task.world)
        result = run(world, task.mode, task.seed, nets=task.nets,
                     log_dir=Path(task.log_dir) if task.log_dir else None,
                     samples=task.samples, params=task.params)
    except (WorldError, RunError) as exc:
        return {"error": str(exc.diagnostic.message), "world": task.world, "mode": task.mode,
                "seed": task.seed}
    except Exception as exc:  # noqa: BLE001 - one run's bug must not lose a whole batch
        import traceback

        where = traceback.extract_tb(exc.__traceback__)[-1]
        return {"error": f"internal error {type(exc).__name__}: {exc} "
                         f"({Path(where.filename).name}:{where.lineno})",
                "world": task.world, "mode": task.mode, "seed": task.seed}
    row = result.to_json()
    if task.samples:
        row["samples"] = result.samples_json()
    return row


def run_batch(tasks: list[Task], jobs: int = 0, dask: str = "",
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Every task's result, in the order of `tasks` (whatever order they finish in)."""
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    done = 0

    def finished(i: int, r: dict[str, Any]) -> None:
        nonlocal done
        results[i] = r
        done += 1
        if progress is not None:
            progress(done, len(tasks))

    if dask:
        _on_dask(tasks, dask, finished)
    elif jobs == 1:
        for i, t in enumerate(tasks):
            finished(i, run_task(t))
    else:
        ctx = multiprocessing.get_context("spawn")  # a fresh libsumo per worker
        with cf.ProcessPoolExecutor(max_workers=jobs or None, mp_context=ctx) as pool:
            futures = {pool.submit(run_task, t): i for i, t in enumerate(tasks)}
            for fut in cf.as_completed(futures):
                finished(futures[fut], fut.result())
    return [r for r in results if r is not None]


def _on_dask(tasks: list[Task], address: str,
             finished: Callable[[int, dict[str, Any]], None]) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if address == "local":
        # One thread per worker process: libsumo holds one simulation per process.
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
            host="127.0.0.1")
        client = Client(cluster)  # type: ignore[no-untyped-call]
    else:
        client = Client(address)  # type: ignore[no-untyped-call]
    try:
        futures = client.map(run_task, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):  # type: ignore[no-untyped-call]
            finished(index[fut.key], fut.result())
    finally:
        client.close()  # type: ignore[no-untyped-call]
        if cluster is not None:
            cluster.close()


__all__ = ["RunResult", "Task", "run_batch", "run_task", "tasks_for"]
