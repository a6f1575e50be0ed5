"""Benchmark of the checker against pm4py in the same run, and the goals of issue 15 as ratios.

Nets of k parallel 3-state branches (ini -fork-> a_i -> b_i -> c_i, c_1..c_k -join-> END) have
3^k + 2 reachable markings. For each k this measures:

- the *whole check* (`check_nets`, every analysis, reduction off): seconds, markings per
  second, and bytes per marking (peak of Python's allocations, numpy's included, measured by
  tracemalloc in a second run, so the timing run is not slowed by it);
- the stubborn-set reduced decision of deadlock and termination (`reduction.decide`);
- pm4py's reachability graph of the same PNML file (pm4py's importer), with a budget per net.

It prints one JSON object with the rows and `ratios`: whole-check markings/s against 1 million,
bytes/marking against 100, the reduced decision of 3^13 against 1 s, and our whole check against
pm4py at the largest k pm4py finished within its budget (goal 100x). The composed executive of
the shipped rules, and of 70 behaviours (benchmarks/bench_scale.py's rule set), is checked and
its size reported.

pm4py is not a project dependency: the script installs it into a throwaway virtual
environment (default /tmp/rulelang-bench-venv, `--reference-venv`) on first use and runs it
there in a subprocess, so nothing of it reaches the project's .venv:

    nice .venv/bin/python benchmarks/bench_checker.py                # k = 4 ... 13
    nice .venv/bin/python benchmarks/bench_checker.py --max-k 14 --reference-budget 120
    nice .venv/bin/python benchmarks/bench_checker.py --no-reference
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rulecore.netmodel import ImmediateTrigger, Net, Place, Transition
from rulecore.pnml_write import render_pnml
from rulelang.analysis.checker import check_nets, check_whole_system
from rulelang.analysis.reduction import decide
from rulelang.analysis.statespace import explore
from rulelang.compiler.compile import compile_paths

# Runs inside the throwaway venv: reads an ISO PNML file with pm4py's own importer and builds
# pm4py's reachability graph; prints one JSON line.
REFERENCE = r"""
import contextlib, io, json, sys, time, warnings
warnings.simplefilter("ignore")
with contextlib.redirect_stdout(io.StringIO()):  # pm4py prints a banner on import
    import pm4py
    from pm4py.objects.petri_net.utils.reachability_graph import construct_reachability_graph
out = []
for path in sys.argv[1:]:
    net, im, _ = pm4py.read_pnml(path)
    t = time.perf_counter()
    g = construct_reachability_graph(net, im)
    out.append({"file": path, "markings": len(g.states), "edges": len(g.transitions),
                "seconds": time.perf_counter() - t})
