"""The model: what a parallel robot *is*, independent of any motion.

Owns: :class:`~parallel_dyn.model.robot.ParallelRobot` and working modes
(``robot``), frame sampling over trajectories (``frames``), loop-closure types
(``closures``), end-effector task coordinates (``tasks``), the optional closed-form
inverse kinematics (``analytic``) and the parametric robot generators
(``generators/``).

May import: the foundation (``errors``, ``units``, ``tolerances``, ``fileio``) and
Pinocchio/NumPy. Nothing above it (kinematics, importers, dynamics, ...).
"""
