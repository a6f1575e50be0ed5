# The car interface: every message the executive hears (events) or sends (commands),
# grouped by the car module that publishes or obeys it. Declared once; rules `import car`.
# Topics are relative, as in a car stack: they resolve in the dispatcher's namespace
# (`-r __ns:=/car1` puts them under /car1; without a namespace they are /map_manager/...).

interface car {
  # The project's own message package (interfaces/rulelang_msgs), beside the standard ones.
  messages from "../interfaces"

  module map_manager {
    # Reports about one regulatory element (`about id`): a behaviour activated for an element
    # hears only the reports about that element.
    # An element ahead is 0 m away or more; a negative, NaN or infinite distance is a fault of
    # the map manager, dropped and reported by the dispatcher (never a reason to stop or go).
    # Farther than the map's horizon (1 km) is implausible too: dropped and reported.
    event next_element : rulelang_msgs/msg/RegulatoryElement on map_manager/next_element about id
      valid distance >= 0, distance <= 1000
    # Once passed, the element may be behind the car: its distance is not restricted.
    event element_passed : rulelang_msgs/msg/RegulatoryElement on map_manager/element_passed about id
    # Remaining distance, in metres, in which overtaking is allowed (0 outside a legal zone).
    event overtaking_zone : std_msgs/msg/Float64 on map_manager/overtaking_allowed_distance
      valid data >= 0
    # The legal speed limit, m/s, of the road the car is on (the map's, for cars). The default
    # behaviour (the selector's) follows the path at it once reported; a limit of 0 or less,
    # NaN or infinite is a fault of the map manager, dropped and reported; so is a limit above
    # what any road has (50 m/s, 180 km/h) — the car is told no more than its envelope anyway.
    event speed_limit : std_msgs/msg/Float64 on map_manager/speed_limit valid data > 0, data <= 50
    command plan_route : geometry_msgs/msg/PoseStamped on map_manager/plan_route
    # The kinds of regulatory element the map reports (`next_element.kind`): a rule may
    # compare a kind only with one declared here; the SUMO bridge maps network features to them.
    element kind traffic_light, stop, allway_stop, yield, right_before_left
    element kind crosswalk, roundabout, level_crossing, school_zone
  }

  module event_monitor {
    # Each reading is about the element its monitor was switched on for (`watch(element_id =
    # ...)`, `about element_id`): a behaviour hears only its own crossing's pedestrians and its
    # own junction's merge state, never those of the next element the monitors already see.
    event pedestrian : rulelang_msgs/msg/PedestrianReading on event_monitor/pedestrian about element_id where present == true
    event no_pedestrian : rulelang_msgs/msg/PedestrianReading on event_monitor/pedestrian about element_id where present == false
    # The overtaking's right-gap monitor reports on this topic too, about no element (0).
    event safe_merge : rulelang_msgs/msg/MergeReading on event_monitor/merge about element_id where safe == true
    event not_safe_merge : rulelang_msgs/msg/MergeReading on event_monitor/merge about element_id where safe == false
    # Traffic-light readings, split by colour (one topic), each about one light.
    event red_light : rulelang_msgs/msg/TrafficLight on event_monitor/traffic_light about element_id where color == "red"
      valid distance >= 0, distance <= 1000
    event amber_light : rulelang_msgs/msg/TrafficLight on event_monitor/traffic_light about element_id where color == "amber"
      valid distance >= 0, distance <= 1000
    event green_light : rulelang_msgs/msg/TrafficLight on event_monitor/traffic_light about element_id where color == "green"
      valid distance >= 0, distance <= 1000
    event unknown_light : rulelang_msgs/msg/TrafficLight on event_monitor/traffic_light about element_id where color != "red" and color != "amber" and color != "green"
      valid distance >= 0, distance <= 1000
    event left_lane : rulelang_msgs/msg/LaneInfo on event_monitor/left_lane valid free_distance >= 0
    # Speed of the car in front, m/s (100 m/s and more is a sensor fault).
    event front_car : std_msgs/msg/Float64 on event_monitor/front_car_speed qos sensor_data
      valid data >= 0, data <= 100
    # Switches one monitor on or off for one element; `monitor` names it (`selects`).
    command watch : rulelang_msgs/msg/MonitorRequest on event_monitor/request selects monitor
    # The monitors `watch` may name, and the readings each answers with.
    monitor pedestrians answers pedestrian, no_pedestrian
    monitor merge answers safe_merge, not_safe_merge
    monitor roundabout answers safe_merge, not_safe_merge
    monitor right_gap answers safe_merge, not_safe_merge
    monitor traffic_light answers red_light, amber_light, green_light, unknown_light
    monitor left_lane answers left_lane
    # A railway level crossing: clear (safe) or closed (not safe) for this crossing.
    monitor level_crossing answers safe_merge, not_safe_merge
  }

  module local_nav {
    # The car's current speed, m/s.
    # Forward only: the executive never drives the car backwards, so a negative speed is a fault.
    event velocity : std_msgs/msg/Float64 on local_nav/velocity qos sensor_data valid data >= 0, data <= 100
    # "left" or "right" once a lane change is complete.
    event lane_switched : std_msgs/msg/String on local_nav/lane_switched
    # The motion commands. Behaviours run concurrently (one per element ahead), and what each
    # asks for is arbitrated by its `motion` role: an emergency stop (`halt`) first, else the
    # stop at the nearest line (by `distance`), else the lowest speed (`data`) any of them
    # allows — a cap on top of the lowest speed to follow the path at (docs/language.md).
    # Follow the planned path at up to `data` m/s.
    # The envelope (`in LOW..HIGH`, Autoware's vehicle_cmd_gate limits): what the car is ever
    # told — no speed above the vehicle's maximum (40 m/s) or below 0, no stop line beyond the
    # map's horizon (1 km; one farther is brought to it). A value outside is brought into it
    # and reported.
    command follow_path : std_msgs/msg/Float64 on local_nav/follow_path motion go(data in 0..40)
    # No faster than `data` m/s.
    command reduce_speed : std_msgs/msg/Float64 on local_nav/max_speed motion cap(data in 0..40)
    command stop_at_line : rulelang_msgs/msg/StopAt on local_nav/stop_at motion stop(distance in 0..1000)
    command switch_lane : rulelang_msgs/msg/LaneChange on local_nav/switch_lane
    command emergency_stop : std_msgs/msg/Empty on local_nav/emergency_stop motion halt
    command manual_mode : std_msgs/msg/Bool on local_nav/manual_mode
  }

  module localization {
    event pose : geometry_msgs/msg/PoseStamped on localization/pose qos sensor_data
  }

  module user_gui {
    event go_to_point : geometry_msgs/msg/PoseStamped on user_gui/go_to_point
    event start_button : std_msgs/msg/Empty on user_gui/start
    event manual_drive : std_msgs/msg/Bool on user_gui/manual_drive where data == true
    event auto_drive : std_msgs/msg/Bool on user_gui/manual_drive where data == false
    event stop_button : std_msgs/msg/Empty on user_gui/stop
    command user_error : std_msgs/msg/String on user_gui/error
    command user_info : std_msgs/msg/String on user_gui/info
  }

  # Properties of the whole executive (start task, selector and behaviours composed; checked
  # by `rulelang check`, docs/checker.md). Besides these, the checker always proves that no
  # motion command overrides a behaviour's stop from outside the arbitration and that each
  # behaviour runs under a deadline that kills it and tells the user.
  property stop_means_stop: never send follow_path after stop_button until start_button
  property manual_means_manual: never send follow_path after manual_drive until start_button
}
