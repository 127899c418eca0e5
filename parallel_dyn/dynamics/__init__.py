"""Closed-loop inverse dynamics and torque distribution.

Owns: RNEA on the open tree projected on the loop constraints, ``N tau = r``, loop
forces and joint reaction wrenches affine in tau (``inverse``); the distribution
objectives and their ProxSuite QPs (``distribution``); the one-call road from a
trajectory to torques and forces (``pipeline``), and the same in chunks of samples
on a thread pool (``chunked``).

May import: the foundation, ``model``, ``trajectories``, ``kinematics``.
"""
