"""The control-rate API's Python path: the batch pipeline's functions on one sample.

:class:`PythonPath` is the part of
:class:`~parallel_dyn.dynamics.controller.InverseDynamicsController` that runs where the
compiled step does not (no compiled kernels; closures or tasks the C++ does not know),
and that names the error of a sample the compiled step rejects. It uses the batch's own
functions (``kinematics.solvers._newton``, ``closed_loop_dynamics``, ``build_problem``)
on a one-sample batch, and solves the reduced QP as the C++ step does (the exact
unconstrained optimum where it keeps within the bounds, else ProxSuite and
:func:`polish`).
"""
from __future__ import annotations

import numpy as np

from ..errors import DistributionError, InvalidArgumentError, SingularityError, UnreachableError
from ..kinematics.closed_motion import check_loop_values
from ..kinematics.solvers import (POSITION_TOL, KinematicTrajectory, _newton, batched_solve,
                                  distance_to_workspace)
from ..validation import BOUNDS, UNITS
from .distribution import build_problem, solve
from .inverse import closed_loop_dynamics


#: The kind of validation.BOUNDS of each input of a call (task coordinates and joint
#: positions share the bound of lengths and angles, 1e4 m or rad).
_INPUT_KINDS = {"x": "length", "q": "angle", "xd": "velocity", "v": "velocity",
                "xdd": "acceleration", "a": "acceleration"}
_INPUT_BOUNDS = {name: BOUNDS[kind] for name, kind in _INPUT_KINDS.items()}


def check_plausible(inputs) -> None:
    """InvalidArgumentError naming the first (name, array) with a NaN, an infinity, or a
    magnitude beyond the plausible one of its kind (:data:`parallel_dyn.validation.BOUNDS`:
    1e4 m or rad, 1e6 m/s or rad/s, 1e10 m/s^2 or rad/s^2). Beyond those no machine
    moves, and the QP solvers iterate on numbers of 1e300 without end. (One reduction
    per input when all is well: a NaN fails the comparison and takes the slow path.)"""
    for name, arr in inputs:
        if np.abs(arr).max(initial=0.0) <= _INPUT_BOUNDS.get(name, BOUNDS["number"]):
            continue
        if not np.all(np.isfinite(arr)):
            raise InvalidArgumentError(f"{name} must be finite, got {arr.tolist()}")
        kind = _INPUT_KINDS.get(name, "number")
        big = float(np.abs(arr).max(initial=0.0))
        raise InvalidArgumentError(
            f"{name} holds {big:.6g}, beyond the plausible magnitude of "
            f"{'an' if kind[0] in 'aeiou' else 'a'} {kind} ({BOUNDS[kind]:.0e} "
            f"{UNITS[kind]}): check the units; got {np.asarray(arr).ravel()[:8].tolist()}")


def polish(H, g, C, lo, hi, x, z):
    """The exact solution of ``min 1/2 x^T H x + g^T x, lo <= C x <= hi`` on the active
    set ProxSuite found (its multipliers z: > 0 upper bound, < 0 lower bound active), or
    None when that set does not give a KKT point.

    ProxSuite's solution meets its tolerance in the scaled problem; on an active bound the
    torque can be 1e-9 (relative) inside it. The equality-constrained QP on the active
    rows (one small KKT solve) gives the solution to rounding; it is kept only if it
    satisfies every bound and the multipliers keep their signs.
    """
    zmax = np.abs(z).max() if z.size else 0.0
    act = np.nonzero(np.abs(z) > 1e-9 * max(zmax, 1e-300))[0] if zmax > 0 else np.zeros(0, int)
    if act.size == 0:
        return None
    n, k = len(x), act.size
    Ca = C[act]
    bound = np.where(z[act] > 0, hi[act], lo[act])
    KKT = np.zeros((n + k, n + k))
    KKT[:n, :n], KKT[:n, n:], KKT[n:, :n] = H, Ca.T, Ca
    try:
        sol = np.linalg.solve(KKT, np.concatenate([-g, bound]))
    except np.linalg.LinAlgError:
        return None
    xp, mu = sol[:n], sol[n:]
    cx = C @ xp
    span = np.maximum(np.abs(hi - lo), 1.0)
    slack = 1e-12 * np.maximum(span, np.abs(cx))
    if np.any(cx < lo - slack) or np.any(cx > hi + slack) or np.any(mu * np.sign(z[act]) < 0):
        return None
    return xp


