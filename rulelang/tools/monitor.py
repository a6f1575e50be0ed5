"""The monitor: a local web page showing every running net on its diagram, live or played back.

Each running net has a tab with its diagram (the SVG of `rulelang.tools.diagram`), its marked places
drawn as tokens and its enabled transitions highlighted, beside the last messages and commands
and the behaviour history (started / ended / killed). Two sources feed one `MonitorState`:

- playback (`Playback`): a run read by `rulelang.tools.timeline.read_run` from a trace or a
  dispatcher log; the page plays it at the recorded pace or faster, pauses, steps one change
  forward or back, jumps to a time, and lists the messages that had arrived;
- live (`LiveFeed`): status records, snapshots and messages pushed by an adapter as they
  arrive. The ROS 2 adapter is the ROS client (only `dispatcher.ros` may import
  rclpy): `dispatcher.ros.client.watch_status(feed, stop_event)` is called in a thread and calls
  `feed.status(fields)`, `feed.snapshot(fields)` (a late joiner gets the latched snapshot) and
  `feed.message(topic, type, fields)`; see docs/monitor.md.

The server is the standard library's `http.server` (a handful of JSON endpoints and static
files do not need a framework), bound to 127.0.0.1 unless told otherwise. The page is
server-rendered HTML with inline SVG and one small script; no build step.
"""

from __future__ import annotations

import bisect
import json
import math
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import parse_qs, urlsplit

import jinja2

from dispatcher.log.protocol import strict_json
from rulecore import __version__
from rulecore.errors import RulelangError
from rulecore.netmodel import Net
from rulelang.compiler.layout import net_dot, timer_durations, transition_label_lines
from rulelang.tools.diagram import inline_svg, render_dot
from rulelang.tools.timeline import Change, Command, Message, Run, status_change

LAST_ITEMS = 30  # messages/commands and history entries shown
BEHAVIOUR_EVENTS = ("started", "ended", "killed", "refused", "error", "queued")
STATIC_FILES = {"monitor.js": "text/javascript", "monitor.css": "text/css"}


# =========================================================================== nets


@dataclass
class NetView:
    """A net as the page draws it: its SVG, and name -> id maps to turn markings into ids."""

    net: Net
    svg: str
    place_ids: dict[str, str]
    labels: dict[str, str]  # transition id -> its label (trigger, guard, actions)

    def marked_ids(self, marking: Sequence[str]) -> list[str]:
        return [self.place_ids.get(m, m) for m in marking]

    def enabled_ids(self, marked: Sequence[str]) -> list[str]:
        """Transitions whose input places are all marked: they wait only for their trigger
        (guards are the dispatcher's to decide; the page shows them in the label)."""
        have = set(marked)
        return [t.id for t in self.net.transitions if t.inputs and set(t.inputs) <= have]


def net_views(nets: Sequence[Net]) -> dict[str, NetView]:
    views = {}
    known = [n.name for n in nets]
    for net in nets:
        svg = inline_svg(render_dot(net_dot(net, link=lambda name: f"#net-{name}", known=known)))
        timers = timer_durations(net)
        labels = {t.id: "\n".join(transition_label_lines(t, timers)) for t in net.transitions}
        views[net.name] = NetView(net, svg, {p.name: p.id for p in net.places}, labels)
    return views


# =========================================================================== state


@dataclass
class Instance:
    instance: int | None
    net: str
    marking: tuple[str, ...]
    owner: str = ""
    parent: int | None = None
    since: float = 0.0


@dataclass
class MonitorState:
    """The instances running at one moment, with what led there."""

    t: float = 0.0
    instances: dict[tuple[str, int | None], Instance] = field(default_factory=dict)

    def apply(self, c: Change) -> None:
        self.t = max(self.t, c.t)
        key = (c.net, c.instance)
        if c.status in ("ended", "killed"):
            self.instances.pop(key, None)
        elif c.status in ("started", "evolved", "running"):
            old = self.instances.get(key)
            since = old.since if old is not None and old.marking == c.marking else c.t
            self.instances[key] = Instance(c.instance, c.net, c.marking, c.owner, c.parent,
                                           since)

    def copy(self) -> MonitorState:
        return MonitorState(self.t, dict(self.instances))


def _item_json(item: Message | Command, new: bool) -> dict[str, Any]:
    if isinstance(item, Message):
        return {"t": item.t, "kind": "message", "topic": item.topic,
                "events": list(item.events), "module": item.module, "data": item.data,
                "new": new}
    return {"t": item.t, "kind": "command", "topic": item.topic, "command": item.command,
            "net": item.net, "data": item.data, "new": new}


