"""The dispatcher's log: an MCAP file in rosbag2 layout that survives a crash, and its reader.

Layout (what `ros2 bag record -s mcap` writes, so `ros2 bag`, Foxglove and PlotJuggler open
it): a folder `NAME/` holding `NAME_0.mcap` and `metadata.yaml`. Each record is a CDR payload
on a channel `topic` with the schema of its ROS 2 type (`ros2msg` text with nested definitions,
made by the rosbags typestore, which also learns the project's own .msg files).

Crash safety: the dispatcher's writer is *unchunked* and flushes after every record, so a
SIGKILL loses at most the record being written (a chunked writer loses the open chunk;
ROS2_NOTES has the measurement). A simulated run's log (`crash_safe=False`) is written chunked
and indexed as it goes instead: a crashed simulation is run again. `metadata.yaml` is
rewritten at the first record of a topic added (at most once per `METADATA_EVERY_S`: a run
adding 30 topics in its first second rewrote it 30 times, 0.4 s), periodically (the node) and
on close; after a crash its counts are up to one period stale until `regenerate_metadata`
rewrites it from the MCAP (the next dispatcher does at start-up; `ros2 bag reindex` would too),
and our reader ignores it (it reads the MCAP).
Reading tolerates a cut file: the stream reader stops at the cut (`EndOfFile`) and reports
`truncated` instead of failing.

Pure Python (mcap, mcap-ros2-support, rosbags, yaml): no rclpy, so `rulelang replay` runs anywhere.
The writer is used from one thread (the node's executor).
"""

from __future__ import annotations

import fcntl
import os
import re
import struct
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import IO, Any, Self

import yaml
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from rulecore.errors import RulelangError

ROS_DISTRO = "jazzy"
BAG_VERSION = 9  # rosbag2 metadata version of Jazzy
# rosbag2 stores the publisher QoS per channel (rmw enums: history 1 keep_last, reliability
# 1 reliable / 2 best_effort, durability 1 transient_local / 2 volatile); `ros2 bag play`
# offers it again, so a latched topic must be recorded as transient-local.
_RELIABILITY = {"reliable": 1, "best_effort": 2}
_DURABILITY = {"transient_local": 1, "volatile": 2}
LogQos = tuple[str, str, int]  # (reliability, durability, depth), the names of rulecore's Qos
DEFAULT_QOS: LogQos = ("reliable", "volatile", 50)


def qos_yaml(qos: LogQos | None) -> str:
    """rosbag2's `offered_qos_profiles` text of one publisher's QoS."""
    reliability, durability, depth = qos or DEFAULT_QOS
    return (f"- history: 1\n  depth: {int(depth)}\n"
            f"  reliability: {_RELIABILITY.get(reliability, 1)}\n"
            f"  durability: {_DURABILITY.get(durability, 2)}\n"
            "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
            "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n"
            "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n"
            "    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n")


_QOS = qos_yaml(None)


METADATA_EVERY_S = 1.0  # at most one metadata.yaml rewrite per this many seconds of writing


class LogError(RulelangError):
    """A log that cannot be written or read (clear text, no traceback for the user)."""


# --------------------------------------------------------------------------- message definitions


def _msg_dirs() -> list[Path]:
    """Where .msg files of installed packages are: every ament prefix's share/, then the
    project's own interfaces/ (so the source tree works before the package is built)."""
    dirs = [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
            if p]
    dirs.append(Path(sys.prefix) / "rulelang_msgs" / "share")
    dirs.append(Path(__file__).resolve().parents[2] / "interfaces")
    return dirs


_SHARED_DEFS: dict[tuple[str, ...], tuple[Any, dict[str, str], dict[str, str]]] = {}


