"""The language's declarations of issue 21: element kinds, monitors, `selects`, and the
internal transition `on X stay`."""

from __future__ import annotations

from rulelang.language import ast
from rulelang.language.parser import parse

INTERFACE = """interface car {
  module event_monitor {
    command watch : rulelang_msgs/msg/MonitorRequest on event_monitor/request selects monitor
    monitor pedestrians answers pedestrian, no_pedestrian
    element kind crosswalk, stop
    element kind level_crossing
  }
}
"""


def test_kinds_monitors_and_a_selecting_command_parse_with_their_names() -> None:
    parsed = parse(INTERFACE, "car.rl")
    assert parsed.diagnostics == [] and parsed.file is not None
    (iface,) = parsed.file.units
    assert isinstance(iface, ast.Interface)
    (watch,) = iface.commands
    assert watch.selects is not None and watch.selects.name == "monitor"
    (mon,) = iface.monitors
    assert (mon.name.name, [a.name for a in mon.answers], mon.module) == (
        "pedestrians", ["pedestrian", "no_pedestrian"], "event_monitor")
    assert [[k.name for k in d.names] for d in iface.element_kinds] == [
        ["crosswalk", "stop"], ["level_crossing"]]


def test_a_kind_or_monitor_keyword_does_not_reserve_the_word_as_a_name() -> None:
    text = """task t {
  var kind = 1
  var element = 2
  var monitor = 3
  initial state s { on velocity when kind + element + monitor > 0 stay }
}
"""
    parsed = parse(text, "t.rl")
    assert parsed.diagnostics == []


def test_stay_is_an_internal_transition_without_targets() -> None:
    text = """task t {
  initial state s {
    on velocity stay { send user_info(data = "x") }
    on velocity when velocity.data > 3.0 stay priority 2 as fast
    on timeout x -> END
  }
}
"""
    parsed = parse(text, "t.rl")
    assert parsed.diagnostics == [] and parsed.file is not None
    (task,) = parsed.file.units
    assert isinstance(task, ast.Behaviour)
    first, fast, _ = task.states[0].clauses
    assert (first.stay, first.targets, len(first.actions)) == (True, (), 1)
    assert fast.stay and fast.priority == 2 and fast.name is not None
    assert fast.name.name == "fast"


def test_stay_with_targets_is_a_syntax_error() -> None:
    parsed = parse("task t {\n  initial state s { on velocity stay -> s }\n}\n", "t.rl")
    (d,) = parsed.diagnostics
    assert (d.code, d.span is not None and d.span.line) == ("syntax-error", 2)
