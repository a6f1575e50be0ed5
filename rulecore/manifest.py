"""The nets folder's manifest.json: its name, format and the one reader (loader, deploy,
diagrams and review read it through `read_manifest`; the compiler writes it)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rulecore.errors import InputError
from rulecore.pnml import DEFAULT_LIMITS, PnmlError, ReadLimits, read_limited

MANIFEST = "manifest.json"
MANIFEST_FORMAT = 1
# A 2,000-behaviour bundle's manifest is about 1 MB (one entry per net, with its parameters).
MAX_MANIFEST_BYTES = 16 * 1024 * 1024


class ManifestError(InputError, ValueError):
    """A manifest that is missing, too large, not JSON or not a format-1 manifest."""


@dataclass(frozen=True)
class Manifest:
    """A read and validated manifest: `data` its exact bytes (what versions hash)."""

    data: bytes
    content: dict[str, Any]
    start: list[str] = field(default_factory=list)
    events: dict[str, tuple[str, str]] = field(default_factory=dict)  # name -> (topic, type)
    commands: dict[str, tuple[str, str]] = field(default_factory=dict)
    # How large a net file of this bundle the readers accept (`limits`, rulecore.pnml).
    limits: ReadLimits = DEFAULT_LIMITS

    @property
    def nets(self) -> list[Any]:
        """The net entries as written (each checked by whoever loads the net it names)."""
        nets: list[Any] = self.content["nets"]
        return nets

    @property
    def element_kinds(self) -> list[str]:
        """The element kinds the rules' interface declares (empty: it declares none)."""
        kinds = self.content.get("element_kinds", [])
        return [k for k in kinds if isinstance(k, str)] if isinstance(kinds, list) else []

    @property
    def monitors(self) -> dict[str, list[str]]:
        """Declared monitor -> the events it answers with (empty: none declared)."""
        raw = self.content.get("monitors", [])
        if not isinstance(raw, list):
            return {}
        return {m["name"]: [a for a in m.get("answers", []) if isinstance(a, str)]
                for m in raw if isinstance(m, dict) and isinstance(m.get("name"), str)
                and isinstance(m.get("answers", []), list)}

    @property
    def files(self) -> list[str]:
        """The file names the entries give (not yet checked to be plain names)."""
        return [e["file"] for e in self.nets
                if isinstance(e, dict) and isinstance(e.get("file"), str)]


def _interface(raw: Any, what: str) -> dict[str, tuple[str, str]]:
    if raw is None:
        return {}
    if not isinstance(raw, list):
        raise ManifestError(f"{what!r} must be a list")
    out: dict[str, tuple[str, str]] = {}
    for item in raw:
        if not (isinstance(item, dict) and all(isinstance(item.get(k), str)
                                               for k in ("name", "topic", "type"))):
            raise ManifestError(f"every entry of {what!r} needs string name, topic and type")
        out[item["name"]] = (item["topic"], item["type"])
    return out


def read_manifest(directory: Path) -> Manifest:
    """The manifest of a nets folder, read with a size limit (never blocks on a FIFO)."""
    path = directory / MANIFEST
    try:
        data = read_limited(path, MAX_MANIFEST_BYTES)
    except OSError as exc:
        raise ManifestError(f"{MANIFEST}: {exc.strerror or exc}") from None
    except PnmlError as exc:
        raise ManifestError(f"{MANIFEST}: {exc.message}") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ManifestError(f"{MANIFEST} is larger than {MAX_MANIFEST_BYTES} bytes")
    try:
        content = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ManifestError(f"{MANIFEST} is not valid JSON ({exc})") from None
    if not isinstance(content, dict) or content.get("format") != MANIFEST_FORMAT:
        raise ManifestError(f"{MANIFEST} is not a format-{MANIFEST_FORMAT} rulelang manifest")
    if not isinstance(content.get("nets"), list):
        raise ManifestError(f"{MANIFEST} has no list of nets")
    start = content.get("start", [])
    if not (isinstance(start, list) and all(isinstance(s, str) for s in start)):
        raise ManifestError(f"{MANIFEST}: 'start' must be a list of net names")
    try:
        limits = ReadLimits.from_json(content.get("limits"))
    except ValueError as exc:
        raise ManifestError(f"{MANIFEST}: {exc}") from None
    return Manifest(data, content, list(start), _interface(content.get("events"), "events"),
                    _interface(content.get("commands"), "commands"), limits)