class MsgDefs:
    """ros2msg schema texts for any ROS 2 type: the rosbags Jazzy store knows the standard
    packages; other types (ours, or any installed package) are registered from their .msg file
    on first use, with the types they nest."""

    def __init__(self) -> None:
        # One type store per process (per set of .msg folders): building one takes ~0.2 s
        # and describing a type ~5 ms, which every log paid again (a drive writes one log
        # per run). The definitions of a type do not change while the folders do not.
        dirs = tuple(str(d) for d in _msg_dirs())
        shared = _SHARED_DEFS.get(dirs)
        if shared is None:
            from rosbags.typesys import Stores, get_typestore

            shared = _SHARED_DEFS[dirs] = (get_typestore(Stores.ROS2_JAZZY), {}, {})
        self._store: Any = shared[0]
        self._cache, self._hashes = shared[1], shared[2]

    def _find_msg_file(self, type_name: str) -> Path | None:
        pkg, _, name = type_name.partition("/msg/")
        for base in _msg_dirs():
            for candidate in (base / pkg / "msg" / f"{name}.msg",):
                if candidate.is_file():
                    return candidate
        return None

    def _register(self, type_name: str, depth: int = 0) -> None:
        from rosbags.typesys import get_types_from_msg

        if depth > 32:
            raise LogError(f"message type {type_name}: nesting too deep")
        path = self._find_msg_file(type_name)
        if path is None:
            raise LogError(f"no definition of message type {type_name!r} is installed")
        types = get_types_from_msg(path.read_text(encoding="utf-8"), type_name)
        self._store.register(types)

    def definition(self, type_name: str) -> str:
        if type_name in self._cache:
            return self._cache[type_name]
        for attempt in range(34):
            try:
                text, _ = self._store.generate_msgdef(type_name, ros_version=2)
                break
            except Exception as exc:  # noqa: BLE001 - rosbags raises several kinds for unknown types
                missing = _missing_type(exc, type_name)
                if missing is None or attempt == 33:
                    raise LogError(f"cannot describe message type {type_name!r}: {exc}") from None
                self._register(missing)
        self._cache[type_name] = str(text)
        return str(text)

    def type_hash(self, type_name: str) -> str:
        """The type's RIHS01 hash (what `ros2 topic info -v` shows and rosbag2 records as
        `type_description_hash`); "" if rosbags cannot compute it."""
        known = self._hashes.get(type_name)
        if known is not None:
            return known
        try:
            self.definition(type_name)
            value = str(self._store.hash_rihs01(type_name))
        except Exception:  # noqa: BLE001 - the hash is a convenience for readers
            value = ""
        self._hashes[type_name] = value
        return value


def _missing_type(exc: Exception, fallback: str) -> str | None:
    """The type rosbags did not know, from its error text (it names it in quotes or plainly)."""
    text = str(exc).strip("'\" ")
    for word in text.replace('"', " ").replace("'", " ").split():
        if "/msg/" in word:
            return word.strip(".,:;")
    return fallback if "/msg/" in fallback else None


# --------------------------------------------------------------------------- writer


def bag_file(bag_dir: Path) -> Path:
    return bag_dir / f"{bag_dir.name}_0.mcap"


_MCAP_MAGIC = b"\x89MCAP0\r\n"  # opens a file, and closes one that was finished


def in_use(bag_dir: Path) -> bool:
    """Whether a live writer holds the log in `bag_dir` (another dispatcher running now)."""
    try:
        with bag_file(bag_dir).open("rb") as fh:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            return False
    except OSError:
        return False


