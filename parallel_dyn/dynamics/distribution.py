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

The equality is eliminated exactly, vectorised over samples, before ProxSuite sees
the problem: with the SVD of N, every feasible torque is ``tau = tau_p + Z xi``
(``tau_p`` the minimum-norm solution, ``Z`` an orthonormal basis of N's null space,
n_act - dof columns), so ProxSuite solves, per sample, the small QP in ``xi``::

    minimise 1/2 xi^T (Z^T H Z) xi + (Z^T (H tau_p + g))^T xi
    s.t.     lower - tau_p <= Z xi <= upper - tau_p

and ``N tau = r`` holds to rounding whatever the QP tolerance. A set without
redundancy has an empty null space: its torques are ``tau_p``, checked against
the limits.

A sample whose reduced objective is strictly convex and whose unconstrained
minimiser ``xi = -Hr^-1 gr`` keeps within the limits (every sample, without
limits) needs no solver: that minimiser is its QP's solution (no bound active), in
closed form (Cholesky, :func:`parallel_dyn.kernels.distribution_free`, which also
gives the equality multipliers). The samples' small linear algebra (the SVD of N,
tau_p, Z, the reduced QP, the min-force Gram products) runs in the kernels
(:mod:`parallel_dyn.kernels`), each sample alone, so a trajectory solved in
chunks gives the same bits as in one piece.

Only the other samples (an active limit) go to ProxSuite. Their QPs are
independent, so by default ProxSuite solves them as one
block-diagonal sparse QP (``method="stacked"``, one solver call for the whole
trajectory, the same solutions); ``method="per-sample"`` solves them one by one
with a warm-started dense QP, and is what locates the sample of an infeasible
limit.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import proxsuite

from .. import kernels
from ..errors import DistributionError, InfeasibleLimitsError
from .inverse import ClosedLoopDynamics, check_solvable
from .objectives import POWER_EPS, POWER_FLOOR, get_objective, objective_names, passive_force_map
from ..tolerances import QP_EPS_ABS, QP_RESIDUAL_TOL

__all__ = ["OBJECTIVES", "POWER_EPS", "POWER_FLOOR", "SOLVED", "SOLVED_INACCURATE",
           "DistributionProblem", "DistributionSolution", "kkt_residuals", "passive_force_map",
           "build_problem", "solve", "distribute"]


def __getattr__(name: str):
    """``OBJECTIVES``: the registered objectives' names, read when asked (an objective is
    added in :mod:`.objectives`, and one registered later is listed too)."""
    if name == "OBJECTIVES":
        return objective_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@dataclass
