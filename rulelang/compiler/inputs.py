"""What the paths of a command line hold, rules or nets: the one loader behind `check`,
`diagram`, `review`, `timeline` and `monitor`. A folder holds rule files (`*.rl`, compiled)
and/or net files (`*.pnml`, read with the bounded reader); a file is one or the other by its
suffix; a missing path or an empty folder is a diagnostic, never an exception."""

from __future__ import annotations

from pathlib import Path

from rulecore.diagnostics import Diagnostic, Span
from rulecore.manifest import MANIFEST, ManifestError, read_manifest
from rulecore.messages import make
from rulecore.netmodel import Net
from rulecore.pnml import DEFAULT_LIMITS, PnmlError, ReadLimits, read_limited, read_pnml

RULE_SUFFIX, NET_SUFFIX = ".rl", ".pnml"


def split_inputs(paths: list[Path], diagnostics: list[Diagnostic], *,
                 prefer_nets: bool = False) -> tuple[list[Path], list[Path]]:
    """(rule paths to compile, net files to read). A folder gives both its rules and its
    nets; with `prefer_nets`, a folder holding nets gives only those (a compiled folder
    beside its rules is drawn as compiled)."""
    rules: list[Path] = []
    nets: list[Path] = []
    for p in paths:
        if p.is_dir():
            found_rules = sorted(p.glob(f"*{RULE_SUFFIX}"))
            found_nets = sorted(p.glob(f"*{NET_SUFFIX}"))
            if found_rules and not (prefer_nets and found_nets):
                rules.append(p)
            nets += found_nets
            if found_nets and (p / MANIFEST).exists():
                _check_manifest(p, diagnostics)
            if not found_rules and not found_nets:
                diagnostics.append(make("no-input", None, path=str(p)))
        elif p.exists():  # a file; a FIFO or device is refused when read, not waited on
            (rules if p.suffix == RULE_SUFFIX and p.is_file() else nets).append(p)
        else:
            diagnostics.append(make("io-error", None, path=str(p),
                                    message="no such file or folder"))
    return rules, nets


def _check_manifest(folder: Path, diagnostics: list[Diagnostic]) -> None:
    """A compiled folder's manifest must be readable: the dispatcher loads nothing from a
    folder whose manifest it cannot read, so a check that passed it would be a false pass."""
    try:
        read_manifest(folder)
    except ManifestError as exc:
        diagnostics.append(make("manifest-unreadable", Span.point(str(folder / MANIFEST), 1, 1),
                                dir=str(folder), reason=str(exc)))


def folder_limits(folder: Path) -> ReadLimits:
    """The reader limits a compiled folder's manifest declares (the defaults without one, or
    with one that cannot be read: `_check_manifest` reports that)."""
    try:
        return read_manifest(folder).limits if (folder / MANIFEST).exists() else DEFAULT_LIMITS
    except ManifestError:
        return DEFAULT_LIMITS


def read_net_file(path: Path, diagnostics: list[Diagnostic],
                  limits: ReadLimits | None = None) -> list[Net]:
    """The nets of one PNML file (bounded read, safe parser); [] with a diagnostic if not.
    Read within `limits`, by default those of the manifest beside it."""
    limits = folder_limits(path.parent) if limits is None else limits
    try:
        return read_pnml(read_limited(path, limits.max_bytes), limits=limits)
    except OSError as exc:
        diagnostics.append(make("io-error", None, path=str(path),
                                message=str(exc.strerror or exc)))
    except PnmlError as exc:
        span = Span.point(str(path), exc.line, 1) if exc.line else None
        diagnostics.append(make("unreadable-net", span, file=str(path), message=exc.message,
                                element=exc.where or None, notes=(f"code: {exc.code}",)))
    return []
