"""The compliance report: per situation, the executive beside SUMO's driver and the car
without the executive — violations per km, collisions, travel time — as data (JSON) and as a
table; and the verdict (any violation or collision of the executive fails)."""

from __future__ import annotations

from collections import defaultdict
from typing import Any

from dispatcher.sim.sumo.loop import MODES

COLUMNS = {"executive": "executive", "sumo": "SUMO driver", "no_executive": "no executive"}
GOAL_TIME_RATIO = 1.3  # the executive's travel time within 1.3x SUMO's driver


def build_report(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Rows (RunResult.to_json or errors) -> the report document."""
    groups: dict[str, dict[str, list[dict[str, Any]]]] = defaultdict(lambda: defaultdict(list))
    errors = [r for r in rows if "error" in r]
    for r in rows:
        if "error" not in r:
            groups[r["situation"]][r["mode"]].append(r)
    situations: dict[str, Any] = {}
    for name in sorted(groups):
        situations[name] = {m: _summary(groups[name].get(m, [])) for m in MODES}
        ex, peer = situations[name]["executive"], situations[name]["sumo"]
        ratio = (ex["travel_time"] / peer["travel_time"]
                 if ex["travel_time"] and peer["travel_time"] else None)
        situations[name]["time_ratio"] = None if ratio is None else round(ratio, 3)
        situations[name]["legs"] = {m: _legs(groups[name].get(m, [])) for m in MODES}
    ex_rows = [r for r in rows if r.get("mode") == "executive" and "error" not in r]
    total = _summary(ex_rows)
    peer_total = _summary([r for r in rows if r.get("mode") == "sumo" and "error" not in r])
    ratio = (total["travel_time"] / peer_total["travel_time"]
             if total["travel_time"] and peer_total["travel_time"] else None)
    return {"situations": situations, "runs": rows, "errors": errors,
            "world_diagnostics": world_diagnostics(rows),
            "executive": total, "sumo": peer_total,
            "time_ratio": None if ratio is None else round(ratio, 3),
            "passed": not errors and total["violations"] == 0 and total["collisions"] == 0,
            "goal": {"violations": 0, "collisions": 0, "time_ratio": GOAL_TIME_RATIO,
                     "met": (not errors and total["violations"] == 0
                             and total["collisions"] == 0 and ratio is not None
                             and ratio <= GOAL_TIME_RATIO)}}


def world_diagnostics(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The world-* notes of the runs (what the map could not say about a route), each once
    with the runs that met it."""
    seen: dict[tuple[str, str, str], dict[str, Any]] = {}
    for r in rows:
        for d in r.get("diagnostics", []):
            key = (d["code"], d["file"], d["sumo_id"])
            entry = seen.setdefault(key, {**d, "runs": 0})
            entry["runs"] += 1
    return [seen[k] for k in sorted(seen)]


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    km = sum(r["distance"] for r in runs) / 1000.0
    violations = [v for r in runs for v in r["violations"] if v["kind"] != "collision"]
    kinds: dict[str, int] = defaultdict(int)
    for v in violations:
        kinds[v["kind"]] += 1
    times = [r["travel_time"] for r in runs if r["travel_time"] is not None]
    passed = sum(len(r.get("passed", [])) for r in runs)
    told = sum(len({p[2] for p in r.get("passed", [])} & set(r.get("told", [])))
               for r in runs)
    return {"runs": len(runs), "km": round(km, 3), "violations": len(violations),
            # the elements the route passed, and of them those the executive was told about
            # before (only the executive's runs are told anything)
            "elements_passed": passed, "elements_told": told,
            "violations_per_km": round(len(violations) / km, 3) if km else 0.0,
            "by_kind": dict(sorted(kinds.items())),
            "collisions": sum(r["collisions"] for r in runs),
            "arrived": sum(1 for r in runs if r["arrived"]),
            "travel_time": round(sum(times) / len(times), 2) if times else None}


def _legs(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Mean seconds per leg of the route (up to each element's line, then the destination)
    and of them standing, over the runs that arrived; legs in route order."""
    order: list[str] = []
    sums: dict[str, list[float]] = {}
    arrived = [r for r in runs if r["arrived"]]
    for r in arrived:
        for leg in r.get("legs", []):
            if leg["to"] not in sums:
                order.append(leg["to"])
                sums[leg["to"]] = [0.0, 0.0]
            sums[leg["to"]][0] += leg["time"]
            sums[leg["to"]][1] += leg["standing"]
    n = max(len(arrived), 1)
    return [{"to": k, "time": round(sums[k][0] / n, 2), "standing": round(sums[k][1] / n, 2)}
            for k in order]


def render_legs(report: dict[str, Any]) -> str:
    """Where the time goes: per situation and leg, the executive's mean seconds (standing)
    beside SUMO's driver's."""
    lines = [f"{'where the time goes':<34}| {'executive s (standing)':<24}| "
             f"{'SUMO driver s (standing)':<24}"]
    for name, row in report["situations"].items():
        legs = row.get("legs", {})
        peer = {leg["to"]: leg for leg in legs.get("sumo", [])}
        for leg in legs.get("executive", []):
            p = peer.get(leg["to"])
            other = f"{p['time']:7.1f} ({p['standing']:5.1f})" if p else "-"
            lines.append(f"{name + ' to ' + leg['to']:<34}| {leg['time']:7.1f} "
                         f"({leg['standing']:5.1f}){'':<9}| {other}")
    return "\n".join(lines)


def render_table(report: dict[str, Any]) -> str:
    """The report as a fixed-width table: a row per situation, three column groups."""
    head = f"{'situation':<16}" + "".join(f"| {COLUMNS[m]:<27}" for m in MODES) + "| time"
    sub = f"{'':<16}" + "".join(f"| {'viol/km':>8} {'coll':>5} {'time s':>8}    " for _ in MODES)
    lines = [head, sub, "-" * len(head)]

    def cells(s: dict[str, Any]) -> str:
        t = "-" if s["travel_time"] is None else f"{s['travel_time']:.1f}"
        return f"| {s['violations_per_km']:>8.2f} {s['collisions']:>5d} {t:>8}    "

    for name, row in report["situations"].items():
        ratio = "-" if row["time_ratio"] is None else f"{row['time_ratio']:.2f}x"
        lines.append(f"{name:<16}" + "".join(cells(row[m]) for m in MODES) + f"| {ratio}")
    lines += ["", render_legs(report)]
    ex = report["executive"]
    kinds = ", ".join(f"{k} {n}" for k, n in ex["by_kind"].items()) or "none"
    ratio = "-" if report["time_ratio"] is None else f"{report['time_ratio']:.2f}x"
    lines += ["", f"executive: {ex['runs']} runs, {ex['km']:.1f} km, {ex['violations']} "
              f"violations ({kinds}), {ex['collisions']} collisions, travel time {ratio} "
              "SUMO's driver"]
    lines.append(f"elements: the executive was told about {ex['elements_told']} of the "
                 f"{ex['elements_passed']} its routes passed")
    for d in report.get("world_diagnostics", []):
        lines.append(f"{d['message']}  [{d['runs']} runs]")
    for e in report["errors"]:
        lines.append(f"error: {e['world']} ({e['mode']}, seed {e['seed']}): {e['error']}")
    lines.append("PASSED" if report["passed"] else "FAILED: the executive violated a rule or "
                 "collided (see the runs in the JSON report)")
    return "\n".join(lines)
