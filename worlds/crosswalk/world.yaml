name: crosswalk in the street
situation: crosswalk
network: {nodes: crosswalk.nod.xml, edges: crosswalk.edg.xml, connections: crosswalk.con.xml}
traffic: crosswalk.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
