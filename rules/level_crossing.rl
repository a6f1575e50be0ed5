# A level crossing (a road over a railway): its barriers and lights are a signal for the road
# (SUMO's rail_crossing: a program that turns red when a train comes). Stop while it is
# closed, while its reading is unknown or missing; cross when it is open. No amber dilemma:
# a closing crossing is never entered once the car can stop.
import car

behaviour level_crossing {
  doc "Stop at a level crossing while it is closed, unknown or silent; cross when it is open."
  activate on next_element when next_element.kind == "level_crossing" and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 75
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 60.0 in 5..200  # m: within it at least, 60 m included
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param comfortable_decel = 2.5 in 0.5..8     # m/s^2 a comfortable stop brakes with
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param reading_timeout = 2.0 in 0.1..600     # s without a reading means stop
  param crossing_speed = 9.0 in 1..40         # m/s over the tracks
  param end_timeout = 300.0 in 1..900         # s (a long train)

  # The barriers are a signal: the light monitor reads them.
  finally { send watch(monitor = "traffic_light", enable = false, element_id = element.id, position = element.position) }

  initial state check_crossing {
    entry {
      send watch(monitor = "traffic_light", enable = true, element_id = element.id, position = element.position)
      start timer reading after reading_timeout
    }
    on current green_light -> cross as open
    on current red_light -> stop as closed
    on current amber_light -> stop as closing
    on current unknown_light -> stop as unknown
    on timeout reading -> stop as no_reading
  }

  state stop {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on green_light -> cross as opened
  }

  state cross {
    entry { send follow_path(data = crossing_speed) }
    on red_light -> stop as closed_ahead
    on amber_light -> stop as closing_ahead
    on element_passed -> END as crossed
  }

  property no_crossing_while_closed: never send follow_path after red_light or amber_light or unknown_light until green_light
  property closed_means_stop: after red_light reach stop before END
}
