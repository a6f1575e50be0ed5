"""Closed-loop runs over ROS 2 as processes: the nets deployed as a signed bundle, then per run
a `rulelang-dispatcher` (use_sim_time, its log the run's log) and a `rulelang-sumo-bridge`
on the claimed loopback ROS domain (`rulelang drive --ros`, the demo, tests, benchmark).

No rclpy here: it starts processes and reads what they write.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from dispatcher.car.processes import Launcher, Proc, launch, ros_environment
from dispatcher.deploy import signing
from dispatcher.deploy.bundle import deploy
from dispatcher.ros import env as ros_env
from rulecore.errors import RulelangError

BIN = Path(sys.executable).parent
START_TIMEOUT = 60.0  # s for a dispatcher to come up on a loaded machine


class RosRunError(RulelangError):
    """A process of the run failed; the text says which and shows its stderr."""


class RosDrive:
    """A deployed bundle, and runs against it over ROS 2 (a context manager: the keys are
    temporary; the bundle target stays, since the logs name it for `rulelang replay`)."""

    def __init__(self, nets: str | Path, target: str | Path,
                 params_file: str | Path | None = None, domain: int | None = None,
                 launch: Launcher = launch) -> None:
        """`launch` starts each process (tests tie them to their own life with it)."""
        self.launch = launch
        self._keys = tempfile.TemporaryDirectory(prefix="rulelang-drive-keys-")
        keys = Path(self._keys.name)
        signing.generate(keys / "drive.key", keys / "drive.pub")
        self.public_key = keys / "drive.pub"
        self.target = Path(target).resolve()
        deploy(nets, self.target, params_file=params_file, check=False,
               key=signing.load_private(keys / "drive.key"))
        self._lock: object | None = None
        if domain is None:
            domain, self._lock = ros_env.claim_domain()
        self.domain = domain
        self.env = ros_environment(domain)
        self._count = 0

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, value: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        self._keys.cleanup()
        if self._lock is not None:
            self._lock.close()  # type: ignore[attr-defined]
            self._lock = None

    def start_dispatcher(self, log: Path | None, folder: Path, name: str) -> Proc:
        """A dispatcher on sim time, started and ready."""
        argv = [str(BIN / "rulelang-dispatcher"), "--ros-args",
                "-p", f"nets:={self.target}", "-p", f"log:={log if log is not None else 'none'}",
                "-p", "use_sim_time:=true", "-p", f"trusted_keys:={self.public_key}",
                # Each run starts fresh: a log beside it is another run's, not a crash.
                "-p", "resume:=false", "-r", f"__node:={name}"]
        proc = Proc("dispatcher", argv, folder, self.env, self.launch)
        end = time.monotonic() + START_TIMEOUT
        while "running bundle" not in proc.out:
            if not proc.alive() or time.monotonic() > end:
                proc.stop()
                raise RosRunError(f"the dispatcher did not start:\n{proc.err[-2000:]}")
            time.sleep(0.05)
        return proc

    def start_bridge(self, world: str | Path, seed: int, folder: Path, dispatcher: str,
                     log: Path | None, samples: bool) -> tuple[Proc, Path]:
        report = folder / "bridge.json"
        argv = [str(BIN / "rulelang-sumo-bridge"), str(world), "--nets", str(self.target),
                "--seed", str(seed), "--report", str(report), "--dispatcher", f"/{dispatcher}",
                "--log", str(log) if log is not None else "",
                "--name", f"{dispatcher}_bridge", *(["--samples"] if samples else [])]
        return Proc("bridge", argv, folder, self.env, self.launch), report

    def run(self, world: str | Path, seed: int, folder: Path, log: Path | None = None,
            samples: bool = True, timeout: float = 1800.0) -> dict[str, Any]:
        """One executive run of `world` over ROS 2: the run's row, as `rulelang drive`
        reports it (with `safe_stops`; `error` when a process failed)."""
        self._count += 1
        name = f"rulelang_dispatcher_{os.getpid()}_{self._count}"
        row: dict[str, Any] = {"world": str(world), "mode": "executive", "seed": seed}
        try:
            dispatcher = self.start_dispatcher(log, folder, name)
        except RosRunError as exc:
            return {**row, "error": str(exc)}
        try:
            bridge, report = self.start_bridge(world, seed, folder, name, log, samples)
            code = bridge.wait(timeout)
            if code is None:
                bridge.stop()
                return {**row, "error": f"the bridge did not finish within {timeout:g} s"}
            bridge.stop()
        finally:
            dispatcher.stop()
        if not report.is_file() or code not in (0, 1):
            return {**row, "error": f"the bridge failed (exit {code}):\n{bridge.err[-2000:]}"}
        out: dict[str, Any] = json.loads(report.read_text())
        return out
