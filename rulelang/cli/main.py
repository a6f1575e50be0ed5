"""The `rulelang` command line: one subcommand per module of this package (`rulelang.cli.check`, ...).

Exit codes, for every subcommand: 0 success (warnings allowed), 1 findings or errors in the
input, 2 usage or I/O errors. Bad input never produces a traceback: an error of the product
(rulecore/errors.py) a subcommand does not handle itself is reported here, once, with the exit
code its class carries.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import Protocol

from rulecore.errors import INTERRUPTED, RulelangError
from rulelang.cli import errors

# Each module defines `register(subparsers)`, which adds its subparser and sets `func`
# (a callable taking the parsed args and returning the exit code). Imported lazily so that
# `rulelang compile` never pays for matplotlib or the engine.
COMMANDS: dict[str, str] = {
    "compile": "rulelang.cli.compile",
    "check": "rulelang.cli.check",
    "diagram": "rulelang.cli.diagram",
    "export": "rulelang.cli.export",
    "review": "rulelang.cli.review",
    "timeline": "rulelang.cli.timeline",
    "monitor": "rulelang.cli.monitor",
    "simulate": "rulelang.cli.simulate",
    "deploy": "rulelang.cli.deploy",
    "replay": "rulelang.cli.replay",
    "drive": "rulelang.cli.drive",
    "keys": "rulelang.cli.keys",
    "log": "rulelang.cli.log",
    # issue 21 (authoring): the scenario suite runner and the language server.
    "test": "rulelang.cli.test",
    "lsp": "rulelang.cli.lsp",
}


class _Command(Protocol):
    def __call__(self, args: argparse.Namespace) -> int: ...


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rulelang", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version",
                        version=f"rulelang {importlib.import_module('rulelang').__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in COMMANDS.items():
        if only is None or only == name:
            importlib.import_module(module).register(sub)
        else:
            sub.add_parser(name, help=f"(see `rulelang {name} --help`)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # Only the chosen subcommand's module is imported.
    chosen = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(chosen if chosen in COMMANDS else None)
    args = parser.parse_args(argv)
    func: _Command | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return func(args)
    except RulelangError as exc:
        return errors.report(args, exc)
    except KeyboardInterrupt:
        return INTERRUPTED
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
