"""The one `Diagnostic` type every stage reports with, and its rendering.

Stages *collect* diagnostics (a `Sink`) instead of raising at the first problem; the texts
live in `rulecore.messages`, keyed by a stable code that tests assert on.
"""

from __future__ import annotations

import difflib
import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

Severity = Literal["error", "warning", "note"]


@dataclass(frozen=True, slots=True)
class Span:
    """A region of a source file, 1-based, `end_*` exclusive of nothing (last column)."""

    file: str
    line: int
    col: int
    end_line: int
    end_col: int

    @staticmethod
    def point(file: str, line: int, col: int, length: int = 1) -> Span:
        return Span(file, line, col, line, col + max(length, 1) - 1)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}:{self.col}"


@dataclass(frozen=True, slots=True)
class Diagnostic:
    code: str
    severity: Severity
    message: str
    span: Span | None = None
    help: str | None = None
    net: str | None = None
    # For checker findings: where in a net (place/transition id) and a witness firing
    # sequence (transition names) that shows the problem.
    element: str | None = None
    witness: tuple[str, ...] | None = None
    notes: tuple[str, ...] = field(default=())
    # The file a diagnostic without a span is about (a missing path, a stale net file).
    file: str | None = None

    @property
    def location(self) -> str:
        if self.span is not None:
            return str(self.span)
        parts = [p for p in (self.file, self.net, self.element) if p]
        return ":".join(parts) or "<unknown>"

    def to_json(self) -> dict[str, Any]:
        return {
            "code": self.code,
            "severity": self.severity,
            "net": self.net,
            "message": self.message,
            "location": None if self.span is None else {
                "file": self.span.file, "line": self.span.line, "col": self.span.col,
                "end_line": self.span.end_line, "end_col": self.span.end_col},
            "element": self.element,
            "help": self.help,
            "witness": None if self.witness is None else list(self.witness),
        }


class Sink:
    """Collects diagnostics for a run; a stage appends, the caller decides what to do."""

    def __init__(self) -> None:
        self.items: list[Diagnostic] = []

    def add(self, diag: Diagnostic) -> None:
        self.items.append(diag)

    def extend(self, diags: Iterable[Diagnostic]) -> None:
        self.items.extend(diags)

    @property
    def errors(self) -> list[Diagnostic]:
        return [d for d in self.items if d.severity == "error"]

    @property
    def has_errors(self) -> bool:
        return any(d.severity == "error" for d in self.items)


def did_you_mean(word: str, candidates: Iterable[str]) -> str | None:
    """The closest candidate to a misspelt name, if one is close enough."""
    close = difflib.get_close_matches(word, sorted(set(candidates)), n=1, cutoff=0.6)
    return close[0] if close else None


# --------------------------------------------------------------------------- rendering


def source_root(path: Path) -> Path:
    """The rules root of a rule (or net) file: the folder holding its folder (for
    `rules/stop.rl`, the project). Every path the tools write is relative to it."""
    return path.resolve().parent.parent


def source_name(path: Path) -> str:
    """How every output names a rule or net file: relative to its rules root
    (`rules/stop.rl`), the same from any working folder, so PNML, manifests, hashes, bundle
    versions and SARIF do not depend on where a command ran."""
    resolved = path.resolve()
    return f"{resolved.parent.name}/{resolved.name}" if resolved.parent.name else resolved.name


class SourceCache:
    """Reads each source file once, for excerpts."""

    def __init__(self, texts: dict[str, str] | None = None) -> None:
        self._texts: dict[str, list[str]] = {k: v.splitlines() for k, v in (texts or {}).items()}

    def line(self, file: str, line: int) -> str | None:
        if file not in self._texts:
            try:
                self._texts[file] = Path(file).read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError):
                self._texts[file] = []
        lines = self._texts[file]
        return lines[line - 1] if 0 < line <= len(lines) else None


def render(diag: Diagnostic, sources: SourceCache | None = None) -> str:
    """ruff-like text: `file:line:col: severity[code] message`, caret excerpt, help, witness."""
    sources = sources or SourceCache()
    head = f"{diag.location}: {diag.severity}[{diag.code}] {diag.message}"
    out = [head]
    span = diag.span
    if span is not None:
        text = sources.line(span.file, span.line)
        if text is not None:
            gutter = " " * len(str(span.line))
            width = (span.end_col - span.col + 1) if span.end_line == span.line else len(text)
            width = max(1, min(width, max(1, len(text) - span.col + 1)))
            caret_pad = "".join("\t" if ch == "\t" else " " for ch in text[: span.col - 1])
            out += [f"{gutter} |", f"{span.line} | {text}", f"{gutter} | {caret_pad}{'^' * width}"]
    if diag.witness is not None:
        seq = " -> ".join(diag.witness) if diag.witness else "(the initial marking)"
        out.append(f"  = witness: {seq}")
    for note in diag.notes:
        out.append(f"  = note: {note}")
    if diag.help:
        out.append(f"  = help: {diag.help}")
    return "\n".join(out)


def render_all(diags: Iterable[Diagnostic], sources: SourceCache | None = None) -> str:
    sources = sources or SourceCache()
    diags = list(diags)
    body = "\n\n".join(render(d, sources) for d in diags)
    errors = sum(d.severity == "error" for d in diags)
    warnings = sum(d.severity == "warning" for d in diags)
    summary = f"{errors} error{'s' if errors != 1 else ''}, {warnings} warning" \
              f"{'s' if warnings != 1 else ''}"
    return f"{body}\n\n{summary}" if body else summary


def render_json(diags: Iterable[Diagnostic]) -> str:
    return json.dumps([d.to_json() for d in diags], indent=2)
