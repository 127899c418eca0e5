"""Task-space trajectories: the data every motion study starts from.

Owns: :class:`~parallel_dyn.trajectories.base.TaskTrajectory` (t, x, x_dot, x_ddot
in SI units), the paper's reference spiral and trajectory CSV files (``base``).

May import: the foundation and ``model``.
"""
