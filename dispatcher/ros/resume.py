"""Crash resume: a dispatcher that finds its predecessor's log unclosed rebuilds the state from it, or declares its safe state.

The rebuild is the replay machinery (`dispatcher.log.replay.restore`) driving the node's own,
fresh engine through the dead dispatcher's log at the logged times, with the node's outputs
silenced: the engine ends in the same markings, its timers at the recorded deadlines (a timer
that expired while no dispatcher ran fires at the first step after the resume). It is trusted
only when every logged decision was made again and the log ran the bundle this dispatcher
runs. Otherwise — another bundle, an unreadable or inconsistent log — the dispatcher goes to
its declared safe state instead of starting fresh: no net runs, the heartbeat says
`safe_state` (the car-side contract: a controlled stop), a `safe_state` status record and the
log tell the user why; an authorised run request (the operator's) ends it.

Also here, as part of the node's start: finding the crashed predecessor (the newest log beside
ours left unclosed) and seeding the replay guard from the logs beside ours.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from dispatcher.deploy.policy import Gatekeeper
from dispatcher.engine import records
from dispatcher.engine.heartbeat import RESUMED as HB_RESUMED
from dispatcher.engine.heartbeat import SAFE_STATE
from dispatcher.engine.instance import InstanceView
from dispatcher.log.mcaplog import LogError, bag_file, in_use, regenerate_metadata, was_finished
from dispatcher.log.protocol import T_STATUS, accepted_stamps, read_dispatcher_log
from dispatcher.log.replay import ReplayError, ReplayResult, chain_start_ns, read_chain, restore
from dispatcher.ros.host import Host
from dispatcher.ros.reports import Reports

RESUMED, SAFE = "resumed", "safe_state"


class Resumable(Host, Protocol):
    """What a resume needs of the node beyond its parts' common surface: an engine it can
    replace and drive on the logged clock, with the node's outputs silenced."""

    restoring: ReplayResult | None  # set while a resume drives the engine: outputs recorded

    def set_engine_time(self, seconds: float) -> None:
        """The engine's clock: the logged time of the dead dispatcher."""

    def fresh_engine(self, seconds: float) -> None:
        """A new, empty engine whose clock starts at `seconds`."""

    def reset_engine(self) -> None:
        """A new, empty engine at the node clock; nothing of the old one's work survives."""

    def heartbeat(self) -> None:
        """One heartbeat now (the state just changed)."""


@dataclass
class ResumeOutcome:
    kind: str  # RESUMED or SAFE
    source: str  # the predecessor's log
    reason: str = ""
    instances: list[InstanceView] = field(default_factory=list)
    inputs: int = 0

    @property
    def resumed(self) -> bool:
        """The state was rebuilt (not the safe state)."""
        return self.kind == RESUMED

    def to_json(self) -> dict[str, Any]:
        return {"outcome": self.kind, "from": self.source, "reason": self.reason,
                "inputs": self.inputs,
                "instances": [{"instance": i.instance, "net": i.net,
                               "marking": list(i.marking), "timers": i.timers}
                              for i in self.instances]}


def rebuild(host: Resumable, predecessor: str) -> ResumeOutcome:
    """Drive `host.engine` through `predecessor`'s log (the node's callbacks stay quiet
    while `host.restoring` is set) and judge the result."""
    result = ReplayResult(Path(predecessor), host.version)
    try:
        chain = read_chain(predecessor)  # each log of the chain read once
    except (ReplayError, OSError) as exc:
        return ResumeOutcome(SAFE, predecessor, f"the state cannot be rebuilt: {exc}")
    # An engine that begins where the dead one began (an engine's clock never goes back).
    host.fresh_engine(chain_start_ns(chain) / 1e9)
    host.restoring = result
    set_clock: Callable[[float], None] = host.set_engine_time
    try:
        restore(chain, host.engine, host.bundle, set_clock, result)
    except (ReplayError, OSError, ValueError, KeyError) as exc:
        return ResumeOutcome(SAFE, predecessor, f"the state cannot be rebuilt: {exc}")
    finally:
        host.restoring = None
    if not result.same:
        return ResumeOutcome(SAFE, predecessor, "the state cannot be rebuilt: the log's "
                             "decisions are not made again (" + "; ".join(result.mismatches[:2])
                             + ")")
    return ResumeOutcome(RESUMED, predecessor, "", host.running(), result.inputs)


