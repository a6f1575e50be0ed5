"""The car as the nets describe it: which topics are event monitors, which commands set the
speed, which module a topic belongs to. Every topic and module comes from the bindings the
compiler carries from `rules/car.rl` into each net, so no stage hard-codes a car topic; what
is fixed here is the vocabulary the rules use for the car (command and event names of
car.rl) and the project's own monitor protocol type."""

from __future__ import annotations

from collections.abc import Iterable

from rulecore.netmodel import Net

# The request the executive sends to the event monitors (rulelang_msgs, the project's own
# message package): the module that obeys it is the event-monitor module.
MONITOR_REQUEST_TYPE = "rulelang_msgs/msg/MonitorRequest"
# The commands of car.rl the car's modules obey, by name (a simulated car dispatches on them).
FOLLOW_PATH, REDUCE_SPEED, STOP_AT_LINE = "follow_path", "reduce_speed", "stop_at_line"
SWITCH_LANE, EMERGENCY_STOP, MANUAL_MODE = "switch_lane", "emergency_stop", "manual_mode"
NAVIGATOR_COMMANDS = (FOLLOW_PATH, REDUCE_SPEED, STOP_AT_LINE, SWITCH_LANE, EMERGENCY_STOP,
                      MANUAL_MODE)  # the local navigator's
PLAN_ROUTE, WATCH = "plan_route", "watch"  # the route planner's, the event monitors'
USER_ERROR, USER_INFO = "user_error", "user_info"  # what the user is told
# The reports of the car's modules, each by the name of a car.rl event on the topic that
# carries it (one reading of the pedestrian monitor goes where `pedestrian` and
# `no_pedestrian` are told apart, one of the light where the four colours are).
POSE, GO_TO_POINT, START_BUTTON, LANE_SWITCHED = "pose", "go_to_point", "start_button", \
    "lane_switched"
NEXT_ELEMENT, ELEMENT_PASSED = "next_element", "element_passed"
OVERTAKING_ZONE, SPEED_LIMIT = "overtaking_zone", "speed_limit"
PEDESTRIAN_READING, MERGE_READING, LIGHT_READING = "pedestrian", "safe_merge", "red_light"
LEFT_LANE, FRONT_CAR = "left_lane", "front_car"
# Commands of car.rl whose `data` field is the speed the car may go (m/s), and those that
# stop it; the event the local navigator reports the speed with.
SPEED_COMMANDS = (FOLLOW_PATH, REDUCE_SPEED)
STOP_COMMANDS = (STOP_AT_LINE, EMERGENCY_STOP)
VELOCITY_EVENT = "velocity"


def monitor_topics(nets: Iterable[Net]) -> dict[str, str]:
    """Event topic -> monitor name, for the events of the module the monitor requests go to
    (`/event_monitor/merge` -> `merge`: a monitor is named by its topic's last part)."""
    nets = list(nets)
    modules = {c.module for n in nets for c in n.commands if c.type == MONITOR_REQUEST_TYPE}
    return {e.topic: e.topic.rsplit("/", 1)[-1] for n in nets for e in n.events
            if e.module and e.module in modules}


def topic_modules(nets: Iterable[Net]) -> dict[str, str]:
    """Topic -> the car module that publishes (events) or obeys (commands) it."""
    out: dict[str, str] = {}
    for n in nets:
        out.update({e.topic: e.module for e in n.events if e.module})
        out.update({c.topic: c.module for c in n.commands if c.module})
    return out


def speed_commands(nets: Iterable[Net]) -> dict[str, str]:
    """Command topic -> command name, for the commands that set or stop the speed."""
    wanted = set(SPEED_COMMANDS) | set(STOP_COMMANDS)
    return {c.topic: c.name for n in nets for c in n.commands if c.name in wanted}
