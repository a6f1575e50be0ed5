"""The product's one error hierarchy: every error raised for a user to read derives from `RulelangError`, which carries the exit code a command ends with.

Exit codes (README, every `rulelang` subcommand): 0 success, 1 errors in the input
(diagnostics, findings, a refused bundle), 2 usage or I/O errors. The command line maps these
errors once (rulelang/cli/main.py): the text (or the diagnostics, with file:line:col) on
stderr, the class's exit code, never a traceback. Errors a stage catches itself (a refused
request becomes a drop, a bad net a diagnostic) derive from it too, so there is one place to
look for what the product raises.
"""

from __future__ import annotations

from typing import ClassVar

from rulecore.diagnostics import Diagnostic

OK, INPUT_ERRORS, USAGE_OR_IO = 0, 1, 2
INTERRUPTED = 130  # SIGINT, as a shell reports it


class RulelangError(Exception):
    """An error whose text is for the user; a usage or I/O error unless a subclass says
    otherwise."""

    exit_code: ClassVar[int] = USAGE_OR_IO

    def diagnostics(self) -> list[Diagnostic]:
        """The diagnostics that say what went wrong with a place in a file (none: the text
        says it)."""
        return []


class InputError(RulelangError):
    """Something in the input is wrong (a net, a world, a bundle, a value): exit 1."""

    exit_code: ClassVar[int] = INPUT_ERRORS


class DiagnosticError(InputError):
    """An input error that is one diagnostic (file:line:col, a code and a hint)."""

    def __init__(self, diagnostic: Diagnostic) -> None:
        super().__init__(diagnostic.message)
        self.diagnostic = diagnostic

    def diagnostics(self) -> list[Diagnostic]:
        return [self.diagnostic]


class Interrupted(RulelangError):
    """The program was asked to end (SIGINT/SIGTERM) before it finished."""

    exit_code: ClassVar[int] = INTERRUPTED
