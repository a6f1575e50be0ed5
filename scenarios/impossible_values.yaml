# Impossible values from the car's modules (issue 11, point 11): a stop sign reported at -inf,
# +inf, NaN or -3 m, and a NaN position, start nothing and reach the car as nothing. The
# dispatcher refuses each (the trace's `dropped` records); the next sound report is taken as
# usual. Inside the stop behaviour a negative or NaN speed is never "stopped".
name: impossible values are refused
until: 20
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - expect_marking: {at: 2.0, net: selector, marking: [select]}
  - {at: 3.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: -.inf, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - {at: 3.1, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: .inf, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - {at: 3.2, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: .nan, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - {at: 3.3, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: -3.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - {at: 3.4, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 20.0, position: {x: .nan, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 4.0, net: selector, marking: [select]}
  - expect_marking: {at: 4.0, net: stop, running: false}
  - expect_none: {from: 2.0, to: 4.9, topic: /local_nav/stop_at}
  # a sound report: the stop behaviour starts and stops at 20 m
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 20.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 5.0, net: stop, running: true}
  - expect: {at: 5.0, topic: /local_nav/stop_at, data: {element_id: 7, distance: 20.0}}
  # a negative or NaN speed is a fault, not a full stop
  - {at: 6.0, topic: /local_nav/velocity, data: {data: -0.5}}
  - {at: 6.5, topic: /local_nav/velocity, data: {data: .nan}}
  - expect_marking: {at: 7.0, net: stop, marking: [stop]}
  - {at: 8.0, topic: /local_nav/velocity, data: {data: 0.0}}
  - expect_marking: {at: 8.0, net: stop, marking: [wait_for_safety]}
