"""Closed-loop inverse dynamics: RNEA on the open tree, projected on the loops.

For a motion (q, v, a) that satisfies the loops, the tree's Newton-Euler terms
``b = rnea(q, v, a)`` (shape (nv,)) must be produced by the actuators and the
loop forces::

    S^T tau + K^T lam = b                                      (1)

With ``G`` the closed mechanism's velocity basis (``v = G x_dot``, shape
(nv, dof)), ``G^T K^T = 0`` and (1) projects to the reduced equation of the
paper's eq (44)::

    N tau = r,   N = (S G)^T = J_alpha^T (dof, n_act),   r = G^T b (dof,)

Every ``tau`` with ``N tau = r`` gives the loop forces (affine in tau)::

    lam = pinv(K^T) (b - S^T tau) = lam0 + Lam tau

and the reaction wrench transmitted by every joint j from its parent body to its
child body, (force [N], moment [N*m] about the joint origin, world axes)::

    w_j = w0_j - C_j lam = w_j0 + W_j tau

where ``w0_j`` is RNEA's joint wrench without loop forces and ``C_j`` sums the
loop wrenches acting on the subtree below j. For the paper's 3-RRR, the force of
w at B_i is its F_Bi (force of the driving link on the driven link).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import kernels
from ..errors import SingularityError
from ..kinematics.solvers import KinematicTrajectory
from ..model.robot import ParallelRobot


@dataclass
class ClosedLoopDynamics:
    """The inverse-dynamics terms of a motion for one actuation set, per sample.

    Attributes:
        actuated: actuated joint names (n_act); t: [s], shape (n,);
        N: shape (n, dof, n_act); r: shape (n, dof) [N*m]: the reduced equation N tau = r;
        b: RNEA terms plus the joints' friction, shape (n, nv); lam0, Lam: loop
        forces lam = lam0 + Lam tau, shapes (n, m), (n, m, n_act); w0, W: wrenches w = w0 + W tau at the joints
        ``joint_names``, shapes (n, nj, 6), (n, nj, 6, n_act) [N, N*m];
        actuated_rates: (n, n_act) [rad/s]; sigma_N: smallest singular value of N
        per sample (type II measure).
    """

    actuated: tuple[str, ...]
    t: np.ndarray
    N: np.ndarray
    r: np.ndarray
    b: np.ndarray
    lam0: np.ndarray
    Lam: np.ndarray
    w0: np.ndarray
    W: np.ndarray
    actuated_rates: np.ndarray
    sigma_N: np.ndarray
    joint_names: tuple[str, ...]

    def loop_forces(self, tau: np.ndarray) -> np.ndarray:
        """Loop multipliers for torques tau (n, n_act): shape (n, m)."""
        return self.lam0 + np.einsum("kma,ka->km", self.Lam, tau)

    def joint_wrenches(self, tau: np.ndarray) -> np.ndarray:
        """Reaction wrench at every joint for torques tau (n, n_act): shape (n, nj, 6)."""
        return self.w0 + np.einsum("kjca,ka->kjc", self.W, tau)

    def joint_index(self, name: str) -> int:
        """Index of a joint in the wrench arrays."""
        return self.joint_names.index(name)


def subtree_membership(model: pin.Model) -> np.ndarray:
    """in_sub[j, i] is True when joint i is in the subtree of joint j; shape (njoints, njoints)."""
    n = model.njoints
    M = np.zeros((n, n), dtype=bool)
    subtrees = model.subtrees  # a copy of the whole list at each access: take it once
    for j in range(n):
        M[j, list(subtrees[j])] = True
    return M


_SIDES: dict = {}


def loop_sides(robot: ParallelRobot, joint_ids: list[int]) -> np.ndarray:
    """sign[i, row] = +1 when the loop of ``row`` acts on the subtree of joint i through
    its body a, -1 through its body b, 0 when neither or both bodies are below the joint
    (internal to it); shape (len(joint_ids), m). Cached per robot and joints (a loaded
    robot's model and loops do not change): a copy is returned."""
    key = (id(robot.model), id(robot.loops), tuple(int(j) for j in joint_ids))
    hit = _SIDES.get(key)
    if hit is not None and hit[0] is robot.model and hit[1] is robot.loops:
        return hit[2].copy()
    in_sub = subtree_membership(robot.model)
    sign = np.zeros((len(joint_ids), robot.loops.rows))
    for c, sl in zip(robot.loops.closures, robot.loops.slices):
        for i, j in enumerate(joint_ids):
            sa, sb = in_sub[j, c.joint_a], in_sub[j, c.joint_b]
            if sa != sb:
                sign[i, sl] = 1.0 if sa else -1.0
    if len(_SIDES) >= 64:
        _SIDES.pop(next(iter(_SIDES)))
    _SIDES[key] = (robot.model, robot.loops, sign)  # kept: their ids stay unique
    return sign.copy()


def _rnea_pass(robot: ParallelRobot, motion: KinematicTrajectory, joint_ids: list[int]):
    """RNEA of every sample; the wrenches and placements of the chosen joints.

    Returns:
        b (n, nv); f (n, J, 6) joint wrenches in the joint frames; R (n, J, 3, 3);
        p (n, J, 3) joint origins in the world.
    """
    return kernels.rnea(robot.model, motion.q, motion.v, motion.a, joint_ids, data=robot.data)


def closed_loop_dynamics(robot: ParallelRobot, motion: KinematicTrajectory,
                         actuated: tuple[str, ...], *, wrench_joints=None,
                         progress=None) -> ClosedLoopDynamics:
    """Inverse-dynamics terms of a motion for an actuation set (see module docstring).

    Args:
        motion: joint motion from :func:`parallel_dyn.kinematics.solvers.track`.
        actuated: actuated joint names.
        wrench_joints: joints whose reaction wrenches are computed (default: the
            robot's passive joints; ``"all"`` for every joint of the tree).
    """
    model = robot.model
    n, nv, m = len(motion.t), model.nv, robot.loops.rows
    na, dof = len(actuated), robot.dof
    if wrench_joints is None:
        wrench_joints = robot.passive_joints
    elif wrench_joints == "all":
        wrench_joints = robot.joint_names
    names = tuple(wrench_joints)
    jids = [robot.joint_id(j) for j in names]
    iv = [robot.v_index(j) for j in actuated]
    fb, A, lu = motion.frames, motion.A, getattr(motion, "lu", None)
    if fb is None or A is None:
        fb = robot.frame_sampler.sample_positions(model, robot.data, motion.q)
        A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
        lu = None
    b, f_loc, Rj, pj = _rnea_pass(robot, motion, jids)
    if robot.friction is not None:  # the joints' friction, on the tree's forces (module doc)
        b = b + robot.friction.generalized_forces(motion.v)
    if progress is not None:
        progress(n - 1)
    G, N, r, lam0, Lam, sigma = kernels.projection(A, b, m, iv, factors=lu)
    # the loops' wrench maps by rows, frame a's origin and the side of each joint's
    # subtree each row's loop acts on (see kernels.joint_wrench_maps)
    sign = loop_sides(robot, jids)
    Wl, pa = np.zeros((n, 6, m)), np.zeros((n, m, 3))
    for c, sl in zip(robot.loops.closures, robot.loops.slices):
        Wl[:, :, sl] = c.wrench_map_batch(fb)                   # (n, 6, rows)
        pa[:, sl] = fb.col("p", c.frame_a_id)[:, None, :]
    w0, Wt = kernels.joint_wrench_maps(f_loc, Rj, pj, Wl, pa, sign, lam0, Lam)
    return ClosedLoopDynamics(tuple(actuated), motion.t, N, r, b, lam0, Lam, w0, Wt,
                              motion.v[:, iv], sigma, names)


def check_solvable(dyn: ClosedLoopDynamics, *, rel_tol: float = 1e-9, first: int = 0) -> None:
    """Raise SingularityError at the first sample where N tau = r has no solution.

    N loses rank at a type II singularity of the actuation set; a solution then
    exists only if r happens to lie in N's range, which a generic motion does not.
    ``first``: the index of dyn's sample 0 in the whole trajectory (the error names it).
    """
    scale = np.linalg.norm(dyn.N, axis=(1, 2))
    bad = np.nonzero(dyn.sigma_N < rel_tol * np.maximum(scale, 1e-300))[0]
    if bad.size:
        k = int(bad[0])
        raise SingularityError(
            f"the actuation set {list(dyn.actuated)} is at a type II singularity "
            f"(smallest singular value of N = {dyn.sigma_N[k]:.3e}): no actuator torques "
            "of this set produce this motion; " + (
                "avoid the singularity (change the path)" if dyn.N.shape[2] > dyn.N.shape[1]
                else "avoid the singularity, or use a set with more actuators if it has none here"),
            sample=first + k, t=float(dyn.t[k]), kind="type II", measure=float(dyn.sigma_N[k]))
