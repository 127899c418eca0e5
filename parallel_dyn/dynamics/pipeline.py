"""One call from a task trajectory to torques and joint forces, for any robot.

:func:`inverse_dynamics` is the run of :mod:`.run` in one chunk (the whole trajectory),
its results kept whole; the CLI's chunked run (:mod:`.chunked`) is the same run in
chunks.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InvalidArgumentError, ParallelDynError
from ..kinematics.solvers import KinematicTrajectory
from ..model.robot import ParallelRobot
from ..resources import check_samples, robot_bytes_per_sample
from ..trajectories.base import TaskTrajectory
from ..validation import limits_dict, require_callable, require_robot, require_trajectory
from .distribution import DistributionProblem, DistributionSolution
from .inverse import ClosedLoopDynamics
from .objectives import get_objective
from .run import given_motions, in_effort_units, run, task_motions

if TYPE_CHECKING:  # for an annotation only: pandas is optional
    import pandas

__all__ = ["TorqueViews", "InverseDynamicsResult", "Plan", "prepare", "resolve_actuation",
           "inverse_dynamics", "dynamics_along", "in_effort_units"]


@dataclass
class TorqueViews:
    """What every inverse-dynamics result has, and the torque views they share (a result
    also has ``tau`` (n, n_act) [N*m or N] and ``dynamics.actuated_rates`` (n, n_act)).

    Attributes:
        robot_name; objective: distribution objective; actuation: actuation set name;
        actuated: its joint names (n_act); motion: the joint motion; passive_joints: the
        joints whose reaction forces are reported; singular_samples: samples flagged at
        or around a singularity of the set (only with ``singular='warn'``; empty
        otherwise), shape (k,); effort_units: 'N*m' or 'N' per actuated joint, shape
        (n_act,).
    """

    robot_name: str
    objective: str
    actuation: str
    actuated: tuple[str, ...]
    motion: KinematicTrajectory
    _: KW_ONLY
    passive_joints: tuple[str, ...] = ()
    singular_samples: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    effort_units: tuple[str, ...] = ()

    @property
    def t(self) -> np.ndarray:
        """Times [s], shape (n,)."""
        return self.motion.t

    @property
    def units(self) -> dict:
        """{actuated joint: 'N*m' (revolute: a torque) or 'N' (prismatic: a force)}."""
        if len(self.effort_units) != len(self.actuated):
            raise InvalidArgumentError(
                f"this result has {len(self.effort_units)} effort units for {len(self.actuated)} "
                "actuated joints: build it with effort_units=robot.effort_units(joints)")
        return dict(zip(self.actuated, self.effort_units))

    def tau_for(self, joints: Sequence[str]) -> np.ndarray:
        """Torques on the named joints, zero where not actuated, shape (n, len(joints))."""
        out = np.zeros((len(self.t), len(joints)))
        for i, j in enumerate(joints):
            if j in self.actuated:
                out[:, i] = self.tau[:, self.actuated.index(j)]
        return out

    def power(self) -> np.ndarray:
        """Mechanical power of each actuator, tau_i * qdot_i [W], shape (n, n_act)."""
        return self.tau * self.dynamics.actuated_rates


@dataclass
class InverseDynamicsResult(TorqueViews):
    """Torques and internal forces of a robot along a trajectory for one objective.

    Attributes: those of :class:`TorqueViews` (``passive_joints``, ``singular_samples``
        and ``effort_units`` keyword-only), and
        dynamics: the projected terms; problem, solution: the distribution QPs;
        tau: actuator efforts, shape (n, n_act): torques [N*m] of revolute actuators,
        forces [N] of prismatic ones (``effort_units``, shape (n_act,), or ``units``);
        loop_forces: loop multipliers [N, N*m], shape (n, m);
        joint_wrenches: (force [N], moment [N*m]) transmitted by every joint to its
        child body, world axes, about the joint origin, shape (n, nj, 6).
    """

    dynamics: ClosedLoopDynamics
    problem: DistributionProblem
    solution: DistributionSolution

    @property
    def tau(self) -> np.ndarray:
        return self.solution.tau

    @property
    def loop_forces(self) -> np.ndarray:
        return self.dynamics.loop_forces(self.tau)

    @property
    def joint_wrenches(self) -> np.ndarray:
        return self.dynamics.joint_wrenches(self.tau)

    def joint_force(self, joint: str) -> np.ndarray:
        """Reaction force at a joint [N], world axes, shape (n, 3)."""
        return self.joint_wrenches[:, self.dynamics.joint_index(joint), :3]

    def power_objective(self) -> np.ndarray:
        """Objective of the minimum-power mode, sum_i (tau_i qdot_i)^2 [W^2], shape (n,)."""
        return np.sum(self.power() ** 2, axis=1)

    def to_dataframe(self) -> pandas.DataFrame:
        """Actuator efforts (``tau_<joint> [N*m]`` of a revolute actuator, ``[N]`` of a
        prismatic one) and passive-joint reaction forces [N] per sample, as a pandas
        DataFrame indexed by t [s] (units in the column names).

        pandas is optional: it is needed only here. Raises ParallelDynError without it.
        """
        try:
            import pandas as pd  # deferred: pandas is optional
        except ImportError as exc:
            raise ParallelDynError("to_dataframe needs pandas (pip install pandas); the "
                                   "same data are in .t, .tau and .joint_force(joint)") from exc
        columns = {f"tau_{j} [{u}]": self.tau[:, k]
                   for k, (j, u) in enumerate(zip(self.actuated, self.effort_units))}
        for j in self.passive_joints:
            f = self.joint_force(j)
            columns.update({f"{j}_f{a} [N]": f[:, i] for i, a in enumerate("xyz")})
        return pd.DataFrame(columns, index=pd.Index(self.t, name="t [s]"))

    def passive_force_sum(self, joints: Sequence[str] | None = None) -> np.ndarray:
        """Sum of squared reaction-force norms at passive joints [N^2], shape (n,)."""
        joints = self.passive_joints if joints is None else joints
        return sum(np.sum(self.joint_force(j) ** 2, axis=1) for j in joints)


def resolve_actuation(robot: ParallelRobot, objective: str, actuation: str | None) -> str:
    """The actuation set an objective uses: the named one, else non-redundant/redundant."""
    if actuation is not None:
        robot.actuation(actuation)  # validates the name
        return actuation
    return robot.actuation_name(get_objective(objective).actuation_kind)


def inverse_dynamics(robot: ParallelRobot, trajectory: TaskTrajectory | KinematicTrajectory,
                     objective: str = "min-force", *, actuation: str | None = None,
                     passive_joints: Sequence[str] | None = None,
                     limits: Mapping[str, tuple[float, float]] | None = None,
                     working_mode: str | None = None,
                     wrench_joints: Sequence[str] | str | None = None,
                     progress: Callable[..., object] | None = None,
                     singular: str = "error") -> InverseDynamicsResult:
    """Closed-loop inverse dynamics and torque distribution along a trajectory.

    Args:
        trajectory: task trajectory, or an already tracked joint motion.
        objective: 'non-redundant', 'min-force', 'min-power' or 'min-norm'.
        actuation: actuation set name (default: the robot's non-redundant set for
            'non-redundant', its redundant set, if any, otherwise).
        passive_joints: joints of the min-force objective (default: robot.passive_joints).
        limits: {joint: (lower, upper)} [N*m]; default: the robot's limits.
        wrench_joints: joints whose reaction wrenches are computed (default: the
            passive joints; ``"all"`` for every joint).
        singular: 'error' (default): a path that reaches or crosses a type I or type II
            singularity of the set in use (between two samples too) raises
            SingularityError naming the samples; 'warn': a SingularityWarning, and the
            samples are flagged in ``singular_samples``
            (:func:`parallel_dyn.kinematics.singularity.check_path`).
    """
    plan = prepare(robot, trajectory, objective, actuation=actuation,
                   passive_joints=passive_joints, limits=limits, wrench_joints=wrench_joints,
                   progress=progress)
    if isinstance(trajectory, KinematicTrajectory):  # ready-made: it must close the loops
        motions = given_motions(robot, trajectory, check=True)
    else:
        motions = task_motions(robot, trajectory, working_mode=working_mode, progress=progress)
    return _whole_run(robot, motions, objective, plan, singular, progress)


def dynamics_along(robot: ParallelRobot, motion: KinematicTrajectory, objective: str,
                   plan: "Plan", *, singular: str = "error", tracked: bool = False,
                   progress=None) -> InverseDynamicsResult:
    """The steps of :func:`inverse_dynamics` after the motion: the singular-path check,
    the dynamics and the distribution (the run of :mod:`.run` in one chunk).

    Args:
        motion: a motion of the closed mechanism with its frames and ``A``: tracked
            (:func:`~parallel_dyn.kinematics.solvers.track`, then ``tracked``: its
            ``det_A`` is the path check's det A_I) or checked
            (:func:`~parallel_dyn.kinematics.closed_motion.with_checked_frames`);
        plan: :func:`prepare`'s.
    """
    return _whole_run(robot, given_motions(robot, motion, check=False, tracked=tracked),
                      objective, plan, singular, progress)


def _kept_whole(motion, dyn, prob, sol):
    """A chunk's results, all of them (the one chunk of a whole run)."""
    return motion, dyn, prob, sol


def _whole_run(robot: ParallelRobot, motions, objective: str, plan: "Plan", singular: str,
               progress) -> InverseDynamicsResult:
    """:func:`.run.run` in one chunk, its results kept whole."""
    pieces, flagged, _ = run(robot, motions, objective, plan, size=max(len(motions.t), 1),
                             keep=_kept_whole, singular=singular, progress=progress)
    motion, dyn, prob, sol = pieces[0].kept
    if motion.lu is not None:  # used: the result does not keep the factors
        motion = dataclasses.replace(motion, lu=None)
    return InverseDynamicsResult(robot.name, objective, plan.set_name, plan.joints, motion, dyn,
                                 prob, sol, passive_joints=plan.passive, singular_samples=flagged,
                                 effort_units=tuple(robot.effort_units(plan.joints).values()))


@dataclass(frozen=True)
class Plan:
    """The validated choices of one inverse-dynamics run (see :func:`prepare`).

    Attributes:
        set_name: actuation set; joints: its joint names; passive: min-force's joints;
        wrench_joints: the joints whose wrenches are computed (passive ones first, or
        "all"); limits: {joint: (lower, upper)} [N*m].
    """

    set_name: str
    joints: tuple
    passive: tuple
    wrench_joints: object
    limits: dict | None


def prepare(robot: ParallelRobot, trajectory, objective: str, *, actuation=None,
            passive_joints=None, limits=None, wrench_joints=None, progress=None,
            bytes_per_sample: float | None = None) -> Plan:
    """Validate the arguments of :func:`inverse_dynamics` and resolve the defaults.

    ``bytes_per_sample``: the memory a sample holds, for the budget check (default:
    :func:`~parallel_dyn.resources.robot_bytes_per_sample`, the whole-array pipeline's).
    """
    require_robot(robot)
    require_trajectory(trajectory)
    require_callable("progress", progress)
    get_objective(objective)  # validates the name (DistributionError listing the valid ones)
    if isinstance(passive_joints, str) or isinstance(wrench_joints, str) and wrench_joints != "all":
        raise InvalidArgumentError("passive_joints and wrench_joints are sequences of joint "
                                   "names (wrench_joints may be 'all'), not one string")
    check_samples(len(trajectory.t), bytes_per_sample=robot_bytes_per_sample(robot)
                  if bytes_per_sample is None else bytes_per_sample)
    set_name = resolve_actuation(robot, objective, actuation)
    joints = robot.actuation(set_name)
    passive = tuple(robot.passive_joints if passive_joints is None else passive_joints)
    for j in passive:
        robot.joint_id(j)
    if wrench_joints is None:
        wrench_joints = passive
    elif wrench_joints != "all":
        wrench_joints = tuple(dict.fromkeys(tuple(passive) + tuple(wrench_joints)))
    lim = robot.limits if limits is None else limits_dict(robot, limits)
    return Plan(set_name, joints, passive, wrench_joints, lim)
