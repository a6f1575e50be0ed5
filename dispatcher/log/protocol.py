"""The dispatcher's log protocol: its control and report topics (names, message types), shared
by the node, its clients and every reader of the log, and the one tolerant reader of a
dispatcher log (decoded records and the bundle it ran) that replay, timeline and monitor use."""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dispatcher.engine.heartbeat import HEARTBEAT_TYPE, T_HEARTBEAT

if TYPE_CHECKING:
    from dispatcher.log.mcaplog import LogContents, LogRecord

# JSON has no NaN or infinities; Python's json writes them as bare `NaN`/`Infinity`, which no
# strict reader (a browser's JSON.parse, jq) takes. Records for other tools (the trace, the
# monitor's API) carry them as these strings, so the value is still told apart; only a message
# the car sent can hold one, and the engine always drops it (docs/trace-format.md).
NON_FINITE = {"nan": "NaN", "inf": "Infinity", "-inf": "-Infinity"}


def strict_json(value: Any) -> Any:
    """`value` (nested dicts, lists, scalars) with every non-finite float as its string."""
    if isinstance(value, float) and not math.isfinite(value):
        return NON_FINITE[repr(value)]
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


T_RUN, T_KILL, T_RELOAD = "/rulelang/run", "/rulelang/kill", "/rulelang/reload"
T_STATUS, T_SNAPSHOT = "/rulelang/status", "/rulelang/snapshot"
T_RELOAD_RESULT, T_DROPPED, T_CONFIG = ("/rulelang/reload_result", "/rulelang/dropped",
                                        "/rulelang/config")
# Lifecycle transitions (JSON: {"lifecycle": "activate"|"deactivate", "safe_command": ...}):
# a log record only, so that replay knows which command the node itself sent.
T_LIFECYCLE = "/rulelang/lifecycle"
LIFECYCLE_OWNER = "lifecycle"  # the owner of the kills a deactivation makes (logged requests)
M = "rulelang_msgs/msg/"


def local_name(topic: str) -> str:
    """The name a control-plane topic is made with (by the node, and by the simulated car for
    the heartbeat): relative, so it resolves in the node's namespace (`/rulelang/run` ->
    `rulelang/run`). Logs keep the canonical names."""
    return topic.lstrip("/")

TOPIC_TYPES = {T_RUN: M + "RunRequest", T_KILL: M + "KillRequest", T_RELOAD: M + "ReloadRequest",
               T_STATUS: M + "NetStatus", T_SNAPSHOT: M + "Snapshot",
               T_RELOAD_RESULT: M + "ReloadResult", T_DROPPED: M + "Dropped",
               T_CONFIG: "std_msgs/msg/String", T_HEARTBEAT: HEARTBEAT_TYPE,
               T_LIFECYCLE: "std_msgs/msg/String"}
# Every topic of the dispatcher's own (control plane and reports) starts with this.
INTERNAL_PREFIX = "/rulelang/"


@dataclass(frozen=True, slots=True)
class Entry:
    """One record of a dispatcher log, decoded with the schema the log stores.

    `data` is None when the payload does not decode: the node logs every input as received,
    so a malformed message it dropped (and reported on /rulelang/dropped) is in the log too.
    Every reader skips such a record instead of failing on it."""

    topic: str
    type: str
    log_time_ns: int
    sequence: int
    data: dict[str, Any] | None
    error: str = ""  # why `data` is None


@dataclass(frozen=True, slots=True)
class Config:
    """A /rulelang/config record: the bundle the node ran from then on, and its parameters."""

    log_time_ns: int
    bundle: str  # the bundle folder, absolute, as the node resolved it
    version: str
    params: dict[str, Any]
    raw: dict[str, Any]


class DispatcherLog:
    """A dispatcher log read once: its records in file order, decoded on demand."""

    def __init__(self, path: Path, contents: LogContents) -> None:
        from dispatcher.log.mcaplog import Decoder

        self.path = path
        self.records: list[LogRecord] = contents.records
        self.truncated = contents.truncated
        self.schemas = contents.schemas
        self._decoder = Decoder(contents.schemas)
        self.configs = [c for c in map(config_of, self.entries(only=(T_CONFIG,)))
                        if c is not None]

    @property
    def t0_ns(self) -> int:
        """The log time of its first record (0 for an empty log)."""
        return self.records[0].log_time_ns if self.records else 0

    @property
    def bundle(self) -> str:
        """The bundle the run started with, as the log names it ("" if it does not)."""
        return self.configs[0].bundle if self.configs else ""

    def decode(self, rec: LogRecord) -> Entry:
        from dispatcher.log.mcaplog import LogError

        try:
            data: dict[str, Any] | None = self._decoder.decode(rec.type, rec.data)
            error = ""
        except LogError as exc:
            data, error = None, str(exc)
        return Entry(rec.topic, rec.type, rec.log_time_ns, rec.sequence, data, error)

    def entries(self, *, skip_types: Collection[str] = (),
                only: Collection[str] | None = None) -> Iterator[Entry]:
        """Every record decoded (or marked undecodable), in file order; records of
        `skip_types` are left out undecoded, and with `only` just those topics are read."""
        for rec in self.records:
            if rec.type in skip_types or (only is not None and rec.topic not in only):
                continue
            yield self.decode(rec)



REQUEST_TOPICS = (T_RUN, T_KILL, T_RELOAD)


def accepted_stamps(log: DispatcherLog) -> dict[str, int]:
    """Per key id, the newest request stamp a dispatcher accepted, as its log records it: the
    node logs a request only once it is authorised (a refused one is a drop record), so these
    are exactly the stamps its replay guard held. Its own start and lifecycle requests carry
    no key and are left out."""
    newest: dict[str, int] = {}
    for e in log.entries(only=REQUEST_TOPICS):
        data = e.data or {}
        key_id = str(data.get("key_id") or "")
        if key_id:
            stamp = int(data.get("stamp_ns") or 0)
            newest[key_id] = max(stamp, newest.get(key_id, stamp))
    return newest


def config_of(entry: Entry) -> Config | None:
    """The configuration a /rulelang/config entry records (None if it is not readable JSON)."""
    text = entry.data.get("data") if entry.data is not None else None
    try:
        value = json.loads(text) if isinstance(text, str) else None
    except ValueError:
        value = None
    if not isinstance(value, dict):
        return None
    params = value.get("params")
    return Config(entry.log_time_ns, str(value.get("bundle") or ""),
                  str(value.get("version") or ""),
                  params if isinstance(params, dict) else {}, value)


def read_dispatcher_log(path: str | Path) -> DispatcherLog:
    """A dispatcher log (bag folder or .mcap file); a cut file is read up to the cut.
    Raises `mcaplog.LogError` only when there is no readable log at `path`."""
    from dispatcher.log.mcaplog import read_log

    return DispatcherLog(Path(path), read_log(path))
