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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dispatcher.log.mcaplog import LogError
from dispatcher.log.protocol import read_dispatcher_log
from dispatcher.log.replay import ReplayError, ReplayResult, chain_start_ns, restore

RESUMED, SAFE = "resumed", "safe_state"


@dataclass
class ResumeOutcome:
    kind: str  # RESUMED or SAFE
    source: str  # the predecessor's log
    reason: str = ""
    instances: list[dict[str, Any]] = field(default_factory=list)
    inputs: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"outcome": self.kind, "from": self.source, "reason": self.reason,
                "inputs": self.inputs,
                "instances": [{"instance": i["instance"], "net": i["net"],
                               "marking": i["marking"], "timers": i["timers"]}
                              for i in self.instances]}


def rebuild(dispatcher: Any, predecessor: str) -> ResumeOutcome:
    """Drive `dispatcher.engine` through `predecessor`'s log (the node's callbacks stay quiet
    while `dispatcher.restoring` is set) and judge the result."""
    result = ReplayResult(Path(predecessor), dispatcher.version)
    try:
        t0 = chain_start_ns(read_dispatcher_log(predecessor))
    except LogError as exc:
        return ResumeOutcome(SAFE, predecessor, f"the state cannot be rebuilt: {exc}")
    # An engine that begins where the dead one began (an engine's clock never goes back).
    dispatcher.fresh_engine(t0 / 1e9)
    dispatcher.restoring = result

    def set_clock(t: float) -> None:
        dispatcher.set_engine_time(t)

    try:
        restore(predecessor, dispatcher.engine, dispatcher.bundle, set_clock, result)
    except (ReplayError, OSError, ValueError, KeyError) as exc:
        return ResumeOutcome(SAFE, predecessor, f"the state cannot be rebuilt: {exc}")
    finally:
        dispatcher.restoring = None
    if not result.same:
        return ResumeOutcome(SAFE, predecessor, "the state cannot be rebuilt: the log's "
                             "decisions are not made again (" + "; ".join(result.mismatches[:2])
                             + ")")
    return ResumeOutcome(RESUMED, predecessor, "", dispatcher.engine.instances(), result.inputs)
