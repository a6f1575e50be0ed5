"""`rulelang review RULES -o DIR`: the static review site (open DIR/index.html)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rulelang.cli import errors


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "review", help="write a static HTML review site of the nets", description=__doc__)
    p.add_argument("inputs", nargs="+", type=Path, metavar="RULES_OR_NETS",
                   help="rule files/folders (compiled in memory) or compiled nets")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    p.add_argument("--sources", type=Path, action="append", default=[], metavar="DIR",
                   help="where to look for the rule sources the nets name (default: the "
                        "current folder and the inputs' parents)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulelang.tools.diagram import load_or_report
    from rulelang.tools.review import build_site, write_site

    if (code := errors.missing([*args.inputs, *args.sources])) is not None:
        return code
    loaded = load_or_report(args.inputs)
    if loaded is None:
        return 1
    roots = list(args.sources) + [Path.cwd()]
    roots += [p.resolve().parent for p in args.inputs] + [p.resolve().parent.parent
                                                          for p in args.inputs]
    try:
        site = build_site(loaded.nets, start=loaded.start, source_roots=roots,
                          sources=loaded.sources)
        written = write_site(site, args.output)
    except OSError as exc:
        return errors.fail(args, f"cannot write to {args.output}: {exc.strerror or exc}")
    print(f"wrote {len(written)} pages to {args.output} (open {args.output / 'index.html'})")
    if site.checker_note:
        print(f"note: {site.checker_note}")
    return 1 if loaded.problems else 0