class DistributionProblem:
    """The stacked QPs of a trajectory.

    Attributes:
        objective: objective name; actuated: joint names (n_act); t: [s], shape (n,);
        H: shape (n, n_act, n_act); g: shape (n, n_act); A: shape (n, dof, n_act);
        b: shape (n, dof); lower, upper: torque bounds [N*m], shape (n_act,), or None;
        regularisation: what was added to make the objective well posed;
        tau_p: minimum-norm solutions of A tau = b, shape (n, n_act);
        Z: orthonormal null-space bases of A, shape (n, n_act, n_act - dof);
        Hr, gr: the reduced QP in xi, shapes (n, r, r), (n, r);
        P: pinv(A^T), shape (n, dof, n_act) (the equality multipliers y = -P grad);
        first: the index of sample 0 in the whole trajectory (a chunk's problem: its
        errors name the trajectory's sample).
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
    tau_p: np.ndarray | None = None
    Z: np.ndarray | None = None
    Hr: np.ndarray | None = None
    gr: np.ndarray | None = None
    P: np.ndarray | None = None
    first: int = 0

    def reduce(self) -> None:
        """Eliminate the equality: fill tau_p, Z, Hr, gr and P (one SVD of A per sample,
        one LU when A is square, :func:`parallel_dyn.kernels.distribution_reduce`)."""
        self.tau_p, self.Z, self.Hr, self.gr, self.P = kernels.distribution_reduce(
            self.A, self.b, self.H, self.g)


#: The statuses of a solution, in the QP solvers' words (OSQP's; ProxSuite's
#: PROXQP_SOLVED): every sample's KKT residuals within :data:`QP_RESIDUAL_TOL`, or not.
#: A sample ProxSuite cannot solve, or limits that exclude every solution, raise instead.
SOLVED, SOLVED_INACCURATE = "solved", "solved inaccurate"


@dataclass
class DistributionSolution:
    """Solved torques, with the KKT residuals of every sample's QP (as a QP solver
    reports them: ProxSuite's ``info.pri_res`` / ``info.dua_res``, OSQP's ``pri_res`` /
    ``dua_res``, infinity norms of the unscaled problem).

    Attributes:
        tau: actuator torques [N*m], shape (n, n_act); y: equality multipliers,
        shape (n, dof); z: bound multipliers, shape (n, n_act) (zeros without limits);
        iterations: solver iterations per sample, shape (n,) (0 for a sample solved in
        closed form: no active limit);
        primal_residual: max(|N tau - r|_inf, bound violation) per sample, shape (n,);
        dual_residual: |H tau + g + N^T y + z|_inf per sample, shape (n,) (the
        objective's gradient units);
        inaccurate: the samples whose residuals exceed :data:`QP_RESIDUAL_TOL` relative
        (:func:`kkt_residuals`), shape (k,);
        status: :data:`SOLVED` (no such sample) or :data:`SOLVED_INACCURATE`.
    """

    tau: np.ndarray
    y: np.ndarray
    z: np.ndarray
    iterations: np.ndarray
    primal_residual: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dual_residual: np.ndarray = field(default_factory=lambda: np.zeros(0))
    inaccurate: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    status: str = SOLVED


def kkt_residuals(p: "DistributionProblem", tau: np.ndarray, y: np.ndarray,
                  z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(primal, dual, inaccurate) of every sample's QP at (tau, y, z): the residuals of
    :class:`DistributionSolution`, shapes (n,), and the samples above
    :data:`QP_RESIDUAL_TOL` relative to max(1, |tau|) (primal) and max(1, |H tau|, |g|)
    (dual), shape (k,)."""
    primal = np.abs(np.einsum("kda,ka->kd", p.A, tau) - p.b).max(axis=1, initial=0.0)
    if p.lower is not None:
        viol = np.maximum(tau - p.upper, 0) + np.maximum(p.lower - tau, 0)
        primal = np.maximum(primal, viol.max(axis=1, initial=0.0))
    htau = np.einsum("kab,kb->ka", p.H, tau)
    dual = np.abs(htau + p.g + np.einsum("kda,kd->ka", p.A, y) + z).max(axis=1, initial=0.0)
    primal_scale = np.maximum(1.0, np.abs(tau).max(axis=1, initial=0.0))
    dual_scale = np.maximum(1.0, np.maximum(np.abs(htau).max(axis=1, initial=0.0),
                                            np.abs(p.g).max(axis=1, initial=0.0)))
    bad = (primal > QP_RESIDUAL_TOL * primal_scale) | (dual > QP_RESIDUAL_TOL * dual_scale)
    return primal, dual, np.nonzero(bad)[0]


def build_problem(dyn: ClosedLoopDynamics, objective: str, *, passive_joints=(),
                  limits: dict[str, tuple[float, float]] | None = None,
                  first: int = 0) -> DistributionProblem:
    """Build the distribution QPs of every sample.

    Args:
        dyn: inverse-dynamics terms for one actuation set.
        objective: one of :data:`OBJECTIVES`.
        passive_joints: joints whose reaction forces ``min-force`` minimises.
        limits: {joint: (lower, upper)} [N*m] for some of the actuated joints.
        first: the index of dyn's sample 0 in the whole trajectory (for a chunk of it:
            the errors, here and in :func:`solve`, name the trajectory's sample).
    Raises:
        DistributionError: unknown objective, a non-square set for ``non-redundant``,
        or ``min-force`` without passive joints.
        SingularityError: a sample at a type II singularity of the set.
    """
    spec = get_objective(objective)
    n, dof, na = dyn.N.shape
    if spec.square_only and na != dof:
        raise DistributionError(f"'{objective}' needs as many actuators as DOF ({dof}); the "
                                f"set {list(dyn.actuated)} has {na}")
    check_solvable(dyn, first=first)
    if spec.needs_passive_joints and not passive_joints:
        raise DistributionError(f"'{objective}' needs at least one passive joint")
    H, g, reg = spec.cost(dyn, tuple(passive_joints))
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
    prob = DistributionProblem(objective, dyn.actuated, dyn.t, H, g, dyn.N.copy(), dyn.r.copy(),
                               lower, upper, reg, first=first)
    prob.reduce()
    return prob


def _new_qp(nx: int, n_in: int):
    qp = proxsuite.proxqp.dense.QP(nx, 0, n_in)
    qp.settings.eps_abs = QP_EPS_ABS
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 1000
    # a thin feasible set (torques at the limits, as a time-optimal law leaves them: a
    # slab 2e-6 wide in xi) is no infeasibility: ProxSuite's default 1e-4 called it one
    qp.settings.eps_primal_inf = 1e-12
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    qp.settings.verbose = False
    return qp


def _block_diagonal(blocks: np.ndarray):
    """Sparse block-diagonal matrix (CSC) of blocks, shape (n, a, b) -> (n*a, n*b)."""
    import scipy.sparse as sp  # deferred: SciPy's sparse module, for the stacked solve only
    n, a, b = blocks.shape
    rows = np.broadcast_to(np.arange(n)[:, None, None] * a + np.arange(a)[None, :, None], blocks.shape)
    cols = np.broadcast_to(np.arange(n)[:, None, None] * b + np.arange(b)[None, None, :], blocks.shape)
    return sp.csc_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(n * a, n * b))