class PythonPath:
    """The Python implementation of one tick (a mixin of the controller: it reads the
    controller's settings and writes its buffers)."""

    # -- the Python path (the batch pipeline's functions on one sample) ----------------------
    def _python_task(self, x, xd, xdd, q_start=None) -> None:
        check_plausible((("x", x), ("xd", xd), ("xdd", xdd)))
        robot, model = self.robot, self.robot.model
        q, res, _ = _newton(robot, self._q_prev if q_start is None else q_start, True, x,
                            POSITION_TOL, 30)
        if not res < POSITION_TOL:
            dist, _ = distance_to_workspace(robot, x, q)
            k = self._ticks - 1
            if dist > 1e-9:
                raise UnreachableError(k, float("nan"), dist, x)
            raise SingularityError(f"inverse kinematics does not converge at {list(x)} "
                                   f"(residual {res:.3e}): the point is on a type I "
                                   "singularity", sample=k, kind="type I")
        sampler = robot.frame_sampler
        fb = sampler.sample_positions(model, robot.data, q[None])
        A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)],
                           axis=1)
        m = robot.loops.rows
        rhs_v = np.concatenate([np.zeros((1, m)), xd[None]], axis=1)
        det = np.linalg.det(A) if A.shape[1] == A.shape[2] else np.ones(1)
        self._check_side(det[0])
        v = batched_solve(A, rhs_v)
        sampler.sample_accelerations(model, robot.data, q[None], v, fb)
        rhs_a = np.concatenate([-robot.loops.drift_batch(fb),
                                xdd[None] - robot.task.drift_batch(fb)], axis=1)
        a = batched_solve(A, rhs_a)
        motion = KinematicTrajectory(np.zeros(1), x[None], xd[None], xdd[None], q[None], v, a,
                                     det, A, fb)
        self._python_dynamics(motion)
        self._q_prev = q

    def _python_joints(self, q, v, a) -> None:
        check_plausible((("q", q), ("v", v), ("a", a)))
        robot, d = self.robot, self.robot.task.size
        fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[None])
        K = robot.loops.jacobian_batch(fb)
        check_loop_values(robot.loops.residual_batch(fb), K, v[None], first=self._ticks - 1)
        A = np.concatenate([K, robot.task.jacobian_batch(fb)], axis=1)
        det = np.linalg.det(A) if A.shape[1] == A.shape[2] else np.ones(1)
        self._check_side(det[0])
        motion = KinematicTrajectory(np.zeros(1), np.zeros((1, d)), np.zeros((1, d)),
                                     np.zeros((1, d)), q[None], v[None], a[None], det, A, fb)
        self._python_dynamics(motion)
        self._q_prev = q.copy()

    def _check_side(self, det: float) -> None:
        sg = 1 if det > 0 else -1
        if self._det_sign and sg != self._det_sign:
            raise SingularityError(
                f"call {self._ticks}: the motion crossed a type I singularity since the "
                "previous call (det [K; J_task] changed sign): the working mode would change; "
                "reset() to start again", sample=self._ticks - 1, kind="type I",
                measure=float(det))
        self._det_sign = sg

    def _python_dynamics(self, motion) -> None:
        dyn = closed_loop_dynamics(self.robot, motion, self.actuated,
                                   wrench_joints=self.wrench_joints)
        prob = build_problem(dyn, self.objective, passive_joints=self.passive_joints,
                             limits=self.limits)
        tau = self._python_solution(prob)
        if tau is None:  # the limits exclude every solution: the batch's solve says where
            solve(prob)
            raise DistributionError(f"call {self._ticks}: no torques within the limits")
        tau = tau[None]
        self.q[:], self.v[:], self.a[:] = motion.q[0], motion.v[0], motion.a[0]
        self.tau[:] = tau[0]
        self.loop_forces[:] = dyn.loop_forces(tau)[0]
        self.wrenches[:] = dyn.joint_wrenches(tau)[0]

    def _python_solution(self, prob):
        """The sample's torques from its reduced QP, as the C++ step finds them: the
        unconstrained optimum when it keeps within the bounds, else the bounded QP's
        solution (:meth:`_solve_qp`); None when the limits exclude every solution."""
        tau_p = prob.tau_p[0]
        bounded = prob.lower is not None
        if bounded:
            lo = np.where(np.isfinite(prob.lower), prob.lower, -1e20) - tau_p
            hi = np.where(np.isfinite(prob.upper), prob.upper, 1e20) - tau_p
        else:
            lo = hi = None
        if prob.Z.shape[2] == 0:
            tau = tau_p.copy()
        else:
            Z = prob.Z[0]
            scale = max(np.abs(prob.Hr[0]).max(), 1e-300)
            Hs, gs = prob.Hr[0] / scale, prob.gr[0] / scale
            try:
                np.linalg.cholesky(Hs)
                xi = np.linalg.solve(Hs, -gs)
            except np.linalg.LinAlgError:
                xi = None
            if xi is not None and (not bounded or np.all((Z @ xi >= lo) & (Z @ xi <= hi))):
                return tau_p + Z @ xi
            if lo is None:
                lo, hi = np.full(len(tau_p), -1e20), np.full(len(tau_p), 1e20)
            box = {}

            def keep(x, z):
                x = polish(Hs, gs, Z, lo, hi, x, z)
                box["x"] = x
                return x is not None
            x = self._solve_qp(Hs, gs, Z, lo, hi, keep)
            if x is None:
                return None
            tau = tau_p + Z @ (box["x"] if x is True else x)
        if bounded:
            viol = np.maximum(tau - prob.upper, 0) + np.maximum(prob.lower - tau, 0)
            if viol.max() > 1e-9 * max(1.0, np.abs(tau).max()):
                return None
        return tau