def _change_json(c: Change) -> dict[str, Any]:
    return {"t": c.t, "net": c.net, "instance": c.instance, "status": c.status,
            "marking": list(c.marking), "transition": c.transition, "cause": c.cause,
            "detail": c.detail}


def state_json(state: MonitorState, views: dict[str, NetView]) -> list[dict[str, Any]]:
    out = []
    for inst in sorted(state.instances.values(), key=lambda i: (i.instance or 0, i.net)):
        view = views.get(inst.net)
        marked = view.marked_ids(inst.marking) if view else list(inst.marking)
        out.append({"instance": inst.instance, "net": inst.net, "owner": inst.owner,
                    "parent": inst.parent, "marking": list(inst.marking), "marked": marked,
                    "enabled": view.enabled_ids(marked) if view else [], "since": inst.since,
                    "known": view is not None})
    return out


# =========================================================================== playback


class Playback:
    """A recorded run as steps: step k is the state after the first k changes."""

    def __init__(self, run: Run, views: dict[str, NetView]) -> None:
        self.run, self.views = run, views
        self.changes = run.changes
        self.items: list[Message | Command] = [i for i in run.items
                                               if isinstance(i, (Message, Command))]
        self._item_times = [i.t for i in self.items]
        self._change_times = [c.t for c in self.changes]
        self._states = [MonitorState()]
        for c in self.changes:
            nxt = self._states[-1].copy()
            nxt.apply(c)
            self._states.append(nxt)

    @property
    def steps(self) -> int:
        return len(self.changes)

    def step_at(self, t: float) -> int:
        """The last step at or before time `t`."""
        return bisect.bisect_right(self._change_times, t)

    def time_of(self, step: int) -> float:
        return 0.0 if step == 0 else self.changes[step - 1].t

    def _items_upto(self, step: int, t: float) -> list[dict[str, Any]]:
        """The messages and commands that had arrived by time `t` (at or after the step),
        newest first; those since the previous step (what made this change) are marked new."""
        end = bisect.bisect_right(self._item_times, t)
        prev_t = self.time_of(step - 1) if step > 0 else -1.0
        shown = self.items[max(0, end - LAST_ITEMS):end]
        return [_item_json(i, new=step > 0 and i.t > prev_t) for i in reversed(shown)]

    def state(self, step: int, at: float | None = None) -> dict[str, Any]:
        """The state after `step` changes; `at` (a jump to a time) shows the time and the
        messages up to then, which may lie after the step's own change."""
        step = max(0, min(step, self.steps))
        t = self.time_of(step) if at is None else max(at, self.time_of(step))
        history = [c for c in self.changes[:step] if c.status in BEHAVIOUR_EVENTS]
        change = self.changes[step - 1] if step > 0 else None
        return {"mode": "playback", "step": step, "steps": self.steps,
                "t": t, "end": self.run.end, "name": self.run.name,
                "instances": state_json(self._states[step], self.views),
                "change": None if change is None else _change_json(change),
                "items": self._items_upto(step, t),
                "history": [_change_json(c) for c in reversed(history[-LAST_ITEMS:])],
                "truncated": self.run.truncated}

    def times(self) -> list[float]:
        return list(self._change_times)


# =========================================================================== live


class LiveFeed:
    """What a live adapter pushes into; thread-safe. Fields are the ROS messages' fields as
    plain dicts (rulelang_msgs/msg/NetStatus, Snapshot)."""

    def __init__(self, views: dict[str, NetView], clock: Callable[[], float]) -> None:
        self.views = views
        self._clock = clock
        self._lock = threading.Lock()
        self._state = MonitorState()
        self._items: deque[Message | Command] = deque(maxlen=LAST_ITEMS)
        self._history: deque[Change] = deque(maxlen=LAST_ITEMS)
        self._last: Change | None = None
        self._sequence = 0
        self.connected = False
        self.error = ""

    def _now(self) -> float:
        return self._clock()

    def status(self, fields: dict[str, Any]) -> None:
        change = status_change(self._now(), fields)
        with self._lock:
            self._state.apply(change)
            self._last = change
            self._sequence += 1
            if change.status in BEHAVIOUR_EVENTS:
                self._history.append(change)

    def snapshot(self, fields: dict[str, Any]) -> None:
        """Every running instance: replaces what the monitor believed (a late joiner's start,
        and a repair if a status record was lost)."""
        now = self._now()
        fresh = MonitorState(now)
        for entry in fields.get("instances") or []:
            if isinstance(entry, dict):
                fresh.apply(status_change(now, {**entry, "event": "running"}))
        with self._lock:
            for key, inst in fresh.instances.items():
                old = self._state.instances.get(key)
                if old is not None and old.marking == inst.marking:
                    inst.since = old.since
            self._state = fresh
            self._sequence += 1

    def message(self, topic: str, type_: str, fields: dict[str, Any],
                events: tuple[str, ...] = (), module: str = "", command: str = "") -> None:
        item: Message | Command = (Command(self._now(), "", command, topic, type_, fields)
                                   if command else
                                   Message(self._now(), topic, type_, fields, events, module))
        with self._lock:
            self._items.append(item)
            self._sequence += 1

    def state(self) -> dict[str, Any]:
        with self._lock:
            state = self._state.copy()
            items = list(self._items)
            history = list(self._history)
            last, seq = self._last, self._sequence
        return {"mode": "live", "step": seq, "steps": seq, "t": self._now(), "end": self._now(),
                "name": "live", "instances": state_json(state, self.views),
                "change": None if last is None else _change_json(last),
                "items": [_item_json(i, new=False) for i in reversed(items)],
                "history": [_change_json(c) for c in reversed(history)],
                "connected": self.connected, "error": self.error, "truncated": False}