def was_finished(bag_dir: Path) -> bool:
    """Whether the log in `bag_dir` was closed by its writer (a crashed or SIGKILLed writer
    leaves no closing magic). Reads 8 bytes, so any size of log is cheap to ask about."""
    try:
        with bag_file(bag_dir).open("rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < 2 * len(_MCAP_MAGIC):
                return False
            fh.seek(-len(_MCAP_MAGIC), os.SEEK_END)
            return fh.read() == _MCAP_MAGIC
    except OSError:
        return False


@dataclass(slots=True)
class _Topic:
    channel_id: int
    type: str
    count: int = 0
    qos: str = _QOS  # offered_qos_profiles
    type_hash: str = ""


class LogWriter:
    """Appends CDR records to `bag_dir` (created; must not hold a bag already).

    `crash_safe` (the dispatcher's log): unchunked, flushed after every record, indexed at
    close. Without (a simulation's log, `rulelang drive`: a run that crashes is run again),
    the file is written chunked and indexed as it goes, buffered: the same file at close, for
    a third of the cost (no flush per record, no second pass), and a crash loses the open
    chunk."""

    def __init__(self, bag_dir: str | Path, msgdefs: MsgDefs | None = None, *,
                 crash_safe: bool = True) -> None:
        self.dir = Path(bag_dir)
        if self.dir.exists() and any(self.dir.iterdir()):
            raise LogError(f"log folder {str(self.dir)!r} already holds files; "
                           "choose a new folder for each run")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            # Held open for the writer's life; closed in close().
            self._file: IO[bytes] = open(bag_file(self.dir), "wb")  # noqa: SIM115
            # An advisory lock for the writer's life: the kernel drops it when the process
            # dies, so a log that is unclosed *and* unlocked is a crashed writer's (`in_use`).
            fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            raise LogError(f"cannot write the log {str(self.dir)!r}: {exc.strerror}") from None
        self._defs = msgdefs or MsgDefs()
        self.crash_safe = crash_safe
        # Unchunked + no summary rewrite games: every record is final once flushed.
        self._writer = Writer(self._file, use_chunking=not crash_safe)
        self._writer.start(profile="ros2", library="rulelang-dispatcher")
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._first_ns: int | None = None
        self._last_ns = 0
        self._seq = 0
        self._closed = False
        self._metadata_stale = False  # a topic was added since metadata.yaml was written
        self._metadata_at = 0.0
        # (topics, metadata.yaml as text pieces and placeholder numbers, alternating)
        self._template: tuple[int, list[str | int]] | None = None
        self._write_metadata()

    @property
    def path(self) -> Path:
        return bag_file(self.dir)

    def add_topic(self, topic: str, type_name: str, qos: LogQos | None = None) -> None:
        """Declare a topic (done implicitly by `write`) with the QoS it is published or
        heard with (default reliable, volatile); a topic keeps one type."""
        known = self._topics.get(topic)
        if known is not None:
            if known.type != type_name:
                raise LogError(f"topic {topic} is logged as {known.type}, not {type_name}")
            return
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=type_name, encoding="ros2msg",
                data=self._defs.definition(type_name).encode())
            self._schemas[type_name] = schema_id
        offered = qos_yaml(qos)
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding="cdr", schema_id=schema_id,
            metadata={"offered_qos_profiles": offered})
        self._topics[topic] = _Topic(channel_id, type_name, qos=offered,
                                     type_hash=self._defs.type_hash(type_name))
        self._file.flush()
        self._metadata_stale = True
        self._maybe_write_metadata()

    def write(self, topic: str, type_name: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        if self._closed:
            return
        self.add_topic(topic, type_name)
        t = self._topics[topic]
        self._writer.add_message(channel_id=t.channel_id, log_time=log_time_ns, data=data,
                                 publish_time=log_time_ns if publish_time_ns is None
                                 else publish_time_ns, sequence=self._seq)
        if self.crash_safe:
            self._file.flush()
        self._seq += 1
        t.count += 1
        if self._first_ns is None:
            self._first_ns = log_time_ns
        self._last_ns = max(self._last_ns, log_time_ns)
        if self._metadata_stale:
            self._maybe_write_metadata()

    def _maybe_write_metadata(self) -> None:
        if time.monotonic() - self._metadata_at >= METADATA_EVERY_S:
            self._write_metadata()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]
            self._file.close()
            if self.crash_safe:  # otherwise it was written indexed
                self._index_in_place()
        finally:
            self._write_metadata()

    def _index_in_place(self) -> None:
        """At a clean close, the unchunked file becomes a chunked, indexed one with its
        summary (indexed readers seek in it). Written beside it and renamed over it: a crash
        now leaves the finished unchunked file, which every reader opens too."""
        tmp = self.dir / ".indexing"
        try:
            hashes = {name: t.type_hash for name, t in self._topics.items()}
            _write_indexed(read_log(self.path), tmp / self.path.name, hashes)
            os.replace(tmp / self.path.name, self.path)
        except (OSError, LogError) as exc:
            print(f"rulelang log: could not index {self.path}: {exc}", file=sys.stderr)
        finally:
            import shutil

            shutil.rmtree(tmp, ignore_errors=True)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def metadata(self) -> dict[str, Any]:
        """rosbag2's metadata.yaml content (version 9, Jazzy)."""
        return _bag_metadata(self.path.name, self._topics, self._first_ns or 0, self._last_ns)

    def refresh_metadata(self) -> None:
        """Rewrite metadata.yaml with the current counts (the node calls it periodically, so
        after a crash it is at most one period stale)."""
        if not self._closed:
            self._write_metadata()

    def _write_metadata(self) -> None:
        self._metadata_stale, self._metadata_at = False, time.monotonic()
        _write_metadata_file(self.dir, self._metadata_text())

    def _metadata_text(self) -> str:
        """metadata.yaml exactly as yaml.dump writes `metadata()`, from a template with
        placeholders for its numbers, dumped again only when a topic is added. Why not a dump
        each time: the node refreshes the metadata periodically on its executor thread, and
        the dump of ~40 topics takes 5 ms (30-40 ms under load) where filling in the numbers
        takes microseconds."""
        if self._template is None or self._template[0] != len(self._topics):
            self._template = (len(self._topics), _metadata_template(self.path.name,
                                                                    self._topics))
        start = self._first_ns or 0
        numbers = [max(0, self._last_ns - start), start,
                   sum(t.count for t in self._topics.values())]
        numbers += [t.count for _, t in sorted(self._topics.items())]
        return "".join(p if isinstance(p, str) else str(numbers[p]) for p in self._template[1])


