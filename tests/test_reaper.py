"""The reaper (tests/reaper.py): a child process a test started does not outlive the session,
whether the test's set-up failed before its teardown or pytest itself was SIGKILLed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, wait_for

TESTS = ROOT / "tests"

# A child that ignores SIGINT and SIGTERM, as a hung dispatcher would.
STUBBORN = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(600)")

SETUP_FAILS = '''
import sys
from pathlib import Path
import pytest
sys.path.insert(0, {tests!r})
from conftest import {what}

@pytest.fixture
def broken(tmp_path):
    {start}
    Path({pidfile!r}).write_text(str(proc.popen.pid))
    raise RuntimeError("set-up fails after the child started")

def test_never_runs(broken):
    pass
'''

HANGS = '''
import sys, time
from pathlib import Path
sys.path.insert(0, {tests!r})
from conftest import Proc

def test_hangs(tmp_path):
    proc = Proc("stubborn", [sys.executable, "-c", {code!r}], tmp_path)
    Path({pidfile!r}).write_text(str(proc.popen.pid))
    time.sleep(600)
'''


def gone(pid: int) -> bool:
    """Not running (a zombie waiting for its new parent counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state in ("Z", "X")


def child_pytest(test_file: Path, tmp: Path) -> subprocess.Popen[str]:
    # The tests' folder first, the product where this session finds it (a worktree's
    # PYTHONPATH, or the venv's install).
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(TESTS), str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                             "-p", "reaper", "--rootdir", str(tmp), str(test_file)],
                            cwd=tmp, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def test_a_child_left_by_a_failed_set_up_is_ended_at_session_finish(tmp_path):
    pidfile = tmp_path / "pid"
    start = f'proc = Proc("stubborn", [sys.executable, "-c", {STUBBORN!r}], tmp_path)'
    test = tmp_path / "test_child.py"
    test.write_text(SETUP_FAILS.format(tests=str(TESTS), what="Proc", start=start,
                                       pidfile=str(pidfile)))
    session = child_pytest(test, tmp_path)
    out, _ = session.communicate(timeout=120)
    assert session.returncode != 0 and "set-up fails" in out, out
    pid = int(pidfile.read_text())
    assert "reaper: ended 1 child" in out, out
    assert wait_for(lambda: gone(pid), 10), f"pid {pid} survived the session:\n{out}"


@pytest.mark.ros
def test_a_dispatcher_whose_test_fails_in_set_up_does_not_outlive_the_session(tmp_path):
    pidfile = tmp_path / "pid"
    start = (f"proc = start_dispatcher(tmp_path, {str(ROOT / 'generated_nets')!r}, None, "
             "insecure_dev_mode=True)")
    test = tmp_path / "test_child.py"
    test.write_text(SETUP_FAILS.format(tests=str(TESTS), what="start_dispatcher", start=start,
                                       pidfile=str(pidfile)))
    session = child_pytest(test, tmp_path)
    out, _ = session.communicate(timeout=180)
    assert "set-up fails" in out, out
    pid = int(pidfile.read_text())
    assert "reaper: ended 1 child" in out, out
    assert wait_for(lambda: gone(pid), 10), f"dispatcher {pid} survived the session:\n{out}"


def test_a_sigkilled_test_session_takes_its_children_with_it(tmp_path):
    pidfile = tmp_path / "pid"
    test = tmp_path / "test_child.py"
    test.write_text(HANGS.format(tests=str(TESTS), code=STUBBORN, pidfile=str(pidfile)))
    session = child_pytest(test, tmp_path)
    try:
        assert wait_for(lambda: pidfile.is_file() and pidfile.read_text(), 60)
        pid = int(pidfile.read_text())
        assert not gone(pid)
        session.send_signal(signal.SIGKILL)  # no hook, no atexit runs now
        session.communicate(timeout=30)
        assert wait_for(lambda: gone(pid), 10), f"pid {pid} outlived the SIGKILLed session"
    finally:
        if session.poll() is None:
            session.kill()
