"""Constrained forward dynamics: simulate a closed-loop robot under actuator torques.

The equations of motion of the open tree with the loop closures as constraints
(see :mod:`parallel_dyn.model.closures` for K, gamma and the sign of lam)::

    M(q) a + h(q, v) = S^T tau(t) - f(v) + K(q)^T lam,        K(q) a + gamma(q, v) = 0

(f: the joints' friction, :mod:`parallel_dyn.model.friction`; none by default)
are solved for (a, lam) at every evaluation by Pinocchio's KKT solver
``pin.forwardDynamics(model, data, q, v, S^T tau, K, gamma, 0)`` with our own
full-row-rank K and gamma (planar and revolute closures keep full rank, where a
3D point constraint on a planar robot does not).

Integration, per step of length h <= dt:

1. classical fourth-order Runge-Kutta on (q, v), with configurations updated on
   the joints' Lie groups (``pin.integrate``; for non-commutative joint groups
   the stage derivatives are mapped through ``pin.dIntegrate``, Runge-Kutta-
   Munthe-Kaas style, so the order stays 4);
2. a drift check: if the loops opened by more than ``max_drift`` during the step
   the step is too large for the motion, and :class:`SimulationError` names the
   time (Runge-Kutta's own drift is a measure of its local error);
3. projection back onto the constraint manifold (not Baumgarte stabilisation):
   Gauss-Newton on phi(q) = 0 with the minimum-norm correction
   ``dq = -K^+ phi`` until ``|phi|_inf <= position_tol``, then the velocity
   projection ``v <- v - K^+ K v`` onto null(K). Both projections use the
   Euclidean metric of the joint coordinates; the corrections are at the level
   of the integrator's local error, so the metric does not matter to first order.

With the compiled kernels, :meth:`ClosedLoopSimulator.run` runs this loop (RK4, KKT)
in C++ (:mod:`~parallel_dyn.simulation.compiled_loop`, the same results to rounding);
the methods below remain the Python reference.

Two cheaper variants are options of :class:`ClosedLoopSimulator`: ``method='ab4'``
(Adams-Bashforth, one evaluation per step) and ``dynamics='rigid'`` (Pinocchio's
``constraintDynamics`` on 3D points, for point-like closures); see
docs/simulation.md for what each costs and gives.

Torques come from :mod:`parallel_dyn.simulation.torques` (a torques.csv interpolated
by a not-a-knot cubic spline, fourth-order accurate like the integrator, or any
callable); what is recorded from :mod:`parallel_dyn.simulation.results`. The loops'
phi, K and gamma at each evaluation are the robot's
:class:`~parallel_dyn.model.closures.LoopConstraints` fast path (one selector product
for point-like closures).

Units are SI: t [s], q [rad or m], v [rad/s or m/s], tau [N*m or N].
"""
from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..errors import SimulationError
from ..model.robot import ParallelRobot
from ..tolerances import MAX_STEP_DRIFT as MAX_DRIFT
from ..tolerances import PROJECTION_TOL as POSITION_TOL
from ..tolerances import START_TOL, TIME_REL_TOL
from .results import (Recorder, SimulationResult, output_times, resolve_time_span, substeps,
                      with_jumps)
from .torques import TorqueInput, check_torques
from .compiled_loop import CompiledLoop, why_not

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# POSITION_TOL (the projection's tolerance on max |phi|), MAX_DRIFT (the largest loop
# opening accepted in one step) and START_TOL (the largest start residual; smaller ones
# are projected away) are the defaults named in parallel_dyn.tolerances.

DYNAMICS = ("kkt", "rigid")
METHODS = ("rk4", "ab4")
#: Failures of a step, by the code the compiled loop reports them with.
NON_FINITE, DRIFT, NO_CONVERGENCE, RUNAWAY = 1, 2, 3, 4


