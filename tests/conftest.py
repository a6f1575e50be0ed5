"""Shared fixtures. ROS 2: DDS kept on loopback, a ROS domain of our own per test session,
helpers to run the dispatcher and the simulated car as separate processes."""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import reaper

from dispatcher.car import processes
from dispatcher.ros import env as ros_env

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent

# Nothing this test suite runs may send DDS traffic beyond 127.0.0.1, whatever the shell says.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)


_DOMAIN, _DOMAIN_LOCK = ros_env.claim_domain()
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)


def pytest_report_header() -> str:
    return f"ROS_DOMAIN_ID={_DOMAIN} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"


# What the suite measures but never asserts (a timed assertion fails on a loaded machine and
# says nothing on an idle one): one line each, printed at the end of the run, so a CI log
# shows it beside the results.
MEASURED: list[str] = []


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if MEASURED:
        terminalreporter.section("measured (reported, not asserted)")
        for line in MEASURED:
            terminalreporter.write_line(line)


# `make test` sets up everything the suite needs (Chromium, SUMO, the message package), so
# there a skip can only hide a test that did not run: RULELANG_NO_SKIPS=1 turns every skip
# (in a test, a fixture or at import) into a failure that names its reason.
NO_SKIPS = os.environ.get("RULELANG_NO_SKIPS") == "1"


def _no_skip(report: Any) -> None:
    if NO_SKIPS and report.skipped and not hasattr(report, "wasxfail"):
        reason = report.longrepr[-1] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = "failed"
        report.longrepr = f"skipped under make test (RULELANG_NO_SKIPS=1): {reason}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: Any, call: Any) -> Iterator[None]:
    outcome = yield
    _no_skip(outcome.get_result())  # type: ignore[attr-defined]


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: Any) -> Iterator[None]:
    outcome = yield
    _no_skip(outcome.get_result())  # type: ignore[attr-defined]


def ros_child_env() -> dict[str, str]:
    """The environment for a ROS child process: loopback, our domain, the message package."""
    return processes.ros_environment(_DOMAIN)


# --------------------------------------------------------------------------- processes


def wait_for(predicate: Callable[[], bool], timeout: float, interval: float = 0.05) -> bool:
    """Poll, never sleep a fixed time: a loaded 2-core machine may be slow."""
    end = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() > end:
            return False
        time.sleep(interval)


class Proc(processes.Proc):
    """The product's process wrapper (dispatcher/car/processes.py) in a test's folder, on this
    session's domain, tracked by the reaper and tied to our life (pdeathsig): a test that
    fails before its stop() cannot leave a dispatcher running past the session."""

    def __init__(self, name: str, argv: list[str], workdir: Path) -> None:
        super().__init__(name, argv, workdir, ros_child_env(), launch=tracked, cwd=workdir)
        self.node_name = ""

    def stop(self, timeout: float = 15.0) -> int:
        return super().stop(timeout)


def tracked(argv: list[str], kwargs: dict[str, Any]) -> subprocess.Popen[Any]:
    """Launch a child tied to this session's life (tests/reaper.py): every test's processes."""
    return reaper.track(subprocess.Popen([*reaper.pdeathsig_prefix(), *argv], **kwargs))


# --------------------------------------------------------------------------- keys and policy

# The clients of the test policy: name -> (priority, extra grants). Every one may run and kill
# the behaviours ("*"); `admin` may also run and kill the start task and the selector;
# `deployer` and `test` may reload.
CLIENTS: dict[str, tuple[int, dict[str, Any]]] = {
    "test": (3, {"reload": True}), "intruder": (1, {}), "late": (0, {}), "count": (0, {}),
    "qos": (0, {}), "early": (0, {}),
    "gui": (10, {}), "deployer": (0, {"reload": True}),
    "admin": (100, {"run": ["*", "start", "selector"], "kill": ["*", "start", "selector"]}),
}


class Security:
    """Real Ed25519 keys for the test session: a bundle-signing key, the clients of a policy,
    and signed deploy targets of the compiled nets folders the tests run."""

    def __init__(self, root: Path) -> None:
        from dispatcher.deploy import signing

        self.root = root
        self.keys = root / "keys"
        self.keys.mkdir(parents=True)
        self.bundles = root / "targets"  # the dispatchers' bundle_root
        self.bundles.mkdir()
        self.bundle_key_file = self.keys / "bundles.key"
        signing.generate(self.bundle_key_file, self.keys / "bundles.pub")
        policy: dict[str, Any] = {"replay_window": 30, "clients": {}}
        for name, (priority, extra) in CLIENTS.items():
            if name == "deployer":  # the deploy workstation: one key signs bundles and reloads
                for end in ("key", "pub"):
                    (self.keys / f"deployer.{end}").symlink_to(f"bundles.{end}")
            else:
                signing.generate(self.keys / f"{name}.key", self.keys / f"{name}.pub")
            policy["clients"][name] = {"key": f"keys/{name}.pub", "priority": priority,
                                       "run": ["*"], "kill": ["*"], **extra}
        import yaml

        self.policy = root / "policy.yaml"
        self.policy.write_text(yaml.safe_dump(policy))
        self._private = {n: signing.load_private(self.keys / f"{n}.key") for n in CLIENTS}
        self._last = 0

    def key_file(self, client: str) -> Path:
        return self.keys / f"{client}.key"

    def sign(self, topic: str, fields: dict[str, Any], client: str = "test") -> dict[str, Any]:
        """`fields` signed by `client`, stamped now (strictly newer than the last one)."""
        from dispatcher.deploy.signing import sign_request

        self._last = max(time.time_ns(), self._last + 1)
        return sign_request(topic, fields, self._private[client], self._last)

    def signed(self, nets: Path | str) -> Path:
        """A deploy target inside the bundle root holding `nets` signed (made once)."""
        from dispatcher.deploy.bundle import deploy
        from dispatcher.deploy.signing import load_private

        src = Path(nets).resolve()
        target = self.bundles / hashlib.sha256(str(src).encode()).hexdigest()[:12]
        deploy(src, target, check=False, key=load_private(self.bundle_key_file))
        return target

    def params(self) -> dict[str, Any]:
        return {"trusted_keys": self.keys / "bundles.pub", "policy": self.policy,
                "bundle_root": self.bundles}


