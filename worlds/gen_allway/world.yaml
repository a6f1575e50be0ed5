# A spider web of all-way stops (as American suburbs have), one lane each way, guessed
# sidewalks and crossings; random traffic.
name: generated all-way stops
situation: gen_allway
network:
  generate: {spider: true, spider.arm-number: 5, spider.circle-number: 3,
             spider.space-radius: 110, default.lanenumber: 1,
             default-junction-type: allway_stop, sidewalks.guess: true,
             crossings.guess: true, no-turnarounds: true, default.speed: 11.11}
traffic:
  random:
    cars: {period: 4.0, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 5, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 700, max_length: 2000}}
start: 30.0
until: 900
