"""Counterexamples of system properties written as scenarios (the scenarios/*.yaml format of
dispatcher/sim/scenario.py), so that `rulelang simulate` replays one to the same violation: its
messages carry the values the solver chose for the step's guards, timeouts become the time
the timer takes, and an expectation states the property (`expect_none` of the command).
"""

from __future__ import annotations

from typing import Any

from rulecore.bindings import root_resolved
from rulecore.netmodel import Expr, Net, NeverSendAfter, action_exprs, refs_in
from rulelang.analysis.system import SystemResult, Violation, all_actions


def _reads(nets: list[Net], events: set[str]) -> set[tuple[str, ...]]:
    """The field paths the nets read of messages of `events` (a message lacking one is
    refused for that event by the engine, so a scenario must carry them)."""
    exprs: list[Expr | None] = []
    for n in nets:
        exprs += [e.where for e in n.events]
        exprs += [t.trigger.guard for t in n.transitions]
        exprs += [x for a in all_actions(n) for x in action_exprs(a)]
        if n.activation is not None:
            exprs += [v for _, v in n.activation.args]
    return {r.path for e in exprs for r in refs_in(e) if r.kind == "event"
            and r.name in events and r.path}


def _nested(values: dict[tuple[str, ...], Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, value in sorted(values.items(), key=lambda kv: len(kv[0])):
        box = out
        for part in path[:-1]:
            nxt = box.setdefault(part, {})
            box = nxt if isinstance(nxt, dict) else {}
        if not isinstance(box.get(path[-1]), dict):
            box[path[-1]] = value
    return out


def scenario_of(v: Violation, result: SystemResult) -> tuple[dict[str, Any] | None, str]:
    """The counterexample as a scenario (scenarios/*.yaml format) whose replay by `rulelang
    simulate` fails on an expectation that states the violated property, or None and why."""
    sysm = result.system
    if sysm is None:
        return None, "no system model"
    nets = [sn.net for sn in sysm.nets.values()]
    known = [d for d in sysm.durations.values() if d is not None and d > 0]
    gap = min([0.01, *(d / 4 for d in known)])
    t = 0.0
    started: dict[tuple[str, str], float] = {}
    steps: list[dict[str, Any]] = []
    after_at: float | None = None
    prop = v.source if isinstance(v.source, NeverSendAfter) else None
    for ext, o in v.steps:
        if ext[0] == "message":
            t += gap
            _, topic, subset = ext
            values: dict[tuple[str, ...], Any] = {p: 0.0 for p in _reads(nets, set(subset))}
            latest: dict[str, dict[tuple[str, ...], Any]] = {}
            for key, value in (o.answer.values if o.answer else ()):
                if key[0] == "msg" and key[1] == topic and key[2]:
                    values[key[2]] = value  # type: ignore[index]
                elif key[0] == "latest" and key[2]:
                    latest.setdefault(str(key[1]), {})[key[2]] = value  # type: ignore[index]
            # The latest values the guards read (a speed-aware activation reads the car's
            # speed): published just before, on their events' topics (unfiltered ones only:
            # a filtered event's value is not the scenario's to choose).
            for event, fields in sorted(latest.items()):
                binding = sysm.events.get(event)
                if binding is not None and binding.where is None:
                    steps.append({"at": round(t - gap / 2, 6), "topic": binding.topic,
                                  "data": _nested(fields)})
            step: dict[str, Any] = {"at": round(t, 6), "topic": topic}
            if values:
                step["data"] = _nested(values)
            steps.append(step)
            if prop is not None and set(subset) & set(prop.after):
                after_at = t
        elif ext[0] == "timeout":
            net = o.labels[0][1]
            d = sysm.durations.get((net, ext[2]))
            if d is None or (net, ext[2]) not in started:
                return None, f"timer {net}.{ext[2]} has no constant length"
            t = max(t + gap, started[(net, ext[2])] + d)
        elif ext[0] == "immediate":
            return None, "a step is a guard over values the scenario cannot set"
        for lab in o.labels:
            if lab[0] == "timer":
                started[(lab[1], lab[2])] = t
    end = round(t + gap, 6)
    if prop is not None and after_at is not None:
        cmd = next((c for n in nets for c in n.commands if c.name == prop.command), None)
        if cmd is None:
            return None, f"no binding of {prop.command!r}"
        steps.append({"expect_none": {"from": round(after_at, 6), "to": end,
                                      "topic": root_resolved(cmd.topic)}})
    elif v.prop == "preempted_finally_first":
        # The last step kills one and starts the other at one instant: the order there.
        steps.append({"expect_order": {"at": round(t, 6), "first": v.behaviour,
                                       "then": v.other}})
    elif v.prop == "one_behaviour_at_a_time":
        steps.append({"expect_marking": {"at": end, "net": v.behaviour, "running": False}})
    else:
        return None, "this property has no expectation a finite scenario can state"
    return {"name": f"counterexample: {v.prop}", "nets": list(sysm.roots), "until": end,
            "steps": steps}, ""
