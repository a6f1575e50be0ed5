"""Security: signed bundles, signed and authorised requests, replay protection, the policy's
owner and priority, protected nets, bounded and non-blocking reloads, the development mode.

The pure checks run without ROS; the attacks run against a real dispatcher process over DDS
on loopback, with real Ed25519 keys made for the session (tests/conftest.py `Security`)."""

from __future__ import annotations

import json
import os
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from conftest import BIN, ROOT, dispatcher_argv, ros_child_env, security, sign, start_dispatcher

from dispatcher.deploy import signing
from dispatcher.deploy.bundle import Trust, deploy, load_for_dispatch
from dispatcher.deploy.policy import Gatekeeper, PolicyError, Refused, RequestGuard, load_policy
from dispatcher.engine import records

NETS = ROOT / "generated_nets"
M = "rulelang_msgs/msg/"
ELEMENT = {"kind": "crosswalk", "id": 4, "distance": 20.0,
           "position": {"x": 50.0, "y": 1.0, "z": 0.0}}
T_RUN, T_KILL, T_RELOAD = "/rulelang/run", "/rulelang/kill", "/rulelang/reload"


# --------------------------------------------------------------------------- keys and bundles


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("keys")
    out: dict[str, Any] = {"dir": d}
    for name in ("good", "evil"):
        out[name] = signing.generate(d / f"{name}.key", d / f"{name}.pub")
        out[name + "_priv"] = signing.load_private(d / f"{name}.key")
    return out


def test_rulelang_keys_makes_a_private_file_only_its_owner_reads_and_prints_the_id(tmp_path):
    out = subprocess.run([str(BIN / "rulelang"), "keys", "generate", "car", "-o", str(tmp_path)],
                         capture_output=True, text=True, check=False, timeout=60)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "car.key").stat().st_mode & 0o777 == 0o600
    shown = subprocess.run([str(BIN / "rulelang"), "keys", "id", str(tmp_path / "car.pub")],
                           capture_output=True, text=True, check=False, timeout=60)
    assert shown.stdout.strip() in out.stdout
    again = subprocess.run([str(BIN / "rulelang"), "keys", "generate", "car", "-o",
                            str(tmp_path)], capture_output=True, text=True, check=False)
    assert again.returncode == 2 and "not overwriting" in again.stderr


def test_a_signed_bundle_loads_and_every_tampering_is_refused(tmp_path, keys):
    root = tmp_path / "root"
    target = root / "car"
    deploy(NETS, target, key=keys["good_priv"])
    trust = Trust({keys["good"].key_id: keys["good"]}, root)
    ok = load_for_dispatch(target, trust=trust)
    assert not ok.errors and ok.signed_by == keys["good"].key_id
    # Another key's bundle, an unsigned one, one outside the root: refused, nothing parsed.
    deploy(NETS, root / "evil", key=keys["evil_priv"])
    assert "not trusted" in " ".join(load_for_dispatch(root / "evil", trust=trust).errors)
    deploy(NETS, root / "plain")
    assert "bundle.sig" in " ".join(load_for_dispatch(root / "plain", trust=trust).errors)
    deploy(NETS, tmp_path / "outside", key=keys["good_priv"])
    refused = load_for_dispatch(tmp_path / "outside", trust=trust)
    assert "outside" in " ".join(refused.errors) and not refused.bundle.programs
    assert "bundle.json" in " ".join(load_for_dispatch(NETS, trust=Trust(trust.keys,
                                                                         NETS)).errors)
    # Changing what was signed: the parameters, the manifest.
    bundle = (target / "current").resolve()
    (bundle / "params.yaml").chmod(0o644)
    (bundle / "params.yaml").write_text("crosswalk: {slow_speed: 50.0}\n")
    assert "params.yaml is not the file that was signed" in " ".join(
        load_for_dispatch(target, trust=trust).errors)


