# The latent start net (paper, Fig. 3): manual drive and the stop button take the car back
# from the executive; killing the selector also kills the behaviour it runs.
name: start net, manual drive and stop button
until: 25
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 50.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - expect: {at: 1.0, topic: /user_gui/info, data: {data: autonomous driving}}
  - {at: 4.0, topic: /map_manager/next_element, data: {kind: stop, id: 1, distance: 20.0, position: {x: 20.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 4.5, net: stop, marking: [stop]}
  # the driver takes the wheel: the selector and its stop behaviour are killed
  - {at: 6.0, topic: /user_gui/manual_drive, data: {data: true}}
  - expect: {at: 6.0, topic: /local_nav/manual_mode, data: {data: true}}
  - expect_marking: {at: 6.0, net: selector, running: false}
  - expect_marking: {at: 6.0, net: stop, running: false}
  - expect_marking: {at: 6.0, net: start, marking: [manual]}
  # behaviours do not start while driving by hand
  - {at: 7.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 2, distance: 20.0, position: {x: 40.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 7.0, net: crosswalk, running: false}
  - {at: 9.0, topic: /user_gui/manual_drive, data: {data: false}}
  - expect: {at: 9.0, topic: /local_nav/manual_mode, data: {data: false}}
  - expect_marking: {at: 9.0, net: start, marking: [wait]}
  # a new goal and start, then the stop button
  - {at: 10.0, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 90.0, y: 0.0, z: 0.0}}}}
  - {at: 11.0, topic: /user_gui/start}
  - expect_marking: {at: 11.5, net: selector, marking: [select]}
  - {at: 15.0, topic: /user_gui/stop}
  - expect: {at: 15.0, topic: /local_nav/emergency_stop}
  - expect_marking: {at: 15.0, net: selector, running: false}
  - expect_marking: {at: 15.0, net: start, marking: [stopped]}
  - {at: 17.0, topic: /user_gui/start}
  - expect_marking: {at: 17.5, net: selector, marking: [select]}