# libyaml's dumper where PyYAML has it: the metadata of a dispatcher's ~40 topics takes ~30 ms
# with the pure-Python one and ~5 ms with it, on the executor thread (measured on this machine).
_DUMPER: Any = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


# Placeholders for the numbers of a metadata template: integers no log holds (21 digits; a
# time in ns since 1970 has 19), dumped by YAML like any number and found again by a regex.
_FIRST_PLACEHOLDER = 987_654_321_987_654_321_000
_PLACEHOLDER = re.compile(r"\b(987654321987654321\d{3})\b")


def _metadata_template(name: str, topics: dict[str, _Topic]) -> list[str | int]:
    """metadata.yaml as text pieces and, between them, which number goes there: 0 duration,
    1 start, 2 total count, 3... each topic's count (sorted by topic)."""
    first = _FIRST_PLACEHOLDER
    meta = _bag_metadata(name, {t: _Topic(v.channel_id, v.type, first + 3 + k, v.qos,
                                          v.type_hash)
                                for k, (t, v) in enumerate(sorted(topics.items()))}, 0, 0)
    info = meta["rosbag2_bagfile_information"]
    for where in (info, info["files"][0]):
        where["duration"]["nanoseconds"] = first
        where["message_count"] = first + 2
    info["starting_time"]["nanoseconds_since_epoch"] = first + 1
    info["files"][0]["starting_time"]["nanoseconds_since_epoch"] = first + 1
    pieces: list[str | int] = []
    for k, piece in enumerate(_PLACEHOLDER.split(_dump(meta))):
        pieces.append(int(piece) - first if k % 2 else piece)
    return pieces


def _dump(meta: dict[str, Any]) -> str:
    return yaml.dump(meta, Dumper=_DUMPER, sort_keys=False)


def _write_metadata_file(bag_dir: Path, text: str) -> None:
    # Written beside the MCAP via a temp file + rename, so it is never half-written.
    tmp = bag_dir / ".metadata.yaml.tmp"
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, bag_dir / "metadata.yaml")
    except OSError:
        pass  # the MCAP is the log; the metadata is a convenience for ros2 bag


def regenerate_metadata(bag_dir: str | Path) -> dict[str, Any]:
    """Rewrite the metadata.yaml of a log from its MCAP: every record the file holds, per
    topic (a crashed writer's is up to one refresh stale; the dispatcher that finds such a
    log beside its own calls this). Returns the metadata; raises LogError without a log."""
    d = Path(bag_dir)
    contents = read_log(d)
    defs = MsgDefs()
    topics = {t: _Topic(0, ty, qos=contents.qos.get(t, _QOS), type_hash=defs.type_hash(ty))
              for t, ty in contents.topics.items()}
    for r in contents.records:
        topics[r.topic].count += 1
    times = [r.log_time_ns for r in contents.records]
    meta = _bag_metadata(bag_file(d).name, topics, min(times, default=0), max(times, default=0))
    _write_metadata_file(d, _dump(meta))
    return meta


def _bag_metadata(name: str, topics: dict[str, _Topic], start: int, last: int) -> dict[str, Any]:
    duration = max(0, last - start)
    count = sum(t.count for t in topics.values())
    return {"rosbag2_bagfile_information": {
        "version": BAG_VERSION, "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": topic, "type": t.type, "serialization_format": "cdr",
                                "offered_qos_profiles": t.qos,
                                "type_description_hash": t.type_hash},
             "message_count": t.count}
            for topic, t in sorted(topics.items())],
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [name],
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": {}, "ros_distro": ROS_DISTRO}}