def test_a_fifo_as_bundle_json_is_refused_without_blocking(tmp_path, keys):
    root = tmp_path / "root"
    bad = root / "fifo"
    bad.mkdir(parents=True)
    os.mkfifo(bad / "bundle.json")
    trust = Trust({keys["good"].key_id: keys["good"]}, root)
    result: list[Any] = []
    t = threading.Thread(target=lambda: result.append(load_for_dispatch(bad, trust=trust)),
                         daemon=True)
    t.start()
    t.join(10)
    assert result, "the reader blocked on a FIFO"
    assert "not a regular file" in " ".join(result[0].errors)
    # Also without a trust (development mode), and for a FIFO net file.
    assert "not a regular file" in " ".join(load_for_dispatch(bad).errors)


# --------------------------------------------------------------------------- the policy


@pytest.fixture
def policy_file(tmp_path, keys) -> Path:
    p = tmp_path / "policy.yaml"
    p.write_text(yaml.safe_dump({"replay_window": 5, "clients": {
        "gui": {"key": str(keys["dir"] / "good.pub"), "priority": 7, "run": ["*"],
                "kill": ["*"]}}}))
    return p


def test_a_request_runs_as_the_policys_owner_and_priority_never_as_it_claims(policy_file,
                                                                            keys):
    guard = RequestGuard(load_policy(policy_file))
    now = time.time_ns()
    req = signing.sign_request(T_RUN, {"net": "stop", "owner": "root", "priority": 1000},
                               keys["good_priv"], now)
    grant = guard.check("run", T_RUN, req, "stop", frozenset({"start", "selector"}), now)
    assert (grant.owner, grant.priority) == ("gui", 7)


def test_forged_replayed_stale_and_ungranted_requests_are_refused(policy_file, keys):
    guard = RequestGuard(load_policy(policy_file))
    now = time.time_ns()
    protected = frozenset({"start", "selector"})

    def refused(fields: dict[str, Any], net: str = "stop", action: Any = "run",
                topic: str = T_RUN) -> str:
        with pytest.raises(Refused) as exc:
            guard.check(action, topic, fields, net, protected, now)
        return str(exc.value)

    assert "not signed" in refused({"net": "stop"})
    evil = signing.sign_request(T_RUN, {"net": "stop"}, keys["evil_priv"], now)
    assert "not in the policy" in refused(evil)
    forged = dict(evil, key_id=keys["good"].key_id)  # claims the good key
    assert "does not verify" in refused(forged)
    good = signing.sign_request(T_RUN, {"net": "stop"}, keys["good_priv"], now)
    assert "does not verify" in refused(dict(good, net="overtaking"), "overtaking")
    # A run request's signature is not a kill request's.
    assert "does not verify" in refused(good, action="kill", topic=T_KILL)
    guard.check("run", T_RUN, good, "stop", protected, now)
    assert "a replay" in refused(good)
    old = signing.sign_request(T_RUN, {"net": "stop"}, keys["good_priv"], now - 60 * 10**9)
    assert "window" in refused(old)
    # "*" never covers the start task or the selector.
    kill = signing.sign_request(T_KILL, {"net": "start"}, keys["good_priv"], now + 1)
    assert "does not let 'gui' kill 'start'" in refused(kill, "start", "kill", T_KILL)
    reload = signing.sign_request(T_RELOAD, {"path": "/x"}, keys["good_priv"], now + 2)
    assert "reload bundles" in refused(reload, "", "reload", T_RELOAD)


