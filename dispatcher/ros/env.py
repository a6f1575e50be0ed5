"""Finding the project's ROS 2 message package (rulelang_msgs) from any process of the venv.

`scripts/build_msgs.sh` installs rulelang_msgs into a prefix beside the venv (`.venv/rulelang_msgs`).
Three things must point there for rclpy to use those messages:
  - `sys.path`, to import `rulelang_msgs.msg`;
  - `AMENT_PREFIX_PATH`, for the ament index (type descriptions, tools);
  - `LD_LIBRARY_PATH` *as the dynamic loader saw it at process start*: the rosidl typesupport
    dlopen()s `librulelang_msgs__rosidl_typesupport_*.so` by name, so setting the variable
    in-process is too late (verified: "invalid allocator" at create_subscription).

What we chose: build_msgs.sh copies this file into the prefix as `rulelang_msgs_env.py` and
writes `_rulelang_msgs.pth` into the venv's site-packages: a path line for the prefix's
site-packages and an import line calling `activate(prefix)`. `.pth` files run in name order,
so ours runs before `ros_wheels_bootstrapper.pth`, which re-executes the interpreter once with
`os.environ`'s LD_LIBRARY_PATH: the variables we add here reach the loader of the re-executed
process. Every `.venv/bin/python`, console script (`rulelang-dispatcher`, `rulelang-simcar`) and
subprocess thus finds the package without `make` or a sourced shell. If the bootstrapper has
already run (inherited guard) but our library folder is missing, `activate` re-executes once
itself. The Makefile's exports do the same for make's own children and are harmless twice.
On a car with a system ROS 2 the package is built with colcon and found by `setup.bash`, and
none of this runs (no .pth is installed there).

This module has no imports from the project and no side effects on import; nor have the
modules that use it (node, client, simcar): `require_messages` activates at run time.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from rulecore.errors import RulelangError

_GUARD = "_RULELANG_MSGS_REEXEC"


def _prepend(var: str, value: str) -> bool:
    """Put `value` first in the path list `var` unless it is there; True if it changed."""
    parts = [p for p in os.environ.get(var, "").split(os.pathsep) if p]
    if value in parts:
        return False
    os.environ[var] = os.pathsep.join([value, *parts])
    return True


def site_packages(prefix: str | Path) -> Path:
    v = sys.version_info
    return Path(prefix) / "lib" / f"python{v.major}.{v.minor}" / "site-packages"


def activate(prefix: str) -> None:
    """Make the rulelang_msgs install at `prefix` visible to this process and its children."""
    if not Path(prefix).is_dir():
        return
    sp = str(site_packages(prefix))
    if sp not in sys.path:
        sys.path.append(sp)
    _prepend("PYTHONPATH", sp)
    # The venv itself is an ament prefix too (the wheels install their index there).
    _prepend("AMENT_PREFIX_PATH", sys.prefix)
    _prepend("AMENT_PREFIX_PATH", prefix)
    lib_changed = _prepend("LD_LIBRARY_PATH", str(Path(prefix) / "lib"))
    # The wheels' bootstrapper re-executes with our LD_LIBRARY_PATH unless it already ran; in
    # that case the loader never saw our folder, so re-execute once ourselves.
    if lib_changed and os.environ.get("_ROS_WHEELS_BOOTSTRAP_COMPLETE") and not os.environ.get(
            _GUARD) and getattr(sys, "orig_argv", None):
        os.environ[_GUARD] = "1"
        try:
            os.execve(sys.executable, sys.orig_argv, dict(os.environ))
        except OSError:
            pass  # carry on; the clear error comes from `require_messages`


def default_prefix() -> Path:
    """Where the set-up installs rulelang_msgs for this interpreter's venv."""
    return Path(sys.prefix) / "rulelang_msgs"


def environment(prefix: str | Path | None = None,
                base: dict[str, str] | None = None) -> dict[str, str]:
    """An environment for a child process that finds rulelang_msgs (for tests and scripts)."""
    env = dict(os.environ if base is None else base)
    pre = str(Path(prefix) if prefix is not None else default_prefix())

    def add(var: str, value: str) -> None:
        parts = [p for p in env.get(var, "").split(os.pathsep) if p]
        if value not in parts:
            env[var] = os.pathsep.join([value, *parts])

    add("PYTHONPATH", str(site_packages(pre)))
    add("AMENT_PREFIX_PATH", sys.prefix)
    add("AMENT_PREFIX_PATH", pre)
    add("LD_LIBRARY_PATH", str(Path(pre) / "lib"))
    return env


class MessagesMissing(RulelangError, RuntimeError):
    """rulelang_msgs cannot be imported: the set-up has not built it."""


def require_messages() -> None:
    """Make this venv's rulelang_msgs install visible (`activate`: a no-op when the .pth hook
    did it at start-up, or on a car whose ROS 2 set-up finds the package), then raise a clear
    error (not an ImportError traceback) when rulelang_msgs is unavailable.

    Every entry point and client calls this before `rclpy.init`, never at import time: so
    importing a module of `dispatcher.ros` has no side effects (no environment change, no
    re-exec), and a process that only imports one (the layer test, a tool) is left alone.
    Importing rclpy itself needs none of this (the wheels' own bootstrapper sets up its
    libraries); only the message package does, when a message type is first used."""
    activate(str(default_prefix()))
    try:
        import rulelang_msgs.msg  # noqa: F401
    except ImportError as exc:
        raise MessagesMissing(
            f"the ROS 2 message package rulelang_msgs is not installed ({exc}); "
            "run `make setup` (it runs scripts/build_msgs.sh)") from None


def claim_domain(lock_dir: str = "/tmp") -> tuple[int, object]:
    """A ROS_DOMAIN_ID (1..101) that no other run on this machine holds: each candidate is a
    lock file, held as long as the returned handle stays open (test sessions, benchmarks and
    the demo all claim theirs this way, so concurrent runs never cross-talk)."""
    import fcntl

    start = os.getpid() % 101
    for k in range(101):
        domain = 1 + (start + k) % 101
        fh = open(f"{lock_dir}/rulelang-ros-domain-{domain}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return domain, fh
    raise RuntimeError("no free ROS domain id (1..101) on this machine")