# --------------------------------------------------------------------------- reader


@dataclass(frozen=True, slots=True)
class LogRecord:
    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


@dataclass(slots=True)
class LogContents:
    records: list[LogRecord] = field(default_factory=list)
    # topic -> type, for every channel in the file (also those with no message yet)
    topics: dict[str, str] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)  # type -> ros2msg text
    qos: dict[str, str] = field(default_factory=dict)  # topic -> offered_qos_profiles text
    truncated: bool = False  # the file ends mid-way (a crashed writer): read up to the cut

    def on(self, topic: str) -> list[LogRecord]:
        return [r for r in self.records if r.topic == topic]


def resolve_log(path: str | Path) -> Path:
    """The MCAP file of a log given as the bag folder or the file itself."""
    p = Path(path)
    if p.is_dir():
        files = sorted(p.glob("*.mcap"))
        if not files:
            raise LogError(f"{str(p)!r} holds no .mcap file")
        return files[0]
    if not p.is_file():
        raise LogError(f"no log at {str(p)!r}")
    return p


def read_log(path: str | Path) -> LogContents:
    """Every record of a log, in file order; a cut file is read up to the cut."""
    file = resolve_log(path)
    out = LogContents()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    try:
        with open(file, "rb") as fh:
            for rec in _records(fh, out):
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                    out.schemas[rec.name] = rec.data.decode("utf-8", "replace")
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                    schema = schemas.get(rec.schema_id)
                    out.topics[rec.topic] = schema.name if schema else ""
                    if "offered_qos_profiles" in rec.metadata:
                        out.qos[rec.topic] = rec.metadata["offered_qos_profiles"]
                elif isinstance(rec, Message):
                    ch = channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    out.records.append(LogRecord(ch.topic, out.topics[ch.topic], rec.log_time,
                                                 rec.publish_time, rec.sequence, rec.data))
    except OSError as exc:
        raise LogError(f"cannot read {str(file)!r}: {exc.strerror}") from None
    return out


def _records(fh: IO[bytes], out: LogContents) -> Iterator[object]:
    """The stream reader's records, stopping quietly at a cut (and noting it)."""
    reader = StreamReader(fh, record_size_limit=256 * 1024 * 1024)
    it = iter(reader.records)
    from mcap.records import Footer

    seen_footer = False
    while True:
        try:
            rec = next(it)
        except StopIteration:
            break
        except (McapError, struct.error, EOFError, ValueError, UnicodeDecodeError):
            # mcap raises EndOfFile (a McapError) at a clean cut; a cut inside a record's
            # fields surfaces as struct/decode errors. Either way: the data before is good.
            out.truncated = True
            break
        if isinstance(rec, Footer):
            seen_footer = True
        yield rec
    if not seen_footer:
        out.truncated = True


# --------------------------------------------------------------------------- decoding


class Decoder:
    """CDR payload -> plain dict, using the schema stored in the log itself (so a log stays
    readable by a later version of the project, whatever its message package has become)."""

    def __init__(self, schemas: dict[str, str]) -> None:
        self._schemas = schemas
        self._fns: dict[str, Callable[[bytes], Any]] = {}

    def decode(self, type_name: str, data: bytes) -> dict[str, Any]:
        from mcap_ros2._dynamic import generate_dynamic

        fn = self._fns.get(type_name)
        if fn is None:
            text = self._schemas.get(type_name)
            if text is None:
                raise LogError(f"the log has no schema for {type_name}")
            fn = generate_dynamic(type_name, text)[type_name]
            self._fns[type_name] = fn
        try:
            return _to_plain(fn(data))  # type: ignore[no-any-return]
        except Exception as exc:  # noqa: BLE001 - a corrupt payload: report, never crash
            raise LogError(f"cannot decode a {type_name} record: {exc}") from None


def _to_plain(value: Any) -> Any:
    if isinstance(value, SimpleNamespace) or hasattr(value, "__slots__") and not isinstance(
            value, (str, bytes, int, float, bool)):
        names = getattr(value, "__slots__", None) or list(vars(value))
        return {n: _to_plain(getattr(value, n)) for n in names}
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    if hasattr(value, "tolist"):  # array.array / numpy arrays of numbers
        return value.tolist()
    if isinstance(value, bytes):
        return list(value)
    return value


