name: all-way stop
situation: stop
network: {nodes: allway_stop.nod.xml, edges: allway_stop.edg.xml}
traffic: allway_stop.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