def divergence_error(code: int, *, t: float, value: float = math.nan, max_drift: float = math.nan,
                     max_newton: int = 0, max_speed: float = math.nan,
                     engine: str = "pinocchio") -> SimulationError:
    """The SimulationError of a failed step (the same words from both loops).

    Args:
        code: NON_FINITE, DRIFT (value: the loop opening), NO_CONVERGENCE (value: the
            residual left) or RUNAWAY; t: the time of the step's end [s].
    """
    if code == NON_FINITE:
        msg = ("the state became non-finite (NaN or inf): the step is too large or the "
               "mechanism is singular")
    elif code == DRIFT:
        msg = (f"the loops opened by {value:.3e} (m or rad) in one step, more than "
               f"max_drift = {max_drift:.1e}: the step is too large for this motion "
               "(reduce dt) or the motion diverges")
    elif code == NO_CONVERGENCE:
        msg = (f"the position projection does not converge (loop residual {value:.3e} "
               f"after {max_newton} Gauss-Newton iterations): the configuration is "
               "singular or far from the loops")
    elif code == RUNAWAY:
        msg = f"a joint speed exceeds {max_speed:g}: the integration diverges"
    else:
        raise ValueError(f"unknown failure code {code}")
    return SimulationError(msg, t=t, engine=engine)


class _RigidConstraintDynamics:
    """Pinocchio's C++ constrained dynamics (``constraintDynamics``) on 3D point
    constraints, one per point-like closure: the whole evaluation (kinematics,
    constraint Jacobian and drift, KKT) in one call.

    Planar closures become 3D points, whose out-of-plane rows are zero: the system
    is rank deficient and is solved by Pinocchio's proximal iterations
    (``ProximalSettings(accuracy, mu, max_iter)``; mu = 1e-12 converges in 2-3
    iterations). Only closures a 3-D point may stand in for
    are accepted (:attr:`~parallel_dyn.model.closures.base.LoopClosure.as_point`, with
    their :meth:`~parallel_dyn.model.closures.base.LoopClosure.substitute_problems`
    checked at ``q_ref``).
    """

    def __init__(self, robot: ParallelRobot, q_ref: np.ndarray, *, accuracy: float = 1e-13,
                 mu: float = 1e-12, max_iter: int = 20):
        model = robot.model
        bad = [f"closure '{c.name}' is of type {c.kind}" for c in robot.loops.closures
               if not c.as_point]
        bad += robot.loops.substitute_problems(model, robot.data, q_ref)
        if bad:
            raise SimulationError("the 'rigid' dynamics takes point and planar point closures "
                                  "only; use dynamics='kkt': " + "; ".join(bad))
        self.cms = pin.StdVec_RigidConstraintModel()
        for c in robot.loops.closures:
            fa, fb = model.frames[c.frame_a_id], model.frames[c.frame_b_id]
            self.cms.append(pin.RigidConstraintModel(
                pin.ContactType.CONTACT_3D, model, fa.parentJoint, fa.placement,
                fb.parentJoint, fb.placement, LWA))
        self.cds = pin.StdVec_RigidConstraintData()
        for cm in self.cms:
            self.cds.append(cm.createData())
        self.data = model.createData()  # its own: the KKT path resizes robot.data's buffers
        pin.initConstraintDynamics(model, self.data, self.cms, self.cds)
        self.settings = pin.ProximalSettings(accuracy, mu, max_iter)

    def __call__(self, model, q, v, tau_tree):
        return pin.constraintDynamics(model, self.data, q, v, tau_tree, self.cms, self.cds,
                                      self.settings)


