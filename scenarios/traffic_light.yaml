# Paper, section 6.2 and Fig. 8: the traffic-light behaviour, five lights in a row.
#   11: green           -> go on, no stop
#   12: red, then green -> stop at the line; green -> follow_path again
#   13: amber at 25 m, 10 m/s (needs 16.7 m at 3 m/s^2) -> room to stop: stop
#   14: amber at 10 m, 10 m/s                           -> no room: go on
#   15: no reading within 2 s                           -> stop
#   16: amber, but no speed known within 0.5 s          -> stop; green, then red -> stop
#   17: an unknown colour                               -> stop
name: traffic light (paper 6.2)
until: 75
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 900.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  # 11: green
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 11, distance: 39.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect: {at: 5.0, topic: /event_monitor/request, data: {monitor: traffic_light, enable: true, element_id: 11}}
  - {at: 6.0, topic: /event_monitor/traffic_light, data: {element_id: 11, color: green, distance: 30.0}}
  - expect_marking: {at: 6.0, net: traffic_light, marking: [follow_path]}
  - {at: 9.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 11, distance: 0.0}}
  - expect_marking: {at: 9.0, net: traffic_light, running: false}
  - expect_none: {from: 5.0, to: 9.0, topic: /local_nav/stop_at}
  # 12: red, then green
  - {at: 12.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 12, distance: 35.0, position: {x: 200.0, y: 0.0, z: 0.0}}}
  - {at: 13.0, topic: /event_monitor/traffic_light, data: {element_id: 12, color: red, distance: 30.0}}
  - expect: {at: 13.0, topic: /local_nav/stop_at, data: {element_id: 12, distance: 35.0}}
  - expect_marking: {at: 13.0, net: traffic_light, marking: [stop]}
  - {at: 14.0, every: 1.0, until: 19.0, topic: /event_monitor/traffic_light, data: {element_id: 12, color: red, distance: 4.0}}
  - expect_marking: {at: 19.0, net: traffic_light, marking: [stop]}
  - {at: 20.0, topic: /event_monitor/traffic_light, data: {element_id: 12, color: green, distance: 4.0}}
  - expect_marking: {at: 20.0, net: traffic_light, marking: [follow_path]}
  - expect: {at: 20.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  - expect_none: {from: 13.0, to: 19.9, topic: /local_nav/follow_path}
  - {at: 23.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 12, distance: 0.0}}
  - expect_marking: {at: 23.0, net: traffic_light, running: false}
  # 13: amber with room to stop
  - {at: 26.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 13, distance: 39.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - {at: 26.5, topic: /local_nav/velocity, data: {data: 10.0}}
  - {at: 27.0, topic: /event_monitor/traffic_light, data: {element_id: 13, color: amber, distance: 25.0}}
  - expect: {at: 27.0, topic: /local_nav/stop_at, data: {element_id: 13}}
  - expect_marking: {at: 27.0, net: traffic_light, marking: [stop]}
  - expect_none: {from: 27.0, to: 29.9, topic: /local_nav/follow_path}
  - {at: 30.0, topic: /event_monitor/traffic_light, data: {element_id: 13, color: green, distance: 2.0}}
  - expect: {at: 30.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  - {at: 32.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 13, distance: 0.0}}
  - expect_marking: {at: 32.0, net: traffic_light, running: false}
  # 14: amber without room to stop: the car is committed
  - {at: 35.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 14, distance: 20.0, position: {x: 400.0, y: 0.0, z: 0.0}}}
  - {at: 35.5, topic: /local_nav/velocity, data: {data: 10.0}}
  - {at: 36.0, topic: /event_monitor/traffic_light, data: {element_id: 14, color: amber, distance: 10.0}}
  - expect_marking: {at: 36.0, net: traffic_light, marking: [follow_path]}
  # committed: it asks to follow the path at 9 m/s, which the car already does (nothing re-sent)
  - expect_none: {from: 35.0, to: 36.5, topic: /local_nav/stop_at}
  - expect_none: {from: 35.0, to: 38.0, topic: /local_nav/stop_at}
  - {at: 37.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 14, distance: 0.0}}
  - expect_marking: {at: 37.0, net: traffic_light, running: false}
  # 15: no reading at all: stop 2 s after watching starts
  - {at: 40.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 15, distance: 38.0, position: {x: 500.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 41.9, net: traffic_light, marking: [check_traffic_light]}
  - expect: {at: 42.0, topic: /local_nav/stop_at, data: {element_id: 15, distance: 38.0}}
  - expect_marking: {at: 42.0, net: traffic_light, marking: [stop]}
  - {at: 45.0, topic: /event_monitor/traffic_light, data: {element_id: 15, color: green, distance: 1.0}}
  - expect: {at: 45.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  - {at: 47.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 15, distance: 0.0}}
  - expect_marking: {at: 47.0, net: traffic_light, running: false}
  # 16: amber; the car's last speed (10 m/s) is known — the selector hears the speed for its
  # speed-aware activations — and 20 m is room to stop from it (10^2 / (2 * 3) = 16.7 m)
  - {at: 50.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 16, distance: 30.0, position: {x: 600.0, y: 0.0, z: 0.0}}}
  - {at: 51.0, topic: /event_monitor/traffic_light, data: {element_id: 16, color: amber, distance: 20.0}}
  - expect: {at: 51.0, topic: /local_nav/stop_at, data: {element_id: 16}}
  - expect_marking: {at: 51.0, net: traffic_light, marking: [stop]}
  # green, then it turns red while the car goes on: stop again
  - {at: 53.0, topic: /event_monitor/traffic_light, data: {element_id: 16, color: green, distance: 15.0}}
  - expect_marking: {at: 53.0, net: traffic_light, marking: [follow_path]}
  - {at: 54.0, topic: /event_monitor/traffic_light, data: {element_id: 16, color: red, distance: 12.0}}
  - expect: {at: 54.0, topic: /local_nav/stop_at, data: {element_id: 16}}
  - expect_marking: {at: 54.0, net: traffic_light, marking: [stop]}
  - {at: 56.0, topic: /event_monitor/traffic_light, data: {element_id: 16, color: green, distance: 1.0}}
  - {at: 57.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 16, distance: 0.0}}
  - expect_marking: {at: 57.0, net: traffic_light, running: false}
  # 17: a reading the monitors cannot classify is a stop
  - {at: 60.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 17, distance: 30.0, position: {x: 700.0, y: 0.0, z: 0.0}}}
  - {at: 61.0, topic: /event_monitor/traffic_light, data: {element_id: 17, color: unknown, distance: 20.0}}
  - expect: {at: 61.0, topic: /local_nav/stop_at, data: {element_id: 17}}
  - expect_marking: {at: 61.0, net: traffic_light, marking: [stop]}
