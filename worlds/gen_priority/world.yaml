# A random network without signals: priority roads and minor roads that give way, random
# priorities and lane numbers with left-turn lanes, joined junctions, guessed crossings;
# random traffic.
name: generated priority roads
situation: gen_priority
network:
  generate: {rand: true, rand.iterations: 50, seed: 11, default.lanenumber: 2,
             random-lanenumber: true, random-priority: true, turn-lanes: 1,
             default-junction-type: priority, sidewalks.guess: true, crossings.guess: true,
             junctions.join: true, no-turnarounds: true}
traffic:
  random:
    cars: {period: 3.0, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 5, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 1000, max_length: 3000}}
start: 30.0
until: 900
