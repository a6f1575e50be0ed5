# Boundaries as the traffic rule says them (issue 11, point 5): "a stop sign at 30 m" starts
# the stop behaviour — a report at exactly the activation distance activates, one just past
# it does not. The car then stops at exactly the full-stop speed, which counts as stopped.
name: an element exactly at the activation distance activates
until: 12
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 3.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 30.01, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 3.0, net: selector, marking: [select]}
  - expect_marking: {at: 3.0, net: stop, running: false}
  - {at: 4.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 30.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 4.0, net: stop, running: true}
  - expect: {at: 4.0, topic: /local_nav/stop_at, data: {element_id: 7, distance: 30.0}}
  - expect_none: {from: 1.5, to: 3.9, topic: /local_nav/stop_at}
  # 0.05 m/s is the full-stop speed: at it the car has stopped
  - {at: 6.0, topic: /local_nav/velocity, data: {data: 0.05}}
  - expect_marking: {at: 6.0, net: stop, marking: [wait_for_safety]}
