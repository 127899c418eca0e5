"""parallel_dyn: kinematics and dynamics of parallel (closed-loop) robots on Pinocchio.

The road every robot goes down (one module per step):

- `parallel_dyn.description.load_robot`: URDF open tree + robot.yaml -> `ParallelRobot`;
- `parallel_dyn.kinematics.track`: q, v, a of every joint along a task trajectory;
- `parallel_dyn.singularity`, `parallel_dyn.workspace`: type I / II measures and maps;
- `parallel_dyn.inverse.closed_loop_dynamics`: RNEA projected on the loops;
- `parallel_dyn.distribution`: torque distribution QPs solved by ProxSuite;
- `parallel_dyn.pipeline.inverse_dynamics`: all of the above in one call.

The package namespace stays light (no eager imports) so that the command line
starts fast; import from the submodules.
"""
from .errors import ParallelDynError

__version__ = "0.1.0"
