"""Run and kill requests of the dispatcher node (authorised by the policy) and its start runs."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from dispatcher.deploy.policy import Action, Refused
from dispatcher.engine import records
from dispatcher.engine.heartbeat import RUNNING, SAFE_STATE
from dispatcher.log.protocol import T_RELOAD, T_RUN, local_name

if TYPE_CHECKING:
    from dispatcher.ros.node import Dispatcher


def protected(disp: Dispatcher) -> frozenset[str]:
    """The nets that keep the executive alive: the start tasks and the selector."""
    return frozenset(disp.bundle.bundle.start) | {
        n for n, prog in disp.bundle.bundle.programs.items() if prog.net.kind == "selector"}


def authorise(disp: Dispatcher, action: Action, topic: str, fields: dict[str, Any],
               net: str) -> tuple[str, int] | None:
    """The owner and priority of a request the policy grants; None (dropped) if not.
    The authorised request is logged (with that owner and priority)."""
    try:
        # The signature covers the topic as this node hears it (its namespace included):
        # a request signed for one car does not verify at another car on the domain.
        wire = disp.node.resolve_topic_name(local_name(topic))
        who = disp.gate.authorise(action, wire, fields, net, protected(disp))
    except Refused as exc:
        key = records.name_of(fields.get("key_id", ""))
        disp._drop(topic, f"{exc} (key {key}, net {records.name_of(net)})")
        return None
    if topic != T_RELOAD:
        logged = dict(fields, owner=who.owner, priority=who.priority)
        disp._log_message(topic, logged)
    else:
        disp._log_message(topic, fields)
    return who.owner, who.priority


def on_run(disp: Dispatcher, topic: str, fields: dict[str, Any]) -> None:
    try:
        order = records.run_order(fields)
    except records.ConvertError as exc:
        disp._drop(topic, str(exc))
        return
    if order.net not in disp.engine.nets:
        disp._drop(topic, f"run request for unknown net {records.name_of(order.net)} "
                   f"(known: {records.clip(', '.join(sorted(disp.engine.nets)))})")
        return
    who = authorise(disp, "run", topic, fields, order.net)
    if who is None:
        return
    order = records.RunOrder(order.net, who[0], who[1], order.mode, order.args)
    disp._step(lambda: run(disp, order))


def run(disp: Dispatcher, order: records.RunOrder) -> None:
    if disp.heartbeat_state == SAFE_STATE:  # the operator takes over
        disp.log_.warning(f"safe state ended by a run of {order.net} ({order.owner})")
        disp.heartbeat_state = RUNNING
    disp.engine.request_run(order.net, owner=order.owner, priority=order.priority,
                            mode=order.mode, args=order.args)


def on_kill(disp: Dispatcher, topic: str, fields: dict[str, Any]) -> None:
    try:
        order = records.kill_order(fields)
    except records.ConvertError as exc:
        disp._drop(topic, str(exc))
        return
    if isinstance(order.target, str) and order.target not in disp.engine.nets:
        disp._drop(topic, f"kill request for unknown net {records.name_of(order.target)}")
        return
    running = {i["instance"]: i["net"] for i in disp.engine.instances()}
    if isinstance(order.target, int) and order.target not in running:
        disp._drop(topic, f"kill request for instance {order.target}, which is not running")
        return
    net = order.target if isinstance(order.target, str) else str(running[order.target])
    who = authorise(disp, "kill", topic, fields, net)
    if who is None:
        return
    order = records.KillOrder(order.target, who[0], who[1])
    disp._step(lambda: kill(disp, order))


def kill(disp: Dispatcher, order: records.KillOrder) -> None:
    disp.engine.request_kill(order.target, owner=order.owner, priority=order.priority)


def start(disp: Dispatcher, names: list[str]) -> None:
    for name in names:
        # Logged as a run request so that a replay starts the same nets at the same time.
        disp._log_message(T_RUN, {"net": name, "owner": "dispatcher", "priority": 0,
                                  "mode": "parallel", "args_json": ""})
        disp.engine.request_run(name, owner="dispatcher")
