schema: 1
name: paper
description: >-
  The paper's 3-RRR study: the reference spiral (1000 samples, 0.5 s), every distribution
  (non-redundant on A1, A2; the minima on A1, A2, A3), the torques replayed open loop in our
  simulator and in MuJoCo, and the naive per-sample QP the pipeline is measured against.
robots: [3rrr]
trajectories: [spiral]
samples: 1000
distributions: all
actuation: allowed
engines: [pinocchio, mujoco]
baseline: true
repeats: 3