def test_the_replay_guard_is_rebuilt_from_a_predecessors_log(policy_file, keys, tmp_path):
    from dispatcher.log.mcaplog import LogWriter, encoder
    from dispatcher.log.protocol import accepted_stamps, read_dispatcher_log

    now = time.time_ns()
    protected = frozenset({"start", "selector"})
    first = RequestGuard(load_policy(policy_file))
    good = signing.sign_request(T_RUN, {"net": "stop"}, keys["good_priv"], now)
    first.check("run", T_RUN, good, "stop", protected, now)
    # The predecessor logs what it accepted (its own start run carries no key).
    run = encoder(M + "RunRequest")
    with LogWriter(tmp_path / "before") as log:
        log.write(T_RUN, M + "RunRequest", run({"net": "start", "owner": "dispatcher"}), now)
        older = signing.sign_request(T_RUN, {"net": "stop"}, keys["good_priv"], now - 10**9)
        log.write(T_RUN, M + "RunRequest", run(older), now)
        log.write(T_RUN, M + "RunRequest", run(good), now)
    stamps = accepted_stamps(read_dispatcher_log(tmp_path / "before"))
    assert stamps == {keys["good"].key_id: now}
    restarted = RequestGuard(load_policy(policy_file))
    restarted.check("run", T_RUN, good, "stop", protected, now)  # a fresh guard takes it again
    rebuilt = RequestGuard(load_policy(policy_file))
    assert rebuilt.remember({**stamps, "not-a-policy-key": now}) == 1
    with pytest.raises(Refused, match="a replay"):
        rebuilt.check("run", T_RUN, good, "stop", protected, now)
    newer = signing.sign_request(T_RUN, {"net": "stop"}, keys["good_priv"], now + 1)
    assert rebuilt.check("run", T_RUN, newer, "stop", protected, now).owner


def test_a_policy_that_does_not_fit_is_a_clear_error(tmp_path, keys):
    for text, why in (("clients: [1]", "mapping"),
                      ("clients: {a: {priority: 1}}", "key"),
                      ("clients: {a: {key: nokey.pub}}", "cannot read"),
                      (f"clients: {{a: {{key: {keys['dir'] / 'good.pub'}, grant: x}}}}", "unknown"),
                      ("replay_window: -1", "positive")):
        (tmp_path / "p.yaml").write_text(text)
        with pytest.raises(PolicyError, match=why):
            load_policy(tmp_path / "p.yaml")
    with pytest.raises(PolicyError, match="no trusted keys"):
        Gatekeeper.from_params(str(NETS), "", "", "", dev=False)


def test_reasons_and_echoed_names_are_clipped():
    assert len(records.clip("x" * 1_000_000)) <= records.MAX_REASON
    assert len(records.name_of("n" * 10_000)) <= records.MAX_NAME + 2


# --------------------------------------------------------------------------- over DDS


@pytest.fixture(scope="module")
def secure(tmp_path_factory: pytest.TempPathFactory, probe: Any, inbox: Any) -> Any:
    """A dispatcher with the session's keys and policy; the start task runs. Ready when its
    report publishers have matched our inboxes (a drop is sent only to matched readers)."""
    for topic, type_ in (("/rulelang/dropped", M + "Dropped"),
                         ("/rulelang/status", M + "NetStatus"),
                         ("/rulelang/reload_result", M + "ReloadResult")):
        inbox(topic, type_)
    work = tmp_path_factory.mktemp("secure")
    disp = start_dispatcher(work, NETS, work / "log", snapshot_period=0.5)

    def matched() -> bool:
        return all(any(i.node_name == disp.node_name
                       for i in probe.node.get_publishers_info_by_topic(t))
                   for t in ("/rulelang/dropped", "/rulelang/status", "/rulelang/reload_result"))

    assert probe.spin_until(matched, 60), disp.err
    probe.spin_until(lambda: False, 1.0)  # both ends of each match see each other
    yield disp
    disp.stop()


def _pub(probe: Any, topic: str, type_: str) -> Any:
    pub = probe.publisher(topic, type_)
    assert probe.wait_matched(topic, 60)
    return pub


def _run_fields(net: str = "crosswalk") -> dict[str, Any]:
    return {"net": net, "args_json": json.dumps({"element": ELEMENT})}


