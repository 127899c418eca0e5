"""Closed-loop kinematics and its analysis.

Owns: assembly, task-space and actuated-space position / velocity / acceleration
solves and tracking along a trajectory (``solvers``), type I / type II singularity
measures (``singularity``) and workspace maps (``workspace``).

May import: the foundation, ``model``, ``trajectories``.
"""