# =========================================================================== the page


def render_page(views: dict[str, NetView], mode: str, title: str) -> str:
    env = jinja2.Environment(loader=jinja2.PackageLoader("rulelang.tools", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined)
    labels = {name: v.labels for name, v in views.items()}
    return env.get_template("monitor.html").render(
        views=list(views.values()), mode=mode, title=title, version=__version__,
        # `<` escaped: the JSON sits in a <script> element, where `</script>` or `<!--` in a
        # label must not end or change it.
        labels_json=json.dumps(labels).replace("<", "\\u003c"))


def static_file(name: str) -> bytes:
    return resources.files("rulelang.tools").joinpath("static", name).read_bytes()


class Source:
    """What the server asks: the page's mode and, per request, a state."""

    def __init__(self, playback: Playback | None = None, live: LiveFeed | None = None) -> None:
        if (playback is None) == (live is None):
            raise ValueError("exactly one of playback and live")
        self.playback, self.live = playback, live

    @property
    def mode(self) -> str:
        return "playback" if self.playback is not None else "live"

    def state(self, query: dict[str, list[str]]) -> dict[str, Any]:
        if self.live is not None:
            return self.live.state()
        assert self.playback is not None
        if "t" in query:
            at = _float(query["t"][0])
            return self.playback.state(self.playback.step_at(at), at)
        return self.playback.state(int(_float(query.get("step", ["0"])[0])))


class BadRequest(RulelangError, ValueError):
    pass


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BadRequest(f"not a number: {text[:40]!r}") from None
    if not math.isfinite(value):
        raise BadRequest("not a finite number")
    return value


def make_handler(source: Source, page: str) -> type[BaseHTTPRequestHandler]:
    page_bytes = page.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        server_version = f"rulelang-monitor/{__version__}"

        def log_message(self, format: str, *args: Any) -> None:  # stdlib's signature
            return  # quiet: the terminal is for the user, not for every poll

        def _send(self, status: int, body: bytes, ctype: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, status: int, data: Any) -> None:
            self._send(status, json.dumps(strict_json(data), default=str).encode("utf-8"),
                       "application/json; charset=utf-8")

        def do_GET(self) -> None:  # stdlib's name
            url = urlsplit(self.path)
            try:
                if url.path in ("/", "/index.html"):
                    self._send(HTTPStatus.OK, page_bytes, "text/html; charset=utf-8")
                elif url.path == "/api/state":
                    self._json(HTTPStatus.OK, source.state(parse_qs(url.query)))
                elif url.path == "/api/times" and source.playback is not None:
                    self._json(HTTPStatus.OK, source.playback.times())
                elif url.path == "/favicon.ico":
                    self._send(HTTPStatus.NO_CONTENT, b"", "image/x-icon")
                elif url.path.startswith("/static/") and url.path[8:] in STATIC_FILES:
                    name = url.path[8:]
                    self._send(HTTPStatus.OK, static_file(name), STATIC_FILES[name])
                else:
                    self._json(HTTPStatus.NOT_FOUND, {"error": "not found"})
            except BadRequest as exc:
                self._json(HTTPStatus.BAD_REQUEST, {"error": str(exc)})
            except (BrokenPipeError, ConnectionResetError):
                pass  # the browser went away mid-answer

    return Handler


def make_server(source: Source, views: dict[str, NetView], host: str = "127.0.0.1",
                port: int = 8765, title: str = "") -> ThreadingHTTPServer:
    """A server ready to `serve_forever()`; port 0 picks a free one (`server.server_port`)."""
    page = render_page(views, source.mode, title or source.mode)
    server = ThreadingHTTPServer((host, port), make_handler(source, page))
    server.daemon_threads = True
    return server