def _solve_stacked(p: DistributionProblem, Hs, gs, lo, hi):
    """All samples' reduced QPs as one block-diagonal sparse ProxSuite QP.

    Returns (xi (n, r), z (n, n_act) scaled, iterations) or None when ProxSuite
    does not report success (the caller then solves sample by sample).
    """
    n, na, r = p.Z.shape
    boxed = lo is not None
    qp = proxsuite.proxqp.sparse.QP(n * r, 0, n * na if boxed else 0)
    qp.settings.eps_abs = QP_EPS_ABS
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 1000
    qp.settings.verbose = False
    H = _block_diagonal(Hs)
    if boxed:
        qp.init(H, gs.ravel(), None, None, _block_diagonal(p.Z), lo.ravel(), hi.ravel())
    else:
        qp.init(H, gs.ravel(), None, None, None, None, None)
    qp.solve()
    if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None
    z = qp.results.z.reshape(n, na) if boxed else np.zeros((n, na))
    return qp.results.x.reshape(n, r), z, np.full(n, qp.results.info.iter)


def solve(problem: DistributionProblem, *, method: str = "stacked") -> DistributionSolution:
    """Solve every sample's QP.

    A sample whose reduced QP is strictly convex and whose unconstrained minimiser
    ``xi = -Hr^-1 gr`` keeps within the limits (every sample, without limits) is
    solved in closed form (the Cholesky factor of Hr): that
    minimiser is the QP's solution, with no bound active
    (:func:`parallel_dyn.kernels.distribution_free`). ProxSuite solves the others.

    Args:
        method: how ProxSuite solves the other samples: "stacked" (one
            block-diagonal sparse QP for all of them) or "per-sample" (a
            warm-started dense QP per sample).

    Raises:
        InfeasibleLimitsError: the limits exclude every solution at some sample (the
        sample, the joint and the excess of the closest solution are given).
        DistributionError: the solver failed for another reason.
    """
    p = problem
    if p.tau_p is None:
        p.reduce()
    n, dof, na = p.A.shape
    r = na - dof
    boxed = p.lower is not None
    z = np.zeros((n, na))
    its = np.zeros(n, dtype=int)
    if method not in ("stacked", "per-sample"):
        raise DistributionError(f"unknown solve method '{method}'; valid: stacked, per-sample")
    if p.P is None:
        p.P = np.linalg.pinv(np.swapaxes(p.A, 1, 2))
    # every sample in closed form first: tau, y, and whether its reduced QP is convex
    tau, y, ok = kernels.distribution_free(p.tau_p, p.Z, p.Hr, p.gr, p.H, p.g, p.P)
    if r > 0:
        free = ok.astype(bool)
        if boxed:  # limits that the unconstrained solution keeps within change nothing
            free &= np.all((tau >= p.lower) & (tau <= p.upper), axis=1)
        rest = np.nonzero(~free)[0]
        if rest.size:  # active limits (or a degenerate objective): ProxSuite
            sub = p if rest.size == n else _subproblem(p, rest)
            lo = hi = None
            if boxed:
                lo = np.where(np.isfinite(p.lower), p.lower, -1e20) - sub.tau_p
                hi = np.where(np.isfinite(p.upper), p.upper, 1e20) - sub.tau_p
            scale = np.maximum(np.abs(sub.Hr).max(axis=(1, 2)), 1e-300)
            Hs = sub.Hr / scale[:, None, None]
            gs = sub.gr / scale[:, None]
            stacked = _solve_stacked(sub, Hs, gs, lo, hi) if method == "stacked" else None
            z_s, its_s = np.zeros((rest.size, na)), np.zeros(rest.size, dtype=int)
            if stacked is not None:
                xi_s, z_s, its_s = stacked
                z_s = z_s * scale[:, None]
            else:
                xi_s = _solve_per_sample(sub, Hs, gs, lo, hi, scale, z_s, its_s,
                                         origin=(p, rest))
            tau_s = sub.tau_p + np.einsum("kar,kr->ka", sub.Z, xi_s)
            grad = np.einsum("kab,kb->ka", sub.H, tau_s) + sub.g + z_s
            # equality multipliers from stationarity: N^T y = -(H tau + g + z)
            tau[rest], y[rest] = tau_s, -np.einsum("kda,ka->kd", sub.P, grad)
            z[rest], its[rest] = z_s, its_s
    if boxed:
        viol = np.maximum(tau - p.upper, 0) + np.maximum(p.lower - tau, 0)
        scale = np.maximum(1.0, np.abs(tau).max(axis=1))
        ks = np.nonzero(viol.max(axis=1) > QP_RESIDUAL_TOL * scale)[0]
        if ks.size:
            _raise_infeasible(p, int(ks[0]))
    primal, dual, inaccurate = kkt_residuals(p, tau, y, z)
    return DistributionSolution(tau, y, z, its, primal, dual, inaccurate,
                                SOLVED_INACCURATE if inaccurate.size else SOLVED)


