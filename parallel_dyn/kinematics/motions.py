"""Trajectories for a given robot: the builder context, joint-space motions, resolution.

:func:`resolve_trajectory` turns what a user writes (``circle:size=0.2``, a CSV
path, a :class:`~parallel_dyn.trajectories.spec.TrajectorySpec`) into a trajectory
for one robot and working mode: a
:class:`~parallel_dyn.trajectories.base.TaskTrajectory` for task-space builders and
files, or a :class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory` for
joint-space motions (every joint's q, v, a already known). Both go into
:func:`parallel_dyn.dynamics.pipeline.inverse_dynamics` unchanged.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import SingularityError
from ..model.robot import ParallelRobot
from ..trajectories.context import Reach
from ..trajectories.registry import builder
from ..trajectories.spec import TrajectorySpec, parse_spec
from .reach import home_configuration, joint_reach, task_reach, task_values
from .solvers import KinematicTrajectory, batched_solve, solve_actuated


class RobotContext:
    """The :class:`~parallel_dyn.trajectories.context.BuildContext` of one robot and
    working mode; home and reach are computed on first use, once.

    Args:
        working_mode: the mode's name (default: the robot's first).
        actuation: the non-redundant set that joint-space motions drive (default:
            the robot's non-redundant set).
    """

    def __init__(self, robot: ParallelRobot, working_mode: str | None = None,
                 actuation: str | None = None):
        self.robot = robot
        self.working_mode = working_mode
        robot.working_mode(working_mode)  # validates the name
        self.coordinates = tuple(robot.task.coordinates)
        self.joints = robot.actuation(actuation or robot.actuation_name("non_redundant"))
        self._q_home = self._reach = self._joint_reach = None

    @property
    def q_home(self) -> np.ndarray:
        """The working mode's closed configuration, shape (nq,)."""
        if self._q_home is None:
            self._q_home = home_configuration(self.robot, self.working_mode)
        return self._q_home

    @property
    def home(self) -> np.ndarray:
        """Task coordinates at home, shape (n_task,) [m, rad]."""
        return task_values(self.robot, self.q_home)

    @property
    def home_joints(self) -> np.ndarray:
        """Positions of ``joints`` at home, shape (len(joints),) [rad or m]."""
        model = self.robot.model
        return np.array([self.q_home[model.joints[self.robot.joint_id(j)].idx_q]
                         for j in self.joints])

    def reach(self) -> Reach:
        if self._reach is None:
            self._reach = task_reach(self.robot, self.working_mode, q_home=self.q_home)
        return self._reach

    def joint_reach(self) -> Reach:
        if self._joint_reach is None:
            self._joint_reach = joint_reach(self.robot, self.joints, self.working_mode,
                                            q_home=self.q_home)
        return self._joint_reach

    def joint_motion(self, t, q, v, a) -> KinematicTrajectory:
        return joint_space_motion(self.robot, t, q, v, a, self.joints, q_start=self.q_home)


def joint_space_motion(robot: ParallelRobot, t: np.ndarray, q_act: np.ndarray,
                       v_act: np.ndarray, a_act: np.ndarray, joints: tuple[str, ...], *,
                       q_start: np.ndarray) -> KinematicTrajectory:
    """Every joint's motion when the actuated ``joints`` follow (q_act, v_act, a_act).

    Positions by Newton on ``[phi(q); q_act(q) - q_act*]`` sample by sample with
    continuation (linear extrapolation of the last two solutions); velocities and
    accelerations from ``[K; S] v = [0; v_act]`` and ``[K; S] a = [-gamma; a_act]``
    for all samples at once; the task motion is then ``x(q)``, ``J v``, ``J a + J_dot v``.

    Args:
        t: [s], shape (n,); q_act, v_act, a_act: shape (n, k) [rad or m, /s, /s^2];
        joints: a non-redundant actuated set (k joints); q_start: configuration near
            the first sample, shape (nq,).
    Raises:
        AssemblyError: a sample where the loops cannot close with these joint values.
        SingularityError: the motion crosses a singularity of the actuated set (the
        sign of det [K; S] changes between two samples).
    """
    model, sampler = robot.model, robot.frame_sampler
    n = len(t)
    Q = np.zeros((n, model.nq))
    guess = np.asarray(q_start, float)
    for k in range(n):
        if k >= 2:
            guess = pin.integrate(model, Q[k - 1], pin.difference(model, Q[k - 2], Q[k - 1]))
        elif k == 1:
            guess = Q[0]
        Q[k] = solve_actuated(robot, q_act[k], joints, guess)
    fb = sampler.sample_positions(model, robot.data, Q)
    K = robot.loops.jacobian_batch(fb)
    S = np.broadcast_to(robot.selection(joints), (n, len(joints), model.nv))
    B = np.concatenate([K, S], axis=1)
    sign = np.sign(np.linalg.det(B)) if B.shape[1] == B.shape[2] else np.ones(n)
    flips = np.nonzero(sign[1:] != sign[:-1])[0]
    if flips.size:
        k = int(flips[0]) + 1
        raise SingularityError(
            f"the joint motion crosses a singularity of the actuated set {list(joints)} between "
            f"samples {k - 1} and {k} (det [K; S] changes sign): the loops would switch branch",
            sample=k, t=float(t[k]), kind="type II")
    m = robot.loops.rows
    V = batched_solve(B, np.concatenate([np.zeros((n, m)), v_act], axis=1))
    sampler.sample_accelerations(model, robot.data, Q, V, fb)
    Acc = batched_solve(B, np.concatenate([-robot.loops.drift_batch(fb), a_act], axis=1))
    J = robot.task.jacobian_batch(fb)
    x = robot.task.value_batch(fb)
    xd = np.einsum("knv,kv->kn", J, V)
    xdd = np.einsum("knv,kv->kn", J, Acc) + robot.task.drift_batch(fb)
    A = np.concatenate([K, J], axis=1)
    det_A = np.linalg.det(A) if A.shape[1] == A.shape[2] else \
        np.linalg.svd(A, compute_uv=False)[:, -1]
    return KinematicTrajectory(np.asarray(t, float), x, xd, xdd, Q, V, Acc, det_A, A, fb)


def resolve_trajectory(robot: ParallelRobot, trajectory, *, working_mode: str | None = None,
                       trust_derivatives: bool = False, context: RobotContext | None = None):
    """The trajectory a user named, built for this robot and working mode.

    Args:
        trajectory: command-line text (``circle:size=0.2``, ``spiral``, ``file.csv``) or a
            :class:`~parallel_dyn.trajectories.spec.TrajectorySpec`.
        trust_derivatives: a CSV's velocities and accelerations are used unchecked.
        context: a :class:`RobotContext` to reuse (its reach is computed once).
    Returns:
        a TaskTrajectory, or a KinematicTrajectory for joint-space builders.
    Raises:
        TrajectoryError: unknown builder or parameter (every problem listed), bad values,
        or a CSV whose derivatives contradict its positions.
    """
    spec = trajectory if isinstance(trajectory, TrajectorySpec) else parse_spec(trajectory)
    params = dict(spec.params)
    if spec.builder == "csv" and trust_derivatives and "derivatives" not in params:
        params["derivatives"] = "trust"
    b = builder(spec.builder)
    ctx = context if context is not None else RobotContext(robot, working_mode)
    return b(ctx, **params)
