# Paper, section 7.1.3 and Fig. 20: a crosswalk with pedestrians on the road test. At about
# 12 s the crosswalk behaviour starts; a pedestrian is reported at 14 s: stop in front of the
# crosswalk. Between 16.5 and 18.2 s the monitors flicker between pedestrian / no pedestrian,
# so stop_at_line and reduce_speed alternate; the last report (no pedestrian, 18.18 s) makes
# the car proceed slowly.
name: crosswalk with pedestrians (paper 7.1.3)
until: 26
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - expect_marking: {at: 2.0, net: selector, marking: [select]}
  - {at: 12.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 5, distance: 28.0, position: {x: 120.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 12.0, net: crosswalk, running: true}
  - expect: {at: 12.0, topic: /event_monitor/request, data: {monitor: pedestrians, enable: true, element_id: 5}}
  - {at: 12.8, topic: /event_monitor/pedestrian, data: {element_id: 5, present: false}}
  - expect_marking: {at: 12.8, net: crosswalk, marking: [follow_path]}
  - {at: 14.0, topic: /event_monitor/pedestrian, data: {element_id: 5, present: true}}
  - expect: {at: 14.0, topic: /local_nav/stop_at, data: {element_id: 5, distance: 28.0}}
  - expect_marking: {at: 14.0, net: crosswalk, marking: [stop]}
  # repeated reports of the same pedestrian change nothing
  - {at: 14.5, every: 0.5, until: 16.0, topic: /event_monitor/pedestrian, data: {element_id: 5, present: true}}
  - expect_none: {from: 14.1, to: 16.4, topic: /local_nav/stop_at}
  # the flicker
  - {at: 16.5, topic: /event_monitor/pedestrian, data: {element_id: 5, present: false}}
  - expect: {at: 16.5, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 16.5, net: crosswalk, marking: [reduce_speed]}
  - {at: 16.9, topic: /event_monitor/pedestrian, data: {element_id: 5, present: true}}
  - expect: {at: 16.9, topic: /local_nav/stop_at, data: {element_id: 5}}
  - expect_marking: {at: 16.9, net: crosswalk, marking: [stop]}
  - {at: 17.3, topic: /event_monitor/pedestrian, data: {element_id: 5, present: false}}
  - expect: {at: 17.3, topic: /local_nav/max_speed, data: {data: 3.0}}
  - {at: 17.7, topic: /event_monitor/pedestrian, data: {element_id: 5, present: true}}
  - expect: {at: 17.7, topic: /local_nav/stop_at, data: {element_id: 5}}
  - expect_marking: {at: 17.7, net: crosswalk, marking: [stop]}
  - expect_none: {from: 16.6, to: 17.2, topic: /local_nav/max_speed}
  # the final (false) no-pedestrian report: proceed slowly
  - {at: 18.18, topic: /event_monitor/pedestrian, data: {element_id: 5, present: false}}
  - expect: {at: 18.18, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 18.18, net: crosswalk, marking: [reduce_speed]}
  - expect_none: {from: 12.0, to: 23.9, topic: /local_nav/follow_path}
  - expect_marking: {at: 22.0, net: crosswalk, marking: [reduce_speed]}
  - {at: 24.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 5, distance: 0.0, position: {x: 120.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 24.0, net: crosswalk, running: false}
  - expect: {at: 24.0, topic: /local_nav/follow_path, data: {data: 9.0}}
