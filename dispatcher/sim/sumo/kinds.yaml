# How the map manager names the regulatory elements it finds in a SUMO network
# (docs/drive.md, "Element kinds"). A world file's `kinds:` section is read the same way and
# its rules come before these. The first rule whose conditions all hold names the element.
#
# junctions: one per junction the route passes, about the ego's link (connection) there.
#   junction_type  SUMO node types (traffic_light, priority, right_before_left, allway_stop,
#                  priority_stop, rail_crossing, rail_signal, zipper, unregulated, ...)
#   link_state     SUMO link states of the ego's link (M major, m minor, = right before left,
#                  s stop sign, w all-way stop, Z zipper, O no signal; signals: the colour)
#   signal         the ego's link is controlled by a signal program
#   roundabout_entry  the junction is on a roundabout and the route comes from outside it
#   car_foe        some car link from another road has priority over the ego's link
#   kind           the element's kind; `none` means: no element here (the route has priority);
#                  `unknown`: the map cannot classify the junction (no element, and the
#                  report says so: world-junction-unclassified)
#   fallback       the kind reported instead while no behaviour of the nets handles `kind`
# crossings: one per pedestrian crossing over the route's incoming road (side entry) or
#   outgoing road (side exit) at a junction.
#   priority       pedestrians have priority there (SUMO: the crossing's link is major)
#   signal         a pedestrian signal (a link of the junction's signal program) controls it
#   side           entry or exit
junctions:
  - {kind: unknown, junction_type: [unregulated, internal, zipper]}
  - {kind: level_crossing, junction_type: [rail_crossing, rail_signal]}
  - {kind: traffic_light, signal: true}
  - {kind: roundabout, roundabout_entry: true}
  - {kind: allway_stop, link_state: [w], fallback: stop}
  - {kind: stop, link_state: [s]}
  - {kind: right_before_left, link_state: ["="], car_foe: true, fallback: yield}
  - {kind: yield, link_state: [m], car_foe: true}
  - {kind: none, link_state: [M, O, m, "="]}
crossings:
  - {kind: crosswalk}
