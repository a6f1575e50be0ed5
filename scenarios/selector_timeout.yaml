# The selector's END deadline (paper, section 5.2): a behaviour that does not reach END in
# time is killed and the user is told. The deployment shortens the crosswalk's deadline
# (its `end_timeout`, which the selector holds as `crosswalk.end_timeout`) to 5 s.
name: selector kills a behaviour on its END deadline
until: 20
params: {crosswalk: {end_timeout: 5.0}}
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 4.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 9, distance: 20.0, position: {x: 50.0, y: 0.0, z: 0.0}}}
  - {at: 5.0, topic: /event_monitor/pedestrian, data: {element_id: 9, present: true}}
  - expect_marking: {at: 8.9, net: crosswalk, marking: [stop]}
  # the pedestrian never leaves, the crosswalk never ends: at 4 + 5 s the selector kills it
  - expect: {at: 9.0, topic: /user_gui/error}
  # killed, not ended: its `finally` still switches the pedestrian monitor off
  - expect: {at: 9.0, topic: /event_monitor/request, data: {monitor: pedestrians, enable: false, element_id: 9}}
  - expect_marking: {at: 9.0, net: crosswalk, running: false}
  - expect_marking: {at: 9.0, net: selector, marking: [select]}
  - expect: {at: 9.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  # a later END of the killed behaviour cannot reach the selector
  - {at: 12.0, topic: /event_monitor/pedestrian, data: {element_id: 9, present: false}}
  - expect_marking: {at: 12.0, net: selector, marking: [select]}
