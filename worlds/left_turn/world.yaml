# Turning left at a signal on a green without priority (SUMO link state g): the oncoming car,
# on its own green, goes first (StVO §9(3)/(4)). It is timed to meet a car at 9 m/s that
# does not give way. The shipped traffic-light behaviour treats every green alike.
name: left turn on a green without priority
situation: left_turn
network: {nodes: left_turn.nod.xml, edges: left_turn.edg.xml, options: {tls.green.time: 60}}
traffic: left_turn.rou.xml
ego: {from: w_in, to: c_n, depart_pos: 5}
start: 55.0
until: 200
