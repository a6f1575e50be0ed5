"""A run as data (from a simulation trace or a dispatcher log) and its timeline figure.

The figure is the paper's Figs. 14/16/20 for any run: the events by module at the top, the
marked state of each net over time in the middle, the commanded speed at the bottom, on one
time axis. `read_run` reads either source into a `Run` (the monitor's playback uses it too);
`build_timeline` turns a run into the figure's data; `render_timeline` draws it (matplotlib).

Sources:
- a trace (`rulelang simulate --format jsonl`, docs/trace-format.md): JSON lines with
  `kind` message / command / fire / status;
- a dispatcher log (dispatcher/log/mcaplog.py: an MCAP bag folder or file): the input messages on
  their topics, `rulelang_msgs/msg/NetStatus` records for every change, `Snapshot`s; the nets'
  bindings say which topics are commands.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dispatcher.engine.expr import EvalError, ExprError, Scope, compile_expr
from dispatcher.engine.records import cause_of
from dispatcher.log.protocol import INTERNAL_PREFIX, T_SNAPSHOT, T_STATUS, TOPIC_TYPES
from rulecore.bindings import root_resolved
from rulecore.car import SPEED_COMMANDS, STOP_COMMANDS, VELOCITY_EVENT
from rulecore.errors import InputError
from rulecore.netmodel import EventBinding, Net

MAX_TRACE_BYTES = 256 * 1024 * 1024
MODULE_ORDER = ("event_monitor", "local_nav", "map_manager", "localization", "user_gui")


class RunReadError(InputError):
    """A trace or log that cannot be read; the message says where."""


# =========================================================================== the run


@dataclass(frozen=True)
class Message:
    """A message that reached the dispatcher (an input)."""

    t: float
    topic: str
    type: str
    data: Any
    events: tuple[str, ...] = ()  # the events it is (after the bindings' `where`)
    module: str = ""
    heard: bool = True


@dataclass(frozen=True)
class Command:
    t: float
    net: str
    command: str
    topic: str
    type: str
    data: Any
    instance: int | None = None


@dataclass(frozen=True)
class Change:
    """One status change of one net instance; `marking` is after the change."""

    t: float
    net: str
    instance: int | None
    status: str  # started, evolved, ended, killed, queued, refused, error, running
    marking: tuple[str, ...] = ()
    transition: str = ""
    cause: str = ""  # "message:<event>", "timeout:<timer>", "ended:<net>", "immediate"
    detail: str = ""
    parent: int | None = None
    owner: str = ""


Item = Message | Command | Change


@dataclass
class Run:
    """Everything a run did, in time order (ties keep source order)."""

    name: str
    items: list[Item] = field(default_factory=list)
    source: str = ""
    kind: Literal["trace", "log"] = "trace"
    truncated: bool = False
    end: float = 0.0
    nets_dir: str = ""  # where the trace (or the log's config record) says its nets are
    undecodable: int = 0  # log records whose payload did not decode (dropped malformed inputs)

    @property
    def messages(self) -> list[Message]:
        return [i for i in self.items if isinstance(i, Message)]

    @property
    def commands(self) -> list[Command]:
        return [i for i in self.items if isinstance(i, Command)]

    @property
    def changes(self) -> list[Change]:
        return [i for i in self.items if isinstance(i, Change)]


# =========================================================================== event names


class EventNamer:
    """Topic + data -> the event names (and module) the nets bind it to, using the bindings'
    `where` filters evaluated by the engine's own expression closures (no second evaluator)."""

    def __init__(self, nets: Iterable[Net]) -> None:
        self._by_topic: dict[str, list[tuple[EventBinding, Any]]] = {}
        self.commands: dict[str, str] = {}  # topic -> command name
        seen: set[tuple[str, str]] = set()
        for net in nets:
            for e in net.events:
                if (e.name, e.topic) in seen:
                    continue
                seen.add((e.name, e.topic))
                fn = None
                if e.where is not None:
                    try:
                        fn = compile_expr(e.where, lambda name: name, set(), set())
                    except ExprError:
                        fn = None
                # The log spells topics as they resolve in the root namespace.
                self._by_topic.setdefault(root_resolved(e.topic), []).append((e, fn))
            for c in net.commands:
                self.commands.setdefault(root_resolved(c.topic), c.name)

    def name(self, topic: str, data: Any) -> tuple[tuple[str, ...], str]:
        names: list[str] = []
        module = ""
        for binding, fn in self._by_topic.get(topic, []):
            module = module or binding.module
            if fn is None and binding.where is None:
                names.append(binding.name)
                continue
            if fn is None:
                continue
            try:
                if fn(Scope({}, override_key=binding.name, override_value=data)) is True:
                    names.append(binding.name)
            except EvalError:
                continue
        return tuple(names), module or _topic_module(topic)