@pytest.mark.ros
def test_forged_runs_are_refused_and_a_signed_one_runs_as_the_policy_says(secure, probe, inbox):
    status, dropped = inbox("/rulelang/status", M + "NetStatus"), inbox("/rulelang/dropped",
                                                                       M + "Dropped")
    s0, d0 = status.mark(), dropped.mark()
    run = _pub(probe, T_RUN, M + "RunRequest")
    run({**_run_fields(), "owner": "gui", "priority": 100})  # unsigned
    forged = sign(T_RUN, _run_fields(), "intruder")
    forged["key_id"] = sign(T_RUN, _run_fields(), "gui")["key_id"]  # claims the gui's key
    run(forged)
    assert dropped.wait(lambda m: "does not verify" in m["reason"], 30, d0), dropped.items[d0:]
    assert dropped.wait(lambda m: "not signed" in m["reason"], 30, d0)
    signed = sign(T_RUN, {**_run_fields(), "owner": "root", "priority": 1000}, "gui")
    run(signed)
    started = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk", 30, s0)
    assert started is not None and started["owner"] == "gui"
    assert [m for m in status.items[s0:] if m["event"] == "started"
            and m["net"] == "crosswalk"] == [started], "a forged run started a behaviour"
    # The same signed message again (a recorded request replayed): refused.
    d1 = dropped.mark()
    run(signed)
    assert dropped.wait(lambda m: "a replay" in m["reason"], 30, d1)
    # A spoofed kill: it claims the owner and a top priority, the key is the intruder's
    # (priority 1 in the policy): the engine refuses it; unsigned, it never gets there.
    kill = _pub(probe, T_KILL, M + "KillRequest")
    kill({"net": "crosswalk", "owner": "gui", "priority": 1000})
    assert dropped.wait(lambda m: "kill refused" in m["reason"], 30, d1)
    kill(sign(T_KILL, {"net": "crosswalk", "owner": "gui", "priority": 1000}, "intruder"))
    refused = status.wait(lambda m: m["event"] == "refused" and m["net"] == "crosswalk", 30, s0)
    assert refused is not None and "intruder" in refused["detail"], refused
    kill(sign(T_KILL, {"instance": started["instance"]}, "gui"))
    assert status.wait(lambda m: m["event"] == "killed" and m["instance"] == started["instance"],
                       30, s0)
    assert "Traceback" not in secure.err


@pytest.mark.ros
def test_killing_the_start_task_remotely_is_refused_unless_the_policy_names_it(secure, probe,
                                                                              inbox):
    status, dropped = inbox("/rulelang/status", M + "NetStatus"), inbox("/rulelang/dropped",
                                                                       M + "Dropped")
    s0, d0 = status.mark(), dropped.mark()
    kill = _pub(probe, T_KILL, M + "KillRequest")
    kill(sign(T_KILL, {"net": "start"}, "gui"))  # gui: kill ["*"], priority 10
    assert dropped.wait(lambda m: "does not let 'gui' kill 'start'" in m["reason"], 30, d0)
    run = _pub(probe, T_RUN, M + "RunRequest")
    run(sign(T_RUN, {"net": "selector"}, "gui"))
    assert dropped.wait(lambda m: "does not let 'gui' run 'selector'" in m["reason"], 30, d0)
    probe.spin_until(lambda: False, 1.0)
    assert not [m for m in status.items[s0:] if m["net"] in ("start", "selector")
                and m["event"] in ("killed", "started")]
    # The admin is named for it: its kill goes through (and a new start task is run).
    kill(sign(T_KILL, {"net": "start"}, "admin"))
    assert status.wait(lambda m: m["event"] == "killed" and m["net"] == "start", 30, s0)
    run(sign(T_RUN, {"net": "start"}, "admin"))
    assert status.wait(lambda m: m["event"] == "started" and m["net"] == "start", 30, s0)