print(json.dumps({"pm4py": pm4py.__version__, "results": out}))
"""


def parallel_net(k: int) -> Net:
    """k parallel 3-state branches: 3^k + 2 reachable markings."""
    places = [Place("ini", "ini", initial=True), Place("END", "END", end=True)]
    places += [Place(f"{x}{i}", f"{x}{i}") for i in range(k) for x in "abc"]
    imm = ImmediateTrigger()
    ts = [Transition("fork", "fork", ("ini",), tuple(f"a{i}" for i in range(k)), imm),
          Transition("join", "join", tuple(f"c{i}" for i in range(k)), ("END",), imm)]
    ts += [Transition(f"{x}{i}", f"{x}{i}", (f"{s}{i}",), (f"{d}{i}",), imm)
           for i in range(k) for x, s, d in (("s", "a", "b"), ("u", "b", "c"))]
    return Net(f"parallel{k}", "plain", tuple(places), tuple(ts))


def ensure_reference(venv: Path) -> Path | None:
    python = venv / "bin" / "python"
    probe = [str(python), "-c", "import pm4py"]
    if python.exists() and subprocess.run(probe, check=False, capture_output=True).returncode == 0:
        return python
    print(f"installing pm4py into {venv} (once) ...", file=sys.stderr)
    # The system python3, not this venv's: the throwaway venv must not see the project.
    steps = [["python3", "-m", "venv", str(venv)],
             [str(python), "-m", "pip", "install", "-q", "pm4py"]]
    for cmd in steps:
        if subprocess.run(cmd, check=False, stdout=sys.stderr).returncode != 0:
            print(f"could not run {' '.join(cmd)}; no reference", file=sys.stderr)
            return None
    return python


def run_reference(python: Path, files: list[Path], budget: float) -> dict[str, Any]:
    try:
        proc = subprocess.run([str(python), "-c", REFERENCE, *map(str, files)],
                              check=False, capture_output=True, text=True, timeout=budget)
    except subprocess.TimeoutExpired:
        return {"error": f"over the budget of {budget:.0f} s"}
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr else "failed"}
    result: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return result


def measure_ours(net: Net, max_markings: int, memory: bool) -> dict[str, Any]:
    started, cpu = time.perf_counter(), time.process_time()
    result = check_nets([net], max_markings=max_markings, reduction=False)
    seconds, cpu = time.perf_counter() - started, time.process_time() - cpu
    (stats,) = result.stats
    # The machine is shared: CPU seconds of this process say what the code costs, wall
    # seconds what a user waits; both are reported, the ratio uses CPU seconds.
    row: dict[str, Any] = {"markings": stats.reachable_markings, "edges": stats.edges,
                           "check_seconds": round(seconds, 4),
                           "check_cpu_seconds": round(cpu, 4),
                           "check_markings_per_second": round(stats.reachable_markings
                                                              / seconds),
                           "check_markings_per_cpu_second": round(stats.reachable_markings
                                                                  / cpu),
                           "findings": [d.code for d in result.diagnostics]}
    ss = explore(net, max_markings=max_markings)
    row["explore_seconds"] = round(ss.seconds, 4)
    if memory:
        tracemalloc.start()
        check_nets([net], max_markings=max_markings, reduction=False)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        row["peak_bytes"] = peak
        row["bytes_per_marking"] = round(peak / stats.reachable_markings, 1)
    red = decide(net, max_markings=max_markings)
    row["reduced"] = {"markings": red.states, "seconds": round(red.seconds, 5),
                      "deadlock": red.deadlock is not None,
                      "no_termination": red.no_termination is not None}
    return row


def measure_system() -> list[dict[str, Any]]:
    """The composed executive of the shipped rules, and of 70 behaviours."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_scale import write_rule_set

    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for size in (7, 70):
            rules = ROOT / "rules" if size == 7 else Path(tmp) / "set" / "rules"
            if size != 7:
                write_rule_set(rules, size)
            compiled = compile_paths([rules])
            started = time.perf_counter()
            found, res = check_whole_system(compiled.nets, compiled.interface.properties)
            seconds = time.perf_counter() - started
            assert res is not None
            out.append({"behaviours_and_tasks": size, "nets": len(compiled.nets),
                        "system_states": res.states, "system_steps": res.edges,
                        "complete": res.complete, "seconds": round(seconds, 3),
                        "properties": 3 + len(compiled.interface.properties),
                        "violations": [d.message for d in found]})
            print(json.dumps(out[-1]), file=sys.stderr)
    return out


