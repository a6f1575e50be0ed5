# A grid city: two lanes each way with a left-turn lane at each junction, signals everywhere
# (with pedestrian signals on the guessed crossings), joined junctions; random traffic.
name: generated grid city
situation: gen_grid
network:
  generate: {grid: true, grid.number: 5, grid.length: 150, default.lanenumber: 2,
             turn-lanes: 1, turn-lanes.length: 30, tls.guess: true, sidewalks.guess: true,
             crossings.guess: true, junctions.join: true, no-turnarounds: true,
             default.speed: 13.89}
traffic:
  random:
    cars: {period: 2.0, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 4, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 900, max_length: 2500}}
start: 30.0
until: 900
