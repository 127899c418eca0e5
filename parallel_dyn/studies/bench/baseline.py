"""The naive way, which the pipeline is measured against: one sample at a time.

For every sample: the kinematics by the generic solver from the previous sample
(unless a joint motion is given), RNEA, the loop Jacobian, the passive joints'
reaction-force maps, and a ProxSuite QP built from scratch over ``x = [tau; lam]``
with the equality ``[S^T, K^T] x = b`` (no elimination, no batching). The
objective is the distribution's, written on x; the torques must agree with the
pipeline's (a bench row records the relative difference).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import proxsuite

from ...dynamics.distribution import POWER_EPS, POWER_FLOOR
from ...errors import DistributionError
from ...dynamics.inverse import subtree_membership
from ...kinematics import solvers as kin
from ...kinematics.reach import home_configuration


#: The objectives the baseline writes itself (on x = [tau; lam]), independently of
#: dynamics.objectives: a second derivation, not a registry.
_IDENTITY_OBJECTIVES = ("non-redundant", "min-norm")
BASELINE_OBJECTIVES = ("min-force", "min-power", *_IDENTITY_OBJECTIVES)


def naive_inverse_dynamics(robot, trajectory, objective: str, actuation: str, *, limits=None,
                           working_mode: str | None = None):
    """Torques and passive-joint forces computed sample by sample (see the module docstring).

    Args:
        trajectory: a TaskTrajectory (its kinematics solved here, sample by sample) or
            a KinematicTrajectory (its q, v, a used as they are).
        objective: a distribution objective; actuation: the set's name;
        limits: {joint: (lower, upper)} [N*m], None for the robot's own.
    Returns:
        (tau (n, n_act) [N*m], passive forces (n, 3 * n_passive) [N]).
    """
    model, data = robot.model, robot.data
    act = robot.actuation(actuation)
    S = robot.selection(act)
    na, m, nv = len(act), robot.loops.rows, model.nv
    in_sub = subtree_membership(model)
    passive = [robot.joint_id(j) for j in robot.passive_joints]
    iv = [robot.v_index(j) for j in act]
    lim = robot.limits if limits is None else limits
    lo = np.array([lim.get(j, (-np.inf, np.inf))[0] for j in act])
    hi = np.array([lim.get(j, (-np.inf, np.inf))[1] for j in act])
    boxed = bool(np.any(np.isfinite(lo) | np.isfinite(hi)))
    given = isinstance(trajectory, kin.KinematicTrajectory)
    q = None if given else home_configuration(robot, working_mode)
    taus, forces = [], []
    for k in range(len(trajectory.t)):
        if given:
            q, v, a = trajectory.q[k], trajectory.v[k], trajectory.a[k]
        else:
            q = kin.solve_task(robot, trajectory.x[k], q)
            v = kin.velocity_from_task(robot, q, trajectory.x_dot[k])
            a = kin.acceleration_from_task(robot, q, v, trajectory.x_ddot[k])
        kin.update_kinematics(robot, q)
        K = robot.loops.jacobian(model, data)
        b = pin.rnea(model, data, q, v, a).copy()
        pin.forwardKinematics(model, data, q)
        F0, C = [], []
        for j in passive:
            F0.append(data.oMi[j].rotation @ data.f[j].linear)
            Cj = np.zeros((3, m))
            for c, sl in zip(robot.loops.closures, robot.loops.slices):
                sa, sb = in_sub[j, c.joint_a], in_sub[j, c.joint_b]
                if sa != sb:
                    Cj[:, sl] = (1.0 if sa else -1.0) * c.wrench_map(data)[:3]
            C.append(Cj)
        F0 = np.concatenate(F0) if F0 else np.zeros(0)
        C = np.vstack(C) if C else np.zeros((0, m))
        H = np.zeros((na + m, na + m))
        g = np.zeros(na + m)
        # the equality fixes tau from lam (S has full row rank) and lam from tau (K^T full
        # column rank): an objective on either is positive definite on the feasible set,
        # and ProxSuite's proximal steps handle the semi-definite H (no regularisation,
        # which would bias the solution where the weights are small)
        if objective == "min-force":
            H[na:, na:] = C.T @ C
            g[na:] = -C.T @ F0
        elif objective == "min-power":
            r2 = v[iv] ** 2
            H[:na, :na] = np.diag(r2 + POWER_EPS * r2.max() + POWER_FLOOR)
        elif objective in _IDENTITY_OBJECTIVES:  # non-redundant (unique) and min-norm
            H[:na, :na] = np.eye(na)
        else:  # an objective registered later: this naive second derivation has no form of it
            raise DistributionError(f"the naive baseline computes {', '.join(BASELINE_OBJECTIVES)}; "
                                    f"it has no form of the objective '{objective}'")
        scale = max(float(np.abs(H).max()), 1e-300)  # ProxSuite's tolerances are absolute:
        H, g = H / scale, g / scale                    # an objective near 1e-8 needs scaling
        qp = proxsuite.proxqp.dense.QP(na + m, nv, na if boxed else 0)
        qp.settings.eps_abs = 1e-12
        if boxed:
            Cb = np.hstack([np.eye(na), np.zeros((na, m))])
            qp.init(H, g, np.hstack([S.T, K.T]), b, Cb, np.where(np.isfinite(lo), lo, -1e20),
                    np.where(np.isfinite(hi), hi, 1e20))
        else:
            qp.init(H, g, np.hstack([S.T, K.T]), b)
        qp.solve()
        x = qp.results.x
        taus.append(x[:na].copy())
        forces.append(F0 - C @ x[na:])
    return np.array(taus), np.array(forces)
