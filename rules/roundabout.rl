# Entering a roundabout: slow on the approach and yield to the traffic already circulating;
# enter when the monitors report a gap. Inside, the circulating car has the right of way.
import car

behaviour roundabout {
  doc "Approach slowly, yield to circulating traffic at the entry line, enter on a gap."
  activate on next_element when next_element.kind == "roundabout" and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 55
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 30.0 in 5..100  # m: within it at least, 30 m included
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param comfortable_decel = 2.5 in 0.5..8     # m/s^2 a comfortable stop brakes with
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param approach_speed = 4.0 in 0.5..15       # m/s on the approach
  param entry_distance = 8.0 in 1..30         # m before the line the gap must be known (at 8 m already)
  param entry_speed = 3.0 in 0.5..10          # m/s entering and inside
  param confirm_timeout = 2.0 in 0.1..600     # s for a report at the line
  param end_timeout = 120.0 in 1..900         # s

  finally { send watch(monitor = "roundabout", enable = false, element_id = element.id, position = element.position) }

  initial state approach {
    entry {
      send reduce_speed(data = approach_speed)
      send watch(monitor = "roundabout", enable = true, element_id = element.id, position = element.position)
    }
    on next_element when next_element.distance <= entry_distance -> yield_entry as near_line
  }

  # The monitor has watched since the approach and may report only on change: its current
  # state at the line decides.
  state yield_entry {
    entry { start timer confirm after confirm_timeout }
    on current safe_merge -> enter
    on current not_safe_merge -> wait_gap
    on timeout confirm -> wait_gap
  }

  # A gap that closed when the car was already at the line: it is in the roundabout, where
  # the circulating car has the right of way, and goes on (it must not stop in the ring).
  state wait_gap {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on safe_merge -> enter
    on element_passed when element_passed.id == element.id -> END as inside_while_waiting
  }

  # Entering slowly takes seconds: a circulating car that comes closer in the meantime
  # closes the gap again (the closed loop showed entries in front of it otherwise).
  state enter {
    entry { send follow_path(data = entry_speed) }
    on not_safe_merge -> wait_gap as gap_closed
    on element_passed -> END as inside
  }

  property yields_to_circulating: never send follow_path after not_safe_merge until safe_merge
}
