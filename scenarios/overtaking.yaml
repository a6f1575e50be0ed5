# Paper, section 6.3 and Figs. 9-10: overtaking. A slower car ahead starts the behaviour; it
# switches left only when the left lane is clear far enough and the legal zone is long
# enough. The first attempt is aborted when the left lane closes during the switch; the
# second passes the car and returns right on a gap.
name: overtaking (paper 6.3)
until: 45
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 2000.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  # the road's limit (50 km/h): the default behaviour follows the path at it
  - {at: 1.5, topic: /map_manager/speed_limit, data: {data: 13.89}}
  - expect: {at: 1.5, topic: /local_nav/follow_path, data: {data: 13.89}}
  # a car ahead at 5 m/s (desired 9, gain 2): the selector starts overtaking
  - {at: 5.0, topic: /event_monitor/front_car_speed, data: {data: 5.0}}
  - expect_marking: {at: 5.0, net: overtaking, running: true}
  - expect: {at: 5.0, topic: /event_monitor/request, data: {monitor: left_lane, enable: true}}
  - expect_marking: {at: 5.0, net: overtaking, marking: [evaluate]}
  # conditions arrive one by one: the left lane too short first, then long enough
  - {at: 6.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 400.0}}
  - {at: 6.5, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 100.0}}
  - expect_marking: {at: 6.5, net: overtaking, marking: [evaluate]}
  - {at: 7.0, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 220.0}}
  - expect: {at: 7.0, topic: /local_nav/switch_lane, data: {direction: left, max_distance: 400.0}}
  - expect_marking: {at: 7.0, net: overtaking, marking: [switch_left]}
  # the left lane closes during the switch: abort and return right
  - {at: 8.0, topic: /event_monitor/left_lane, data: {clear: false, free_distance: 30.0}}
  - expect: {at: 8.0, topic: /local_nav/switch_lane, data: {direction: right, max_distance: 0.0}}
  - expect_marking: {at: 8.0, net: overtaking, marking: [return_right]}
  - expect_none: {from: 5.0, to: 10.9, topic: /local_nav/follow_path}
  - {at: 11.0, topic: /local_nav/lane_switched, data: {data: right}}
  # back in the right lane: END, and the behaviour's `finally` switches its monitors off
  - expect: {at: 11.0, topic: /event_monitor/request, data: {monitor: left_lane, enable: false}}
  - expect: {at: 11.0, topic: /event_monitor/request, data: {monitor: right_gap, enable: false}}
  - expect_marking: {at: 11.0, net: overtaking, running: false}
  # the aborted attempt never asked for another speed: the car keeps the road's
  - expect_none: {from: 1.6, to: 18.9, topic: /local_nav/follow_path}
  # second attempt: the earlier lane and zone reports are not reused, fresh ones are needed
  - {at: 15.0, topic: /event_monitor/front_car_speed, data: {data: 4.0}}
  - expect_marking: {at: 15.0, net: overtaking, running: true}
  - {at: 15.5, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 300.0}}
  - expect_marking: {at: 15.5, net: overtaking, marking: [evaluate]}
  - {at: 16.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 500.0}}
  - expect: {at: 16.0, topic: /local_nav/switch_lane, data: {direction: left, max_distance: 500.0}}
  - {at: 19.0, topic: /local_nav/lane_switched, data: {data: left}}
  - expect: {at: 19.0, topic: /local_nav/follow_path, data: {data: 11.0}}
  - expect: {at: 19.0, topic: /event_monitor/request, data: {monitor: right_gap, enable: true}}
  - expect_marking: {at: 19.0, net: overtaking, marking: [overtaking]}
  - {at: 20.0, every: 2.0, until: 26.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 300.0}}
  - expect_marking: {at: 26.0, net: overtaking, marking: [overtaking]}
  # passed: a gap on the right
  - {at: 27.0, topic: /event_monitor/merge, data: {element_id: 0, safe: true}}
  - expect: {at: 27.0, topic: /local_nav/switch_lane, data: {direction: right}}
  - expect_marking: {at: 27.0, net: overtaking, marking: [return_right]}
  - {at: 30.0, topic: /local_nav/lane_switched, data: {data: right}}
  - expect_marking: {at: 30.0, net: overtaking, running: false}
  - expect_marking: {at: 30.0, net: selector, marking: [select]}
  - expect: {at: 30.0, topic: /local_nav/follow_path, data: {data: 13.89}}
  # a third car, but the legal zone is ending: return before it ends
  - {at: 33.0, topic: /event_monitor/front_car_speed, data: {data: 5.0}}
  - {at: 33.5, topic: /map_manager/overtaking_allowed_distance, data: {data: 260.0}}
  - {at: 34.0, topic: /event_monitor/left_lane, data: {clear: true, free_distance: 200.0}}
  - {at: 36.0, topic: /local_nav/lane_switched, data: {data: left}}
  - expect_marking: {at: 36.0, net: overtaking, marking: [overtaking]}
  - {at: 38.0, topic: /map_manager/overtaking_allowed_distance, data: {data: 70.0}}
  - expect: {at: 38.0, topic: /local_nav/switch_lane, data: {direction: right}}
  - expect_marking: {at: 38.0, net: overtaking, marking: [return_right]}
  - {at: 40.0, topic: /local_nav/lane_switched, data: {data: right}}
  - expect_marking: {at: 40.0, net: overtaking, running: false}
