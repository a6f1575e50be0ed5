"""The figure of one closed-loop run: the behaviours' marked states (from the run's log, drawn
as `rulelang timeline` draws them), the speed, and the position along the route with each
situation passed — every violation marked on all three.

Input: a report row of `rulelang drive` (RunResult.to_json with its thinned `samples`) and,
when there is one, the run's MCAP log.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rulelang.tools.diagram import load_nets
from rulelang.tools.timeline import (
    Timeline,
    _draw_speed,  # the timeline's own panels: one visual language for every run figure
    _draw_states,
    build_timeline,
    read_run,
)

VIOLATION = "#c92a2a"
SITUATION = "#5c940d"


def timeline_of(row: dict[str, Any], nets_dir: Path | None = None) -> Timeline:
    """The timeline of the run's log (its commands named by the nets), or one built from the
    samples alone (no log)."""
    log = row.get("log") or ""
    if log and Path(log).exists():
        nets = load_nets([nets_dir]).nets if nets_dir is not None else []
        tl = build_timeline(read_run(Path(log), nets), nets)
    else:
        tl = Timeline(row["world"], 0.0, 1.0, [], [], [], [], [], [])
    samples = row.get("samples") or []
    if samples:
        tl.end = max(tl.end, samples[-1][0])
        tl.velocity = [(s[0], s[1]) for s in samples]
    tl.title = f"{row['world']} — {row['mode']}, seed {row['seed']}"
    return tl


def render_drive_figure(row: dict[str, Any], out: Path, nets_dir: Path | None = None) -> None:
    """Draw the run's figure to `out` (PNG or SVG from the suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl = timeline_of(row, nets_dir)
    samples = row.get("samples") or []
    with plt.rc_context({"svg.hashsalt": "rulelang", "svg.fonttype": "none", "font.size": 8,
                         "font.family": "DejaVu Sans"}):
        rows_mid = max(len(tl.nets), 1)
        heights = [rows_mid * 0.42 + 0.3, 1.6, 1.8]
        fig, (mid, speed, pos) = plt.subplots(
            3, 1, sharex=True, figsize=(12, sum(heights) + 0.9),
            gridspec_kw={"height_ratios": heights, "hspace": 0.08})
        outcome = "no violation" if not row["violations"] else \
            f"{len(row['violations'])} violation(s)"
        time = "did not arrive" if row["travel_time"] is None else \
            f"travel time {row['travel_time']:.1f} s"
        fig.suptitle(f"Closed loop: {tl.title} — {outcome}, {time}", fontsize=11, y=0.995)
        _draw_states(mid, tl, fig)
        _draw_speed(speed, tl)
        if samples:
            pos.plot([s[0] for s in samples], [s[2] for s in samples], color="#1864ab",
                     linewidth=1.4, label="position along the route")
        for t, odo, key in row.get("passed") or []:
            pos.plot([t], [odo], marker="o", color=SITUATION, markersize=5)
            pos.annotate(key.split(":")[0], (t, odo), xytext=(3, -10), textcoords="offset points",
                         fontsize=7, color=SITUATION)
        for v in row["violations"]:
            for ax in (mid, speed, pos):
                ax.axvline(v["t"], color=VIOLATION, linewidth=1.0, linestyle="--")
            pos.plot([v["t"]], [v["odometer"]], marker="X", color=VIOLATION, markersize=8)
            pos.annotate(v["kind"], (v["t"], v["odometer"]), xytext=(4, 4),
                         textcoords="offset points", fontsize=7, color=VIOLATION)
        pos.set_ylabel("position (m)")
        pos.set_xlabel("simulated time (s)")
        pos.set_xlim(0.0, tl.end + 0.5)
        for ax in (mid, speed, pos):
            ax.grid(axis="x", color="#dddddd", linewidth=0.6)
            ax.set_axisbelow(True)
        fig.subplots_adjust(left=0.11, right=0.99, top=0.95, bottom=0.06)
        fmt = out.suffix.lstrip(".") or "png"
        fig.savefig(out, format=fmt, dpi=110, metadata={"Date": None} if fmt == "svg" else {})
        plt.close(fig)
