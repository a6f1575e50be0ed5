"""No child process outlives the test session: every dispatcher, simulated car or monitor a test
starts is tracked here and its whole process group is ended when the session finishes.

Three layers, because a test can leave a child behind in three ways:
  - a fixture or test that fails between starting a child and its own `stop()` (set-up
    failures skip the teardown code after the failing line): `pytest_sessionfinish` ends every
    tracked child that is still alive (SIGINT, so a dispatcher closes its log, then SIGKILL of
    the process group after a grace period);
  - pytest itself ending without its hooks (an exception in a hook, `sys.exit` from a plugin):
    the same reaping runs from `atexit`;
  - pytest being SIGKILLed (a CI job timeout): no Python code runs then, so children are started
    under `setpriv --pdeathsig KILL` (util-linux), which makes the kernel SIGKILL the child when
    the process that started it dies. The signal is tied to the *thread* that forked: start
    children from the main thread (fixtures do).

A plugin of its own (conftest.py loads it with `pytest_plugins`), so a test can run a pytest
session with just this plugin and show that nothing survives it (tests/test_reaper.py).
"""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import subprocess
import time
from typing import Any

GRACE_S = 5.0  # a dispatcher's clean shutdown (safe command, log index) takes well under this

_tracked: list[subprocess.Popen[Any]] = []


def pdeathsig_prefix() -> list[str]:
    """argv prefix that makes the kernel SIGKILL the child when this process dies."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "KILL"] if setpriv else []


def track(popen: subprocess.Popen[Any]) -> subprocess.Popen[Any]:
    """Remember a child (started with start_new_session=True: its pid is its process group)."""
    _tracked.append(popen)
    return popen


def survivors() -> list[int]:
    return [p.pid for p in _tracked if p.poll() is None]


def _signal_group(p: subprocess.Popen[Any], sig: int) -> None:
    try:
        os.killpg(p.pid, sig)  # its own session: the group is the child and what it started
    except (ProcessLookupError, PermissionError):
        try:
            p.send_signal(sig)
        except ProcessLookupError:
            pass


def reap() -> list[int]:
    """End every tracked child still alive; returns the pids it had to end."""
    alive = [p for p in _tracked if p.poll() is None]
    for p in alive:
        _signal_group(p, signal.SIGINT)
    end = time.monotonic() + GRACE_S
    for p in alive:
        try:
            p.wait(timeout=max(0.0, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for p in alive:
        _signal_group(p, signal.SIGKILL)  # also what the child left behind in its group
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    _tracked[:] = [p for p in _tracked if p.poll() is None]
    return [p.pid for p in alive]


atexit.register(reap)


def pytest_sessionfinish(session: Any) -> None:
    ended = reap()
    if ended:
        # Loud: a test left a child running (its teardown did not run or did not stop it).
        print(f"\nreaper: ended {len(ended)} child process(es) left running by the tests: "
              f"{', '.join(map(str, ended))}")
