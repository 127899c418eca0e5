schema: 1
name: pipeline
description: >-
  The 3-RRR pipeline stage by stage on the reference spiral (1000 samples, best of 5), every
  distribution, against the naive per-sample QP: the figures of docs/benchmarks.md.
robots: [3rrr]
trajectories: [spiral]
samples: 1000
distributions: all
actuation: allowed
baseline: true
repeats: 5
