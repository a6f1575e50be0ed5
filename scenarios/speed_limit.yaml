# The default behaviour drives at the road's speed limit: at default_speed until the map
# manager reports a limit, then at the limit; a repeated report changes nothing, a new limit
# is followed at once; after a behaviour the car goes on at the limit in force, not at
# default_speed. A limit that is no speed (0 or less) is refused, never followed.
name: the default behaviour follows the road's speed limit
until: 30
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  - expect: {at: 1.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  - {at: 2.0, topic: /map_manager/speed_limit, data: {data: 11.11}}
  - expect: {at: 2.0, topic: /local_nav/follow_path, data: {data: 11.11}}
  - expect_marking: {at: 2.0, net: selector, marking: [select]}
  - {at: 2.1, every: 0.1, until: 4.0, topic: /map_manager/speed_limit, data: {data: 11.11}}
  - expect_none: {from: 2.05, to: 4.5, topic: /local_nav/follow_path}
  - {at: 5.0, topic: /map_manager/speed_limit, data: {data: 0.0}}
  - expect_none: {from: 4.9, to: 5.5, topic: /local_nav/follow_path}
  - {at: 6.0, topic: /map_manager/speed_limit, data: {data: 13.89}}
  - expect: {at: 6.0, topic: /local_nav/follow_path, data: {data: 13.89}}
  # a crosswalk behaviour runs and ends: back at the limit in force
  - {at: 10.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 5, distance: 28.0, position: {x: 120.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 10.0, net: crosswalk, running: true}
  - {at: 10.5, topic: /event_monitor/pedestrian, data: {element_id: 5, present: false}}
  - {at: 12.0, topic: /localization/pose, data: {header: {frame_id: map}, pose: {position: {x: 110.0, y: 0.0, z: 0.0}}}}
  - expect: {at: 12.0, topic: /local_nav/max_speed, data: {data: 3.0}}
  - {at: 18.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 5, distance: 0.0, position: {x: 120.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 18.0, net: selector, marking: [select]}
  - expect: {at: 18.0, topic: /local_nav/follow_path, data: {data: 13.89}}