def _subproblem(p: DistributionProblem, ks: np.ndarray) -> DistributionProblem:
    """The samples ks of a reduced problem (for the solvers; its index k is ks[k])."""
    return DistributionProblem(p.objective, p.actuated, p.t[ks], p.H[ks], p.g[ks], p.A[ks],
                               p.b[ks], p.lower, p.upper, p.regularisation, p.tau_p[ks],
                               p.Z[ks], p.Hr[ks], p.gr[ks], None if p.P is None else p.P[ks])


def _solve_per_sample(p: DistributionProblem, Hs, gs, lo, hi, scale, z, its, *,
                      origin=None) -> np.ndarray:
    """Warm-started dense QPs, sample by sample; fills z and its; returns xi (n, r).

    ``origin``: (the whole problem, the index there of each of p's samples), for the
    errors to name the trajectory's sample."""
    n, na, r = p.Z.shape
    boxed = lo is not None
    qp = _new_qp(r, na if boxed else 0)
    solved = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    xi = np.zeros((n, r))
    for k in range(n):
        if k == 0:
            if boxed:
                qp.init(Hs[k], gs[k], None, None, p.Z[k], lo[k], hi[k])
            else:
                qp.init(Hs[k], gs[k], None, None)
        elif boxed:
            qp.update(H=Hs[k], g=gs[k], C=p.Z[k], l=lo[k], u=hi[k])
        else:
            qp.update(H=Hs[k], g=gs[k])
        qp.solve()
        res = qp.results
        if res.info.status != solved:
            whole, kk = (p, k) if origin is None else (origin[0], int(origin[1][k]))
            if boxed:
                _raise_infeasible(whole, kk)
            raise DistributionError(f"sample {whole.first + kk} (t = {p.t[k]:.6g} s): ProxSuite "
                                    f"did not solve the '{p.objective}' QP (status "
                                    f"{res.info.status})")
        xi[k] = res.x
        if boxed:
            z[k] = res.z * scale[k]
        its[k] = res.info.iter
    return xi


