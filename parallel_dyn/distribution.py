"""Actuator torque distribution: one QP per sample, built then solved by ProxSuite.

For each sample the feasible torques are ``N tau = r`` (see :mod:`inverse`); the
objective picks one of them::

    minimise 1/2 tau^T H tau + g^T tau   s.t.  N tau = r,  lower <= tau <= upper

==================  ===============================================================
objective           H, g
==================  ===============================================================
``non-redundant``   a square actuation set: the unique solution (H = I)
``min-norm``        H = I: smallest sum of tau_i^2
``min-force``       sum of squared reaction-force norms ||F_j||^2 at the chosen
                    passive joints, with F = F0 + D tau: H = D^T D, g = D^T F0
``min-power``       sum of (tau_i * alphadot_i)^2: H = diag(w), with the
                    regularised weights w_i = alphadot_i^2 + eps * max_j alphadot_j^2
                    + floor (the problem is degenerate where a rate vanishes; the
                    regularisation is reported with the solution)
==================  ===============================================================

:func:`build_problem` returns a :class:`DistributionProblem` that can be
inspected, benchmarked or replayed; :func:`solve` solves it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import proxsuite

from .errors import DistributionError, InfeasibleLimitsError
from .inverse import ClosedLoopDynamics, check_solvable

OBJECTIVES = ("non-redundant", "min-force", "min-power", "min-norm")
#: Relative and absolute regularisation of the minimum-power weights [-, (rad/s)^2].
POWER_EPS = 1e-6
POWER_FLOOR = 1e-12


@dataclass
class DistributionProblem:
    """The stacked QPs of a trajectory.

    Attributes:
        objective: objective name; actuated: joint names (n_act); t: [s], shape (n,);
        H: shape (n, n_act, n_act); g: shape (n, n_act); A: shape (n, dof, n_act);
        b: shape (n, dof); lower, upper: torque bounds [N*m], shape (n_act,), or None;
        regularisation: what was added to make the objective well posed.
    """

    objective: str
    actuated: tuple[str, ...]
    t: np.ndarray
    H: np.ndarray
    g: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    regularisation: dict = field(default_factory=dict)


@dataclass
class DistributionSolution:
    """Solved torques.

    Attributes:
        tau: actuator torques [N*m], shape (n, n_act); y: equality multipliers,
        shape (n, dof); z: bound multipliers, shape (n, n_act) (zeros without limits);
        iterations: solver iterations per sample, shape (n,).
    """

    tau: np.ndarray
    y: np.ndarray
    z: np.ndarray
    iterations: np.ndarray


def passive_force_map(dyn: ClosedLoopDynamics, joints) -> tuple[np.ndarray, np.ndarray]:
    """(F0, D): stacked reaction forces F = F0 + D tau at the joints, shapes (n, 3k), (n, 3k, n_act)."""
    idx = [dyn.joint_index(j) for j in joints]
    F0 = dyn.w0[:, idx, :3].reshape(len(dyn.t), -1)
    D = dyn.W[:, idx, :3, :].reshape(len(dyn.t), -1, len(dyn.actuated))
    return F0, D


def build_problem(dyn: ClosedLoopDynamics, objective: str, *, passive_joints=(),
                  limits: dict[str, tuple[float, float]] | None = None) -> DistributionProblem:
    """Build the distribution QPs of every sample.

    Args:
        dyn: inverse-dynamics terms for one actuation set.
        objective: one of :data:`OBJECTIVES`.
        passive_joints: joints whose reaction forces ``min-force`` minimises.
        limits: {joint: (lower, upper)} [N*m] for some of the actuated joints.
    Raises:
        DistributionError: unknown objective, a non-square set for ``non-redundant``,
        or ``min-force`` without passive joints.
        SingularityError: a sample at a type II singularity of the set.
    """
    if objective not in OBJECTIVES:
        raise DistributionError(f"unknown distribution objective '{objective}'; valid: "
                                f"{', '.join(OBJECTIVES)}")
    n, dof, na = dyn.N.shape
    if objective == "non-redundant" and na != dof:
        raise DistributionError(f"'non-redundant' needs as many actuators as DOF ({dof}); the "
                                f"set {list(dyn.actuated)} has {na}")
    check_solvable(dyn)
    reg: dict = {}
    if objective in ("non-redundant", "min-norm"):
        H = np.broadcast_to(np.eye(na), (n, na, na)).copy()
        g = np.zeros((n, na))
    elif objective == "min-force":
        if not passive_joints:
            raise DistributionError("'min-force' needs at least one passive joint")
        F0, D = passive_force_map(dyn, passive_joints)
        H = np.einsum("kia,kib->kab", D, D)
        g = np.einsum("kia,ki->ka", D, F0)
        reg = {"passive_joints": list(passive_joints)}
    else:
        rate2 = dyn.actuated_rates**2
        w = rate2 + POWER_EPS * rate2.max(axis=1, keepdims=True) + POWER_FLOOR
        H = np.einsum("ka,ab->kab", w, np.eye(na))
        g = np.zeros((n, na))
        reg = {"weights": "alphadot_i^2 + eps*max_j alphadot_j^2 + floor",
               "eps": POWER_EPS, "floor_rad2_per_s2": POWER_FLOOR,
               "samples_at_rest": int(np.sum(rate2.max(axis=1) == 0.0))}
    lower = upper = None
    if limits:
        lower = np.full(na, -np.inf)
        upper = np.full(na, np.inf)
        for j, (lo, hi) in limits.items():
            if j in dyn.actuated:
                k = dyn.actuated.index(j)
                lower[k], upper[k] = lo, hi
        if not np.any(np.isfinite(lower) | np.isfinite(upper)):
            lower = upper = None
    return DistributionProblem(objective, dyn.actuated, dyn.t, H, g, dyn.N.copy(), dyn.r.copy(),
                               lower, upper, reg)


def _new_qp(na: int, dof: int, boxed: bool):
    qp = proxsuite.proxqp.dense.QP(na, dof, 0, boxed)
    qp.settings.eps_abs = 1e-12
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 1000
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    qp.settings.verbose = False
    return qp


def _scale(p: DistributionProblem, k: int) -> float:
    """Scale of sample k's objective, so ProxSuite works on O(1) numbers."""
    return max(float(np.abs(p.H[k]).max()), 1e-300)


