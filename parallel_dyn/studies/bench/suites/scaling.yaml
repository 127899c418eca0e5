schema: 1
name: scaling
description: >-
  Cost per sample of the 3-RRR pipeline (reference spiral, min-force) from 1e2 to 1e5
  samples, in one process and split over two worker processes.
robots: [3rrr]
trajectories: [spiral]
samples: [100, 1000, 10000, 100000]
distributions: [min-force]
actuation: default
workers: [1, 2]
repeats: 1