def crashed_predecessor(log_dir: Path | None, logger: Any) -> str:
    """The newest other log beside ours (`log_dir`), if its dispatcher died without closing
    it: this start is then a restart after a crash, and the log says so."""
    if log_dir is None:
        return ""
    here = log_dir.resolve()
    # A log another running dispatcher holds is not a predecessor (its writer is alive).
    others = [d for d in here.parent.iterdir()
              if d.is_dir() and d.resolve() != here and bag_file(d).is_file()
              and not in_use(d)]
    if not others:
        return ""
    newest = max(others, key=lambda d: bag_file(d).stat().st_mtime)
    if was_finished(newest):
        return ""
    logger.warning(f"restarting after a crash: the previous log {newest} was not closed")
    try:  # its metadata.yaml was as stale as its last refresh: current from the MCAP now
        regenerate_metadata(newest)
    except LogError as exc:
        logger.warning(f"cannot bring {newest}/metadata.yaml up to date: {exc}")
    return str(newest)


def restore_replay_guard(gate: Gatekeeper, log_dir: Path | None, logger: Any) -> list[str]:
    """Seed the replay guard with the newest stamp per key that the logs beside ours
    recorded as accepted, so a request replayed across a restart (a crash or not) is
    still a replay. Only logs written to within two replay windows can matter: a stamp
    is at most one window ahead of the dispatcher that accepted it, and a replay is
    refused anyway once its stamp is one window behind now. Without a log
    (`log:=none`) there is nothing to rebuild from (docs/security.md)."""
    guard = gate.guard
    if guard is None or log_dir is None:
        return []
    since = time.time() - 2 * guard.policy.window_s
    here = log_dir.resolve()
    used: list[str] = []
    for d in sorted(here.parent.iterdir()):
        try:
            if d.resolve() == here or bag_file(d).stat().st_mtime < since:
                continue
            stamps = accepted_stamps(read_dispatcher_log(d))
        except (OSError, LogError):
            continue  # not a log (or not readable): it cannot have accepted anything
        guard.remember(stamps)
        used.append(str(d))
    if used:
        logger.info(f"replay guard: the newest accepted stamps of {len(guard.last_stamp)}"
                    f" keys rebuilt from {', '.join(used)}")
    return used


def resume(host: Resumable, predecessor: str) -> ResumeOutcome:
    outcome = rebuild(host, predecessor)
    host.tick()  # back to the node clock
    if outcome.kind != RESUMED:
        # Nothing of a half-rebuilt state survives: a fresh engine, no subscriptions.
        host.reset_engine()
    return outcome


def announce_resume(host: Resumable, outcome: ResumeOutcome, reports: Reports) -> None:
    """Say what the resume did (log, status, heartbeat), then carry on."""
    host.tick()
    if outcome.kind == RESUMED:
        host.heartbeat_state = HB_RESUMED
        running = ", ".join(f"{i.net}#{i.instance} {list(i.marking)}"
                            for i in outcome.instances) or "no net"
        host.logger.warning(f"resumed after a crash from {outcome.source}: {running}")
        for i in outcome.instances:
            host.publish(T_STATUS, node_status(host, "resumed", i.net, i.instance,
                                               list(i.marking), f"rebuilt from {outcome.source}",
                                               i.owner))
        # Subscriptions of the rebuilt nets, then timers that expired meanwhile fire.
        host.step(host.engine.advance)
    else:
        host.heartbeat_state = SAFE_STATE
        host.logger.error(f"SAFE STATE after a crash: {outcome.reason}; no net runs until "
                          "an authorised run request")
        host.publish(T_STATUS, node_status(host, "safe_state", "dispatcher", 0, [],
                                           records.clip(outcome.reason)))
    host.heartbeat()
    reports.publish_snapshot()


def node_status(host: Host, event: str, net: str, instance: int, marking: list[str],
                detail: str, owner: str = "") -> dict[str, Any]:
    return {"stamp": records.time_fields(host.seconds()), "event": event,
            "instance": instance, "net": net, "owner": owner, "parent": 0,
            "marking": list(marking), "transition": "", "cause": "resume",
            "detail": detail, "bundle_version": host.version}