_security: list[Security] = []


def security() -> Security:
    if not _security:
        _security.append(Security(Path(tempfile.mkdtemp(prefix="rulelang-test-keys-"))))
    return _security[0]


def pytest_sessionfinish() -> None:
    ended = reaper.reap()  # no dispatcher or simcar outlives the session
    if ended:
        print(f"\nreaper: ended {len(ended)} child process(es) the tests left running: "
              f"{', '.join(map(str, ended))}")
    for sec in _security:
        shutil.rmtree(sec.root, ignore_errors=True)


def sign(topic: str, fields: dict[str, Any], client: str = "test") -> dict[str, Any]:
    return security().sign(topic, fields, client)


def dispatcher_argv(nets: Path | str, log: Path | None, **params: Any) -> list[str]:
    """The dispatcher's command line. Unless the test asks for `insecure_dev_mode` or gives
    its own `trusted_keys`, it runs secure: a compiled nets folder is deployed signed into the
    session's bundle root first, and the session's keys and policy are its parameters."""
    if not params.get("insecure_dev_mode") and "trusted_keys" not in params:
        sec = security()
        path = Path(nets)
        if (path / "manifest.json").is_file() and not (path / "bundle.json").exists():
            nets = sec.signed(path)
        params = {**sec.params(), **params}
    argv = [str(BIN / "rulelang-dispatcher"), "--ros-args", "-p", f"nets:={nets}",
            "-p", f"log:={log if log is not None else 'none'}"]
    for key, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        argv += ["-p", f"{key}:={text or chr(34) * 2}"]  # "" is YAML's empty string
    return argv


_node_names = iter(range(1, 10_000))


def start_dispatcher(workdir: Path, nets: Path | str, log: Path | None, name: str = "dispatcher",
                     **params: Any) -> Proc:
    """A dispatcher process, started and ready. Each gets its own node name, so the ROS graph
    never mixes it up with one that was just killed (DDS forgets a dead node only after its
    lease expires)."""
    node_name = f"rulelang_dispatcher_{os.getpid()}_{next(_node_names)}"
    proc = Proc(name, [*dispatcher_argv(nets, log, **params), "-r", f"__node:={node_name}"],
                workdir)
    proc.node_name = node_name
    if not wait_for(lambda: "running bundle" in proc.out or not proc.alive(), 60):
        proc.stop()
        raise AssertionError(f"the dispatcher did not start:\n{proc.err}")
    if not proc.alive():
        raise AssertionError(f"the dispatcher exited:\n{proc.err}")
    return proc


def simcar_argv(scenario: Path, *extra: str) -> list[str]:
    return [str(BIN / "rulelang-simcar"), str(scenario), "--nets", str(ROOT / "generated_nets"),
            *extra]


@pytest.fixture(scope="session")
def probe() -> Iterator[Any]:
    """This test process's own ROS node (through the project's ROS port), for publishing
    requests and watching the dispatcher's topics and the ROS graph."""
    from dispatcher.ros.client import RosSession

    session = RosSession(f"rulelang_test_probe_{os.getpid()}")
    yield session
    session.close()


class Inbox:
    """Messages a probe subscription collected, polled by spinning the probe."""

    def __init__(self, probe: Any, topic: str, type_: str, latched: bool = False) -> None:
        self.items: list[dict[str, Any]] = []
        self.probe = probe
        probe.subscribe(topic, type_, self.items.append, latched=latched)

    def mark(self) -> int:
        """Where the next test's messages begin (the inbox is shared by the session)."""
        return len(self.items)

    def wait(self, predicate: Callable[[dict[str, Any]], bool], timeout: float = 30.0,
             since: int = 0) -> dict[str, Any] | None:
        found: list[dict[str, Any]] = []

        def done() -> bool:
            found[:] = [m for m in self.items[since:] if predicate(m)]
            return bool(found)

        self.probe.spin_until(done, timeout)
        return found[0] if found else None


@pytest.fixture(scope="session")
def inbox(probe: Any) -> Callable[[str, str], Inbox]:
    made: dict[str, Inbox] = {}

    def get(topic: str, type_: str) -> Inbox:
        if topic not in made:
            made[topic] = Inbox(probe, topic, type_, latched=topic == "/rulelang/snapshot")
        return made[topic]

    return get
