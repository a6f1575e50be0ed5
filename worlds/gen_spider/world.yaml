# A spider web: radial avenues and rings, random lane numbers, signals guessed where the
# roads are big enough, crossings and sidewalks guessed; random traffic.
name: generated spider web
situation: gen_spider
network:
  generate: {spider: true, spider.arm-number: 6, spider.circle-number: 4,
             spider.space-radius: 120, default.lanenumber: 2, random-lanenumber: true,
             tls.guess: true, tls.guess.threshold: 60, sidewalks.guess: true,
             crossings.guess: true, junctions.join: true, no-turnarounds: true, seed: 3}
traffic:
  random:
    cars: {period: 2.5, fringe-factor: 5, min-distance: 300}
    pedestrians: {period: 4, max-distance: 600}
ego: {pick: {candidates: 300, min_length: 900, max_length: 2500}}
start: 30.0
until: 900