def encoder(type_name: str, msgdefs: MsgDefs | None = None) -> Callable[[dict[str, Any]], bytes]:
    """dict -> CDR bytes for `type_name`, in pure Python (tests and tools without rclpy)."""
    from mcap_ros2._dynamic import serialize_dynamic

    defs = msgdefs or MsgDefs()
    text = defs.definition(type_name)
    fn = _ENCODERS.get((type_name, text))  # built once per process: parsing it takes ms
    if fn is None:
        slow: Callable[[dict[str, Any]], bytes] = serialize_dynamic(type_name, text)[type_name]
        fn = _ENCODERS[(type_name, text)] = _planned(type_name, text, slow) or slow
    return fn


_ENCODERS: dict[tuple[str, str], Callable[[dict[str, Any]], bytes]] = {}

# --------------------------------------------------------------------------- a faster encoder
# mcap_ros2's encoder walks the parsed definition for every message (~30 us for a
# RegulatoryElement, most of a drive log's cost). `_planned` walks it once into a list of
# steps with precompiled structs: the same bytes (tests/test_mcaplog.py compares them on every
# type the logs carry) for the types made of primitives, strings, nested messages and
# unbounded sequences; anything else (fixed or bounded arrays, defaults, wstring, byte
# strings, a value that is not a dict) is left to mcap_ros2.

_PRIMITIVES: dict[str, tuple[struct.Struct, type]] = {
    name: (struct.Struct("<" + code), conv) for name, code, conv in (
        ("bool", "?", bool), ("byte", "B", int), ("char", "b", int), ("int8", "b", int),
        ("uint8", "B", int), ("int16", "h", int), ("uint16", "H", int), ("int32", "i", int),
        ("uint32", "I", int), ("int64", "q", int), ("uint64", "Q", int),
        ("float32", "f", float), ("float64", "d", float))}
_U32 = struct.Struct("<I")
_Step = Callable[[dict[str, Any], bytearray], None]


class _Unplanned(Exception):
    """A message the plan does not cover: encode it with mcap_ros2."""


def _planned(type_name: str, text: str, slow: Callable[[dict[str, Any]], bytes]
             ) -> Callable[[dict[str, Any]], bytes] | None:
    from mcap_ros2._dynamic import _for_each_msgdef

    specs: dict[str, Any] = {}

    def keep(name: str, short: str, spec: Any) -> None:
        specs.setdefault(name, spec)
        specs.setdefault(short, spec)

    try:
        _for_each_msgdef(type_name, text, keep)
        steps = _plan(specs[type_name], specs, 0)
    except (_Unplanned, KeyError, ValueError):
        return None

    def encode(msg: dict[str, Any]) -> bytes:
        if type(msg) is not dict:
            return slow(msg)
        out = bytearray(b"\x00\x01\x00\x00")  # CDR, little endian
        try:
            for step in steps:
                step(msg, out)
        except (_Unplanned, TypeError, ValueError, struct.error, AttributeError):
            return slow(msg)  # the library raises its own error, or copes
        return bytes(out)

    return encode


def _pad(out: bytearray, size: int) -> None:
    gap = -(len(out) - 4) % size  # the 4-byte header does not count for alignment
    if gap:
        out.extend(bytes(gap))


def _plan(spec: Any, specs: dict[str, Any], depth: int) -> list[_Step]:
    if depth > 32:
        raise _Unplanned
    if not spec.fields:  # ROS 2 gives an empty message one uint8
        return [lambda msg, out: out.append(0)]
    return [_field_step(f, specs, depth) for f in spec.fields]