#: Iterations of the diagnostic QP of :func:`_raise_infeasible` (it is scaled to torques
#: of order one, where ProxSuite needs tens; the bound keeps absurd inputs finite in time).
_DIAGNOSTIC_MAX_ITER = 2000


def _raise_infeasible(p: DistributionProblem, k: int) -> None:
    """Find the joint whose limit the closest feasible-dynamics torque violates most."""
    na = p.A.shape[2]
    # closest torques to the box that satisfy the dynamics: min ||tau - clip(tau)||^2 is
    # not a QP; use min sum of squared bound violations via slack variables s >= 0:
    # variables (tau, s_hi, s_lo): tau - s_hi <= upper, tau + s_lo >= lower.
    # Solved in units of `scale` (the largest of |b| and the finite limits), so that an
    # absurd input (accelerations of 1e15) is a problem of order one, not one ProxSuite
    # iterates on without end.
    finite = np.concatenate([p.lower[np.isfinite(p.lower)], p.upper[np.isfinite(p.upper)]])
    scale = max(1.0, float(np.abs(p.b[k]).max(initial=0.0)), float(np.abs(finite).max(initial=0.0)))
    lo = np.where(np.isfinite(p.lower), p.lower / scale, -1e20)
    hi = np.where(np.isfinite(p.upper), p.upper / scale, 1e20)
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
    qp.settings.max_iter = _DIAGNOSTIC_MAX_ITER
    qp.init(H, np.zeros(nvar), A, p.b[k] / scale, C, l, u, lb, ub)  # (no reduction: a one-off)
    qp.solve()
    x = qp.results.x * scale
    if not np.all(np.isfinite(x)):  # not solved within its iterations: the least-norm torques
        x = np.zeros(nvar)
        x[:na] = np.linalg.lstsq(p.A[k], p.b[k], rcond=None)[0]
        x[na:2 * na] = np.maximum(x[:na] - p.upper, 0.0)
        x[2 * na:] = np.maximum(p.lower - x[:na], 0.0)
    excess = x[na:2 * na] + x[2 * na:]
    j = int(np.argmax(excess))
    limit = p.upper[j] if x[na + j] >= x[2 * na + j] else p.lower[j]
    raise InfeasibleLimitsError(p.first + k, float(p.t[k]), p.actuated[j], float(excess[j]),
                                float(limit))


def distribute(dyn: ClosedLoopDynamics, objective: str, *, passive_joints=(),
               limits=None) -> tuple[DistributionProblem, DistributionSolution]:
    """Build and solve in one call: returns (problem, solution)."""
    prob = build_problem(dyn, objective, passive_joints=passive_joints, limits=limits)
    return prob, solve(prob)
