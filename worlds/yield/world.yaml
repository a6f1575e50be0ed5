name: give way on the minor road
situation: yield
network: {nodes: yield.nod.xml, edges: yield.edg.xml}
traffic: yield.rou.xml
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 1.0
until: 150
