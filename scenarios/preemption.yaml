# Preemption (issue 11, point 1). Overtaking declares `interruptible by priority` and
# `uninterruptible in switch_left, overtaking, return_right`.
#   - While it only waits for its conditions, a traffic light ahead (priority 70 > 10) takes
#     over in the same step: overtaking is killed (its `finally` switches its monitors off)
#     and the traffic light starts, with no default command in between.
#   - While the lane change is under way it is not killed: overtaking aborts back on its own
#     (no passing this close to a regulatory element), and the traffic light starts at once
#     beside it (behaviours run concurrently; the arbiter keeps the light's stop in force).
name: a more urgent situation interrupts a behaviour that may be interrupted
until: 35
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 2000.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 5.0, topic: /event_monitor/front_car_speed, data: {data: 5.0}}
  - expect_marking: {at: 5.0, net: overtaking, running: true}
  - expect_marking: {at: 5.0, net: overtaking, marking: [evaluate]}
  # a traffic light within 40 m while overtaking only waits for its conditions
  - {at: 8.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 21, distance: 35.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 8.0, net: traffic_light, running: true}
  - expect_marking: {at: 8.0, net: overtaking, running: false}
  - expect: {at: 8.0, topic: /event_monitor/request, data: {monitor: left_lane, enable: false}}
  - expect_none: {from: 5.0, to: 10.9, topic: /local_nav/follow_path}
  - expect: {at: 8.0, topic: /event_monitor/request, data: {monitor: traffic_light, enable: true, element_id: 21}}
  - {at: 9.0, topic: /event_monitor/traffic_light, data: {element_id: 21, color: red, distance: 30.0}}
  - expect: {at: 9.0, topic: /local_nav/stop_at, data: {element_id: 21}}
  - {at: 11.0, topic: /event_monitor/traffic_light, data: {element_id: 21, color: green, distance: 2.0}}
  - {at: 12.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 21, distance: 0.0}}
  - expect_marking: {at: 12.0, net: selector, marking: [select]}
  # a second slower car: this time the lane change is under way when the next light comes up
  - {at: 15.0, topic: /event_monitor/front_car_speed, data: {data: 4.0}}
  - {at: 15.5, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 300.0}}
  - {at: 16.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 500.0}}
  - expect_marking: {at: 16.0, net: overtaking, marking: [switch_left]}
  - {at: 17.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 22, distance: 38.0, position: {x: 600.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 17.0, net: overtaking, running: true}
  - expect: {at: 17.0, topic: /local_nav/switch_lane, data: {direction: right}}
  - expect_marking: {at: 17.0, net: overtaking, marking: [return_right]}
  - expect_marking: {at: 17.0, net: traffic_light, running: true}
  - {at: 19.0, topic: /local_nav/lane_switched, data: {data: right}}
  - expect_marking: {at: 19.0, net: selector, marking: [select]}
  - {at: 20.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 22, distance: 25.0, position: {x: 600.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 20.0, net: traffic_light, running: true}
