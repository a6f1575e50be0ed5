name: plain road
situation: plain_road
network: {nodes: plain.nod.xml, edges: plain.edg.xml}
ego: {from: ab, to: bc}
start: 1.0
until: 90
