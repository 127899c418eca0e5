"""One entry point for both engines: ``simulate(robot, torques, engine=...)``.

``engine="pinocchio"`` is our simulator (:mod:`parallel_dyn.simulation.engine`),
``engine="mujoco"`` the robot exported to MJCF and stepped by MuJoCo
(:mod:`parallel_dyn.simulation.mujoco_engine`; MuJoCo is imported only then). Both
return a :class:`~parallel_dyn.simulation.results.SimulationResult` measured on the
same scale.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..errors import SimulationError, TorqueInputError
from ..kinematics.solvers import assemble
from ..model.robot import ParallelRobot
from ..validation import check_number, require_robot
from .engine import ClosedLoopSimulator
from .results import SimulationResult
from .torques import TorqueFunction, TorqueInput, TorqueTable, match_actuation

ENGINES = ("pinocchio", "mujoco")


def rest_state(robot: ParallelRobot, working_mode: str | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(q0, v0): the working mode's configuration closed by Newton, at rest."""
    q0 = assemble(robot, robot.working_mode(working_mode).q_guess)
    return q0, np.zeros(robot.model.nv)


def simulate(robot: ParallelRobot, torques: TorqueInput | Callable, *,
             q0: np.ndarray | None = None, v0: np.ndarray | None = None,
             actuation: str | None = None, engine: str = "pinocchio", t0: float | None = None,
             t_end: float | None = None, dt: float | None = None,
             t_out: np.ndarray | None = None,
             **options) -> SimulationResult:
    """Simulate ``robot`` under ``torques`` in one engine.

    Args:
        torques: a TorqueTable, a TorqueFunction, or a callable ``tau(t)`` for the
            actuation set (``actuation`` or the robot's first).
        q0, v0: start state, shapes (nq,), (nv,) (default: the first working mode at rest).
        engine: 'pinocchio' (ours) or 'mujoco' (the exported MJCF model).
        t0, t_end, dt, t_out: see :meth:`ClosedLoopSimulator.run`.
        options: engine settings (ClosedLoopSimulator's keyword arguments, or
            :class:`~parallel_dyn.simulation.mujoco_engine.MujocoSimulator`'s).
    Raises:
        SimulationError, TorqueInputError, ExportError (MuJoCo model).
    """
    require_robot(robot)
    if engine not in ENGINES:
        raise SimulationError(f"unknown engine '{engine}'; valid engines: {', '.join(ENGINES)}")
    for name, value in (("dt", dt), ("t0", t0), ("t_end", t_end)):
        if value is not None:
            check_number(name, value, "time", positive=name == "dt", error=SimulationError)
    if isinstance(torques, (TorqueTable, TorqueFunction)):
        set_name = match_actuation(robot, torques.joints, actuation)
        joints = robot.actuation(set_name)
        if tuple(torques.joints) != tuple(joints):
            raise TorqueInputError(f"order the torque columns as the actuation set: {list(joints)}")
    elif callable(torques):
        set_name = actuation
        joints = robot.actuation(actuation)
        torques = TorqueFunction(torques, joints)
    else:
        raise TorqueInputError(f"torques must be a table or a callable, got {type(torques).__name__}")
    if q0 is None:
        q0, v_rest = rest_state(robot)
        v0 = v_rest if v0 is None else v0
    elif v0 is None:
        v0 = np.zeros(robot.model.nv)
    if engine == "pinocchio":
        sim = ClosedLoopSimulator(robot, joints, **options)
    else:
        from .mujoco_engine import MujocoSimulator  # deferred: MuJoCo only when asked for
        sim = MujocoSimulator(robot, actuation=set_name, **options)
    return sim.run(torques, q0, v0, t0=t0, t_end=t_end, dt=dt, t_out=t_out)
