# Pedestrian and merge readings about another element never decide (issue 11, point 3). The
# monitors already see the next crosswalk and the next junction while the car deals with this
# one: a pedestrian on crosswalk 52 does not stop the car at crosswalk 51, a "no pedestrian" of
# 52 does not release 51's wait for its monitor; at stop sign 53, a "not safe" of junction 54
# neither clears the "safe" 53 reported during the full-stop hold nor stops the crossing, and a
# "safe" of 54 does not end 53's stop again; at give-way 55 a "safe" of 54 is no reason to
# merge: with no reading of its own the car stops at the line.
name: readings about another crosswalk or junction are ignored
until: 60
reactions:
  - when: {topic: /local_nav/stop_at, data: {element_id: 53}}
    after: 2.0
    publish: {topic: /local_nav/velocity, data: {data: 0.0}}
steps:
  - {at: 0.5, topic: /user_gui/go_to_point, data: {header: {frame_id: map}, pose: {position: {x: 900.0, y: 0.0, z: 0.0}}}}
  - {at: 1.0, topic: /user_gui/start}
  # crosswalk 51: a "no pedestrian" of 52 is not 51's confirmation
  - {at: 5.0, topic: /map_manager/next_element, data: {kind: crosswalk, id: 51, distance: 28.0, position: {x: 100.0, y: 0.0, z: 0.0}}}
  - {at: 5.5, topic: /event_monitor/pedestrian, data: {element_id: 52, present: false}}
  - expect_marking: {at: 5.5, net: crosswalk, marking: [watch_for_pedestrians]}
  - {at: 6.0, topic: /event_monitor/pedestrian, data: {element_id: 51, present: false}}
  - expect_marking: {at: 6.0, net: crosswalk, marking: [follow_path]}
  # a pedestrian on 52: the car goes on through 51
  - {at: 7.0, topic: /event_monitor/pedestrian, data: {element_id: 52, present: true}}
  - expect_marking: {at: 7.0, net: crosswalk, marking: [follow_path]}
  - expect_none: {from: 5.0, to: 8.9, topic: /local_nav/stop_at}
  # and one on 51 stops it
  - {at: 9.0, topic: /event_monitor/pedestrian, data: {element_id: 51, present: true}}
  - expect: {at: 9.0, topic: /local_nav/stop_at, data: {element_id: 51}}
  # 52's pedestrian gone is not 51's
  - {at: 10.0, topic: /event_monitor/pedestrian, data: {element_id: 52, present: false}}
  - expect_marking: {at: 10.0, net: crosswalk, marking: [stop]}
  - {at: 11.0, topic: /event_monitor/pedestrian, data: {element_id: 51, present: false}}
  - expect_marking: {at: 11.0, net: crosswalk, marking: [reduce_speed]}
  - {at: 12.0, topic: /map_manager/element_passed, data: {kind: crosswalk, id: 51, distance: 0.0}}
  - expect_marking: {at: 12.0, net: selector, marking: [select]}
  # stop sign 53: stopped at 17 s, held until 18 s; 53 reports "safe" once during the hold,
  # then 54 (the next junction) reports "not safe": 53's state is still "safe"
  - {at: 15.0, topic: /map_manager/next_element, data: {kind: stop, id: 53, distance: 20.0, position: {x: 300.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 17.4, net: stop, marking: [wait_for_safety]}
  - {at: 17.5, topic: /event_monitor/merge, data: {element_id: 53, safe: true}}
  - {at: 17.8, topic: /event_monitor/merge, data: {element_id: 54, safe: false}}
  - expect: {at: 18.0, topic: /local_nav/follow_path, data: {data: 3.0}}
  - expect_marking: {at: 18.0, net: stop, marking: [follow_path]}
  # 54 still not safe: 53 is crossed without stopping again
  - {at: 19.0, topic: /event_monitor/merge, data: {element_id: 54, safe: false}}
  - expect_marking: {at: 19.0, net: stop, marking: [follow_path]}
  # 53 not safe: stop again; 54's "safe" does not end it, 53's does
  - {at: 20.0, topic: /event_monitor/merge, data: {element_id: 53, safe: false}}
  - expect_marking: {at: 20.0, net: stop, marking: [stop_again]}
  - {at: 21.0, topic: /event_monitor/merge, data: {element_id: 54, safe: true}}
  - expect_marking: {at: 21.0, net: stop, marking: [stop_again]}
  - {at: 22.0, topic: /event_monitor/merge, data: {element_id: 53, safe: true}}
  - expect_marking: {at: 22.0, net: stop, marking: [follow_path]}
  - {at: 24.0, topic: /map_manager/element_passed, data: {kind: stop, id: 53, distance: 0.0}}
  - expect_marking: {at: 24.0, net: selector, marking: [select]}
  # give-way 55: a "safe" of 54 (reported before and after the behaviour started) is no
  # confirmation; no reading of 55 within its 3 s: stop at the line
  - {at: 26.0, topic: /event_monitor/merge, data: {element_id: 54, safe: true}}
  - {at: 27.0, topic: /map_manager/next_element, data: {kind: yield, id: 55, distance: 25.0, position: {x: 500.0, y: 0.0, z: 0.0}}}
  - expect_marking: {at: 27.0, net: yield, marking: [check_merge]}
  - {at: 28.0, topic: /event_monitor/merge, data: {element_id: 54, safe: true}}
  - expect_marking: {at: 28.0, net: yield, marking: [check_merge]}
  - expect_none: {from: 27.0, to: 32.0, topic: /local_nav/max_speed}
  - expect: {at: 30.0, topic: /local_nav/stop_at, data: {element_id: 55}}
  - expect_marking: {at: 30.0, net: yield, marking: [stop]}
  - {at: 32.5, topic: /event_monitor/merge, data: {element_id: 55, safe: true}}
  - expect_marking: {at: 32.5, net: yield, marking: [slow]}
  - {at: 35.0, topic: /map_manager/element_passed, data: {kind: yield, id: 55, distance: 0.0}}
  - expect_marking: {at: 35.0, net: selector, marking: [select]}
