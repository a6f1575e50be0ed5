# A random town the way netgenerate makes them: signals guessed at the busy junctions, with
# guessed crossings and sidewalks, joined junction clusters, 1-2 lanes per road (not every
# lane goes on), priority junctions elsewhere; random cars and pedestrians per seed.
name: generated random town
situation: gen_rand
network:
  generate: {rand: true, rand.iterations: 60, seed: 5, default.lanenumber: 2,
             random-lanenumber: true, tls.guess: true, tls.guess.threshold: 60,
             sidewalks.guess: true, crossings.guess: true, junctions.join: true,
             no-turnarounds: true}
traffic:
  random:
    cars: {period: 2.0, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 4, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 1200, max_length: 3000}}
start: 30.0
until: 900
