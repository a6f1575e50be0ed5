name: town
situation: town
network:
  nodes: town.nod.xml
  edges: town.edg.xml
  connections: town.con.xml
traffic: town.rou.xml
ego: {from: main1, to: country_end, depart_pos: 5}
start: 1.0
until: 600
