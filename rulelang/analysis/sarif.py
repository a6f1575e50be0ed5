"""Diagnostics as a SARIF 2.1.0 log, so that CI systems show the checker's findings inline.

Written as plain JSON data (the object model packages add nothing for a one-way export).
A finding on a rule source has a physical location; one on a plain PNML net a logical
location (net, element) plus the net file when known. Witnesses go to the result's property
bag and, one step per firing, to a `codeFlow` so that viewers can step through them: each step
is located at the fired transition (its rule line, or net/transition in the net file).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from rulecore import __version__
from rulecore.diagnostics import Diagnostic, Span
from rulecore.messages import MESSAGES
from rulecore.netmodel import Net

SCHEMA = "https://json.schemastore.org/sarif-2.1.0.json"
# Artifact URIs are relative to their rules root (rulecore.diagnostics.source_name), named by
# a base id (SRCROOT, SRCROOT2, ... one per root); the run's originalUriBaseIds says where
# each root is.
URI_BASE = "SRCROOT"
Bases = dict[str, str]  # artifact name -> its base id
_LEVEL = {"error": "error", "warning": "warning", "note": "note"}


def _template(text: str) -> str:
    """A message template with its {placeholders} shown as <placeholders>."""
    return re.sub(r"\{(\w+)(?:![rsa])?\}", r"<\1>", text)


# The reference for every code is the table in docs/checker.md. SARIF wants an absolute URI
# and the project has no hosted documentation, so it is the file's URI where the docs are
# installed beside the package (a source checkout), and left out elsewhere.
_DOCS = Path(__file__).resolve().parents[2] / "docs" / "checker.md"


def help_uri() -> str | None:
    return _DOCS.as_uri() + "#what-is-checked" if _DOCS.is_file() else None


def _rule(code: str, uri: str | None) -> dict[str, Any]:
    severity, text, help_text = MESSAGES.get(code, ("error", code, None))
    full = _template(text) + (f". {_template(help_text)}." if help_text else ".")
    rule: dict[str, Any] = {
        "id": code,
        "name": "".join(w.capitalize() for w in code.split("-")),
        "shortDescription": {"text": _template(text)},
        "fullDescription": {"text": full},
        "defaultConfiguration": {"level": _LEVEL[severity]},
    }
    if help_text:
        rule["help"] = {"text": _template(help_text)}
    if uri:
        rule["helpUri"] = uri
    return rule


def _artifact(name: str, bases: Bases) -> dict[str, Any]:
    base = bases.get(name)
    return {"uri": name, "uriBaseId": base} if base else {"uri": name}


def _location(span: Span | None, net: str | None, element: str | None,
              files: dict[str, str], bases: Bases) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if span is not None:
        out["physicalLocation"] = {
            "artifactLocation": _artifact(span.file, bases),
            "region": {"startLine": span.line, "startColumn": span.col,
                       "endLine": span.end_line, "endColumn": span.end_col + 1},
        }
    elif net is not None and net in files:
        out["physicalLocation"] = {"artifactLocation": _artifact(files[net], bases)}
    if net is not None:
        name = element or net
        out["logicalLocations"] = [{
            "name": name,
            "fullyQualifiedName": net if element is None else f"{net}/{element}",
            "kind": "module" if element is None else "element",
        }]
    return out


def _locations(d: Diagnostic, files: dict[str, str], bases: Bases) -> dict[str, Any]:
    return _location(d.span, d.net, d.element, files, bases)


Steps = dict[str, dict[str, tuple[str, Span | None]]]  # net -> transition name -> (id, span)


def transition_steps(nets: Iterable[Net]) -> Steps:
    """Where each transition of each net is: its id and its rule line (if compiled)."""
    return {n.name: {t.name: (t.id, None if t.source is None else
                              Span.point(t.source.file, t.source.line, t.source.col))
                     for t in n.transitions} for n in nets}


def _step(d: Diagnostic, name: str, loc: dict[str, Any], files: dict[str, str],
          steps: Steps, bases: Bases) -> dict[str, Any]:
    """One code-flow step: at the fired transition when it is known, else at the finding.
    A witness that spans nets names its firings `net/transition`."""
    net, _, tname = name.rpartition("/") if "/" in name else (d.net or "", "", name)
    where = steps.get(net, {}).get(tname)
    at = _location(where[1], net, where[0], files, bases) if where else loc
    return {"location": {**at, "message": {"text": f"fire {name}"}}}


def _result(d: Diagnostic, index: dict[str, int], files: dict[str, str],
            steps: Steps, bases: Bases) -> dict[str, Any]:
    text = d.message + (f" ({d.help})" if d.help else "")
    result: dict[str, Any] = {
        "ruleId": d.code,
        "ruleIndex": index[d.code],
        "level": _LEVEL[d.severity],
        "message": {"text": text},
    }
    loc = _locations(d, files, bases)
    if loc:
        result["locations"] = [loc]
    props: dict[str, Any] = {}
    if d.witness is not None:
        props["witness"] = list(d.witness)
        flow = [_step(d, name, loc, files, steps, bases) for name in d.witness] if loc else []
        if flow:
            result["codeFlows"] = [{"threadFlows": [{"locations": flow}]}]
    if d.notes:
        props["notes"] = list(d.notes)
    if props:
        result["properties"] = props
    return result


def build_sarif(diags: Iterable[Diagnostic], files: dict[str, str] | None = None,
                nets: Iterable[Net] = (), roots: dict[str, Path] | None = None
                ) -> dict[str, Any]:
    """The SARIF log (data); `files` maps a net name to the PNML file it was read from,
    `nets` are the checked nets (where their transitions are, for the code-flow steps);
    `roots` maps an artifact name (`rules/stop.rl`) to the rules root it is relative to."""
    diags = list(diags)
    files = files or {}
    steps = transition_steps(nets)
    uri = help_uri()
    codes = list(dict.fromkeys(d.code for d in diags))
    index = {c: i for i, c in enumerate(codes)}
    ids: dict[Path, str] = {}
    for root in (roots or {}).values():
        ids.setdefault(root, URI_BASE + (str(len(ids) + 1) if ids else ""))
    bases = {name: ids[root] for name, root in (roots or {}).items()}
    run: dict[str, Any] = {
        "tool": {"driver": {"name": "rulelang check", "version": __version__,
                            "semanticVersion": __version__,
                            "rules": [_rule(c, uri) for c in codes]}},
        "columnKind": "unicodeCodePoints",
        "results": [_result(d, index, files, steps, bases) for d in diags],
    }
    if ids:
        run["originalUriBaseIds"] = {base: {"uri": root.resolve().as_uri() + "/"}
                                     for root, base in ids.items()}
    return {"$schema": SCHEMA, "version": "2.1.0", "runs": [run]}