def measure_default(k: int, tmp: Path) -> dict[str, Any]:
    """`rulelang check` of the k-branch net as a user runs it, default settings (the marking
    limit below 3^k for k >= 13): whole-process wall and CPU seconds, exit code and findings.
    Issue 23's goal: fully decided (no error) in < 2 s."""
    import resource
    import subprocess

    path = tmp / f"default{k}.pnml"
    path.write_bytes(render_pnml(parallel_net(k)))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run([str(Path(sys.executable).parent / "rulelang"), "check", str(path),
                           "--format", "json"], capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    findings = json.loads(done.stdout) if done.stdout.strip().startswith("[") else []
    return {"k": k, "exit": done.returncode, "wall_seconds": round(wall, 3),
            "cpu_seconds": round(cpu, 3),
            "findings": sorted(f"{f['severity']}[{f['code']}]" for f in findings)}


def ratio(measured: float | None, target: float, higher_is_better: bool) -> dict[str, Any]:
    if measured is None:
        return {"measured": None, "target": target, "ratio": None, "met": False}
    r = measured / target if higher_is_better else target / measured if measured else None
    return {"measured": measured, "target": target, "ratio": r and round(r, 3),
            "met": bool(r is not None and r >= 1.0)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min-k", type=int, default=4)
    ap.add_argument("--max-k", type=int, default=13)
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--reference-venv", type=Path, default=Path("/tmp/rulelang-bench-venv"))
    ap.add_argument("--reference-budget", type=float, default=120.0,
                    help="seconds pm4py may take per net; past it, larger k are not tried")
    ap.add_argument("--max-markings", type=int, default=10_000_000)
    ap.add_argument("--no-system", action="store_true", help="skip the composed executive")
    args = ap.parse_args()
    python = None if args.no_reference else ensure_reference(args.reference_venv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.min_k, args.max_k + 1):
            net = parallel_net(k)
            row: dict[str, Any] = {"k": k, "expected": 3 ** k + 2}
            row.update(measure_ours(net, args.max_markings, memory=True))
            row["agree_expected"] = row["markings"] == row["expected"]
            if python is not None:
                path = Path(tmp) / f"{net.name}.pnml"
                path.write_bytes(render_pnml(net))
                ref = run_reference(python, [path], args.reference_budget)
                row["reference"] = ref.get("results", [ref])[0]
                seconds = row["reference"].get("seconds")
                if seconds:
                    # pm4py's time is its own wall clock in a subprocess: compare wall with wall.
                    row["speedup_whole_check"] = round(seconds / row["check_seconds"], 1)
                    row["agree"] = row["reference"]["markings"] == row["markings"]
                else:
                    python = None  # over the budget: larger nets are not tried with pm4py
            print(json.dumps(row), file=sys.stderr)
            rows.append(row)
    biggest = rows[-1]
    k13 = next((r for r in rows if r["k"] == 13), None)
    ref_rows = [r for r in rows if "speedup_whole_check" in r]
    ratios = {
        "whole_check_markings_per_cpu_second (largest k)": ratio(
            biggest["check_markings_per_cpu_second"], 1_000_000, True),
        "bytes_per_marking (largest k)": ratio(biggest.get("bytes_per_marking"), 100, False),
        "reduced_deadlock_termination_3^13_seconds": ratio(
            k13["reduced"]["seconds"] if k13 else None, 1.0, False),
        "speedup_vs_pm4py (largest k pm4py finished)": ratio(
            ref_rows[-1]["speedup_whole_check"] if ref_rows else None, 100, True),
    }
    if ref_rows:
        ratios["speedup_vs_pm4py (largest k pm4py finished)"]["k"] = ref_rows[-1]["k"]
    with tempfile.TemporaryDirectory() as tmp:
        default = measure_default(13, Path(tmp))
    ratios["fully_decided_3^13_default_settings_wall_seconds"] = {
        **ratio(default["wall_seconds"], 2.0, False), **default}
    system = [] if args.no_system else measure_system()
    print(json.dumps({
        "benchmark": "checker: whole check of k parallel 3-state branches, against pm4py",
        "python": platform.python_version(), "machine": platform.machine(),
        "load_average": list(os.getloadavg()),
        "reference_budget_seconds": args.reference_budget,
        "ratios": ratios, "results": rows, "composed_system": system}, indent=2))
    disagree = [r for r in rows if r.get("agree") is False or not r["agree_expected"]]
    return 1 if disagree else 0


if __name__ == "__main__":
    sys.exit(main())
