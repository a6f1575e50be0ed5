# Paper, section 7.1.2 and Fig. 16: entering a roundabout. First a crosswalk with nobody on
# it (the crosswalk behaviour slows to 3 m/s and ends on top of the crosswalk), then the
# yield at the roundabout entry: a safe merge (follow the path), yieldClose (slow down), then
# not-safe / safe / not-safe / safe merges before entering.
name: entering a roundabout (paper 7.1.2)
until: 40
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 400.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - expect: {at: 1.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  # the crosswalk before the roundabout, nobody crossing
  - {at: 6.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 3, distance: 28.0, position: {x: 60.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 6.0, net: crosswalk, running: true}
  - expect: {at: 6.0, topic: /event_monitor/request, data: {monitor: pedestrians, enable: true, element_id: 3}}
  - {at: 7.0, topic: /event_monitor/pedestrian, data: {element_id: 3, present: false}}
  - expect_marking: {at: 7.0, net: crosswalk, marking: [follow_path]}
  - {at: 8.0, every: 1.0, until: 11.0, topic: /localization/pose, data: {header: {frame_id: map}, pose: {position: {x: 40.0, y: 0.0, z: 0.0}}}}
  - {at: 11.5, topic: /localization/pose, data: {header: {frame_id: map}, pose: {position: {x: 47.0, y: 0.0, z: 0.0}}}}
  - expect: {at: 11.5, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 11.5, net: crosswalk, marking: [reduce_speed]}
  - expect_none: {from: 6.0, to: 14.0, topic: /local_nav/stop_at}
  - {at: 14.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 3, distance: 0.0, position: {x: 60.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 14.0, net: crosswalk, running: false}
  - expect_marking: {at: 14.0, net: selector, marking: [select]}
  - expect: {at: 14.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  # the yield sign at the roundabout entry
  - {at: 16.0, topic: /map_manager/next_element, data: {kind: yield, id: 4, distance: 29.0, position: {x: 90.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 16.0, net: yield, running: true}
  - expect: {at: 16.0, topic: /event_monitor/request, data: {monitor: merge, enable: true, element_id: 4}}
  - {at: 17.0, topic: /event_monitor/merge, data: {element_id: 4, safe: true}}
  - expect_marking: {at: 17.0, net: yield, marking: [follow_path]}
  - {at: 19.0, topic: /map_manager/next_element, data: {kind: yield, id: 4, distance: 15.0, position: {x: 90.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 19.0, net: yield, marking: [follow_path]}
  - {at: 20.0, topic: /map_manager/next_element, data: {kind: yield, id: 4, distance: 9.0, position: {x: 90.0, y: 0.0, z: 0.0}}}
  - expect: {at: 20.0, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 20.0, net: yield, marking: [slow]}
  - {at: 21.0, topic: /event_monitor/merge, data: {element_id: 4, safe: false}}
  - expect: {at: 21.0, topic: /local_nav/stop_at, data: {element_id: 4}}
  - expect_marking: {at: 21.0, net: yield, marking: [stop]}
  # the monitors lose the circulating car for a moment
  - {at: 23.0, topic: /event_monitor/merge, data: {element_id: 4, safe: true}}
  - expect: {at: 23.0, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 23.0, net: yield, marking: [slow]}
  - {at: 24.0, topic: /event_monitor/merge, data: {element_id: 4, safe: false}}
  - expect: {at: 24.0, topic: /local_nav/stop_at, data: {element_id: 4}}
  - {at: 25.0, every: 1.0, until: 27.0, topic: /event_monitor/merge, data: {element_id: 4, safe: false}}
  - expect_marking: {at: 27.0, net: yield, marking: [stop]}
  - expect_none: {from: 24.1, to: 27.9, topic: /local_nav/max_speed}
  # the circulating car moves away: enter
  - {at: 28.0, topic: /event_monitor/merge, data: {element_id: 4, safe: true}}
  - expect: {at: 28.0, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 28.0, net: yield, marking: [slow]}
  - {at: 31.0, topic: /map_manager/element_passed, data: {kind: yield, id: 4, distance: 0.0, position: {x: 90.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 31.0, net: yield, running: false}
  - expect: {at: 31.0, topic: /local_nav/follow_path, data: {data: 9.0}}
