name: passing a tractor
situation: overtaking
network: {nodes: overtaking.nod.xml, edges: overtaking.edg.xml}
traffic: overtaking.rou.xml
ego: {from: ab, to: cd, depart_pos: 5}
start: 1.0
until: 250
