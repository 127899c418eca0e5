schema: 1
name: catalog
description: >-
  Every catalog robot (built-in and third-party; those that do not load are rows with their
  reason) on a default trajectory sized to it (a circle of 20 % of the reach in its first two
  position coordinates, or a joint-space motion where the task cannot move), with every
  distribution its actuation sets allow.
robots: catalog
trajectories: [auto]
samples: 200
distributions: all
actuation: allowed
limits: [robot]
round_trip: true
repeats: 1
