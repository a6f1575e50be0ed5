"""`rulelang lsp`: the language server over stdio, for editors (docs: editors/README.md)."""

from __future__ import annotations

import argparse

from rulelang.cli import errors


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("lsp", help="run the language server (stdio), for editors",
                       description="The rule language's server (Language Server Protocol over "
                                   "stdin/stdout): diagnostics as you type, hover, go to "
                                   "definition, completion, symbols and rename of a state.")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        from rulelang.lsp.server import main
    except ImportError as exc:  # pygls/lsprotocol not installed in this environment
        return errors.fail(args, f"the language server needs pygls and lsprotocol ({exc})")
    main()
    return errors.OK
