# Stop sign (paper, Fig. 7): stop at the line, hold a full stop for at least hold_time, then
# wait for a safe merge. Not safe again before entering: stop again. Past the line: cross.
import car

behaviour stop {
  doc "Full stop at the line, held at least one second, then cross when the intersection is clear."
  activate on next_element when (next_element.kind == "stop" or next_element.kind == "allway_stop") and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 60
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 30.0 in 5..100  # m: "a stop sign at 30 m" starts it (inclusive), farther when the stopping distance at the current speed is longer
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param comfortable_decel = 2.5 in 0.5..8     # m/s^2 a comfortable stop brakes with
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param stopped_speed = 0.05 in 0..0.5        # m/s: at or below this the car has stopped (above: rolling)
  param hold_time = 1.0 in 0.1..60            # s of full stop before the intersection is checked
  param crossing_speed = 3.0 in 0.5..10       # m/s through the intersection
  param end_timeout = 120.0 in 1..900         # s the selector waits for END

  finally { send watch(monitor = "merge", enable = false, element_id = element.id, position = element.position) }

  initial state stop {
    entry {
      send watch(monitor = "merge", enable = true, element_id = element.id, position = element.position)
      send stop_at_line(element_id = element.id, distance = element.distance, position = element.position)
    }
    on velocity when velocity.data <= stopped_speed -> wait_for_safety as stopped
  }

  # "wait 1 s for safety": the stop must be held; rolling on starts it again.
  state wait_for_safety {
    entry { start timer safety after hold_time }
    on velocity when velocity.data > stopped_speed -> stop as rolled
    on timeout safety -> wait_safe_merge
  }

  # The merge monitor may report only on change: a "safe" reported during the hold counts.
  state wait_safe_merge {
    on current safe_merge -> follow_path
  }

  state follow_path {
    entry { send follow_path(data = crossing_speed) }
    on not_safe_merge -> stop_again
    on element_passed -> END as crossed
  }

  # Not safe any more before the line: stop again, without a new full-stop hold. `element`
  # follows the map's reports about this stop: the distance is the latest one.
  # Not safe reported too late to stop before the line: the car is in the intersection and
  # clears it (the closed loop showed it standing inside the junction for good otherwise).
  state stop_again {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on safe_merge -> follow_path
    on element_passed -> END as crossed_while_stopping
  }

  property full_stop_first: after stop reach wait_for_safety before follow_path
  property no_go_while_unsafe: never send follow_path after not_safe_merge until safe_merge
  property stopped_or_going: never follow_path and (stop or stop_again)
}
