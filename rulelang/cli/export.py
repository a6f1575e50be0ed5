"""`rulelang export NETS_OR_RULES -o DIR [--format pm4py]`: the nets in the flavour another
Petri-net tool reads (PM4Py: with its `<finalmarkings>`); docs/pnml-extension.md."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from rulelang.cli import errors


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "export", help="write the nets for another Petri-net tool (PM4Py)", description=__doc__)
    p.add_argument("inputs", nargs="+", type=Path, metavar="NETS_OR_RULES",
                   help="compiled nets (.pnml files or a folder such as generated_nets/), or "
                        "rule files/folders, compiled in memory")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="DIR")
    p.add_argument("--format", choices=("pm4py",), default="pm4py",
                   help="pm4py: ISO PNML plus PM4Py's <finalmarkings> (not ISO any more)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulecore.diagnostics import SourceCache, render_all
    from rulelang.tools.export import export_nets, write_export

    if (code := errors.missing(args.inputs)) is not None:
        return code
    exported = export_nets(args.inputs, args.format)
    if exported.diagnostics:
        print(render_all(exported.diagnostics, SourceCache(exported.sources)), file=sys.stderr)
    failed = any(d.severity == "error" for d in exported.diagnostics)
    if not exported.files:
        return 1
    try:
        written = write_export(exported, args.output)
    except OSError as exc:
        return errors.fail(args, f"cannot write to {args.output}: {exc.strerror or exc}")
    print(f"wrote {len(written)} {args.format} net files to {args.output}")
    return 1 if failed else 0