class ClosedLoopSimulator:
    """Our constrained simulator (see the module docstring for the scheme).

    Args:
        robot: the robot; actuated: names of the joints the torques drive.
        method: 'rk4' (classical Runge-Kutta, 4 evaluations per step, self-starting)
            or 'ab4' (fourth-order Adams-Bashforth, 1 evaluation per step, started
            and restarted by RK4 whenever the step length changes; for robots whose
            joints all have commutative configuration groups).
        dynamics: 'kkt' (our K and gamma, Pinocchio's ``forwardDynamics`` KKT solve;
            every closure type) or 'rigid' (Pinocchio's ``constraintDynamics`` on 3D
            point constraints, several times cheaper; point-like closures only).
        position_tol: projection tolerance on max |phi| [m, rad].
        max_drift: largest loop opening accepted in one step before projection [m, rad].
        max_newton: projection iterations before giving up.
        max_speed: a joint speed above this is reported as a divergence [rad/s, m/s].
        q_ref: configuration for the planarity check of dynamics='rigid', shape (nq,)
            (default: the first working mode's guess).
        compiled: run the integration loop in C++
            (:mod:`~parallel_dyn.simulation.compiled_loop`, same results to rounding):
            None (default) when the compiled kernels are in use and the robot and
            options allow it, else the Python loop; True to require it
            (:class:`SimulationError` naming why not); False for the Python loop.

    Attributes:
        last_loop: 'compiled' or 'python', the loop the last :meth:`run` used.
    """

    engine = "pinocchio"

    def __init__(self, robot: ParallelRobot, actuated: Sequence[str], *, method: str = "rk4",
                 dynamics: str = "kkt", position_tol: float = POSITION_TOL,
                 max_drift: float = MAX_DRIFT, max_newton: int = 10, max_speed: float = 1e6,
                 q_ref: np.ndarray | None = None, compiled: bool | None = None):
        if method not in METHODS:
            raise SimulationError(f"unknown method '{method}'; valid methods: {', '.join(METHODS)}")
        if dynamics not in DYNAMICS:
            raise SimulationError(f"unknown dynamics '{dynamics}'; valid: {', '.join(DYNAMICS)}")
        self.robot = robot
        self.model, self.data = robot.model, robot.data
        self.actuated = tuple(actuated)
        self.iv = np.array([robot.v_index(j) for j in self.actuated], dtype=int)
        self.loops = robot.loops
        self._work = robot.loops.workspace(robot.model.nv)  # this simulator's scratch arrays
        self.method = method
        self.dynamics = dynamics
        self.position_tol = position_tol
        self.max_drift = max_drift
        self.max_newton = max_newton
        self.max_speed = max_speed
        self._zero = np.zeros(self.model.nv)
        self._tau_tree = np.zeros(self.model.nv)
        self._abelian = all(self.model.joints[j].nv == 1
                            or self.model.joints[j].shortname() == "JointModelTranslation"
                            for j in range(1, self.model.njoints))
        if method == "ab4" and not self._abelian:
            raise SimulationError("method 'ab4' needs joints with commutative configuration "
                                  "groups (revolute, prismatic, continuous); use 'rk4'")
        self._rigid = None
        if dynamics == "rigid" and self.loops.rows:
            self._rigid = _RigidConstraintDynamics(
                robot, robot.working_mode().q_guess if q_ref is None else q_ref)
        nv = self.model.nv
        self._hv = np.zeros((4, nv))  # AB4 history (ring buffers)
        self._ha = np.zeros((4, nv))
        self._count = 0
        self._history_h = 0.0
        coef = np.array([55.0, -59.0, 37.0, -9.0]) / 24.0  # current, previous, ...
        self._ab_weights = np.zeros((4, 4))
        for slot in range(4):
            for lag in range(4):
                self._ab_weights[slot, (slot - lag) % 4] = coef[lag]
        self.evaluations = 0
        if compiled not in (None, True, False):
            raise SimulationError(f"compiled must be None, True or False, got {compiled!r}")
        self.compiled = compiled
        self._compiled_loop = None
        self.last_loop = ""
        if compiled:
            self._loop_for(None)  # refuse now what cannot run compiled

    @property
    def settings(self) -> dict:
        """The settings, for reports."""
        return {"integrator": f"{self.method} + projection (Gauss-Newton on phi, v onto null(K))",
                "dynamics": self.dynamics, "position_tol": self.position_tol,
                "max_drift": self.max_drift, "max_newton": self.max_newton}

    # -- dynamics ---------------------------------------------------------------------
    def acceleration(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Constrained joint accelerations a, shape (nv,), for torques tau (n_act,).

        Loop forces are left in ``robot.data.lambda_c`` (Pinocchio's sign:
        M a + h = tau + K^T lambda_c); with dynamics='rigid', in the rigid solver's
        own data, as the 3D constraints' forces.
        """
        model, data = self.model, self.data
        self._tau_tree[self.iv] = tau
        tau_tree = self._tau_tree
        if self.robot.friction is not None:  # M a + h = S^T tau - f(v) + K^T lam
            tau_tree = tau_tree - self.robot.friction.generalized_forces(v)
        self.evaluations += 1
        if self.loops.rows == 0:
            return pin.aba(model, data, q, v, tau_tree).copy()
        if self._rigid is not None:
            return self._rigid(model, q, v, tau_tree).copy()
        pin.forwardKinematics(model, data, q, v, self._zero)
        pin.computeJointJacobians(model, data)
        pin.updateFramePlacements(model, data)
        K = self.loops.jacobian(model, data, work=self._work)
        gamma = self.loops.drift(model, data, work=self._work)
        return pin.forwardDynamics(model, data, q, v, tau_tree, K, gamma, 0.0).copy()

    def _tangent(self, q: np.ndarray, y: np.ndarray, v: np.ndarray) -> np.ndarray:
        """dy/dt for q(t) = integrate(q, y(t)) moving with velocity v (RKMK)."""
        if self._abelian:
            return v
        Jy = pin.dIntegrate(self.model, q, y, pin.ArgumentPosition.ARG1)
        return np.linalg.solve(Jy, v)

    def rk4(self, q: np.ndarray, v: np.ndarray, t: float, h: float, torques,
            a1: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One classical Runge-Kutta step of length h [s], without projection.

        Args:
            a1: the acceleration at (q, v, t) if already known.
        """
        integ = pin.integrate
        model = self.model
        if a1 is None:
            a1 = self.acceleration(q, v, torques(t))
        y2 = 0.5 * h * v
        v2 = v + 0.5 * h * a1
        q2 = integ(model, q, y2)
        tm = torques(t + 0.5 * h)
        a2 = self.acceleration(q2, v2, tm)
        d2 = self._tangent(q, y2, v2)
        y3 = 0.5 * h * d2
        v3 = v + 0.5 * h * a2
        q3 = integ(model, q, y3)
        a3 = self.acceleration(q3, v3, tm)
        d3 = self._tangent(q, y3, v3)
        y4 = h * d3
        v4 = v + h * a3
        q4 = integ(model, q, y4)
        a4 = self.acceleration(q4, v4, torques.left(t + h))  # a jump at t + h: before it
        d4 = self._tangent(q, y4, v4)
        q_new = integ(model, q, (h / 6.0) * (v + 2.0 * d2 + 2.0 * d3 + d4))
        v_new = v + (h / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        return q_new, v_new

    def ab4(self, q: np.ndarray, v: np.ndarray, t: float, h: float,
            torques) -> tuple[np.ndarray, np.ndarray]:
        """One fourth-order Adams-Bashforth step (RK4 while fewer than 3 past steps
        of the same length h are known), without projection.

        The past velocities and accelerations sit in ring buffers of 4 rows; the
        weights (55, -59, 37, -9)/24 are applied by one matrix product each.
        """
        a = self.acceleration(q, v, torques(t))
        if self._count and abs(h - self._history_h) > TIME_REL_TOL * h:
            self._count = 0
        self._history_h = h
        slot = self._count % 4
        self._hv[slot] = v
        self._ha[slot] = a
        self._count += 1
        if self._count < 4:
            return self.rk4(q, v, t, h, torques, a1=a)
        w = self._ab_weights[slot] * h
        return pin.integrate(self.model, q, w @ self._hv), v + w @ self._ha

    # -- projection -------------------------------------------------------------------
    def project(self, q: np.ndarray, v: np.ndarray, *, t: float = float("nan"),
                max_residual: float = math.inf) -> tuple[np.ndarray, np.ndarray, float]:
        """Project (q, v) onto phi(q) = 0 and K(q) v = 0.

        When the residual is already tiny (below ``1e3 * position_tol``), one
        Gauss-Newton correction is taken: what it leaves is of the order of the
        curvature of phi times the residual squared (1e-22 here), far below
        ``position_tol``, and the velocity is projected with the same K. Larger
        residuals (fast motions, a start state) are iterated to ``position_tol``
        with K re-evaluated and the residual checked at every iteration.

        Args:
            max_residual: a residual above this before projection raises
                :class:`SimulationError` (the step was too large).
        Returns:
            (q, v, residual before projection [m, rad]).
        Raises:
            SimulationError: too large a residual, or Gauss-Newton does not converge.
        """
        model, data, loops = self.model, self.data, self.loops
        if loops.rows == 0:
            return q, v, 0.0
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        phi = loops.residual(data)
        before = float(abs(phi).max())
        if not before <= max_residual:
            raise divergence_error(DRIFT, t=t, value=before, max_drift=max_residual,
                                   engine=self.engine)
        K = loops.jacobian(model, data, work=self._work)
        if before > 1e3 * self.position_tol:
            res = before
            for it in range(self.max_newton):
                q = pin.integrate(model, q, -K.T @ np.linalg.solve(K @ K.T, phi))
                pin.computeJointJacobians(model, data, q)
                pin.updateFramePlacements(model, data)
                phi = loops.residual(data)
                K = loops.jacobian(model, data, work=self._work)
                res = float(abs(phi).max())
                if res <= self.position_tol:
                    break
            else:
                raise divergence_error(NO_CONVERGENCE, t=t, value=res,
                                       max_newton=self.max_newton, engine=self.engine)
            return q, v - K.T @ np.linalg.solve(K @ K.T, K @ v), before
        if before > self.position_tol:
            x = np.linalg.solve(K @ K.T, np.column_stack([phi, K @ v]))
            return pin.integrate(model, q, -K.T @ x[:, 0]), v - K.T @ x[:, 1], before
        return q, v - K.T @ np.linalg.solve(K @ K.T, K @ v), before

    # -- start state ------------------------------------------------------------------
    def check_start(self, q0: np.ndarray, v0: np.ndarray, *, t0: float = 0.0,
                    tol: float = START_TOL) -> tuple[np.ndarray, np.ndarray]:
        """Validate a start state and project it exactly onto the loops.

        Raises:
            SimulationError: wrong shapes, non-finite values, loop residual above
                ``tol`` [m, rad], or loop velocity |K v0| above ``tol`` times (1 + |v0|).
        """
        model = self.model
        q0 = np.asarray(q0, float).reshape(-1)
        v0 = np.asarray(v0, float).reshape(-1)
        if q0.shape != (model.nq,) or v0.shape != (model.nv,):
            raise SimulationError(f"the start state has shapes q {q0.shape}, v {v0.shape}; "
                                  f"expected ({model.nq},), ({model.nv},)", t=t0)
        if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
            raise SimulationError("the start state has non-finite values", t=t0)
        pin.computeJointJacobians(model, self.data, q0)
        pin.updateFramePlacements(model, self.data)
        phi = self.loops.residual(self.data)
        res = float(np.max(np.abs(phi))) if phi.size else 0.0
        if res > tol:
            name = self.loops.closure_at_row(int(np.argmax(np.abs(phi)))).name
            raise SimulationError(
                f"the start state violates the loop closures: |phi| = {res:.3e} (m or rad) at "
                f"loop '{name}', tolerance {tol:.1e}; start from an assembled configuration "
                "(parallel_dyn.kinematics.solvers.assemble)", t=t0)
        if phi.size:
            kv = float(np.max(np.abs(self.loops.jacobian(model, self.data) @ v0)))
            if kv > tol * (1.0 + float(np.max(np.abs(v0)))):
                raise SimulationError(
                    f"the start velocity opens the loops: |K v0| = {kv:.3e}, tolerance "
                    f"{tol:.1e}; use a velocity in null(K) (velocity_from_task)", t=t0)
        q, v, _ = self.project(q0, v0, t=t0)
        return q, v

    # -- run --------------------------------------------------------------------------
    def _loop_for(self, torques):
        """The compiled loop for a run with these torques, or None for the Python loop
        (see ``compiled`` in the class docstring)."""
        if self.compiled is False:
            return None
        reason = why_not(self, torques)
        if reason:
            if self.compiled:
                raise SimulationError(f"the compiled loop cannot run this simulation: {reason}")
            return None
        if self._compiled_loop is None or self._compiled_loop.settings != self._tolerances():
            self._compiled_loop = CompiledLoop(self)  # built at the first run (or changes)
        return self._compiled_loop

    def _tolerances(self) -> tuple:
        return (self.position_tol, self.max_drift, self.max_speed, self.max_newton)

    def step(self, q: np.ndarray, v: np.ndarray, t: float, h: float,
             torques) -> tuple[np.ndarray, np.ndarray]:
        """One step of length h [s] from (q, v) at t: integration, checks, projection.

        Raises:
            SimulationError: non-finite state, loops opened by more than max_drift,
                projection failure or runaway speed, with the time of the step's end.
        """
        if self.method == "ab4":
            q_new, v_new = self.ab4(q, v, t, h, torques)
        else:
            q_new, v_new = self.rk4(q, v, t, h, torques)
        te = t + h
        if not math.isfinite(q_new.sum() + v_new.sum()):
            raise divergence_error(NON_FINITE, t=te, engine=self.engine)
        q_new, v_new, _ = self.project(q_new, v_new, t=te, max_residual=self.max_drift)
        if float(abs(v_new).max()) > self.max_speed:
            raise divergence_error(RUNAWAY, t=te, max_speed=self.max_speed, engine=self.engine)
        return q_new, v_new

    def run(self, torques: TorqueInput, q0: np.ndarray, v0: np.ndarray, *, t0: float | None = None,
            t_end: float | None = None, dt: float | None = None,
            t_out=None) -> SimulationResult:
        """Integrate from (q0, v0) at t0 to t_end, recording at ``t_out``.

        Args:
            torques: a :class:`TorqueTable` or :class:`TorqueFunction` for ``actuated``.
            q0, v0: closed start state, shapes (nq,), (nv,).
            t0, t_end: time span [s] (default: the torque table's).
            dt: largest step [s] (default: the table's sample interval); steps are
                shortened to land exactly on every recording time.
            t_out: recording times [s] (default: the table's times when dt is not
                given, else every dt from t0, and t_end).
        Raises:
            SimulationError: bad start state, divergence (with its time).
            TorqueInputError: torque columns that are not this simulator's joints.
        """
        check_torques(torques, self.actuated)
        if t_out is None and dt is None and torques.t is not None:
            t_out = torques.times
        t0, t_end, dt = resolve_time_span(torques, t0, t_end, dt)
        times = output_times(t0, t_end, dt, t_out)
        grid, recorded = with_jumps(times, torques)
        q, v = self.check_start(q0, v0, t0=t0)
        self._count = 0
        loop = self._loop_for(torques)
        self.last_loop = "python" if loop is None else "compiled"
        rec = Recorder(self.robot, len(times), len(self.actuated))
        rec.add(0, times[0], q, v, torques(times[0]))
        steps = 0
        wall = time.perf_counter()
        if loop is not None:  # the same loop in C++, then the same records
            Q, V, st = loop.run(torques, q, v, grid, dt)
            Q, V = Q[recorded], V[recorded]
            self.evaluations += st["evaluations"]
            if st["code"]:
                raise divergence_error(st["code"], t=st["t"], value=st["value"],
                                       max_drift=self.max_drift, max_newton=self.max_newton,
                                       max_speed=self.max_speed, engine=self.engine)
            steps = st["steps"]
            for k in range(1, len(times)):
                rec.add(k, times[k], Q[k], V[k], torques(times[k]))
        else:
            t = grid[0]
            k = 0
            for g in range(1, len(grid)):
                n, h = substeps(t, grid[g], dt)
                for s in range(n):
                    q, v = self.step(q, v, t + s * h, h, torques)
                steps += n
                t = grid[g]
                if recorded[g]:
                    k += 1
                    rec.add(k, t, q, v, torques(t))
        wall = time.perf_counter() - wall
        return rec.result(self.engine, self.actuated, dt, steps, wall, self.settings)
