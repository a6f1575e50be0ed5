"""`rulelang log repair LOG -o OUT`: an indexed, summarised copy of a dispatcher log cut by a crash."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("log", help="dispatcher logs: repair a log cut by a crash",
                       description="The dispatcher writes its log unchunked and flushed per "
                                   "record, so a SIGKILL loses nothing acknowledged, but a cut "
                                   "file has no summary or index: `rulelang log repair` writes "
                                   "a valid chunked, indexed copy with a current metadata.yaml "
                                   "that mcap's indexed reader, rosbags and ros2 bag open.")
    ls = p.add_subparsers(dest="log_command", metavar="ACTION")
    rep = ls.add_parser("repair", help="write an indexed copy of a (cut) log")
    rep.add_argument("log", type=Path, help="the log folder (or its .mcap file)")
    rep.add_argument("-o", "--out", type=Path, required=True, help="a new folder for the copy")
    rep.set_defaults(func=run_repair)

    def usage(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=usage)


def run_repair(args: argparse.Namespace) -> int:
    from dispatcher.log.mcaplog import repair

    contents = repair(args.log, args.out)
    state = "cut by a crash" if contents.truncated else "complete"
    print(f"{len(contents.records)} records of {len(contents.topics)} topics ({state}) "
          f"written to {args.out}")
    return 0
