"""Benchmark of the checker's state-space exploration, against pm4py in the same run.

Nets with k parallel binary branches (ini -fork-> a_1..a_k, a_i -t_i-> b_i, b_1..b_k -join->
END) have 2^k + 2 reachable markings. For each k this reports markings explored per second by
`rulelang.analysis.statespace.explore` (integer bitsets), the time of the whole check (`check_nets`:
exploration, networkx graph, every analysis), and the same count computed by pm4py's
reachability graph from the same PNML file, with its time and the ratio. The shipped nets in
generated_nets/ are counted by both too.

pm4py is not a project dependency: the script installs it into a throwaway virtual
environment (default /tmp/rulelang-bench-venv, `--reference-venv`) on first use and runs it
there in a subprocess, so nothing of it reaches the project's .venv:

    .venv/bin/python benchmarks/bench_checker.py            # k = 4, 6, ..., 18, JSON on stdout
    .venv/bin/python benchmarks/bench_checker.py --max-k 20 --reference-budget 900
    .venv/bin/python benchmarks/bench_checker.py --no-reference
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from rulecore.netmodel import ImmediateTrigger, Net, Place, Transition
from rulecore.pnml import read_pnml, render_pnml
from rulelang.analysis.checker import check_nets
from rulelang.analysis.statespace import explore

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
    places = [Place("ini", "ini", initial=True), Place("END", "END", end=True)]
    places += [Place(f"{x}{i}", f"{x}{i}") for i in range(k) for x in "ab"]
    imm = ImmediateTrigger()
    ts = [Transition("fork", "fork", ("ini",), tuple(f"a{i}" for i in range(k)), imm),
          Transition("join", "join", tuple(f"b{i}" for i in range(k)), ("END",), imm)]
    ts += [Transition(f"t{i}", f"t{i}", (f"a{i}",), (f"b{i}",), imm) for i in range(k)]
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


def measure_ours(net: Net, full_check: bool, max_markings: int) -> dict[str, Any]:
    ss = explore(net, max_markings=max_markings)
    row: dict[str, Any] = {"markings": ss.num_states, "edges": ss.num_edges,
                           "explore_seconds": round(ss.seconds, 4),
                           "markings_per_second": round(ss.num_states / ss.seconds)}
    if full_check:
        started = time.perf_counter()
        result = check_nets([net], max_markings=max_markings)
        row["check_seconds"] = round(time.perf_counter() - started, 4)
        row["check_findings"] = [d.code for d in result.diagnostics]
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min-k", type=int, default=4)
    ap.add_argument("--max-k", type=int, default=18)
    ap.add_argument("--step", type=int, default=2)
    ap.add_argument("--full-check-max-k", type=int, default=16,
                    help="run the whole check (networkx graph included) up to this k")
    ap.add_argument("--no-reference", action="store_true")
    ap.add_argument("--reference-venv", type=Path, default=Path("/tmp/rulelang-bench-venv"))
    ap.add_argument("--reference-budget", type=float, default=600.0,
                    help="seconds pm4py may take per net before it is skipped")
    ap.add_argument("--max-markings", type=int, default=10_000_000,
                    help="state-space cap of our explorer (a run stops there)")
    ap.add_argument("--budget", type=float, default=None, metavar="SECONDS",
                    help="stop raising k once our exploration of one k takes longer than "
                         "this; the output names the largest k that fit")
    args = ap.parse_args()
    python = None if args.no_reference else ensure_reference(args.reference_venv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.min_k, args.max_k + 1, args.step):
            net = parallel_net(k)
            row: dict[str, Any] = {"k": k, "expected": 2 ** k + 2}
            row.update(measure_ours(net, k <= args.full_check_max_k, args.max_markings))
            row["capped"] = row["markings"] >= args.max_markings
            if python is not None:
                path = Path(tmp) / f"{net.name}.pnml"
                path.write_bytes(render_pnml(net))
                ref = run_reference(python, [path], args.reference_budget)
                row["reference"] = ref.get("results", [ref])[0]
                seconds = row["reference"].get("seconds")
                if seconds:
                    row["reference"]["markings_per_second"] = round(
                        row["reference"]["markings"] / seconds)
                    row["speedup"] = round(seconds / row["explore_seconds"], 1)
                    row["agree"] = row["reference"]["markings"] == row["markings"]
            print(json.dumps(row), file=sys.stderr)
            rows.append(row)
            if row["capped"] or (args.budget is not None
                                 and row["explore_seconds"] > args.budget):
                break
    shipped = []
    files = sorted((ROOT / "generated_nets").glob("*.pnml"))
    ref_shipped = run_reference(python, files, args.reference_budget) \
        if python is not None and files else {}
    by_file = {Path(r["file"]).name: r for r in ref_shipped.get("results", [])}
    for path in files:
        (net,) = read_pnml(path.read_bytes())
        ours = explore(net).num_states
        theirs = by_file.get(path.name, {}).get("markings")
        shipped.append({"net": net.name, "markings": ours, "reference_markings": theirs,
                        "agree": None if theirs is None else theirs == ours})
    print(json.dumps({
        "benchmark": "checker state-space exploration, k parallel binary branches",
        "python": platform.python_version(), "machine": platform.machine(),
        "reference": ref_shipped.get("pm4py") and f"pm4py {ref_shipped['pm4py']}",
        "budget_seconds": args.budget,
        "largest_k_within_budget": max((r["k"] for r in rows if not r["capped"] and (
            args.budget is None or r["explore_seconds"] <= args.budget)), default=None),
        "results": rows, "shipped_nets": shipped}, indent=2))
    disagree = [r for r in rows if r.get("agree") is False] + \
        [s for s in shipped if s["agree"] is False]
    return 1 if disagree else 0


if __name__ == "__main__":
    sys.exit(main())