@pytest.mark.ros
def test_reloads_forged_hostile_or_impossible_are_answered_and_refused(secure, probe, inbox,
                                                                       tmp_path):
    results = inbox("/rulelang/reload_result", M + "ReloadResult")
    status = inbox("/rulelang/status", M + "NetStatus")
    r0, s0 = results.mark(), status.mark()
    sec = security()
    reload = _pub(probe, T_RELOAD, M + "ReloadRequest")

    def answer(rid: str) -> dict[str, Any]:
        got = results.wait(lambda m: m["request_id"] == rid, 30, r0)
        assert got is not None, f"no answer to {rid}"
        return got

    # A bundle that passes every check but is not signed by the trusted key (an attacker's
    # folder inside the root), asked for with a valid request: refused.
    deploy(NETS, sec.bundles / "unsigned")
    reload(sign(T_RELOAD, {"path": str(sec.bundles / "unsigned"), "request_id": "unsigned"}))
    assert not answer("unsigned")["accepted"]
    assert "bundle.sig" in " ".join(answer("unsigned")["errors"])
    # A signed bundle outside the root.
    deploy(NETS, tmp_path / "elsewhere", key=signing.load_private(sec.bundle_key_file))
    reload(sign(T_RELOAD, {"path": str(tmp_path / "elsewhere"), "request_id": "outside"}))
    assert "outside" in " ".join(answer("outside")["errors"])
    # A good bundle, but an unsigned request, or one by a client without the reload grant.
    good = sec.signed(NETS)
    reload({"path": str(good), "request_id": "unsigned-request"})
    assert not answer("unsigned-request")["accepted"]
    reload(sign(T_RELOAD, {"path": str(good), "request_id": "no-grant"}, "gui"))
    assert not answer("no-grant")["accepted"]
    # A FIFO as bundle.json, and a path component longer than the OS allows: answered.
    fifo = sec.bundles / f"fifo-{os.getpid()}"
    fifo.mkdir(exist_ok=True)
    if not (fifo / "bundle.json").exists():
        os.mkfifo(fifo / "bundle.json")
    reload(sign(T_RELOAD, {"path": str(fifo), "request_id": "fifo"}))
    run = _pub(probe, T_RUN, M + "RunRequest")
    run(sign(T_RUN, _run_fields(), "late"))  # served while the FIFO reload is pending
    assert "not a regular file" in " ".join(answer("fifo")["errors"])
    assert status.wait(lambda m: m["event"] == "started" and m["owner"] == "late", 30, s0)
    long = str(sec.bundles / ("x" * 300))
    reload(sign(T_RELOAD, {"path": long, "request_id": "long"}))
    too_long = answer("long")
    assert not too_long["accepted"] and all(len(e) <= records.MAX_REASON
                                            for e in too_long["errors"])
    # The properly signed bundle from the root, with a granted request: accepted.
    reload(sign(T_RELOAD, {"path": str(good), "request_id": "good"}, "deployer"))
    assert answer("good")["accepted"], answer("good")
    probe.publisher(T_KILL, M + "KillRequest")(sign(T_KILL, {"net": "crosswalk"}, "late"))
    assert "Traceback" not in secure.err


@pytest.mark.ros
def test_a_huge_request_is_dropped_with_a_short_reason(secure, probe, inbox):
    dropped = inbox("/rulelang/dropped", M + "Dropped")
    d0 = dropped.mark()
    run = _pub(probe, T_RUN, M + "RunRequest")
    for _ in range(3):
        run({"net": "n" * 1_000_000})
    assert dropped.wait(lambda m: "unknown net" in m["reason"], 30, d0)
    assert probe.spin_until(lambda: len(dropped.items) - d0 >= 3, 30)
    assert max(len(m["reason"]) for m in dropped.items[d0:]) <= records.MAX_REASON


@pytest.mark.ros
def test_without_keys_the_dispatcher_refuses_to_start_and_the_dev_mode_is_loud(tmp_path):
    out = subprocess.run(dispatcher_argv(NETS, None, trusted_keys=""), check=False,
                         capture_output=True, text=True, timeout=120, env=ros_child_env())
    assert out.returncode == 2 and "no trusted keys" in out.stderr
    assert "Traceback" not in out.stderr
    dev = start_dispatcher(tmp_path, NETS, tmp_path / "log", insecure_dev_mode=True)
    try:
        assert "INSECURE DEVELOPMENT MODE" in dev.err
    finally:
        dev.stop()
    from dispatcher.log.mcaplog import Decoder, read_log

    log = read_log(tmp_path / "log")
    config = [Decoder(log.schemas).decode(r.type, r.data) for r in log.on("/rulelang/config")]
    assert "INSECURE DEVELOPMENT MODE" in json.loads(config[0]["data"])["security"]


