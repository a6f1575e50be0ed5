"""`rulelang deploy NETS_DIR TARGET_DIR`: write a deployment bundle atomically, optionally reload."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from rulelang.cli import errors


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("deploy", help="write compiled nets as a bundle a dispatcher reads",
                       description="Validate compiled nets (every net loads, the parameter "
                                   "overrides fit), then write them with the manifest and the "
                                   "overrides as a new bundle in TARGET_DIR and make it current "
                                   "atomically: a dispatcher never sees a half-written bundle.")
    p.add_argument("nets", type=Path, help="compiled nets folder (with manifest.json)")
    p.add_argument("target", type=Path, help="the folder a dispatcher reads (nets:=TARGET_DIR)")
    p.add_argument("--params", type=Path, default=None, metavar="YAML",
                   help="parameter overrides {net: {param: value}} shipped with the bundle")
    p.add_argument("--key", type=Path, default=None, metavar="KEY",
                   help="private key (`rulelang keys generate`) that signs the bundle and the "
                        "reload request; without it the bundle is unsigned and only a "
                        "dispatcher in development mode loads it")
    p.add_argument("--no-check", dest="check", action="store_false",
                   help="write the bundle without validating it (the dispatcher still does)")
    p.add_argument("--reload", action="store_true",
                   help="then ask the running dispatcher (over ROS 2) to load it, and wait for "
                        "its answer")
    p.add_argument("--timeout", type=float, default=20.0, help="seconds to wait with --reload")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dispatcher.deploy.bundle import deploy
    from dispatcher.deploy.signing import load_private

    if (code := errors.missing([args.nets, args.params])) is not None:
        return code
    key = load_private(args.key) if args.key else None
    done = deploy(args.nets, args.target, args.params, check=args.check, key=key)
    if key is None:
        errors.warn(args, "the bundle is unsigned (no --key); only a dispatcher in development "
                    "mode loads it")
    if done.unchanged:
        print(f"bundle {done.version} is already current in {args.target}")
    else:
        was = f" (was {done.previous})" if done.previous else ""
        print(f"bundle {done.version} is current in {args.target}{was}")
    if not args.reload:
        return 0
    # The only module that talks ROS 2; imported by name because rclpy is untyped and stays
    # out of the strictly type-checked code.
    ros_node = importlib.import_module("dispatcher.ros.client")
    answer = ros_node.request_reload(str(args.target), timeout=args.timeout,
                                     key_file=str(args.key) if args.key else None)
    if answer is None:
        return errors.fail(args, f"no dispatcher answered within {args.timeout:g} s")
    if answer["accepted"]:
        print(f"the dispatcher runs bundle {answer['bundle_version']} for new behaviours")
        return 0
    print(f"the dispatcher refused the bundle; {answer['bundle_version']} stays active:",
          file=sys.stderr)
    for e in answer["errors"]:
        print(f"  {e}", file=sys.stderr)
    return 1
