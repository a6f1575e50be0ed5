# A behaviour reacts only to its own regulatory element, and reads its latest report (issue
# 11, points 3 and 4). The traffic light of light 31 hears a green for light 32 (the next
# one, seen early by the monitors) and a "passed" for another element: neither drives the car
# through light 31. The crosswalk is activated at 28 m; the map keeps reporting it; the stop
# command for the pedestrian says the latest distance, not the 28 m it was started with.
name: readings about another element never decide, and commands carry the latest report
until: 40
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 900.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 31, distance: 39.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 5.0, net: traffic_light, marking: [check_traffic_light]}
  # green for the light after this one: not ours
  - {at: 5.5, topic: /event_monitor/traffic_light, data: {element_id: 32, color: green, distance: 80.0}}
  - expect_marking: {at: 5.5, net: traffic_light, marking: [check_traffic_light]}
  - expect_none: {from: 5.0, to: 6.9, topic: /local_nav/follow_path}
  # no reading of light 31 within 2 s: stop, at the latest distance the map reported
  - {at: 6.0, topic: /map_manager/next_element, data: {kind: traffic_light, id: 31, distance: 30.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect: {at: 7.0, topic: /local_nav/stop_at, data: {element_id: 31, distance: 30.0}}
  - expect_marking: {at: 7.0, net: traffic_light, marking: [stop]}
  - {at: 8.0, topic: /event_monitor/traffic_light, data: {element_id: 32, color: green, distance: 70.0}}
  - expect_marking: {at: 8.0, net: traffic_light, marking: [stop]}
  # another element passed: the light stays
  - {at: 9.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 30, distance: 0.0}}
  - expect_marking: {at: 9.0, net: traffic_light, marking: [stop]}
  - {at: 10.0, topic: /event_monitor/traffic_light, data: {element_id: 31, color: green, distance: 5.0}}
  - expect_marking: {at: 10.0, net: traffic_light, marking: [follow_path]}
  - {at: 12.0, topic: /map_manager/element_passed, data: {kind: traffic_light, id: 31, distance: 0.0}}
  - expect_marking: {at: 12.0, net: selector, marking: [select]}
  # the crosswalk: started at 28 m, reported again at 20 m, then a pedestrian
  - {at: 15.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 33, distance: 28.0, position: {x: 200.0, y: 0.0, z: 0.0}}}
  - {at: 15.5, topic: /event_monitor/pedestrian, data: {element_id: 33, present: false}}
  - expect_marking: {at: 15.5, net: crosswalk, marking: [follow_path]}
  - {at: 16.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 33, distance: 20.0, position: {x: 200.0, y: 0.0, z: 0.0}}}
  # a report about another element does not move this one
  - {at: 16.5, topic: /map_manager/next_element, data: {kind: stop, id: 34, distance: 60.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - {at: 17.0, topic: /event_monitor/pedestrian, data: {element_id: 33, present: true}}
  - expect: {at: 17.0, topic: /local_nav/stop_at, data: {element_id: 33, distance: 20.0}}
  - {at: 19.0, topic: /event_monitor/pedestrian, data: {element_id: 33, present: false}}
  - {at: 21.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 33, distance: 0.0}}
  - expect_marking: {at: 21.0, net: crosswalk, running: false}
