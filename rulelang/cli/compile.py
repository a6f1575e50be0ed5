"""`rulelang compile`: rule files to PNML nets and a manifest, or check that a folder is current."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rulelang.cli import errors


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("compile", help="compile rule files into PNML nets",
                       description="Compile every rule file (*.rl) into one PNML file per net "
                                   "plus manifest.json, the generated selector included.")
    p.add_argument("rules", nargs="+", type=Path, help="rule files or folders of rule files")
    group = p.add_mutually_exclusive_group(required=True)
    group.add_argument("-o", "--output", type=Path, metavar="OUT_DIR",
                       help="folder to write the nets into")
    group.add_argument("--check", type=Path, metavar="OUT_DIR",
                       help="exit 1, naming the files, if OUT_DIR is not exactly what the rules "
                            "compile to")
    p.add_argument("--format", choices=("text", "json"), default="text",
                   help="how to print diagnostics")
    p.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulecore.diagnostics import SourceCache, render_all, render_json
    from rulecore.messages import make
    from rulelang.compiler.compile import compile_paths
    from rulelang.compiler.layout import DiagramError
    from rulelang.compiler.output import build_output, compare_output, write_output

    if args.check is not None and (code := errors.missing([args.check])) is not None:
        return code
    result = compile_paths(args.rules)
    diags = result.diagnostics
    out = sys.stdout
    if diags:
        text = render_json(diags) if args.format == "json" else render_all(
            diags, SourceCache(result.sources))
        print(text, file=sys.stderr if args.format == "text" else out)
    if not result.ok:
        return 2 if all(d.code in ("io-error", "no-rules") for d in result.diagnostics
                        if d.severity == "error") else 1
    problems: list[str] = []
    try:
        files = build_output(result, problems)
    except DiagramError as exc:
        print(render_all([make("layout-failed", None, reason=str(exc))]), file=sys.stderr)
        return 2
    for reason in problems:  # laid out in layers instead: the compile goes on
        print(render_all([make("layout-fallback", None, reason=reason)]), file=sys.stderr)
    if args.check is not None:
        diffs = compare_output(files, args.check)
        rules = " ".join(str(r) for r in args.rules)
        stale = [make("generated-stale", None, file=f, why=why, rules=rules, out=args.check)
                 for f, why in diffs]
        if stale:
            print(render_all(stale), file=sys.stderr)
            return 1
        if not args.quiet:
            print(f"{args.check} is up to date ({len(files) - 1} nets)", file=out)
        return 0
    try:
        changed = write_output(files, args.output)
    except OSError as exc:
        print(render_all([make("io-error", None, path=str(args.output),
                                  message=exc.strerror or str(exc))]), file=sys.stderr)
        return 2
    if not args.quiet:
        for net in result.nets:
            print(f"{net.name:<16} {net.kind:<10} {len(net.places):>3} places "
                  f"{len(net.transitions):>3} transitions  <- {net.source_file or '(generated)'}",
                  file=out)
        print(f"{args.output}: {len(changed)} file(s) changed" if changed
              else f"{args.output}: up to date", file=out)
    return 0
