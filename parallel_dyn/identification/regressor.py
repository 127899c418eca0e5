"""The closed-loop identification model: ``N tau = Y(q, v, a) pi + F(v) phi``.

On the open tree, the generalized forces are linear in the standard inertial
parameters (Pinocchio's joint torque regressor ``Y_tree``, shape (nv, 10 nb)) and a
joint's friction adds ``f_j = fv_j v_j + fc_j sign(v_j)`` to its generalized force
(``sign`` is 0 below ``tolerances.COULOMB_DEADBAND``; the model of
:mod:`parallel_dyn.model.friction`, which inverse dynamics and simulation use)::

    b + f = Y_tree(q, v, a) pi + F_tree(v) phi_joints = S^T tau + K^T lam

The loop projection of inverse dynamics (:mod:`parallel_dyn.dynamics.inverse`:
``G`` the velocity basis, ``N = (S G)^T``, ``r = G^T b``) removes the loop forces,
column by column::

    N (tau - offset) = G^T Y_tree pi + G^T F_tree phi_joints

so that, with the actuator offsets (``tau_measured = tau + offset``) as parameters
with the columns of N, the equation of one sample is ``N tau = W theta`` with
``W = [G^T Y_tree, G^T F_tree, N]`` (dof rows) and ``theta = [pi; phi]``.

Standard parameters, 10 per body of the tree in Pinocchio's order
(``model.inertias[i].toDynamicParameters()``): ``m, mx, my, mz, Ixx, Ixy, Iyy, Ixz,
Iyz, Izz`` with the first moments ``m c`` in the joint frame [kg*m] and the inertia
about the joint origin, joint axes [kg*m^2]. A link welded to its parent by a fixed
URDF joint is part of the parent joint's body (Pinocchio merges it); the bodies are
named by their joints' child links (the first link of each body). Friction:
``fv_<joint>`` [N*m*s/rad or N*s/m] and ``fc_<joint>`` [N*m or N] for every one-dof
joint, actuated and passive (joints with several coordinates get none), and
``off_<joint>`` [N*m or N] per actuator.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import kernels
from ..kinematics.solvers import KinematicTrajectory
from ..model.friction import coulomb_sign
from ..model.robot import ParallelRobot
from ..validation import require_robot

#: Names of the 10 standard parameters of a body, Pinocchio's order.
BODY_PARAMETERS = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
#: Unit of each of them.
BODY_UNITS = ("kg", "kg*m", "kg*m", "kg*m") + ("kg*m^2",) * 6


def body_names(robot: ParallelRobot) -> list[str]:
    """Name of every body of the tree (one per joint, model order): the joint's child
    link, i.e. the first BODY frame attached to the joint (the joint's name when the
    model has no body frames)."""
    model = robot.model
    names = [None] * model.njoints
    for f in model.frames:
        j = f.parentJoint
        if f.type == pin.FrameType.BODY and j > 0 and names[j] is None:
            names[j] = f.name
    return [names[j] or model.names[j] for j in range(1, model.njoints)]


def friction_joints(robot: ParallelRobot) -> list[str]:
    """The one-dof joints of the tree, model order: those that carry friction parameters."""
    model = robot.model
    return [model.names[j] for j in range(1, model.njoints) if model.joints[j].nv == 1]


def standard_parameters(robot: ParallelRobot) -> np.ndarray:
    """The robot's own inertial parameters pi, shape (10 nb,), Pinocchio's order."""
    model = robot.model
    return np.concatenate([model.inertias[j].toDynamicParameters()
                           for j in range(1, model.njoints)])


def parameter_names(robot: ParallelRobot, actuated: tuple[str, ...]) -> tuple[list[str], list[str]]:
    """(names of the inertial parameters, names of the friction and offset parameters)."""
    inertial = [f"{p}_{b}" for b in body_names(robot) for p in BODY_PARAMETERS]
    fj = friction_joints(robot)
    friction = [f"fv_{j}" for j in fj] + [f"fc_{j}" for j in fj] + [f"off_{j}" for j in actuated]
    return inertial, friction


def parameter_units(robot: ParallelRobot, actuated: tuple[str, ...]) -> list[str]:
    """The unit of every parameter, in the order of :func:`parameter_names` (both lists)."""
    model = robot.model
    units = list(BODY_UNITS) * (model.njoints - 1)

    def prismatic(j):
        return "P" in model.joints[robot.joint_id(j)].shortname()
    fj = friction_joints(robot)
    units += ["N*s/m" if prismatic(j) else "N*m*s/rad" for j in fj]
    units += ["N" if prismatic(j) else "N*m" for j in fj]
    units += ["N" if prismatic(j) else "N*m" for j in actuated]
    return units


@dataclass
class Regressor:
    """The identification equations of a motion for one actuation set.

    Attributes:
        actuated: actuated joint names (n_act); names: every parameter's name (p);
        n_inertial: how many of them are inertial (10 per body; the rest are friction
        then offsets); t: [s], shape (n,);
        W: the regressor, shape (n, dof, p): ``N tau = W theta`` per sample;
        N: shape (n, dof, n_act) (the pipeline's). For the robot's own inertial
        parameters pi, ``W[:, :, :n_inertial] @ pi`` is the pipeline's right-hand side r.
    """

    actuated: tuple[str, ...]
    names: list[str]
    n_inertial: int
    t: np.ndarray
    W: np.ndarray
    N: np.ndarray

    @property
    def p(self) -> int:
        return self.W.shape[2]

    def lhs(self, tau: np.ndarray) -> np.ndarray:
        """The measured side N tau for torques tau (n, n_act) [N*m or N]: shape (n, dof)."""
        return np.einsum("kda,ka->kd", self.N, np.asarray(tau, float))

    def stacked(self) -> np.ndarray:
        """W as one matrix, shape (n dof, p) (samples' rows consecutive)."""
        return self.W.reshape(-1, self.p)


def tree_regressor(robot: ParallelRobot, motion: KinematicTrajectory) -> np.ndarray:
    """Pinocchio's joint torque regressor of every sample, shape (n, nv, 10 nb)."""
    model, data = robot.model, robot.data
    n = len(motion.t)
    out = np.empty((n, model.nv, 10 * (model.njoints - 1)))
    for k in range(n):
        out[k] = pin.computeJointTorqueRegressor(model, data, motion.q[k], motion.v[k], motion.a[k])
    return out


def friction_columns(robot: ParallelRobot, v: np.ndarray) -> np.ndarray:
    """The tree's friction regressor: viscous then Coulomb columns of the one-dof joints,
    shape (n, nv, 2 nf)."""
    fj = friction_joints(robot)
    iv = [robot.v_index(j) for j in fj]
    n, nf = len(v), len(fj)
    F = np.zeros((n, robot.model.nv, 2 * nf))
    rows = np.arange(nf)
    F[:, iv, rows] = v[:, iv]
    vj = v[:, iv]
    F[:, iv, nf + rows] = coulomb_sign(vj)
    return F


def projection_basis(robot: ParallelRobot, motion: KinematicTrajectory, actuated) -> tuple:
    """(G (n, nv, dof), N (n, dof, n_act)): the pipeline's projection
    (:func:`parallel_dyn.kernels.projection`, the operator of
    :func:`parallel_dyn.dynamics.inverse.closed_loop_dynamics`) at the motion's samples."""
    A = motion.A
    if A is None:
        fb = robot.frame_sampler.sample_positions(robot.model, robot.data, motion.q)
        A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
    iv = [robot.v_index(j) for j in actuated]
    G, N, _, _, _, _ = kernels.projection(A, np.zeros((len(A), robot.model.nv)),
                                          robot.loops.rows, iv)
    return G, N


def regressor(robot: ParallelRobot, motion: KinematicTrajectory,
              actuation: str | tuple[str, ...] | None = None, *,
              friction: bool = True) -> Regressor:
    """The identification regressor of a closed motion (see the module docstring).

    Args:
        motion: every joint's q, v, a (a closed motion: :func:`parallel_dyn.track`, a
            joint-space motion, or a log read by :func:`~.logs.read_log`).
        actuation: an actuation set name or the actuated joint names (default: the
            robot's non-redundant set).
        friction: include the friction and offset columns (default True).
    Returns:
        a :class:`Regressor` (``W`` of shape (n, dof, p)).
    """
    require_robot(robot)
    if actuation is None or isinstance(actuation, str):
        actuated = robot.actuation(actuation or robot.actuation_name("non_redundant"))
    else:
        actuated = tuple(actuation)
        for j in actuated:
            robot.joint_id(j)
    G, N = projection_basis(robot, motion, actuated)
    Yt = tree_regressor(robot, motion)
    parts = [Yt]
    if friction:
        parts.append(friction_columns(robot, motion.v))
    Wt = np.concatenate(parts, axis=2) if len(parts) > 1 else Yt
    W = np.einsum("kvd,kvp->kdp", G, Wt)          # G^T column by column
    if friction:
        W = np.concatenate([W, N], axis=2)
    inertial, fric = parameter_names(robot, actuated)
    names = inertial + (fric if friction else [])
    return Regressor(tuple(actuated), names, len(inertial), np.asarray(motion.t, float), W, N)
