name: traffic light
situation: traffic_light
network: {nodes: tl.nod.xml, edges: tl.edg.xml}
traffic: tl.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
