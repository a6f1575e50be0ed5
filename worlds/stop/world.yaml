name: stop sign on the minor road
situation: stop
network: {nodes: stop.nod.xml, edges: stop.edg.xml}
traffic: stop.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
