"""The closed-loop dynamics along a geometric path, as functions of the path speed.

A path is a joint motion q(s) of the closed mechanism over a path parameter
s in [0, 1], with its derivatives q'(s) = dq/ds and q''(s) = d^2q/ds^2. It is
represented by a :class:`~parallel_dyn.kinematics.solvers.KinematicTrajectory` whose
"time" is s: ``t = s``, ``v = q'``, ``a = q''`` (and ``x_dot = x'``, ``x_ddot = x''``
for the task). :func:`path_motion` makes one from any trajectory a builder or a CSV
gives (its own time law is dropped: only its geometry and parameterisation are kept).

Along a time law s(t), with sd = ds/dt and sdd = d^2s/dt^2, the joint motion is
``v = q' sd``, ``a = q' sdd + q'' sd^2``, and RNEA, quadratic in v and linear in a,
gives ``b = M q' sdd + (M q'' + C(q, q') q') sd^2 + g``. Its projection on the loops
(:func:`~parallel_dyn.dynamics.inverse.closed_loop_dynamics`) is therefore::

    N(s) tau = a(s) sdd + b(s) sd^2 + c(s)

with ``c = r(q, 0, 0)``, ``a = r(q, 0, q') - c``, ``b = r(q, q', q'') - c``: three
calls of the same pipeline per grid point (all points at once), not a second
implementation of the dynamics. N, the loop-force and the joint-wrench maps
depend on q only; the wrench offsets split the same way, so every joint wrench is
``w = w_c + w_a sdd + w_b sd^2 + W tau`` (affine in (sdd, sd^2, tau)).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import TrajectoryError
from ..kinematics.solvers import KinematicTrajectory, track
from ..model.robot import ParallelRobot
from ..trajectories.base import TaskTrajectory
from .inverse import ClosedLoopDynamics, closed_loop_dynamics


@dataclass
class PathDynamics:
    """The terms of ``N tau = a sdd + b sd^2 + c`` at every grid point of a path.

    Attributes:
        actuated: actuated joint names (n_act); path: the path (t = s), see the module
        docstring; s: grid, shape (n,); N: shape (n, dof, n_act);
        a, b, c: shape (n, dof) [N*m per unit sdd, per unit sd^2, N*m];
        joint_names: the joints of the wrench terms (nj); W: shape (n, nj, 6, n_act);
        w_a, w_b, w_c: wrench offsets, shape (n, nj, 6) [N, N*m];
        rates: actuated joint derivatives dq_act/ds, shape (n, n_act) [rad or m];
        sigma_N: smallest singular value of N per grid point, shape (n,);
        static, accelerating, moving: the pipeline's terms of (q, 0, 0), (q, 0, q'),
        (q, q', q'').
    """

    actuated: tuple[str, ...]
    path: KinematicTrajectory
    s: np.ndarray
    N: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    joint_names: tuple[str, ...]
    W: np.ndarray
    w_a: np.ndarray
    w_b: np.ndarray
    w_c: np.ndarray
    rates: np.ndarray
    sigma_N: np.ndarray
    static: ClosedLoopDynamics
    accelerating: ClosedLoopDynamics | None = None
    moving: ClosedLoopDynamics | None = None

    def rhs(self, sdd: np.ndarray, sd2: np.ndarray) -> np.ndarray:
        """``a sdd + b sd^2 + c`` for per-point sdd, sd^2, shape (n,): shape (n, dof)."""
        return self.a * sdd[:, None] + self.b * sd2[:, None] + self.c

    def closed_loop_at(self, t: np.ndarray, sd: np.ndarray, sdd: np.ndarray) -> ClosedLoopDynamics:
        """The inverse-dynamics terms of the path timed by (t [s], sd [1/s], sdd [1/s^2],
        shape (n,)), combined from the three calls (every term is affine in (sdd, sd^2))."""
        st, da, db = self.static, self.accelerating, self.moving
        u, x = np.asarray(sdd, float), np.asarray(sd, float) ** 2

        def mix(name):
            c, a, b = getattr(st, name), getattr(da, name), getattr(db, name)
            shape = (-1,) + (1,) * (c.ndim - 1)
            return c + (a - c) * u.reshape(shape) + (b - c) * x.reshape(shape)
        return ClosedLoopDynamics(self.actuated, np.asarray(t, float), st.N, mix("r"), mix("b"),
                                  mix("lam0"), st.Lam, mix("w0"), st.W,
                                  self.rates * np.asarray(sd, float)[:, None], st.sigma_N,
                                  st.joint_names)

    def joint_wrenches(self, sdd: np.ndarray, sd2: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint wrenches for per-point sdd, sd^2 (n,) and torques (n, n_act): (n, nj, 6)."""
        return (self.w_c + self.w_a * sdd[:, None, None] + self.w_b * sd2[:, None, None]
                + np.einsum("kjca,ka->kjc", self.W, tau))


def path_motion(robot: ParallelRobot, trajectory, *, working_mode: str | None = None
                ) -> KinematicTrajectory:
    """A path over s in [0, 1] from a timed trajectory on [t0, T] (``s = (t - t0)/(T - t0)``).

    Args:
        trajectory: a TaskTrajectory (tracked here: q' and q'' come from the velocity
            and acceleration solves of :func:`~parallel_dyn.kinematics.solvers.track` with
            x' = x_dot (T - t0) and x'' = x_ddot (T - t0)^2), or a joint-space
            KinematicTrajectory (its rates scaled alike).
    Returns:
        the path: a KinematicTrajectory with t = s, v = q', a = q''.
    Raises:
        TrajectoryError: fewer than 2 samples, or times not increasing.
    """
    t = np.asarray(trajectory.t, float)
    if len(t) < 2 or not np.all(np.diff(t) > 0):
        raise TrajectoryError("a path needs at least 2 samples at increasing times")
    span = float(t[-1] - t[0])
    s = (t - t[0]) / span
    s[-1] = 1.0
    xd, xdd = np.asarray(trajectory.x_dot) * span, np.asarray(trajectory.x_ddot) * span**2
    if isinstance(trajectory, KinematicTrajectory):
        return replace(trajectory, t=s, x_dot=xd, x_ddot=xdd, v=trajectory.v * span,
                       a=trajectory.a * span**2)
    task = TaskTrajectory(s, trajectory.x, xd, xdd, trajectory.coordinates)
    return track(robot, task, working_mode=working_mode)


def _frozen(path: KinematicTrajectory, v: np.ndarray, a: np.ndarray) -> KinematicTrajectory:
    """The path's positions (and frames, Jacobians) with joint velocities v and accelerations a."""
    return replace(path, v=v, a=a)


def path_dynamics(robot: ParallelRobot, path: KinematicTrajectory, actuated: tuple[str, ...],
                  *, wrench_joints=None) -> PathDynamics:
    """The terms a, b, c (and the wrench maps) of a path for an actuation set.

    Args:
        path: from :func:`path_motion` (t = s, v = q', a = q'').
        actuated: the actuation set's joint names.
        wrench_joints: joints whose wrench terms are kept (default: the passive joints).
    """
    zero = np.zeros_like(path.v)
    kw = dict(wrench_joints=wrench_joints)
    d_c = closed_loop_dynamics(robot, _frozen(path, zero, zero), actuated, **kw)
    d_a = closed_loop_dynamics(robot, _frozen(path, zero, path.v), actuated, **kw)
    d_b = closed_loop_dynamics(robot, _frozen(path, path.v, path.a), actuated, **kw)
    iv = [robot.v_index(j) for j in actuated]
    return PathDynamics(tuple(actuated), path, path.t, d_c.N, d_a.r - d_c.r, d_b.r - d_c.r,
                        d_c.r, d_c.joint_names, d_c.W, d_a.w0 - d_c.w0, d_b.w0 - d_c.w0,
                        d_c.w0, path.v[:, iv], d_c.sigma_N, d_c, d_a, d_b)



def timed(robot: ParallelRobot, path: KinematicTrajectory, t: np.ndarray, sd: np.ndarray,
          sdd: np.ndarray, *, joint_space: bool = False):
    """The path followed with the time law s(t) sampled at the grid: times t [s], path
    speeds sd [1/s] and accelerations sdd [1/s^2], shape (n,).

    Returns:
        a TaskTrajectory (x, x' sd, x' sdd + x'' sd^2); with ``joint_space``, the joint
        motion (q, q' sd, q' sdd + q'' sd^2) as a KinematicTrajectory.
    """
    t, sd, sdd = (np.asarray(z, float) for z in (t, sd, sdd))
    xd = path.x_dot * sd[:, None]
    xdd = path.x_dot * sdd[:, None] + path.x_ddot * (sd**2)[:, None]
    if joint_space:
        return replace(path, t=t, x_dot=xd, x_ddot=xdd, v=path.v * sd[:, None],
                       a=path.v * sdd[:, None] + path.a * (sd**2)[:, None], frames=None, A=None)
    return TaskTrajectory(t, path.x, xd, xdd, tuple(robot.task.coordinates))
