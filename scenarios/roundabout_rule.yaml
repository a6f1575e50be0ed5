# The roundabout behaviour (rules/roundabout.rl): slow on the approach, yield at the entry
# line while the circulating traffic is not clear, enter on a gap.
name: roundabout behaviour
until: 30
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 500.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 20, distance: 25.0, position: {x: 80.0, y: 0.0, z: 0.0}}}
  - expect: {at: 5.0, topic: /local_nav/max_speed, data: {data: 4.0}}
  - expect: {at: 5.0, topic: /event_monitor/request, data: {monitor: roundabout, enable: true, element_id: 20}}
  - {at: 7.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 20, distance: 12.0, position: {x: 80.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 7.0, net: roundabout, marking: [approach]}
  - {at: 8.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 20, distance: 7.5, position: {x: 80.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 8.0, net: roundabout, marking: [yield_entry]}
  - {at: 9.0, topic: /event_monitor/merge, data: {element_id: 20, safe: false}}
  - expect: {at: 9.0, topic: /local_nav/stop_at, data: {element_id: 20}}
  - expect_marking: {at: 9.0, net: roundabout, marking: [wait_gap]}
  - {at: 10.0, every: 1.0, until: 13.0, topic: /event_monitor/merge, data: {element_id: 20, safe: false}}
  - expect_none: {from: 5.0, to: 13.9, topic: /local_nav/follow_path}
  - {at: 14.0, topic: /event_monitor/merge, data: {element_id: 20, safe: true}}
  - expect: {at: 14.0, topic: /local_nav/follow_path, data: {data: 3.0}}
  - expect_marking: {at: 14.0, net: roundabout, marking: [enter]}
  - {at: 18.0, topic: /map_manager/element_passed, data: {kind: roundabout, id: 20, distance: 0.0}}
  - expect: {at: 18.0, topic: /event_monitor/request, data: {monitor: roundabout, enable: false, element_id: 20}}
  - expect_marking: {at: 18.0, net: roundabout, running: false}
  - expect: {at: 18.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  # a second roundabout with no report at the line: wait for the gap
  - {at: 20.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 21, distance: 25.0, position: {x: 180.0, y: 0.0, z: 0.0}}}
  - {at: 22.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 21, distance: 6.0, position: {x: 180.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 23.9, net: roundabout, marking: [yield_entry]}
  - expect: {at: 24.0, topic: /local_nav/stop_at, data: {element_id: 21}}
  - expect_marking: {at: 24.0, net: roundabout, marking: [wait_gap]}
