# Paper, section 7.1.1 and Fig. 14: intersection with a STOP, then a crosswalk right after.
# Go to a point, start, full speed; the stop sign within 30 m starts the stop behaviour; the
# car reaches the line about 12 s later (the reaction below plays the local navigator);
# not-safe merges for about 8 s, then a safe merge; crossing ends the behaviour; the
# crosswalk at the start of the new lane starts the crosswalk behaviour.
name: intersection with stop (paper 7.1.1)
until: 50
reactions:
  - when: {topic: /local_nav/stop_at, data: {element_id: 7}}
    after: 12.0
    publish: {topic: /local_nav/velocity, data: {data: 0.0}}
steps:
  - {at: 1.0, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 300.0, y: 80.0, z: 0.0}}}}
  - expect: {at: 1.0, topic: /map_manager/plan_route, data: {pose: {position: {x: 300.0, y: 80.0}}}}
  - {at: 3.0, topic: /user_gui/start}
  - expect: {at: 3.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  - expect_marking: {at: 3.0, net: start, marking: [run_start]}
  - expect_marking: {at: 4.0, net: selector, marking: [select]}
  # the map manager reports the stop while still too far, then within 30 m
  - {at: 8.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 45.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 8.0, net: stop, running: false}
  - {at: 10.0, topic: /map_manager/next_element, data: {kind: stop, id: 7, distance: 29.5, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 10.0, net: stop, running: true}
  - expect: {at: 10.0, topic: /event_monitor/request, data: {monitor: merge, enable: true, element_id: 7}}
  - expect: {at: 10.0, topic: /local_nav/stop_at, data: {element_id: 7, distance: 29.5}}
  # approaching: the car still moves
  - {at: 11.0, every: 2.0, until: 21.0, topic: /local_nav/velocity, data: {data: 3.0}}
  - expect_marking: {at: 20.0, net: stop, marking: [stop]}
  # 22.0: the reaction reports velocity 0 -> a full stop held for 1 s
  - expect_marking: {at: 22.5, net: stop, marking: [wait_for_safety]}
  - expect_marking: {at: 23.4, net: stop, marking: [wait_safe_merge]}
  # a car comes along the other lane: not safe for about 8 s
  - {at: 23.5, every: 1.0, until: 31.5, topic: /event_monitor/merge, data: {element_id: 7, safe: false}}
  - expect_marking: {at: 31.5, net: stop, marking: [wait_safe_merge]}
  - expect_none: {from: 10.0, to: 31.9, topic: /local_nav/follow_path}
  - {at: 32.0, topic: /event_monitor/merge, data: {element_id: 7, safe: true}}
  - expect: {at: 32.0, topic: /local_nav/follow_path, data: {data: 3.0}}
  - expect_marking: {at: 32.0, net: stop, marking: [follow_path]}
  # in the middle of the intersection: the stop behaviour ends, the default behaviour resumes
  - {at: 36.0, topic: /map_manager/element_passed, data: {kind: stop, id: 7, distance: 0.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 36.0, net: stop, running: false}
  - expect_marking: {at: 36.0, net: selector, marking: [select]}
  - expect: {at: 36.0, topic: /local_nav/follow_path, data: {data: 9.0}}
  # the crosswalk at the beginning of the new lane
  - {at: 37.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 8, distance: 25.0, position: {x: 100.0, y: 40.0, z: 0.0}}}
  - expect_marking: {at: 37.0, net: crosswalk, running: true}
  - expect: {at: 37.0, topic: /event_monitor/request, data: {monitor: pedestrians, enable: true, element_id: 8}}
  - {at: 38.0, topic: /event_monitor/pedestrian, data: {element_id: 8, present: false}}
  - expect_marking: {at: 38.0, net: crosswalk, marking: [follow_path]}
  - {at: 39.0, topic: /localization/pose, data: {header: {frame_id: map}, pose: {position: {x: 100.0, y: 20.0, z: 0.0}}}}
  - expect_marking: {at: 39.0, net: crosswalk, marking: [follow_path]}
  - {at: 40.0, topic: /localization/pose, data: {header: {frame_id: map}, pose: {position: {x: 100.0, y: 27.0, z: 0.0}}}}
  - expect: {at: 40.0, topic: /local_nav/max_speed, data: {data: 3.0}}
  - expect_marking: {at: 40.0, net: crosswalk, marking: [reduce_speed]}
  - {at: 44.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 8, distance: 0.0, position: {x: 100.0, y: 40.0, z: 0.0}}}
  - expect_marking: {at: 44.0, net: crosswalk, running: false}
  - expect: {at: 44.0, topic: /local_nav/follow_path, data: {data: 9.0}}
