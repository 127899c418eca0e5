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

from .errors import SingularityError
from .kinematics import KinematicTrajectory, task_velocity_matrix, update_kinematics
from .robot import ParallelRobot


@dataclass
class ClosedLoopDynamics:
    """The inverse-dynamics terms of a motion for one actuation set, per sample.

    Attributes:
        actuated: actuated joint names (n_act); t: [s], shape (n,);
        N: shape (n, dof, n_act); r: shape (n, dof) [N*m]: the reduced equation N tau = r;
        b: RNEA terms, shape (n, nv); lam0, Lam: loop forces lam = lam0 + Lam tau,
        shapes (n, m), (n, m, n_act); w0, W: joint wrenches w = w0 + W tau,
        shapes (n, nj, 6), (n, nj, 6, n_act) [N, N*m]; actuated_rates: (n, n_act)
        [rad/s]; sigma_N: smallest singular value of N per sample (type II measure).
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
    for j in range(n):
        M[j, list(model.subtrees[j])] = True
    return M


def _loop_wrench_maps(robot: ParallelRobot, in_sub: np.ndarray) -> np.ndarray:
    """C, shape (nj, 6, m): loop wrenches on the subtree of each joint, about its origin."""
    model, data = robot.model, robot.data
    nj = model.njoints - 1
    C = np.zeros((nj, 6, robot.loops.rows))
    for c, sl in zip(robot.loops.closures, robot.loops.slices):
        Wc = c.wrench_map(data)
        pa = data.oMf[c.frame_a_id].translation
        pb = data.oMf[c.frame_b_id].translation
        for j in range(1, model.njoints):
            sa, sb = in_sub[j, c.joint_a], in_sub[j, c.joint_b]
            if sa == sb:
                continue  # none or both sides in the subtree: internal to it
            p = pa if sa else pb
            sign = 1.0 if sa else -1.0
            pj = data.oMi[j].translation
            F = Wc[:3]
            C[j - 1, :3, sl] += sign * F
            C[j - 1, 3:, sl] += sign * (Wc[3:] + np.cross(p - pj, F, axis=0))
    return C


def closed_loop_dynamics(robot: ParallelRobot, motion: KinematicTrajectory,
                         actuated: tuple[str, ...], *, progress=None) -> ClosedLoopDynamics:
    """Inverse-dynamics terms of a motion for an actuation set (see module docstring).

    Args:
        motion: joint motion from :func:`parallel_dyn.kinematics.track`.
        actuated: actuated joint names.
    """
    model, data = robot.model, robot.data
    n, nv, m = len(motion.t), model.nv, robot.loops.rows
    na, dof = len(actuated), robot.dof
    nj = model.njoints - 1
    S = robot.selection(actuated)
    iv = [robot.v_index(j) for j in actuated]
    in_sub = subtree_membership(model)
    out = dict(N=np.zeros((n, dof, na)), r=np.zeros((n, dof)), b=np.zeros((n, nv)),
               lam0=np.zeros((n, m)), Lam=np.zeros((n, m, na)), w0=np.zeros((n, nj, 6)),
               W=np.zeros((n, nj, 6, na)), sigma=np.zeros(n))
    rhs = np.vstack([np.zeros((m, dof)), np.eye(dof)])
    for k in range(n):
        q, v, a = motion.q[k], motion.v[k], motion.a[k]
        update_kinematics(robot, q)
        A = task_velocity_matrix(robot)
        K = A[:m]
        G = np.linalg.solve(A, rhs) if A.shape[0] == A.shape[1] else np.linalg.lstsq(A, rhs, rcond=None)[0]
        C = _loop_wrench_maps(robot, in_sub)
        b = pin.rnea(model, data, q, v, a).copy()
        for j in range(1, model.njoints):
            R = data.oMi[j].rotation
            f = data.f[j]
            out["w0"][k, j - 1, :3] = R @ f.linear
            out["w0"][k, j - 1, 3:] = R @ f.angular
        N = (S @ G).T
        P = np.linalg.pinv(K.T) if m else np.zeros((0, nv))
        lam0 = P @ b
        Lam = -P @ S.T
        out["N"][k], out["r"][k], out["b"][k] = N, G.T @ b, b
        out["lam0"][k], out["Lam"][k] = lam0, Lam
        out["w0"][k] -= np.einsum("jcm,m->jc", C, lam0)
        out["W"][k] = -np.einsum("jcm,ma->jca", C, Lam)
        out["sigma"][k] = np.linalg.svd(N, compute_uv=False)[-1]
        if progress is not None:
            progress(k)
    return ClosedLoopDynamics(tuple(actuated), motion.t, out["N"], out["r"], out["b"],
                              out["lam0"], out["Lam"], out["w0"], out["W"],
                              motion.v[:, iv], out["sigma"], tuple(model.names[1:]))


def check_solvable(dyn: ClosedLoopDynamics, *, rel_tol: float = 1e-9) -> None:
    """Raise SingularityError at the first sample where N tau = r has no solution.

    N loses rank at a type II singularity of the actuation set; a solution then
    exists only if r happens to lie in N's range, which a generic motion does not.
    """
    scale = np.linalg.norm(dyn.N, axis=(1, 2))
    bad = np.nonzero(dyn.sigma_N < rel_tol * np.maximum(scale, 1e-300))[0]
    if bad.size:
        k = int(bad[0])
        raise SingularityError(
            f"the actuation set {list(dyn.actuated)} is at a type II singularity "
            f"(smallest singular value of N = {dyn.sigma_N[k]:.3e}): no actuator torques "
            "produce this motion; use a redundant actuation set or avoid the singularity",
            sample=k, t=float(dyn.t[k]), kind="type II", measure=float(dyn.sigma_N[k]))
