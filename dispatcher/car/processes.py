"""Child processes of a run (dispatchers, bridges, simulated cars): their ROS environment, and a process with its output in files, stopped with SIGINT then SIGKILL, that dies with its parent.

The one process wrapper: `rulelang drive --ros` (sumo_run.py) uses it as it is; the tests
extend it (tests/conftest.py: each process tracked by the session's reaper). No rclpy here.
"""

from __future__ import annotations

import signal
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from dispatcher.ros import env as ros_env

STOP_TIMEOUT = 20.0  # s a child gets to end cleanly (a dispatcher closes its log, sends its
# safe command) before SIGKILL

Launcher = Callable[[list[str], dict[str, Any]], "subprocess.Popen[Any]"]


def ros_environment(domain: int) -> dict[str, str]:
    """A child's environment: loopback DDS, the domain, the message package."""
    env = ros_env.environment()
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["ROS_DOMAIN_ID"] = str(domain)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def _die_with_parent() -> None:
    """In the child before exec: the kernel SIGKILLs it when the process that started it dies
    (prctl PR_SET_PDEATHSIG), so no dispatcher or bridge outlives a killed `rulelang drive`."""
    import ctypes

    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG


def launch(argv: list[str], kwargs: dict[str, Any]) -> subprocess.Popen[Any]:
    """The default launcher: a child that dies with this process."""
    return subprocess.Popen(argv, preexec_fn=_die_with_parent, **kwargs)  # noqa: PLW1509


class Proc:
    """A child process with its output in files (read them any time, no pipe to fill up)."""

    def __init__(self, name: str, argv: list[str], folder: Path, env: dict[str, str],
                 launch: Launcher = launch, cwd: Path | None = None) -> None:
        """`launch` starts it (the tests tie each process to their session with it)."""
        folder.mkdir(parents=True, exist_ok=True)
        self.name = name
        self.out_path, self.err_path = folder / f"{name}.out", folder / f"{name}.err"
        self._files: list[IO[str]] = [open(self.out_path, "w"), open(self.err_path, "w")]  # noqa: SIM115
        self.popen = launch(argv, {"stdout": self._files[0], "stderr": self._files[1],
                                   "env": env, "cwd": cwd, "start_new_session": True})

    @property
    def out(self) -> str:
        return self.out_path.read_text(errors="replace")

    @property
    def err(self) -> str:
        return self.err_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.popen.poll() is None

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def kill9(self) -> None:
        """SIGKILL: a crash, as far as the child can tell."""
        if self.alive():
            self.popen.kill()
        self.popen.wait()

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """SIGINT (a clean shutdown: the dispatcher closes its log, sends its safe command),
        SIGKILL if it hangs; the exit code."""
        if self.alive():
            self.popen.send_signal(signal.SIGINT)
            if self.wait(timeout) is None:
                self.kill9()
        for f in self._files:
            f.close()
        return int(self.popen.returncode)