def _topic_module(topic: str) -> str:
    parts = [p for p in topic.split("/") if p]
    return parts[0] if len(parts) > 1 else "other"


# =========================================================================== reading


def _num(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RunReadError(f"{where}: 't' must be a number of seconds")
    return float(value)


def _str(rec: dict[str, Any], key: str) -> str:
    value = rec.get(key, "")
    return value if isinstance(value, str) else str(value)


def _opt_int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _trace_item(rec: dict[str, Any], where: str, namer: EventNamer) -> Item | None:
    kind = rec.get("kind")
    if kind not in ("message", "command", "fire", "status"):
        return None
    t = _num(rec.get("t"), where)
    if kind == "message":
        events, module = namer.name(_str(rec, "topic"), rec.get("data"))
        return Message(t, _str(rec, "topic"), _str(rec, "type"), rec.get("data"), events, module,
                       rec.get("heard") is not False)
    if kind == "command":
        return Command(t, _str(rec, "net"), _str(rec, "command"), _str(rec, "topic"),
                       _str(rec, "type"), rec.get("data"), _opt_int(rec.get("instance")))
    marking = rec.get("marking") or []
    if not isinstance(marking, list):
        raise RunReadError(f"{where}: 'marking' must be a list of place names")
    return Change(t, _str(rec, "net"), _opt_int(rec.get("instance")),
                  "evolved" if kind == "fire" else _str(rec, "status"),
                  tuple(str(m) for m in marking), _str(rec, "transition"),
                  cause_of(trig if isinstance(trig := rec.get("trigger"), dict) else None), _str(rec, "detail"),
                  _opt_int(rec.get("parent")), _str(rec, "owner"))


def read_trace(path: Path, nets: Sequence[Net] = ()) -> Run:
    """A JSON-lines trace; a line that is not JSON or not a record is an error naming it."""
    try:
        if path.stat().st_size > MAX_TRACE_BYTES:
            raise RunReadError(f"{path}: larger than {MAX_TRACE_BYTES} bytes")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RunReadError(f"{path}: cannot read it ({exc})") from None
    namer = EventNamer(nets)
    run = Run(name=path.stem, source=str(path), kind="trace")
    for no, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{no}"
        try:
            rec = json.loads(line)
        except ValueError as exc:
            raise RunReadError(f"{where}: not a JSON record ({exc.args[0]})") from None
        if not isinstance(rec, dict):
            raise RunReadError(f"{where}: a record must be a JSON object")
        if rec.get("kind") == "scenario":
            run.name = _str(rec, "name") or run.name
            run.nets_dir = _str(rec, "nets_dir")
        if rec.get("kind") == "result" and isinstance(rec.get("t"), (int, float)):
            run.end = max(run.end, float(rec["t"]))
        item = _trace_item(rec, where, namer)
        if item is not None:
            run.items.append(item)
    return _finish(run)


def _finish(run: Run) -> Run:
    run.items.sort(key=lambda i: i.t)  # stable
    if run.items:
        run.end = max(run.end, run.items[-1].t)
    return run


def read_log(path: Path, nets: Sequence[Net] = ()) -> Run:
    """A dispatcher log (MCAP bag folder or file). Times are seconds from its first record.
    A record that does not decode (a malformed input the node logged as received and dropped)
    is counted in `Run.undecodable`, not drawn: the node's drop report says what it was."""
    # Imported here: the trace path needs no MCAP libraries.
    from dispatcher.log.mcaplog import LogError
    from dispatcher.log.protocol import read_dispatcher_log

    try:
        log = read_dispatcher_log(path)
    except LogError as exc:
        raise RunReadError(str(exc)) from None
    namer = EventNamer(nets)
    run = Run(name=path.name, source=str(path), kind="log", truncated=log.truncated,
              nets_dir=log.bundle)
    # Snapshots carry what the changes do; they serve live joins.
    for rec in log.entries(skip_types=(TOPIC_TYPES[T_SNAPSHOT],)):
        t = (rec.log_time_ns - log.t0_ns) * 1e-9
        data = rec.data
        if data is None:
            run.undecodable += 1
        elif rec.type == TOPIC_TYPES[T_STATUS]:
            run.items.append(status_change(t, data))
        elif rec.topic.startswith(INTERNAL_PREFIX):
            continue  # the dispatcher's own requests, config and drop reports
        elif rec.topic in namer.commands:
            run.items.append(Command(t, "", namer.commands[rec.topic], rec.topic, rec.type, data))
        else:
            events, module = namer.name(rec.topic, data)
            run.items.append(Message(t, rec.topic, rec.type, data, events, module))
    return _finish(run)


def status_change(t: float, data: dict[str, Any]) -> Change:
    """A `rulelang_msgs/msg/NetStatus` (as a dict) at time `t` as a change."""
    instance = _opt_int(data.get("instance"))
    parent = _opt_int(data.get("parent"))
    marking = data.get("marking") or []
    return Change(t, _str(data, "net"), instance or None, _str(data, "event"),
                  tuple(str(m) for m in marking), _str(data, "transition"),
                  _str(data, "cause"), _str(data, "detail"), parent or None, _str(data, "owner"))


def read_run(path: Path, nets: Sequence[Net] = ()) -> Run:
    """A trace (`.jsonl`, `.json`) or a dispatcher log (a bag folder or an `.mcap` file)."""
    if path.is_dir() or path.suffix == ".mcap":
        return read_log(path, nets)
    if not path.is_file():
        raise RunReadError(f"{path}: no such file or folder")
    return read_trace(path, nets)


# =========================================================================== figure data


@dataclass(frozen=True)
class EventMark:
    """One or more messages of the same event in a row (`count` of them from `t` to `t_end`)."""

    t: float
    t_end: float
    module: str
    label: str
    count: int
    fired: bool  # some transition fired on it


@dataclass(frozen=True)
class Segment:
    net: str
    t0: float
    t1: float
    label: str  # the marked places
    end: str = ""  # "ended", "killed", or "" while still running at the end of the run


@dataclass
class Timeline:
    title: str
    start: float
    end: float
    modules: list[str]
    events: list[EventMark]
    nets: list[str]
    segments: list[Segment]
    speed: list[tuple[float, float]]  # commanded speed steps (t, m/s)
    velocity: list[tuple[float, float]]  # reported by the local navigator


GROUP_GAP_S = 2.5  # repeats of one event closer than this are one labelled mark


def _event_marks(run: Run) -> list[EventMark]:
    fired = {(c.t, c.cause[len("message:"):]) for c in run.changes
             if c.status == "evolved" and c.cause.startswith("message:")}
    marks: list[EventMark] = []
    open_by_row: dict[tuple[str, str], int] = {}
    for m in run.messages:
        label = " / ".join(m.events) if m.events else m.topic
        key = (m.module, label)
        hit = any((m.t, e) in fired for e in m.events)
        i = open_by_row.get(key)
        if i is not None and m.t - marks[i].t_end <= GROUP_GAP_S:
            prev = marks[i]
            marks[i] = EventMark(prev.t, m.t, prev.module, label, prev.count + 1,
                                 prev.fired or hit)
            continue
        open_by_row[key] = len(marks)
        marks.append(EventMark(m.t, m.t, m.module, label, 1, hit))
    return marks


def _segments(run: Run) -> list[Segment]:
    out: list[Segment] = []
    current: dict[tuple[str, int | None], tuple[float, tuple[str, ...]]] = {}
    last: dict[tuple[str, int | None], int] = {}  # index in `out` of an instance's last state
    for c in run.changes:
        key = (c.net, c.instance)
        if c.status in ("queued", "refused", "error") and key not in current:
            continue
        ends = c.status in ("ended", "killed")
        if key in current:
            t0, marking = current.pop(key)
            if c.t > t0:
                last[key] = len(out)
                out.append(Segment(c.net, t0, c.t, "+".join(marking), c.status if ends else ""))
            elif ends and key in last:
                # reaching END and ending happen at one instant: the state before ends it
                prev = out[last[key]]
                out[last[key]] = Segment(prev.net, prev.t0, prev.t1, prev.label, c.status)
        if not ends:
            current[key] = (c.t, c.marking)
    for (net, _), (t0, marking) in current.items():
        out.append(Segment(net, t0, run.end, "+".join(marking)))
    return sorted(out, key=lambda s: (s.t0, s.net))


def _net_order(run: Run, kinds: dict[str, str]) -> list[str]:
    """Behaviours on top in order of first run, then the selector, then the tasks (start):
    the paper's order."""
    first: list[str] = []
    for c in run.changes:
        if c.net and c.net not in first and c.status not in ("queued", "refused"):
            first.append(c.net)
    rank = {"behaviour": 0, "plain": 1, "selector": 2, "task": 3}
    return sorted(first, key=lambda n: (rank.get(kinds.get(n, "behaviour"), 0), first.index(n)))


def _speed(run: Run) -> list[tuple[float, float]]:
    steps: list[tuple[float, float]] = []
    for c in run.commands:
        value: float | None = None
        if c.command in STOP_COMMANDS:
            value = 0.0
        elif c.command in SPEED_COMMANDS and isinstance(c.data, dict):
            raw = c.data.get("data")
            if isinstance(raw, (int, float)) and not isinstance(raw, bool):
                value = float(raw)
        if value is not None:
            steps.append((c.t, value))
    return steps


def _velocity(run: Run) -> list[tuple[float, float]]:
    out = []
    for m in run.messages:
        if VELOCITY_EVENT in m.events and isinstance(m.data, dict):
            raw = m.data.get("data")
            if isinstance(raw, (int, float)) and not isinstance(raw, bool):
                out.append((m.t, float(raw)))
    return out


def build_timeline(run: Run, nets: Sequence[Net] = ()) -> Timeline:
    kinds: dict[str, str] = {n.name: n.kind for n in nets}
    events = _event_marks(run)
    present = {e.module for e in events}
    modules = [m for m in MODULE_ORDER if m in present]
    modules += sorted(present - set(modules))
    return Timeline(title=run.name, start=0.0, end=max(run.end, 1.0), modules=modules,
                    events=events, nets=_net_order(run, kinds), segments=_segments(run),
                    speed=_speed(run), velocity=_velocity(run))


# =========================================================================== drawing


def render_timeline(tl: Timeline, out: Path, fmt: str | None = None) -> None:
    """Draw the figure to `out` (PNG or SVG, from the suffix unless `fmt` is given)."""
    import matplotlib

    matplotlib.use("Agg")  # files only, never a window
    import matplotlib.pyplot as plt

    fmt = fmt or (out.suffix.lstrip(".") or "png")
    # svg.fonttype none: text stays text (searchable, smaller); hashsalt: stable ids.
    with plt.rc_context({"svg.hashsalt": "rulelang", "svg.fonttype": "none", "font.size": 8,
                         "font.family": "DejaVu Sans"}):
        fig = _figure(tl, plt)
        metadata: dict[str, Any] = {"Date": None} if fmt == "svg" else {}
        fig.savefig(out, format=fmt, dpi=130, metadata=metadata)
        plt.close(fig)


def _figure(tl: Timeline, plt: Any) -> Any:
    rows_top = max(len(tl.modules), 1)
    rows_mid = max(len(tl.nets), 1)
    heights = [rows_top * 0.55 + 0.9, rows_mid * 0.42 + 0.3, 1.6]
    fig, (top, mid, bottom) = plt.subplots(
        3, 1, sharex=True, figsize=(12, sum(heights) + 0.8),
        gridspec_kw={"height_ratios": heights, "hspace": 0.08})
    fig.suptitle(f"Run timeline: {tl.title}", fontsize=11, y=0.995)
    _draw_events(top, tl)
    _draw_states(mid, tl, fig)
    _draw_speed(bottom, tl)
    bottom.set_xlim(tl.start, tl.end + 0.5)
    bottom.set_xlabel("time (s)")
    for ax in (top, mid, bottom):
        ax.grid(axis="x", color="#dddddd", linewidth=0.6)
        ax.set_axisbelow(True)
    fig.subplots_adjust(left=0.11, right=0.99, top=0.95, bottom=0.06)
    return fig


def _draw_events(ax: Any, tl: Timeline) -> None:
    rows = {m: i for i, m in enumerate(reversed(tl.modules))}
    for e in tl.events:
        y = rows[e.module]
        colour = "#c2255c" if e.fired else "#495057"
        if e.count > 1:
            ax.plot([e.t, e.t_end], [y, y], color=colour, linewidth=2.5, alpha=0.45,
                    solid_capstyle="butt")
        ax.plot([e.t], [y], marker="v", color=colour, markersize=5)
        label = e.label if e.count == 1 else f"{e.label} \u00d7{e.count}"
        ax.annotate(label, (e.t, y), xytext=(2, 5), textcoords="offset points", rotation=28,
                    fontsize=7, color=colour, ha="left", va="bottom")
    ax.set_yticks(list(rows.values()), list(rows.keys()))
    ax.set_ylim(-0.5, len(rows) + 0.6)
    ax.set_ylabel("events")
    ax.text(1.0, 1.0, "\u25bc fired a transition", color="#c2255c", fontsize=7, ha="right",
            va="bottom", transform=ax.transAxes)


_PALETTE = ("#a5d8ff", "#b2f2bb", "#ffec99", "#ffc9c9", "#d0bfff", "#99e9f2", "#ffd8a8",
            "#eebefa", "#c0eb75", "#e9ecef")


def _draw_states(ax: Any, tl: Timeline, fig: Any) -> None:
    rows = {n: i for i, n in enumerate(reversed(tl.nets))}
    colours: dict[str, str] = {}
    width_in = fig.get_figwidth() * 0.88
    sec_per_char = (tl.end - tl.start + 0.5) / width_in * 0.052  # ~7 pt characters
    for s in tl.segments:
        if s.net not in rows:
            continue
        y = rows[s.net]
        colour = colours.setdefault(s.label, _PALETTE[len(colours) % len(_PALETTE)])
        width = max(s.t1 - s.t0, 0.02)
        ax.broken_barh([(s.t0, width)], (y - 0.36, 0.72), facecolors=colour,
                       edgecolors="#495057", linewidth=0.5)
        for size in (7.0, 5.5):  # a smaller font before giving up on a short state
            if width > sec_per_char * size / 7.0 * (len(s.label) + 1):
                ax.text(s.t0 + width / 2, y, s.label, ha="center", va="center", fontsize=size)
                break
        if s.end == "killed":
            ax.plot([s.t1], [y], marker="x", color="#c92a2a", markersize=7)
    ax.set_yticks(list(rows.values()), list(rows.keys()))
    ax.set_ylim(-0.6, max(len(rows), 1) - 0.4)
    ax.set_ylabel("marked state")


def _draw_speed(ax: Any, tl: Timeline) -> None:
    if tl.speed:
        xs = [t for t, _ in tl.speed] + [tl.end]
        ys = [v for _, v in tl.speed] + [tl.speed[-1][1]]
        ax.step(xs, ys, where="post", color="#1864ab", linewidth=1.6, label="commanded")
    if tl.velocity:
        ax.plot([t for t, _ in tl.velocity], [v for _, v in tl.velocity], color="#868e96",
                linewidth=0.8, marker=".", markersize=3, label="reported velocity")
    top = max([v for _, v in tl.speed + tl.velocity] + [1.0])
    ax.set_ylim(-0.3, top * 1.15 + 0.3)
    ax.set_ylabel("speed (m/s)")
    if tl.speed or tl.velocity:
        ax.legend(loc="upper right", fontsize=7, frameon=False)
