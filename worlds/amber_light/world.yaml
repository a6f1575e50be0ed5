# The signal turns amber while a car at 9 m/s is about 16 m from the line, with room to stop
# comfortably (9^2 / (2 * 3) = 13.5 m): a car that does not obey crosses on amber; SUMO's
# driver and the executive, at the road's 50 km/h, are through on green.
name: amber light
situation: amber_light
network:
  nodes: tl.nod.xml
  edges: tl.edg.xml
  options: {tls.green.time: 22, tls.yellow.time: 4}
ego: {from: w_in, to: e_out, depart_pos: 5}
start: 27.0
until: 150
