# Overtaking (paper, Fig. 9): only in a legal zone, with the left lane clear and a slower car
# ahead; abort when the left lane closes; return before the legal zone ends. While it only
# waits for the conditions, a more urgent situation (any behaviour of higher priority) takes
# over; once the car leaves its lane it first finishes or aborts back.
import car

behaviour overtaking {
  doc "Pass a slower car in a legal zone with a clear left lane, and be back before the zone ends."
  activate on front_car when front_car.data < desired_speed - min_speed_gain
  priority 10
  deadline end_timeout
  interruptible by priority
  uninterruptible in switch_left, overtaking, return_right

  param desired_speed = 9.0 in 1..40           # m/s the car would drive
  param min_speed_gain = 2.0 in 0.5..10        # m/s: slower than desired by more than this is worth passing
                                               # (exactly this much is not: a risky manoeuvre starts only past the bound)
  param min_free_distance = 150.0 in 50..500   # m of clear left lane needed (150 m is enough)
  param min_zone_distance = 250.0 in 50..1000  # m of legal zone needed to start (250 m is enough)
  param return_margin = 80.0 in 20..300        # m of legal zone left when the car must head back (at 80 m already)
  param element_margin = 60.0 in 10..200       # m: no passing this close to a regulatory element (at 60 m already)
  param overtaking_speed = 11.0 in 1..40       # m/s while passing
  param wait_timeout = 20.0 in 0.1..600        # s to wait for the conditions
  param end_timeout = 90.0 in 1..900           # s

  finally {
    send watch(monitor = "left_lane", enable = false)
    send watch(monitor = "right_gap", enable = false)
  }

  # The paper's start/evaluateCond: every report re-evaluates the conditions.
  initial state evaluate {
    entry {
      send watch(monitor = "left_lane", enable = true)
      start timer give_up after wait_timeout
    }
    on immediately when left_lane.clear and left_lane.free_distance >= min_free_distance and front_car.data < desired_speed - min_speed_gain and overtaking_zone.data >= min_zone_distance -> switch_left as conditions_met
    on front_car when front_car.data >= desired_speed - min_speed_gain -> END as not_slower
    on timeout give_up -> END as gave_up
  }

  # The manoeuvre: every state of it aborts back on the same events (the checker wants it).
  state switch_left {
    entry { send switch_lane(direction = "left", max_distance = overtaking_zone.data) }
    on lane_switched when lane_switched.data == "left" -> overtaking
    abort on left_lane when not left_lane.clear -> return_right as abort
    abort on overtaking_zone when overtaking_zone.data <= return_margin -> return_right as zone_ending_while_switching
    abort on next_element when next_element.distance <= element_margin -> return_right as element_ahead_while_switching
  }

  state overtaking {
    entry {
      send follow_path(data = overtaking_speed)
      send watch(monitor = "right_gap", enable = true)
    }
    on safe_merge -> return_right as passed
    abort on left_lane when not left_lane.clear -> return_right as lane_closing
    abort on overtaking_zone when overtaking_zone.data <= return_margin -> return_right as zone_ending
    abort on next_element when next_element.distance <= element_margin -> return_right as element_ahead
  }

  state return_right {
    entry { send switch_lane(direction = "right", max_distance = 0.0) }
    on lane_switched when lane_switched.data == "right" -> END as back
  }

  property back_before_end: after switch_left reach return_right before END
}
