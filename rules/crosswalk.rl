# Pedestrian crossing (paper, Fig. 6): watch for pedestrians, slow down near the crosswalk,
# stop while someone is on it. No confirmation from the monitors means stop.
import car

behaviour crosswalk {
  doc "Slow down near a crosswalk; stop in front of it while a pedestrian is crossing."
  activate on next_element when next_element.kind == "crosswalk" and (next_element.distance <= activation_distance or next_element.distance <= reaction_time * velocity.data + velocity.data * velocity.data / (2.0 * comfortable_decel) + stop_margin)
  priority 50
  deadline end_timeout

  input element : rulelang_msgs/msg/RegulatoryElement

  param activation_distance = 30.0 in 5..100  # m: the selector starts this behaviour within it at least (30 m included)
  param reaction_time = 1.0 in 0.2..3         # s before the car brakes (perception, decision)
  param comfortable_decel = 2.5 in 0.5..8     # m/s^2 a comfortable stop brakes with
  param stop_margin = 10.0 in 0..100          # m added to the stopping distance
  param close_distance = 15.0 in 1..50        # m: slow down from here on (at 15 m already)
  param slow_speed = 3.0 in 0.5..10           # m/s near the crosswalk
  param confirm_timeout = 2.0 in 0.1..600     # s to wait for the monitors' first report
  param end_timeout = 90.0 in 1..900          # s the selector waits for END before killing it

  # However the behaviour ends, the pedestrian monitor is not needed any more.
  finally { send watch(monitor = "pedestrians", enable = false, element_id = element.id, position = element.position) }

  initial state watch_for_pedestrians {
    entry {
      send watch(monitor = "pedestrians", enable = true, element_id = element.id, position = element.position)
      start timer confirm after confirm_timeout
    }
    on current no_pedestrian -> follow_path
    on current pedestrian -> stop
    on timeout confirm -> stop        # no confirmation from the monitors: stop
  }

  state follow_path {
    on pedestrian -> stop
    on pose when distance(pose, element.position) <= close_distance -> reduce_speed
    on element_passed -> END
  }

  state reduce_speed {
    entry { send reduce_speed(data = slow_speed) }
    on pedestrian -> stop
    on element_passed -> END
  }

  # `element` follows the map's reports about this crosswalk: the distance is the latest one.
  state stop {
    entry { send stop_at_line(element_id = element.id, distance = element.distance, position = element.position) }
    on no_pedestrian -> reduce_speed
  }

  property never_moving_while_stopped: never stop and reduce_speed
  property stops_for_pedestrians: never send reduce_speed after pedestrian until no_pedestrian
  property pedestrian_means_stop: after pedestrian reach stop before END
}
