name: roundabout
situation: roundabout
network: {nodes: roundabout.nod.xml, edges: roundabout.edg.xml}
traffic: roundabout.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