def solve(problem: DistributionProblem) -> DistributionSolution:
    """Solve every sample's QP with ProxSuite (dense, warm-started sample to sample).

    Raises:
        InfeasibleLimitsError: the limits exclude every solution at some sample (the
        sample, the joint and the excess of the closest solution are given).
        DistributionError: the solver failed for another reason.
    """
    p = problem
    n, dof, na = p.A.shape
    boxed = p.lower is not None
    qp = _new_qp(na, dof, boxed)
    tau = np.zeros((n, na))
    y = np.zeros((n, dof))
    z = np.zeros((n, na))
    its = np.zeros(n, dtype=int)
    solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    lo = np.where(np.isfinite(p.lower), p.lower, -1e20) if boxed else None
    hi = np.where(np.isfinite(p.upper), p.upper, 1e20) if boxed else None
    for k in range(n):
        s = _scale(p, k)
        if k == 0:
            if boxed:
                qp.init(p.H[k] / s, p.g[k] / s, p.A[k], p.b[k], None, None, None, lo, hi)
            else:
                qp.init(p.H[k] / s, p.g[k] / s, p.A[k], p.b[k])
        else:
            qp.update(H=p.H[k] / s, g=p.g[k] / s, A=p.A[k], b=p.b[k], update_preconditioner=True)
        qp.solve()
        info = qp.results.info
        if info.status != solved:
            if boxed:
                _raise_infeasible(p, k)
            raise DistributionError(f"sample {k} (t = {p.t[k]:.6g} s): ProxSuite did not solve "
                                    f"the '{p.objective}' QP (status {info.status})")
        tau[k] = qp.results.x
        y[k] = qp.results.y * s
        if boxed:
            z[k] = qp.results.z[-na:] * s
        its[k] = info.iter
    if boxed:
        viol = np.maximum(tau - p.upper, 0) + np.maximum(p.lower - tau, 0)
        ks = np.nonzero(viol.max(axis=1) > 1e-8 * max(1.0, np.abs(tau).max()))[0]
        if ks.size:
            _raise_infeasible(p, int(ks[0]))
    return DistributionSolution(tau, y, z, its)


def _raise_infeasible(p: DistributionProblem, k: int) -> None:
    """Find the joint whose limit the closest feasible-dynamics torque violates most."""
    na = p.A.shape[2]
    # closest torques to the box that satisfy the dynamics: min ||tau - clip(tau)||^2 is
    # not a QP; use min sum of squared bound violations via slack variables s >= 0:
    # variables (tau, s_hi, s_lo): tau - s_hi <= upper, tau + s_lo >= lower
    lo = np.where(np.isfinite(p.lower), p.lower, -1e20)
    hi = np.where(np.isfinite(p.upper), p.upper, 1e20)
    nvar = 3 * na
    H = np.zeros((nvar, nvar))
    H[na:, na:] = np.eye(2 * na)
    H[:na, :na] = 1e-12 * np.eye(na)
    A = np.hstack([p.A[k], np.zeros((p.A.shape[1], 2 * na))])
    C = np.vstack([np.hstack([np.eye(na), -np.eye(na), np.zeros((na, na))]),
                   np.hstack([np.eye(na), np.zeros((na, na)), np.eye(na)])])
    l = np.concatenate([np.full(na, -1e20), lo])
    u = np.concatenate([hi, np.full(na, 1e20)])
    lb = np.concatenate([np.full(na, -1e20), np.zeros(2 * na)])
    ub = np.full(nvar, 1e20)
    qp = proxsuite.proxqp.dense.QP(nvar, A.shape[0], C.shape[0], True)
    qp.settings.eps_abs = 1e-10
    qp.init(H, np.zeros(nvar), A, p.b[k], C, l, u, lb, ub)
    qp.solve()
    x = qp.results.x
    excess = x[na:2 * na] + x[2 * na:]
    j = int(np.argmax(excess))
    limit = p.upper[j] if x[na + j] >= x[2 * na + j] else p.lower[j]
    raise InfeasibleLimitsError(k, float(p.t[k]), p.actuated[j], float(excess[j]), float(limit))


def distribute(dyn: ClosedLoopDynamics, objective: str, *, passive_joints=(),
               limits=None) -> tuple[DistributionProblem, DistributionSolution]:
    """Build and solve in one call: returns (problem, solution)."""
    prob = build_problem(dyn, objective, passive_joints=passive_joints, limits=limits)
    return prob, solve(prob)
