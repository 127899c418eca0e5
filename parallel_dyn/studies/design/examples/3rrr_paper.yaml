# The worked example of docs/design-studies.md: the paper's 3-RRR, redundant actuation
# with the minimum passive-joint force distribution, along the reference spiral.
# Vary the base pivot radius and both link lengths within +-30% of the paper's
# geometry; minimise the peak actuator torque and the peak passive-joint force while
# the type II measure of the actuation set (A1, A2, A3) stays above 0.07 along the
# spiral (the paper's geometry: 0.088).
schema: 1
name: 3rrr_paper
description: >-
  The paper's 3-RRR (min-force, reference spiral): pivot radius, l1 and l2 within
  +-30% of the paper's geometry, minimising peak torque and peak passive-joint force.
family: 3rrr
parameters:
  vary:
    pivot_radius: {relative: 0.3}   # paper: 0.289 m (A1); the base scales homothetically
    l1: {relative: 0.3}             # paper: 0.244 m
    l2: {relative: 0.3}             # paper: 0.244 m
working_mode: paper
motion:
  trajectory: {type: spiral, samples: 1000}
distribution: min-force
objectives: [peak_torque, peak_passive_force]
constraints:
  reachable: true
  type_II: {min: 0.07}            # redundant set (A1, A2, A3); paper geometry: 0.088
search: {method: nsga2, population: 40, generations: 25, seed: 1}
report: {best: 3, workspace_resolution: 41}
