"""Nets built in Python for the review/monitor tests: a start task, a small selector and the
paper's crosswalk behaviour (Fig. 6), independent of the compiler."""

from __future__ import annotations

from rulecore.netmodel import (
    Activation,
    Binary,
    CommandBinding,
    Const,
    EndedTrigger,
    EventBinding,
    ImmediateTrigger,
    MessageTrigger,
    Net,
    Param,
    Place,
    Publish,
    Ref,
    RunNet,
    SourceRef,
    StartTimer,
    TimeoutTrigger,
    Transition,
    Variable,
    place_id,
    transition_id,
)

F64 = "std_msgs/msg/Float64"
BOOL = "std_msgs/msg/Bool"
ELEMENT = "rulelang_msgs/msg/RegulatoryElement"


def _ini(net: str, first: str, src: str) -> tuple[Place, Transition]:
    ini = Place(place_id(net, "ini"), "ini", initial=True,
                entry=(StartTimer("ini", Const(0.3)),), source=SourceRef(src, 1, 1))
    t = Transition(transition_id(net, "ini_done"), "ini_done", (ini.id,),
                   (place_id(net, first),), TimeoutTrigger("ini"))
    return ini, t


def crosswalk_net(src: str = "rules/crosswalk.rl") -> Net:
    n = "crosswalk"
    P = lambda name: place_id(n, name)
    ini, t_ini = _ini(n, "watch", src)
    watch = Place(P("watch"), "watch", entry=(
        Publish("watch", "/event_monitor/request", "rulelang_msgs/msg/MonitorRequest",
                ((("kind",), Const("pedestrian")), (("enable",), Const(True)))),
        StartTimer("confirm", Ref("param", "confirm_timeout")),
    ), source=SourceRef(src, 12, 3))
    proceed = Place(P("proceed"), "proceed", entry=(
        Publish("follow_path", "/local_nav/follow_path", F64,
                ((("data",), Ref("param", "slow_speed")),)),), source=SourceRef(src, 16, 3))
    stop = Place(P("stop"), "stop", entry=(
        Publish("stop_at_line", "/local_nav/stop_at", "rulelang_msgs/msg/StopAt",
                ((("distance",), Ref("input", "element", ("distance",))),)),),
        source=SourceRef(src, 20, 3))
    end = Place(P("END"), "END", end=True, source=SourceRef(src, 30, 3))
    near = Binary("<", Ref("event", "element_passed", ("id",)), Const(0))
    ts = (
        t_ini,
        Transition(transition_id(n, "no_pedestrian"), "no_pedestrian", (watch.id,),
                   (proceed.id,), MessageTrigger("no_pedestrian"), source=SourceRef(src, 13, 5)),
        Transition(transition_id(n, "pedestrian"), "pedestrian", (watch.id,), (stop.id,),
                   MessageTrigger("pedestrian"), priority=1, source=SourceRef(src, 14, 5)),
        Transition(transition_id(n, "no_answer"), "no_answer", (watch.id,), (stop.id,),
                   TimeoutTrigger("confirm"), source=SourceRef(src, 15, 5)),
        Transition(transition_id(n, "person_on_crossing"), "person_on_crossing",
                   (proceed.id,), (stop.id,), MessageTrigger("pedestrian"),
                   source=SourceRef(src, 17, 5)),
        Transition(transition_id(n, "crossing_clear"), "crossing_clear", (stop.id,),
                   (proceed.id,), MessageTrigger("no_pedestrian"), source=SourceRef(src, 21, 5)),
        Transition(transition_id(n, "passed"), "passed", (proceed.id,), (end.id,),
                   MessageTrigger("element_passed", Binary(
                       "and", Binary("==", Ref("event", "element_passed", ("id",)),
                                     Ref("input", "element", ("id",))),
                       Binary("or", near, Const(True)))),
                   source=SourceRef(src, 18, 5)),
    )
    return Net(
        name=n, kind="behaviour", places=(ini, watch, proceed, stop, end), transitions=ts,
        doc="Paper Fig. 6: slow down at a crosswalk, stop for pedestrians.",
        events=(
            EventBinding("pedestrian", "/event_monitor/pedestrian", BOOL,
                         Binary("==", Ref("event", "pedestrian", ("data",)), Const(True)),
                         module="event_monitor"),
            EventBinding("no_pedestrian", "/event_monitor/pedestrian", BOOL,
                         Binary("==", Ref("event", "no_pedestrian", ("data",)), Const(False)),
                         module="event_monitor"),
            EventBinding("element_passed", "/map_manager/element_passed", ELEMENT,
                         module="map_manager"),
        ),
        commands=(
            CommandBinding("watch", "/event_monitor/request", "rulelang_msgs/msg/MonitorRequest",
                           module="event_monitor"),
            CommandBinding("follow_path", "/local_nav/follow_path", F64, module="local_nav"),
            CommandBinding("stop_at_line", "/local_nav/stop_at", "rulelang_msgs/msg/StopAt",
                           module="local_nav"),
        ),
        params=(Param("slow_speed", "float", 3.0), Param("confirm_timeout", "float", 2.0)),
        variables=(Variable("element", "message", message_type=ELEMENT, kind="input"),),
        activation=Activation(
            MessageTrigger("next_element", Binary(
                "and", Binary("==", Ref("event", "next_element", ("kind",)), Const("crosswalk")),
                Binary("<", Ref("event", "next_element", ("distance",)), Const(30.0)))),
            priority=2, timeout=Const(120.0),
            args=(("element", Ref("event", "next_element")),)),
        source_file=src, source=SourceRef(src, 1, 1),
    )


