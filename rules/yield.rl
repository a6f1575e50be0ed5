# Give way (paper, Fig. 17): like the stop sign without the full stop. Safe: go on, slowing
# near the line; not safe: stop at the line until it is.
import car

behaviour yield {
  doc "Give way: slow near the line, stop only while merging is not safe."
  activate on next_element when (next_element.kind == "yield" or next_element.kind == "right_before_left") and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 40
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 30.0 in 5..100  # m: within it at least, 30 m included
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param comfortable_decel = 2.5 in 0.5..8     # m/s^2 a comfortable stop brakes with
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param close_distance = 10.0 in 1..50        # m: "yieldClose", slow down from here (10 m included)
  param slow_speed = 3.0 in 0.5..10           # m/s near the line
  param confirm_timeout = 3.0 in 0.1..600     # s for the monitors' first report
  param end_timeout = 120.0 in 1..900         # s

  finally { send watch(monitor = "merge", enable = false, element_id = element.id, position = element.position) }

  initial state check_merge {
    entry {
      send watch(monitor = "merge", enable = true, element_id = element.id, position = element.position)
      start timer confirm after confirm_timeout
    }
    on current safe_merge -> follow_path
    on current not_safe_merge -> stop
    on timeout confirm -> stop       # no report from the monitors: do not merge blind
  }

  state follow_path {
    on not_safe_merge -> stop
    on next_element when next_element.distance <= close_distance -> slow as yield_close
    on element_passed -> END as passed
  }

  state slow {
    entry { send reduce_speed(data = slow_speed) }
    on not_safe_merge -> stop
    on element_passed -> END as passed_slowly
  }

  # Not safe reported too late to stop before the line: the car is in the junction and
  # clears it (the closed loop showed it stopping there for good otherwise).
  state stop {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on safe_merge -> slow
    on element_passed when element_passed.id == element.id -> END as passed_while_stopping
  }

  property no_merge_while_unsafe: never send reduce_speed after not_safe_merge until safe_merge
  property unsafe_means_stop: after not_safe_merge reach stop before END
}
