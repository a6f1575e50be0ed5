"""`rulelang timeline LOG_OR_TRACE -o plot.png`: the run timeline figure (PNG or SVG) of a
simulation trace or a dispatcher log: events by module, marked states, commanded speed."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.cli import errors

if TYPE_CHECKING:
    from rulecore.netmodel import Net


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "timeline", help="draw the timeline of a run (trace or dispatcher log)",
        description=__doc__)
    p.add_argument("run", type=Path, metavar="LOG_OR_TRACE",
                   help="a trace (`rulelang simulate --format jsonl`) or a dispatcher log "
                        "(MCAP bag folder or .mcap file)")
    p.add_argument("-o", "--output", type=Path, required=True,
                   help="the figure: .png or .svg")
    p.add_argument("--nets", type=Path, metavar="DIR",
                   help="the compiled nets, to name the events (default: the trace's own "
                        "nets folder, else ./generated_nets)")
    p.set_defaults(func=run)


def find_nets(explicit: Path | None, from_run: str) -> tuple[list[Net], list[str]]:
    """The nets to name a run's events with (and the monitor to draw): the folder given, else
    the run's own (a trace's nets folder, a log's bundle), else ./generated_nets; with the
    problems found, which always say so when no nets were found."""
    from rulelang.tools.diagram import load_nets

    if explicit is not None:
        if not explicit.is_dir():
            return [], [f"{explicit}: no such folder"]
        loaded = load_nets([explicit])
        return loaded.nets, loaded.problems
    problems: list[str] = []
    if from_run:
        if Path(from_run).is_dir():
            loaded = load_nets([Path(from_run)])
            return loaded.nets, loaded.problems
        problems.append(f"the run names its nets at {from_run}, which is not a folder here")
    default = Path("generated_nets")
    if default.is_dir():
        if problems:
            problems.append(f"using ./{default} instead (pass --nets to choose)")
        loaded = load_nets([default])
        return loaded.nets, problems + loaded.problems
    where = "" if from_run else " (the run does not name them)"
    problems.append(f"no nets found{where} and no ./{default}: events are not named and "
                    "no diagram is drawn; pass --nets DIR")
    return [], problems


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulelang.tools.timeline import build_timeline, read_run, render_timeline

    if args.output.suffix not in (".png", ".svg"):
        return errors.fail(args, "the output must end in .png or .svg")
    if (code := errors.missing([args.run, args.nets])) is not None:
        return code
    first = read_run(args.run)  # once without nets: learn where its nets are
    nets, problems = find_nets(args.nets, first.nets_dir)
    for problem in problems:
        errors.warn(args, problem)
    runlog = read_run(args.run, nets) if nets else first
    if not runlog.items:
        return errors.fail(args, f"{args.run}: no messages, commands or status records in it",
                           errors.INPUT_ERRORS)
    timeline = build_timeline(runlog, nets)
    try:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        render_timeline(timeline, args.output)
    except OSError as exc:
        return errors.fail(args, f"cannot write {args.output}: {exc.strerror or exc}")
    note = " (the log is cut: a crashed dispatcher; drawn up to the cut)" \
        if runlog.truncated else ""
    print(f"wrote {args.output}: {len(runlog.messages)} messages, {len(runlog.commands)} "
          f"commands, {len(runlog.changes)} changes over {runlog.end:.1f} s{note}")
    return 0
