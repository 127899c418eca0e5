"""parallel_dyn: kinematics and dynamics of parallel (closed-loop) robots on Pinocchio.

The face of the library, for scripts and notebooks::

    import parallel_dyn as pd
    robot = pd.load_robot("3rrr")
    spiral = pd.reference_spiral(200)
    result = pd.inverse_dynamics(robot, spiral, "min-force")   # result.tau [N*m]; result.units
    report = pd.verify(robot, spiral, ["min-force"], engines=("pinocchio",))
    assert report.summary()["all_targets_met"]

Every name here is loaded on first use, so ``import parallel_dyn`` (and the command
line) stays fast; the subpackages, in the order data flows through them, are
``model`` (robot, closures, tasks, generators), ``trajectories``, ``kinematics``,
``importers``, ``dynamics``, ``simulation``, ``report``, ``studies``, ``viewer`` and
``cli`` (docs/design.md).
"""
from __future__ import annotations

import importlib

from .errors import ParallelDynError
from .version import __version__

#: Public name -> the module that defines it (imported on first access).
_EXPORTS = {
    # loading robots
    "load_robot": "parallel_dyn.importers.loader",
    "ParallelRobot": "parallel_dyn.model.robot",
    "WorkingMode": "parallel_dyn.model.robot",
    # trajectories
    "TaskTrajectory": "parallel_dyn.trajectories.base",
    "reference_spiral": "parallel_dyn.trajectories.base",
    "load_trajectory_csv": "parallel_dyn.trajectories.base",
    # kinematics and analysis
    "track": "parallel_dyn.kinematics.solvers",
    "KinematicTrajectory": "parallel_dyn.kinematics.solvers",
    "workspace_map": "parallel_dyn.kinematics.workspace",
    # dynamics
    "inverse_dynamics": "parallel_dyn.dynamics.pipeline",
    "InverseDynamicsResult": "parallel_dyn.dynamics.pipeline",
    "OBJECTIVES": "parallel_dyn.dynamics.distribution",
    "InverseDynamicsController": "parallel_dyn.dynamics.controller",
    "time_optimal": "parallel_dyn.dynamics.time_optimal",
    "TimeOptimalResult": "parallel_dyn.dynamics.time_optimal",
    # simulation and verification
    "simulate": "parallel_dyn.simulation.simulate",
    "SimulationResult": "parallel_dyn.simulation.results",
    "verify": "parallel_dyn.studies.verify",
    "VerificationReport": "parallel_dyn.studies.verify",
    "VerificationTargets": "parallel_dyn.studies.verify",
}

__all__ = ["ParallelDynError", "__version__", *_EXPORTS]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'parallel_dyn' has no attribute {name!r}; the public "
                             f"names are: {', '.join(sorted(__all__))}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
