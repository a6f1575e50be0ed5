"""`rulelang monitor [LOG_OR_TRACE | --live]`: the monitor web page on http://127.0.0.1:8765/ —
every running net on its diagram; playback of a trace or log, or live from the dispatcher."""

from __future__ import annotations

import argparse
import importlib
import ipaddress
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rulelang.cli import errors
from rulelang.cli.timeline import find_nets

if TYPE_CHECKING:
    from rulelang.tools.monitor import LiveFeed


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "monitor", help="serve the monitor page (playback of a run, or live)",
        description=__doc__)
    p.add_argument("run", type=Path, nargs="?", metavar="LOG_OR_TRACE",
                   help="play back this trace or dispatcher log")
    p.add_argument("--live", action="store_true",
                   help="follow the running dispatcher over ROS 2 (its status topic)")
    p.add_argument("--nets", type=Path, metavar="DIR",
                   help="the compiled nets to draw (default: the trace's, else ./generated_nets)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8765, help="port (0: any free one)")
    p.set_defaults(func=run)


def _live_thread(feed: LiveFeed, stop: threading.Event) -> None:
    """The live source: the ROS 2 client (`dispatcher.ros`, the only package allowed to import
    rclpy) pushes into `feed` until `stop` is set. Imported by name: ROS may be missing here,
    which the page then says."""
    try:
        client = importlib.import_module("dispatcher.ros.client")
    except Exception as exc:  # noqa: BLE001 - ROS missing or broken: say so on the page
        feed.error = f"live mode needs ROS 2 (dispatcher.ros.client): {exc}"
        return
    feed.connected = True
    try:
        client.watch_status(feed, stop)
    except Exception as exc:  # noqa: BLE001 - shown on the page, the server keeps running
        feed.error = f"live source stopped: {exc}"
    finally:
        feed.connected = False


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from rulelang.tools.monitor import LiveFeed, Playback, Source, make_server, net_views
    from rulelang.tools.timeline import read_run

    if (args.run is None) == (not args.live):
        return errors.fail(args, "give a trace or log to play back, or --live")
    if args.host not in ("localhost",):
        try:
            if not ipaddress.ip_address(args.host).is_loopback:
                errors.warn(args, f"listening on {args.host}: other machines can reach the "
                            "monitor")
        except ValueError:
            return errors.fail(args, f"--host {args.host!r} is not an IP address")
    if (code := errors.missing([args.run, args.nets])) is not None:
        return code
    try:
        hint = read_run(args.run).nets_dir if args.run is not None else ""
        nets, problems = find_nets(args.nets, hint)
        for problem in problems:
            errors.warn(args, problem)
        views = net_views(nets)
        stop = threading.Event()
        if args.run is not None:
            recorded = read_run(args.run, nets)
            source = Source(playback=Playback(recorded, views))
            title = recorded.name
        else:
            started = time.monotonic()
            feed = LiveFeed(views, clock=lambda: time.monotonic() - started)
            threading.Thread(target=_live_thread, args=(feed, stop), daemon=True).start()
            source, title = Source(live=feed), "live"
        server = make_server(source, views, args.host, args.port, title)
    except OSError as exc:
        return errors.fail(args, f"cannot listen on {args.host}:{args.port}: "
                           f"{exc.strerror or exc}")
    print(f"monitor ({source.mode}) on http://{args.host}:{server.server_port}/ — "
          "Ctrl-C stops it", flush=True)
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        server.server_close()
    return 0
