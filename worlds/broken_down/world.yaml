name: a car broken down ahead
situation: broken_down
network: {nodes: overtaking.nod.xml, edges: overtaking.edg.xml}
traffic: broken_down.rou.xml
ego: {from: ab, to: cd, depart_pos: 5}
start: 1.0
until: 400
