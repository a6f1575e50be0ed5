# Traffic light (paper, Fig. 8). Red, an unknown reading or no reading at all: stop. Green:
# go. Amber: stop only if the stopping distance allows, otherwise the car is committed.
import car

behaviour traffic_light {
  doc "Stop for red, unknown or missing readings; go on green; on amber stop only if there is room to."
  activate on next_element when next_element.kind == "traffic_light" and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 70
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 40.0 in 5..150  # m: within it at least, 40 m included
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param reading_timeout = 2.0 in 0.1..600     # s without a reading means stop
  param comfortable_decel = 3.0 in 0.5..8     # m/s^2 the car may brake with on amber
  param decide_timeout = 0.5 in 0.05..60      # s to learn the speed on amber; none: stop
  param proceed_speed = 9.0 in 1..40          # m/s through the intersection
  param end_timeout = 180.0 in 1..900         # s (a long red)

  finally { send watch(monitor = "traffic_light", enable = false, element_id = element.id, position = element.position) }

  initial state check_traffic_light {
    entry {
      send watch(monitor = "traffic_light", enable = true, element_id = element.id, position = element.position)
      start timer reading after reading_timeout
    }
    on current red_light -> stop as red
    on current unknown_light -> stop as unknown
    on timeout reading -> stop as no_reading
    on current green_light -> follow_path as green
    on current amber_light -> amber
  }

  # Room to stop: the distance to the line covers v^2 / (2 a) at the current speed. Exactly
  # enough room counts as room (stop at the line); the two guards are complements.
  state amber {
    entry { start timer decide after decide_timeout }
    on immediately when amber_light.distance >= velocity.data * velocity.data / (2.0 * comfortable_decel) -> stop as safe_stop
    on immediately when amber_light.distance < velocity.data * velocity.data / (2.0 * comfortable_decel) -> follow_path as not_safe_stop
    on timeout decide -> stop as no_speed
  }

  state stop {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on green_light -> follow_path as green_again
  }

  state follow_path {
    entry { send follow_path(data = proceed_speed) }
    on red_light -> stop as turned_red
    on amber_light -> amber as turned_amber
    on element_passed -> END as crossed
  }

  property no_go_on_red: never send follow_path after red_light or unknown_light until green_light or amber_light
  property red_means_stop: after red_light reach stop before END
}
