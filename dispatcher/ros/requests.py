"""Run and kill requests of the dispatcher node (authorised by the policy) and its start runs."""

from __future__ import annotations

from typing import Any

from dispatcher.deploy.policy import Action, Refused
from dispatcher.engine import records
from dispatcher.engine.heartbeat import RUNNING, SAFE_STATE
from dispatcher.log.protocol import T_RELOAD, T_RUN, local_name
from dispatcher.ros.host import Host


def protected(host: Host) -> frozenset[str]:
    """The nets that keep the executive alive: the start tasks and the selector."""
    return frozenset(host.bundle.bundle.start) | {
        n for n, prog in host.bundle.bundle.programs.items() if prog.net.kind == "selector"}


def authorise(host: Host, action: Action, topic: str, fields: dict[str, Any],
               net: str) -> tuple[str, int] | None:
    """The owner and priority of a request the policy grants; None (dropped) if not.
    The authorised request is logged (with that owner and priority)."""
    try:
        # The signature covers the topic as this node hears it (its namespace included):
        # a request signed for one car does not verify at another car on the domain.
        wire = host.node.resolve_topic_name(local_name(topic))
        who = host.gate.authorise(action, wire, fields, net, protected(host))
    except Refused as exc:
        key = records.name_of(fields.get("key_id", ""))
        host.drop(topic, f"{exc} (key {key}, net {records.name_of(net)})")
        return None
    if topic != T_RELOAD:
        logged = dict(fields, owner=who.owner, priority=who.priority)
        host.log_message(topic, logged)
    else:
        host.log_message(topic, fields)
    return who.owner, who.priority


def on_run(host: Host, topic: str, fields: dict[str, Any]) -> None:
    try:
        order = records.run_order(fields)
    except records.ConvertError as exc:
        host.drop(topic, str(exc))
        return
    if order.net not in host.engine.nets:
        host.drop(topic, f"run request for unknown net {records.name_of(order.net)} "
                   f"(known: {records.clip(', '.join(sorted(host.engine.nets)))})")
        return
    who = authorise(host, "run", topic, fields, order.net)
    if who is None:
        return
    order = records.RunOrder(order.net, who[0], who[1], order.mode, order.args)
    host.step(lambda: run(host, order))


def run(host: Host, order: records.RunOrder) -> None:
    if host.heartbeat_state == SAFE_STATE:  # the operator takes over
        host.logger.warning(f"safe state ended by a run of {order.net} ({order.owner})")
        host.heartbeat_state = RUNNING
    host.engine.request_run(order.net, owner=order.owner, priority=order.priority,
                            mode=order.mode, args=order.args)


def on_kill(host: Host, topic: str, fields: dict[str, Any]) -> None:
    try:
        order = records.kill_order(fields)
    except records.ConvertError as exc:
        host.drop(topic, str(exc))
        return
    if isinstance(order.target, str) and order.target not in host.engine.nets:
        host.drop(topic, f"kill request for unknown net {records.name_of(order.target)}")
        return
    running = {i.instance: i.net for i in host.running()}
    if isinstance(order.target, int) and order.target not in running:
        host.drop(topic, f"kill request for instance {order.target}, which is not running")
        return
    net = order.target if isinstance(order.target, str) else str(running[order.target])
    who = authorise(host, "kill", topic, fields, net)
    if who is None:
        return
    order = records.KillOrder(order.target, who[0], who[1])
    host.step(lambda: kill(host, order))


def kill(host: Host, order: records.KillOrder) -> None:
    host.engine.request_kill(order.target, owner=order.owner, priority=order.priority)


def start(host: Host, names: list[str]) -> None:
    for name in names:
        # Logged as a run request so that a replay starts the same nets at the same time.
        host.log_message(T_RUN, {"net": name, "owner": "dispatcher", "priority": 0,
                                  "mode": "parallel", "args_json": ""})
        host.engine.request_run(name, owner="dispatcher")
