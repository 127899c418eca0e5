"""parallel_dyn: kinematics and dynamics of parallel (closed-loop) robots on Pinocchio.

The road every robot goes down (one module per step):

- `parallel_dyn.importers.load_robot`: a catalog name, robot folder, MJCF or SDF file -> `ParallelRobot`;
- `parallel_dyn.kinematics.solvers.track`: q, v, a of every joint along a task trajectory;
- `parallel_dyn.kinematics.singularity`, `parallel_dyn.kinematics.workspace`: type I / II measures and maps;
- `parallel_dyn.dynamics.inverse.closed_loop_dynamics`: RNEA projected on the loops;
- `parallel_dyn.dynamics.distribution`: torque distribution QPs solved by ProxSuite;
- `parallel_dyn.dynamics.pipeline.inverse_dynamics`: all of the above in one call.

The package namespace stays light (no eager imports) so that the command line
starts fast; import from the submodules.
"""
from .errors import ParallelDynError

__version__ = "0.1.0"
