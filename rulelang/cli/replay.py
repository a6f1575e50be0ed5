"""`rulelang replay LOG`: re-run a dispatcher log through the engine and print its timeline."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rulelang.cli import errors


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("replay", help="replay a dispatcher log (determinism check, timeline)",
                       description="Re-run the input messages and requests recorded in a "
                                   "dispatcher log (MCAP, rosbag2 layout) through the engine, "
                                   "check that it takes the same decisions (commands and status "
                                   "records), and print the timeline. Exit 0: the same; 1: the "
                                   "decisions differ; 2: the log cannot be replayed.")
    p.add_argument("log", type=Path, help="the log folder (or its .mcap file)")
    p.add_argument("--nets", type=Path, default=None,
                   help="bundle or nets folder to replay with (default: the one the log names)")
    p.add_argument("--format", choices=("text", "json"), default="text")
    p.add_argument("-q", "--quiet", action="store_true", help="only the verdict")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dispatcher.log.replay import render_timeline, replay

    if (code := errors.missing([args.log, args.nets])) is not None:
        return code
    result = replay(args.log, args.nets)
    if args.format == "json":
        print(json.dumps({
            "log": str(result.log), "bundle_version": result.bundle_version,
            "same": result.same, "mismatches": result.mismatches, "inputs": result.inputs,
            "commands": len(result.recorded_commands), "truncated": result.truncated,
            "timeline": [{"t": r.t, "kind": r.kind, "text": r.text} for r in result.timeline],
        }, indent=2))
    else:
        if not args.quiet:
            print(render_timeline(result.timeline))
            print()
        cut = " (the log ends mid-record: read up to the cut" + (
            f"; {result.cut_decisions} decisions of the step it cut are not in it)"
            if result.cut_decisions else ")") if result.truncated else ""
        if result.same:
            print(f"replay of {result.log}: {result.inputs} inputs, "
                  f"{len(result.recorded_commands)} commands, {len(result.recorded_status)} "
                  f"status records: the engine takes the same decisions{cut}")
        else:
            print(f"replay of {result.log}: the decisions differ{cut}")
            for m in result.mismatches:
                print(f"  {m}")
    return 0 if result.same else 1
