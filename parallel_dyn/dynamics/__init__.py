"""Closed-loop inverse dynamics and torque distribution.

Owns: RNEA on the open tree projected on the loop constraints, ``N tau = r``, loop
forces and joint reaction wrenches affine in tau (``inverse``); the distribution
objectives and their ProxSuite QPs (``distribution``); the one-call road from a
trajectory to torques and forces (``pipeline``), and the same in chunks of samples
on a thread pool (``chunked``), both the one orchestration of ``run``; the time-optimal law along a path (``path_dynamics``:
``N tau = a sdd + b sd^2 + c``; ``path_constraints``: the feasible (sdd, sd^2) with a
redundant set's free torques eliminated; ``reachability``: TOPP-RA; ``time_optimal``).

May import: the foundation, ``model``, ``trajectories``, ``kinematics``.
"""
