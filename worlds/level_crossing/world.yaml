# A road over a railway at a level crossing (SUMO's rail_crossing junction: its barriers are
# a signal program that turns red for the road when a train comes). A train timed to close
# it as a car at 9 m/s gets there. The map reports kind level_crossing; the shipped rules
# have no behaviour for it yet (the report says world-kind-unhandled).
name: level crossing
situation: level_crossing
network: {nodes: lc.nod.xml, edges: lc.edg.xml}
traffic: lc.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
until: 120
