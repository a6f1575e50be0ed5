"""Small nets built in Python for the engine, loader and simulator tests (the car interface of
docs/contracts.md, and a builder that turns place names into ids)."""

from __future__ import annotations

from typing import Any

from rulecore.netmodel import (
    Action,
    Binary,
    CommandBinding,
    Const,
    EventBinding,
    Expr,
    Net,
    Param,
    Place,
    Publish,
    Ref,
    StartTimer,
    TimeoutTrigger,
    Transition,
    Trigger,
    Variable,
    place_id,
    transition_id,
)

BOOL, F64 = "std_msgs/msg/Bool", "std_msgs/msg/Float64"


def _is(value: bool, name: str) -> Expr:
    return Binary("==", Ref("event", name, ("data",)), Const(value))


EVENTS: dict[str, EventBinding] = {e.name: e for e in (
    EventBinding("next_element", "/map_manager/next_element",
                 "rulelang_msgs/msg/RegulatoryElement", module="map_manager"),
    EventBinding("pedestrian", "/event_monitor/pedestrian", BOOL, _is(True, "pedestrian"), module="event_monitor"),
    EventBinding("no_pedestrian", "/event_monitor/pedestrian", BOOL, _is(False, "no_pedestrian"), module="event_monitor"),
    EventBinding("safe_merge", "/event_monitor/merge", BOOL, _is(True, "safe_merge"), module="event_monitor"),
    EventBinding("not_safe_merge", "/event_monitor/merge", BOOL, _is(False, "not_safe_merge"), module="event_monitor"),
    EventBinding("velocity", "/local_nav/velocity", F64, module="local_nav"),
    EventBinding("front_car", "/event_monitor/front_car_speed", F64, module="event_monitor"),
    EventBinding("pose", "/localization/pose", "geometry_msgs/msg/PoseStamped", module="localization"),
    EventBinding("start_button", "/user_gui/start", "std_msgs/msg/Empty", module="user_gui"),
)}
COMMANDS: dict[str, CommandBinding] = {c.name: c for c in (
    CommandBinding("follow_path", "/local_nav/follow_path", F64, module="local_nav"),
    CommandBinding("reduce_speed", "/local_nav/max_speed", F64, module="local_nav"),
    CommandBinding("user_error", "/user_gui/error", "std_msgs/msg/String", module="user_gui"),
    CommandBinding("user_info", "/user_gui/info", "std_msgs/msg/String", module="user_gui"),
    # the monitor requests make /event_monitor/* the event monitors (rulecore.car)
    CommandBinding("watch", "/event_monitor/request", "rulelang_msgs/msg/MonitorRequest",
                   module="event_monitor"),
)}


def publish(command: str, **fields: Any) -> Publish:
    c = COMMANDS[command]
    return Publish(command, c.topic, c.type, tuple(
        ((k,), v if isinstance(v, (Const, Ref, Binary)) else Const(v))
        for k, v in fields.items()))


def place(name: str, *entry: Action, initial: bool = False, end: bool = False) -> dict[str, Any]:
    return {"name": name, "entry": entry, "initial": initial, "end": end}


def trans(name: str, src: str | list[str], dst: str | list[str], trigger: Trigger,
          *actions: Action, priority: int = 0) -> dict[str, Any]:
    return {"name": name, "src": [src] if isinstance(src, str) else src,
            "dst": [dst] if isinstance(dst, str) else dst, "trigger": trigger,
            "actions": actions, "priority": priority}


def ini(first: str) -> list[dict[str, Any]]:
    """A 0.3 s starting sequence, as the paper opens every net (the compiler no longer adds
    one: engine tests use it as a plain timer): ini --(timer "ini", 0.3 s)--> first."""
    return [place("ini", StartTimer("ini", Const(0.3)), initial=True),
            trans("ini_timeout", "ini", first, TimeoutTrigger("ini"))]


def make_net(name: str, *items: dict[str, Any] | list[dict[str, Any]], kind: str = "behaviour",
             params: tuple[Param, ...] = (), variables: tuple[Variable, ...] = (),
             events: tuple[str, ...] | None = None, commands: tuple[str, ...] | None = None,
             forever: bool = False) -> Net:
    flat: list[dict[str, Any]] = []
    for it in items:
        flat.extend(it if isinstance(it, list) else [it])
    places = [Place(place_id(name, p["name"]), p["name"], p["initial"], p["end"], p["entry"])
              for p in flat if "entry" in p]
    transitions = [Transition(transition_id(name, t["name"]), t["name"],
                              tuple(place_id(name, s) for s in t["src"]),
                              tuple(place_id(name, d) for d in t["dst"]),
                              t["trigger"], t["actions"], t["priority"])
                   for t in flat if "trigger" in t]
    return Net(name=name, kind=kind, places=tuple(places),  # type: ignore[arg-type]
               transitions=tuple(transitions), forever=forever,
               events=tuple(EVENTS[e] for e in (events if events is not None else EVENTS)),
               commands=tuple(COMMANDS[c] for c in (commands if commands is not None
                                                    else COMMANDS)),
               params=params, variables=variables)