def _namespaced(work: Path, ns: str, log: Path, name: str) -> Any:
    """A secure dispatcher in its own namespace (so no other test's dispatcher hears what this
    test publishes), ready."""
    from conftest import Proc, wait_for

    proc = Proc(name, [*dispatcher_argv(NETS, log, start="[]", snapshot_period=0.5),
                       "-r", f"__ns:={ns}", "-r", f"__node:={name}_{os.getpid()}"], work)
    proc.node_name = f"{name}_{os.getpid()}"
    if not wait_for(lambda: "running bundle" in proc.out or not proc.alive(), 60):
        proc.stop()
        raise AssertionError(proc.err)
    return proc


@pytest.mark.ros
def test_a_request_replayed_across_a_dispatcher_restart_or_to_another_car_is_refused(tmp_path, probe, inbox):
    from dispatcher.log.protocol import read_dispatcher_log

    ns = "/replay_guard"
    status = inbox(ns + T_RUN.replace("run", "status"), M + "NetStatus")
    dropped = inbox(ns + "/rulelang/dropped", M + "Dropped")
    run = probe.publisher(ns + T_RUN, M + "RunRequest")
    kill = probe.publisher(ns + T_KILL, M + "KillRequest")

    def ready(proc: Any) -> None:
        # This dispatcher's own endpoints (the killed one's stay in the graph for a while).
        assert probe.spin_until(lambda: {ns + T_RUN, ns + T_KILL} <= set(
            probe.node_subscriptions(proc.node_name, ns)), 60), proc.err
        assert probe.spin_until(lambda: all(any(
            i.node_name == proc.node_name for i in probe.node.get_publishers_info_by_topic(t))
            for t in (ns + "/rulelang/status", ns + "/rulelang/dropped")), 60), proc.err
        probe.spin_until(lambda: False, 1.0)  # both ends of each match see each other

    logs = tmp_path / "logs"
    first = _namespaced(tmp_path, ns, logs / "a", "replay_a")
    second = None
    try:
        ready(first)
        s0, d0 = status.mark(), dropped.mark()
        # Signed for the car in the root namespace: it does not verify at this one.
        run(sign(T_RUN, _run_fields(), "gui"))
        other_car = dropped.wait(lambda m: m["topic"] == T_RUN, 30, d0)
        assert other_car is not None and "does not verify" in other_car["reason"], \
            dropped.items[d0:]
        recorded = sign(ns + T_RUN, _run_fields(), "gui")
        run(recorded)
        started = status.wait(lambda m: m["event"] == "started" and m["net"] == "crosswalk",
                              30, s0)
        assert started is not None and started["owner"] == "gui"
        first.kill9()  # a crash, well within the request's 30 s window
        second = _namespaced(tmp_path, ns, logs / "b", "replay_b")
        ready(second)
        s1, d1 = status.mark(), dropped.mark()
        run(recorded)  # the recorded request, replayed to the restarted dispatcher
        refused = dropped.wait(lambda m: m["topic"] == T_RUN, 30, d1)
        assert refused is not None and "a replay" in refused["reason"], dropped.items[d1:]
        assert not [m for m in status.items[s1:] if m["event"] == "started"]
        # A fresh request of the same client is carried out: the resumed crosswalk is killed.
        kill(sign(ns + T_KILL, {"instance": started["instance"]}, "gui"))
        assert status.wait(lambda m: m["event"] == "killed"
                           and m["instance"] == started["instance"], 30, s1), second.err
    finally:
        first.stop()
        if second is not None:
            second.stop()
    config = read_dispatcher_log(logs / "b").configs[0].raw
    assert config["replay_guard_from"] == [str(logs / "a")]
