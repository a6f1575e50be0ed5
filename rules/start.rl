# The latent net (paper, Fig. 3): always running, it waits for the user. A destination and
# the start button hand the car to the executive: run the selector and follow the path.
import car

task start {
  doc "Wait for a destination and the start button, then drive autonomously; manual drive and the stop button take the car back."
  autostart
  forever

  initial state wait {
    on go_to_point -> wait_start {
      send plan_route(header = go_to_point.header, pose = go_to_point.pose)
    }
    on manual_drive -> manual
  }

  state wait_start {
    on start_button -> run_start
    on go_to_point stay as new_goal {       # a new destination while waiting: the state is not left
      send plan_route(header = go_to_point.header, pose = go_to_point.pose)
    }
    on manual_drive -> manual
  }

  # RUN_start in the paper: run the selector, which starts the default behaviour (follow the
  # path at the road's limit) and arbitrates the behaviours' motion commands with it.
  state run_start {
    entry {
      run selector()
      send user_info(data = "autonomous driving")
    }
    on manual_drive -> manual { kill selector }
    on stop_button -> stopped { kill selector }
    # The selector killed from outside (an authorised kill request) or unable to run: nothing
    # chooses the behaviours any more. Restarting it would overrule whoever killed it, and
    # driving on with the last command leaves the car to a behaviour no one watches: stop.
    on end of selector -> selector_lost
  }

  # The executive's safe state: the car stopped (as by the stop button), the user told why;
  # the start button drives again with a fresh selector.
  state selector_lost {
    entry {
      send emergency_stop()
      send user_error(data = "the selector was stopped from outside: the car is stopped; press start to drive again")
    }
    on start_button -> run_start
    on go_to_point -> wait_start {
      send plan_route(header = go_to_point.header, pose = go_to_point.pose)
    }
    on manual_drive -> manual
  }

  state manual {
    entry { send manual_mode(data = true) }
    on auto_drive -> wait { send manual_mode(data = false) }
  }

  state stopped {
    entry {
      send emergency_stop()
      send user_info(data = "stopped by the stop button")
    }
    on start_button -> run_start
    on go_to_point -> wait_start {
      send plan_route(header = go_to_point.header, pose = go_to_point.pose)
    }
    on manual_drive -> manual
  }

  property one_mode_at_a_time: never (run_start and manual) or (run_start and stopped) or (run_start and selector_lost)
}