def _field_step(f: Any, specs: dict[str, Any], depth: int) -> _Step:
    t, name = f.type, f.name
    if f.default_value is not None or t.array_size is not None or (
            t.is_array and t.is_fixed_size_array()) or t.type == "wstring":
        raise _Unplanned
    if not t.is_primitive_type():
        inner = _plan(specs[f"{t.pkg_name}/{t.type}"], specs, depth + 1)
        if t.is_array:
            def items(msg: dict[str, Any], out: bytearray) -> None:
                seq = msg.get(name)
                seq = [] if seq is None else seq
                if type(seq) is not list:
                    raise _Unplanned
                _pad(out, 4)
                out.extend(_U32.pack(len(seq)))
                for item in seq:
                    if type(item) is not dict:
                        raise _Unplanned
                    for step in inner:
                        step(item, out)
            return items

        def nested(msg: dict[str, Any], out: bytearray) -> None:
            sub = msg.get(name) or {}
            if type(sub) is not dict:
                raise _Unplanned
            for step in inner:
                step(sub, out)
        return nested
    if t.type == "string":
        def text(value: Any, out: bytearray) -> None:
            data = ("" if value is None else str(value)).encode("utf-8")
            _pad(out, 4)
            out.extend(_U32.pack(len(data) + 1))
            out.extend(data)
            out.append(0)
        if t.is_array:
            def strings(msg: dict[str, Any], out: bytearray) -> None:
                seq = msg.get(name)
                seq = [] if seq is None else seq
                if type(seq) not in (list, tuple) or any(v is None for v in seq):
                    raise _Unplanned
                _pad(out, 4)
                out.extend(_U32.pack(len(seq)))
                for v in seq:
                    text(v, out)
            return strings
        return lambda msg, out: text(msg.get(name), out)
    packer, conv = _PRIMITIVES[t.type]
    size, zero = packer.size, conv(0)
    if t.is_array:
        def numbers(msg: dict[str, Any], out: bytearray) -> None:
            seq = msg.get(name)
            seq = [] if seq is None else seq
            if type(seq) not in (list, tuple) or any(v is None for v in seq):
                raise _Unplanned
            _pad(out, 4)
            out.extend(_U32.pack(len(seq)))
            for v in seq:
                if size > 1:
                    _pad(out, size)
                out.extend(packer.pack(conv(v)))
        return numbers

    def number(msg: dict[str, Any], out: bytearray) -> None:
        v = msg.get(name)
        if size > 1:
            _pad(out, size)
        out.extend(packer.pack(zero if v is None else conv(v)))
    return number


# --------------------------------------------------------------------------- repair


def repair(src: str | Path, dst: str | Path) -> LogContents:
    """Write a valid, indexed copy of a (cut) log: every record the cut left readable, in
    a chunked MCAP with its summary and index (what mcap's indexed reader and rosbags need),
    and a current metadata.yaml. `rulelang log repair` calls it; the source is not touched."""
    contents = read_log(src)
    out = Path(dst)
    if out.exists() and any(out.iterdir()):
        raise LogError(f"{str(out)!r} already holds files; repair into a new folder")
    out.mkdir(parents=True, exist_ok=True)
    topics, first, last = _write_indexed(contents, bag_file(out))
    meta = _bag_metadata(bag_file(out).name, topics, first, last)
    (out / "metadata.yaml").write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    return contents


def _write_indexed(contents: LogContents, file: Path,
                   type_hashes: dict[str, str] | None = None
                   ) -> tuple[dict[str, _Topic], int, int]:
    """`contents` as a chunked MCAP with index and summary; the topics, first and last time.
    `type_hashes` (topic -> hash), when the caller knows them, spare a type store (building
    one and describing every type took 0.3 s at the close of a drive's log)."""
    file.parent.mkdir(parents=True, exist_ok=True)
    defs = MsgDefs() if type_hashes is None else None
    topics: dict[str, _Topic] = {}
    first: int | None = None
    last = 0
    with open(file, "wb") as fh:
        writer = Writer(fh)  # chunked, indexed, with a summary: what indexed readers want
        writer.start(profile="ros2", library="rulelang-dispatcher")
        schema_ids: dict[str, int] = {}
        for topic, type_name in contents.topics.items():
            if type_name not in schema_ids:
                schema_ids[type_name] = writer.register_schema(
                    name=type_name, encoding="ros2msg",
                    data=contents.schemas.get(type_name, "").encode())
            offered = contents.qos.get(topic, _QOS)
            topics[topic] = _Topic(writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=schema_ids[type_name],
                metadata={"offered_qos_profiles": offered}), type_name, qos=offered,
                type_hash=defs.type_hash(type_name) if defs is not None
                else (type_hashes or {}).get(topic, ""))
        for r in contents.records:
            t = topics[r.topic]
            writer.add_message(channel_id=t.channel_id, log_time=r.log_time_ns, data=r.data,
                               publish_time=r.publish_time_ns, sequence=r.sequence)
            t.count += 1
            first = r.log_time_ns if first is None else min(first, r.log_time_ns)
            last = max(last, r.log_time_ns)
        writer.finish()  # type: ignore[no-untyped-call]
        fh.flush()
        os.fsync(fh.fileno())
    return topics, first or 0, last
