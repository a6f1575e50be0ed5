# Monitors that report only on change (issue 11, point 6). At the stop sign the merge monitor
# reports "safe" once, while the car holds its full stop: the behaviour acts on that state
# when the hold is over instead of stalling until its deadline. At the roundabout the monitor
# reported "not safe" once on the approach: at the line the car stops at once, and goes on
# the first "safe".
name: a state reported before the behaviour waits for it still counts
until: 45
reactions:
  - when: {topic: /local_nav/stop_at, data: {element_id: 41}}
    after: 2.0
    publish: {topic: /local_nav/velocity, data: {data: 0.0}}
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 900.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: stop, id: 41, distance: 20.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  # 7.0: stopped; the hold lasts 1 s; the monitor reports "safe" once, during the hold
  - expect_marking: {at: 7.4, net: stop, marking: [wait_for_safety]}
  - {at: 7.8, topic: /event_monitor/merge, data: {element_id: 41, safe: true}}
  - expect_marking: {at: 7.9, net: stop, marking: [wait_for_safety]}
  - expect: {at: 8.0, topic: /local_nav/follow_path, data: {data: 3.0}}
  - expect_marking: {at: 8.0, net: stop, marking: [follow_path]}
  - {at: 12.0, topic: /map_manager/element_passed, data: {kind: stop, id: 41, distance: 0.0}}
  - expect_marking: {at: 12.0, net: selector, marking: [select]}
  # the roundabout: one "not safe" on the approach, nothing more until a gap
  - {at: 15.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 42, distance: 25.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - {at: 16.0, topic: /event_monitor/merge, data: {element_id: 42, safe: false}}
  - {at: 18.0, topic: /map_manager/next_element, data: {kind: roundabout, id: 42, distance: 7.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - expect: {at: 18.0, topic: /local_nav/stop_at, data: {element_id: 42, distance: 7.0}}
  - expect_marking: {at: 18.0, net: roundabout, marking: [wait_gap]}
  - {at: 21.0, topic: /event_monitor/merge, data: {element_id: 42, safe: true}}
  - expect: {at: 21.0, topic: /local_nav/follow_path, data: {data: 3.0}}
  - {at: 24.0, topic: /map_manager/element_passed, data: {kind: roundabout, id: 42, distance: 0.0}}
  - expect_marking: {at: 24.0, net: roundabout, running: false}
