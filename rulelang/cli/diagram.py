"""`rulelang diagram NETS_OR_RULES -o DIR [--format svg|png|dot]`: one SVG (PNG, or Graphviz
DOT source) per net, plus the hierarchy overview."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.cli import errors

if TYPE_CHECKING:
    from rulelang.tools.diagram import Format


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "diagram", help="draw the nets (SVG, PNG) and which net starts which",
        description=__doc__)
    p.add_argument("inputs", nargs="+", type=Path, metavar="NETS_OR_RULES",
                   help="compiled nets (.pnml files or a folder such as generated_nets/), or "
                        "rule files/folders, compiled in memory")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    p.add_argument("--format", action="append", choices=("svg", "png", "dot"), dest="formats",
                   metavar="{svg,png,dot}",
                   help="what to write (repeatable; default svg): svg, png, or dot, the "
                        "Graphviz source for your own tools")
    p.add_argument("--png", action="store_true", help="also write PNG files")
    p.add_argument("--only-png", action="store_true", help="write PNG files only")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulelang.tools.diagram import load_or_report, write_diagrams

    if (code := errors.missing(args.inputs)) is not None:
        return code
    loaded = load_or_report(args.inputs)
    if loaded is None:
        return 1
    formats: list[Format] = ["png"] if args.only_png else (["svg", "png"] if args.png
                                                           else ["svg"])
    if args.formats:
        formats = list(dict.fromkeys(args.formats + (["png"] if args.png else [])))
    try:
        written = write_diagrams(loaded.nets, args.output, formats, start=loaded.start)
    except OSError as exc:
        return errors.fail(args, f"cannot write to {args.output}: {exc.strerror or exc}")
    print(f"wrote {len(written)} files for {len(loaded.nets)} nets to {args.output}")
    return 1 if loaded.problems else 0