def selector_net() -> Net:
    n = "selector"
    P = lambda name: place_id(n, name)
    ini, t_ini = _ini(n, "select", "rules/selector")
    select = Place(P("select"), "select")
    run_cw = Place(P("run_crosswalk"), "run_crosswalk", entry=(
        RunNet("crosswalk", (("element", Ref("event", "next_element")),)),))
    ts = (
        t_ini,
        Transition(transition_id(n, "to_crosswalk"), "to_crosswalk", (select.id,),
                   (run_cw.id,), MessageTrigger("next_element", Binary(
                       "<", Ref("event", "next_element", ("distance",)), Const(30.0)))),
        Transition(transition_id(n, "crosswalk_ended"), "crosswalk_ended", (run_cw.id,),
                   (select.id,), EndedTrigger("crosswalk")),
    )
    return Net(name=n, kind="selector", places=(ini, select, run_cw), transitions=ts,
               forever=True,
               events=(EventBinding("next_element", "/map_manager/next_element", ELEMENT,
                                    module="map_manager"),))


def start_net() -> Net:
    n = "start"
    P = lambda name: place_id(n, name)
    ini, t_ini = _ini(n, "wait", "rules/start.rl")
    wait = Place(P("wait"), "wait")
    run = Place(P("run"), "run", entry=(
        RunNet("selector"), Publish("follow_path", "/local_nav/follow_path", F64,
                                    ((("data",), Const(9.0)),))))
    ts = (
        t_ini,
        Transition(transition_id(n, "go"), "go", (wait.id,), (run.id,),
                   MessageTrigger("start_button")),
        Transition(transition_id(n, "stop"), "stop", (run.id,), (wait.id,),
                   ImmediateTrigger(Binary("==", Ref("global", "stopped"), Const(True)))),
    )
    return Net(name=n, kind="task", places=(ini, wait, run), transitions=ts, forever=True,
               events=(EventBinding("start_button", "/user_gui/start", "std_msgs/msg/Empty",
                                    module="user_gui"),),
               commands=(CommandBinding("follow_path", "/local_nav/follow_path", F64,
                                        module="local_nav"),),
               variables=(Variable("stopped", "bool", False),))


def all_nets() -> list[Net]:
    return [start_net(), selector_net(), crosswalk_net()]
