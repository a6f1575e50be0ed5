# A manoeuvre stays legal in every state (issue 11, point 7): the overtaking zone ends while
# the car is still switching to the left lane. The switch is aborted at once and the car
# returns right; before, only the `overtaking` state handled the zone ending, so the car went
# on switching left out of the legal zone.
name: the legal zone ends during the lane change
until: 20
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 2000.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 5.0, topic: /event_monitor/front_car_speed, data: {data: 5.0}}
  - {at: 5.5, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 300.0}}
  - {at: 6.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 260.0}}
  - expect: {at: 6.0, topic: /local_nav/switch_lane, data: {direction: left, max_distance: 260.0}}
  - expect_marking: {at: 6.0, net: overtaking, marking: [switch_left]}
  - {at: 7.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 150.0}}
  - expect_marking: {at: 7.0, net: overtaking, marking: [switch_left]}
  - {at: 8.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 70.0}}
  - expect: {at: 8.0, topic: /local_nav/switch_lane, data: {direction: right}}
  - expect_marking: {at: 8.0, net: overtaking, marking: [return_right]}
  - {at: 10.0, topic: /local_nav/lane_switched, data: {data: right}}
  - expect_marking: {at: 10.0, net: overtaking, running: false}
  # it never asked for another speed: the default behaviour's stays in force, nothing is re-sent
  - expect_none: {from: 1.1, to: 20.0, topic: /local_nav/follow_path}
