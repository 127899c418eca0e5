"""Task-space trajectories: the data every motion study starts from.

Owns: :class:`~parallel_dyn.trajectories.base.TaskTrajectory` (t, x, x_dot, x_ddot
in SI units), the paper's reference spiral and trajectory CSV files (``base``,
``files``), the registry of trajectory builders (``registry``, ``spec`` for the
``NAME:KEY=VALUE`` syntax) and the built-in builders (``builders``, with ``shapes``,
``timing``, ``context``). Robot-dependent parts (reach, joint-space
motions) live one layer up, in ``kinematics``.

May import: the foundation and ``model``.
"""

# The built-in builders register themselves when their module is imported; importing
# the package does it once, so that the registry is full wherever it is read (and the
# registry itself never imports its builders: no import cycle).
from . import builders  # noqa: E402,F401
