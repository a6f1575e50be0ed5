"""Diagnostics as a SARIF 2.1.0 log, so that CI systems show the checker's findings inline.

Written as plain JSON data (the object model packages add nothing for a one-way export).
A finding on a rule source has a physical location; one on a plain PNML net a logical
location (net, element) plus the net file when known. Witnesses go to the result's property
bag and, one step per firing, to a `codeFlow` so that viewers can step through them.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Any

from rulecore import __version__
from rulecore.diagnostics import Diagnostic
from rulecore.messages import MESSAGES

SCHEMA = "https://json.schemastore.org/sarif-2.1.0.json"
_LEVEL = {"error": "error", "warning": "warning", "note": "note"}


def _template(text: str) -> str:
    """A message template with its {placeholders} shown as <placeholders>."""
    return re.sub(r"\{(\w+)(?:![rsa])?\}", r"<\1>", text)


def _rule(code: str) -> dict[str, Any]:
    severity, text, help_text = MESSAGES.get(code, ("error", code, None))
    rule: dict[str, Any] = {
        "id": code,
        "name": "".join(w.capitalize() for w in code.split("-")),
        "shortDescription": {"text": _template(text)},
        "defaultConfiguration": {"level": _LEVEL[severity]},
    }
    if help_text:
        rule["help"] = {"text": _template(help_text)}
    return rule


def _locations(d: Diagnostic, files: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if d.span is not None:
        out["physicalLocation"] = {
            "artifactLocation": {"uri": d.span.file},
            "region": {"startLine": d.span.line, "startColumn": d.span.col,
                       "endLine": d.span.end_line, "endColumn": d.span.end_col + 1},
        }
    elif d.net is not None and d.net in files:
        out["physicalLocation"] = {"artifactLocation": {"uri": files[d.net]}}
    if d.net is not None:
        name = d.element or d.net
        out["logicalLocations"] = [{
            "name": name,
            "fullyQualifiedName": d.net if d.element is None else f"{d.net}/{d.element}",
            "kind": "module" if d.element is None else "element",
        }]
    return out


def _result(d: Diagnostic, index: dict[str, int], files: dict[str, str]) -> dict[str, Any]:
    text = d.message + (f" ({d.help})" if d.help else "")
    result: dict[str, Any] = {
        "ruleId": d.code,
        "ruleIndex": index[d.code],
        "level": _LEVEL[d.severity],
        "message": {"text": text},
    }
    loc = _locations(d, files)
    if loc:
        result["locations"] = [loc]
    props: dict[str, Any] = {}
    if d.witness is not None:
        props["witness"] = list(d.witness)
        steps = [{"location": {**loc, "message": {"text": f"fire {name}"}}}
                 for name in d.witness] if loc else []
        if steps:
            result["codeFlows"] = [{"threadFlows": [{"locations": steps}]}]
    if d.notes:
        props["notes"] = list(d.notes)
    if props:
        result["properties"] = props
    return result


def build_sarif(diags: Iterable[Diagnostic], files: dict[str, str] | None = None) -> dict[str, Any]:
    """The SARIF log (data); `files` maps a net name to the PNML file it was read from."""
    diags = list(diags)
    files = files or {}
    codes = list(dict.fromkeys(d.code for d in diags))
    index = {c: i for i, c in enumerate(codes)}
    return {
        "$schema": SCHEMA,
        "version": "2.1.0",
        "runs": [{
            "tool": {"driver": {"name": "rulelang check", "version": __version__,
                                "semanticVersion": __version__,
                                "rules": [_rule(c) for c in codes]}},
            "columnKind": "unicodeCodePoints",
            "results": [_result(d, index, files) for d in diags],
        }],
    }
