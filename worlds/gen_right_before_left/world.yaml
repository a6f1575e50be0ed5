# A residential grid where every junction is right before left (no signs), one lane each
# way, 30 km/h, guessed sidewalks and crossings (pedestrians give way there); random traffic.
name: generated right-before-left grid
situation: gen_right_before_left
network:
  generate: {grid: true, grid.number: 5, grid.length: 120, default.lanenumber: 1,
             default-junction-type: right_before_left, default.speed: 8.33,
             sidewalks.guess: true, crossings.guess: true, no-turnarounds: true}
traffic:
  random:
    cars: {period: 3.0, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 4, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 700, max_length: 2000}}
start: 30.0
until: 900
