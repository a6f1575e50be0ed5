"""Usage and I/O errors of every subcommand: one wording and one exit code.

Exit codes (README): 0 success, 1 errors in the input (diagnostics, findings, a refused
bundle), 2 usage or I/O errors. A path on the command line that does not exist is an I/O
error in every command, reported as the compiler reports it (`PATH: error[io-error] ...`);
any other usage or I/O error reads `rulelang COMMAND: error: MESSAGE`, argparse's own style.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable
from pathlib import Path

from rulecore.diagnostics import render, render_all
from rulecore.errors import INPUT_ERRORS, OK, USAGE_OR_IO, RulelangError
from rulecore.messages import make

__all__ = ["INPUT_ERRORS", "OK", "USAGE_OR_IO", "fail", "missing", "report", "warn"]


def _name(args: argparse.Namespace) -> str:
    command = getattr(args, "command", None)
    return f"rulelang {command}" if command else "rulelang"


def fail(args: argparse.Namespace, message: str, code: int = USAGE_OR_IO) -> int:
    """Say what went wrong on stderr; the exit code to return (2 unless told)."""
    print(f"{_name(args)}: error: {message}", file=sys.stderr)
    return code


def report(args: argparse.Namespace, exc: RulelangError) -> int:
    """An error of the product (rulecore/errors.py) a command did not handle itself: its
    diagnostics when it has them (file:line:col), else its text; its exit code."""
    diagnostics = exc.diagnostics()
    if diagnostics:
        print("\n\n".join(render(d) for d in diagnostics), file=sys.stderr)
        return exc.exit_code
    return fail(args, str(exc), exc.exit_code)


def warn(args: argparse.Namespace, message: str) -> None:
    print(f"{_name(args)}: warning: {message}", file=sys.stderr)


def missing(paths: Iterable[Path | None]) -> int | None:
    """2, after naming each one, when a path given on the command line does not exist."""
    gone = [make("io-error", None, path=str(p), message="no such file or folder")
            for p in paths if p is not None and not p.exists()]
    if not gone:
        return None
    print(render_all(gone), file=sys.stderr)
    return USAGE_OR_IO
