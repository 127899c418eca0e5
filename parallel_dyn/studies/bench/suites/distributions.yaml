schema: 1
name: distributions
description: >-
  Every distribution objective on every redundantly actuated robot of the catalog, without
  torque limits and with symmetric limits at 95 % of the unlimited solution's peak torque
  (so the bounds are active), on a default trajectory sized to each robot.
robots: redundant
trajectories: [auto]
samples: 200
distributions: [min-force, min-power, min-norm]
actuation: allowed
limits: [none, {peak_fraction: 0.95}]
repeats: 1
