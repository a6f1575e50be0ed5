name: passing a tractor on the opposite lane
situation: opposite_lane
network:
  nodes: opposite.nod.xml
  edges: opposite.edg.xml
  options: {no-turnarounds: true}
traffic: opposite.rou.xml
ego: {from: ab, to: cd, depart_pos: 5}
start: 1.0
until: 250
