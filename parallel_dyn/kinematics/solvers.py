"""Closed-loop kinematics: assembly, inverse/forward position, velocity, acceleration.

The loops give ``phi(q) = 0`` (m rows), the task map gives ``x(q)`` (n_task rows).
Everything here is Newton's method or a linear solve on the stacked system:

- inverse kinematics (task -> joints): ``[phi(q); x(q) - x*] = 0`` with Jacobian
  ``A = [K; J_task]``; velocities ``A v = [0; x_dot]``; accelerations
  ``A a = [-gamma; x_ddot - J_task_dot v]``;
- forward kinematics (actuated joints -> all joints): the same with the
  selection ``S`` of the actuated joints in place of ``J_task``.

Working modes (assembly branches) are controlled by continuation: a trajectory
starts from the working mode's configuration guess, each sample starts from a
second-order prediction of the previous one, and a change of sign of
``det A`` between two samples (a type I singularity crossed, which is where a
branch can switch) is an error.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .. import kernels
from ..errors import AssemblyError, SingularityError, TrajectoryError, UnreachableError
from ..model.frames import FrameBatch
from ..model.robot import ParallelRobot
#: Convergence tolerance of the position solvers, on the residual norm [m, rad].
from ..trajectories.base import TaskTrajectory
from ..tolerances import ASSEMBLY_TOL as POSITION_TOL, LM_DAMPING_MAX, LM_DAMPING_MIN
from ..validation import (as_array, configuration, require_callable, require_robot,
                          require_trajectory)
from ..model import analytic as analytic_mod


def update_kinematics(robot: ParallelRobot, q: np.ndarray) -> None:
    """Placements and joint Jacobians of ``q`` in ``robot.data``."""
    pin.computeJointJacobians(robot.model, robot.data, q)
    pin.updateFramePlacements(robot.model, robot.data)


def update_motion(robot: ParallelRobot, q: np.ndarray, v: np.ndarray) -> None:
    """Velocities and zero-acceleration (bias) accelerations of (q, v) in ``robot.data``."""
    pin.forwardKinematics(robot.model, robot.data, q, v, np.zeros(robot.model.nv))
    pin.updateFramePlacements(robot.model, robot.data)


def loop_residual(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    """phi(q), shape (m,) [m, rad]."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return robot.loops.residual(robot.data)


def constraint_jacobian(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    """K(q), shape (m, nv)."""
    update_kinematics(robot, q)
    return robot.loops.jacobian(robot.model, robot.data)


def _newton(robot: ParallelRobot, q0: np.ndarray, with_task: bool, target: np.ndarray,
            tol: float, max_iter: int) -> tuple[np.ndarray, float, int]:
    """Newton / Gauss-Newton on [phi(q); x(q) - target] = 0 (task rows if with_task).

    Returns (q, residual norm, iterations); robot.data holds the kinematics of q
    (placements and joint Jacobians) on return.
    """
    model, data, sampler = robot.model, robot.data, robot.frame_sampler
    q = np.asarray(q0, float).copy()
    res = np.inf
    for it in range(max_iter + 1):
        fb = sampler.sample_positions(model, data, q[None])
        r = robot.loops.residual_batch(fb)[0]
        J = robot.loops.jacobian_batch(fb)[0]
        if with_task:
            r = np.concatenate([r, robot.task.error_batch(fb, target[None])[0]])
            J = np.vstack([J, robot.task.jacobian_batch(fb)[0]])
        res = float(np.linalg.norm(r))
        if res < tol or it == max_iter:
            break
        if J.shape[0] == J.shape[1]:
            try:
                dq = -np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                dq = -np.linalg.lstsq(J, r, rcond=None)[0]
        else:
            dq = -np.linalg.lstsq(J, r, rcond=None)[0]
        step = np.linalg.norm(dq)
        if step > 0.5:  # keep Newton near the branch it started on
            dq *= 0.5 / step
        q = pin.integrate(model, q, dq)
    update_kinematics(robot, q)  # the compiled kernels do not fill data
    return q, res, it


def assemble(robot: ParallelRobot, q_guess: np.ndarray, *, tol: float = POSITION_TOL,
             max_iter: int = 50) -> np.ndarray:
    """Close the loops from a guess: the nearest configuration with phi(q) = 0.

    Args:
        q_guess: configuration guess, shape (nq,).
    Returns:
        q, shape (nq,).
    Raises:
        AssemblyError: Newton did not converge (residual and iterations given).
    """
    require_robot(robot)
    q, res, it = _newton(robot, configuration(robot, q_guess, "q_guess"), False, np.zeros(0),
                         tol, max_iter)
    if res >= tol:
        raise AssemblyError(f"robot '{robot.name}': the loops cannot be closed from this guess",
                            res, it)
    return q


def solve_task(robot: ParallelRobot, x: np.ndarray, q_guess: np.ndarray, *,
               tol: float = POSITION_TOL, max_iter: int = 30) -> np.ndarray:
    """Inverse kinematics: the configuration with task coordinates ``x`` [m, rad].

    Args:
        x: task coordinates, shape (n_task,); q_guess: start, shape (nq,) (selects the branch).
    Raises:
        AssemblyError: no convergence (use :func:`distance_to_workspace` to know why).
    """
    require_robot(robot)
    q, res, it = _newton(robot, configuration(robot, q_guess, "q_guess"), True,
                         as_array("x", x, (robot.task.size,), "length"),
                         tol, max_iter)
    if res >= tol:
        raise AssemblyError(f"robot '{robot.name}': no configuration reaches {list(x)}", res, it)
    return q


def solve_actuated(robot: ParallelRobot, q_act: np.ndarray, joints: tuple[str, ...],
                   q_guess: np.ndarray, *, tol: float = POSITION_TOL,
                   max_iter: int = 30) -> np.ndarray:
    """Forward kinematics: the configuration where the actuated joints are at ``q_act``.

    Args:
        q_act: actuated joint positions [rad or m], shape (n_act,); joints: their names;
        q_guess: start, shape (nq,) (selects the assembly branch).
    Returns:
        q, shape (nq,). With redundant actuation, ``q_act`` must be consistent.
    """
    require_robot(robot)
    if isinstance(joints, str):
        joints = (joints,)
    for j in joints:
        robot.joint_id(j)
    q_act = as_array("q_act", q_act, (len(joints),), "angle")
    # start on the actuated target (continuous joints: their angles)
    q = robot.with_joint_positions(configuration(robot, q_guess, "q_guess"), joints, q_act)

    model = robot.model
    res, it = np.inf, 0
    S = robot.selection(joints)
    unbounded = np.array([robot.model.joints[robot.joint_id(j)].nq == 2 for j in joints], bool)
    for it in range(max_iter + 1):
        update_kinematics(robot, q)
        d_act = robot.joint_positions(q, joints) - q_act
        d_act = np.where(unbounded, np.arctan2(np.sin(d_act), np.cos(d_act)), d_act)
        r = np.concatenate([robot.loops.residual(robot.data), d_act])
        J = np.vstack([robot.loops.jacobian(model, robot.data), S])
        res = float(np.linalg.norm(r))
        if res < tol:
            return q
        dq = -np.linalg.lstsq(J, r, rcond=None)[0]
        step = np.linalg.norm(dq)
        if step > 0.5:
            dq *= 0.5 / step
        q = pin.integrate(model, q, dq)
    raise AssemblyError(f"robot '{robot.name}': no assembly with {dict(zip(joints, q_act))}",
                        res, it)


def distance_to_workspace(robot: ParallelRobot, x: np.ndarray, q_guess: np.ndarray,
                          *, max_iter: int = 300) -> tuple[float, np.ndarray]:
    """Distance from a task point to the closest point the closed mechanism reaches.

    Levenberg-Marquardt on ``[w*phi(q); x(q) - x]`` with a heavy loop weight w,
    from ``q_guess`` (so within the working mode's branch as far as possible).
    Returns:
        (distance [task units], closest task point, shape (n_task,)).
    """
    model, data, sampler = robot.model, robot.data, robot.frame_sampler
    x = np.asarray(x, float)
    q = np.asarray(q_guess, float).copy()
    w = 1e4
    mu = 1e-3

    def residual(qq):
        fb = sampler.sample_positions(model, data, qq[None])
        r = np.concatenate([w * robot.loops.residual_batch(fb)[0],
                            robot.task.error_batch(fb, x[None])[0]])
        return r, fb

    for _ in range(max_iter):
        r, fb = residual(q)
        J = np.vstack([w * robot.loops.jacobian_batch(fb)[0], robot.task.jacobian_batch(fb)[0]])
        dq = -np.linalg.solve(J.T @ J + mu * np.eye(model.nv), J.T @ r)
        q_new = pin.integrate(model, q, dq)
        r_new, _ = residual(q_new)
        if r_new @ r_new < r @ r:
            q, mu = q_new, max(mu / 3, LM_DAMPING_MIN)
            if np.linalg.norm(dq) < 1e-13:
                break
        else:
            mu *= 4
            if mu > LM_DAMPING_MAX:
                break
    r, fb = residual(q)
    return float(np.linalg.norm(r[robot.loops.rows:])), robot.task.value_batch(fb)[0]


def task_velocity_matrix(robot: ParallelRobot) -> np.ndarray:
    """A = [K; J_task], shape (m + n_task, nv), at the kinematics in ``robot.data``."""
    return np.vstack([robot.loops.jacobian(robot.model, robot.data),
                      robot.task.jacobian(robot.model, robot.data)])


def velocity_from_task(robot: ParallelRobot, q: np.ndarray, x_dot: np.ndarray) -> np.ndarray:
    """Joint velocities v, shape (nv,), for task velocity x_dot, shape (n_task,)."""
    update_kinematics(robot, q)
    A = task_velocity_matrix(robot)
    rhs = np.concatenate([np.zeros(robot.loops.rows), x_dot])
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


def acceleration_drift(robot: ParallelRobot, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(gamma_loops (m,), gamma_task (n_task,)): K_dot v and J_task_dot v."""
    update_motion(robot, q, v)
    return (robot.loops.drift(robot.model, robot.data),
            robot.task.drift(robot.model, robot.data))


def acceleration_from_task(robot: ParallelRobot, q: np.ndarray, v: np.ndarray,
                           x_ddot: np.ndarray) -> np.ndarray:
    """Joint accelerations a, shape (nv,), for task acceleration x_ddot, shape (n_task,)."""
    g_loop, g_task = acceleration_drift(robot, q, v)
    update_kinematics(robot, q)
    A = task_velocity_matrix(robot)
    rhs = np.concatenate([-g_loop, x_ddot - g_task])
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


def velocity_from_actuated(robot: ParallelRobot, q: np.ndarray, joints: tuple[str, ...],
                           v_act: np.ndarray) -> np.ndarray:
    """Joint velocities v, shape (nv,), from actuated joint rates, shape (n_act,)."""
    update_kinematics(robot, q)
    A = np.vstack([robot.loops.jacobian(robot.model, robot.data), robot.selection(joints)])
    rhs = np.concatenate([np.zeros(robot.loops.rows), v_act])
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


def acceleration_from_actuated(robot: ParallelRobot, q: np.ndarray, v: np.ndarray,
                               joints: tuple[str, ...], a_act: np.ndarray) -> np.ndarray:
    """Joint accelerations a, shape (nv,), from actuated joint accelerations (n_act,)."""
    g_loop, _ = acceleration_drift(robot, q, v)
    update_kinematics(robot, q)
    A = np.vstack([robot.loops.jacobian(robot.model, robot.data), robot.selection(joints)])
    rhs = np.concatenate([-g_loop, a_act])
    return np.linalg.lstsq(A, rhs, rcond=None)[0]


@dataclass
class KinematicTrajectory:
    """Joint motion along a task trajectory.

    Attributes:
        t: times [s], shape (n,); x, x_dot, x_ddot: task motion, shape (n, n_task);
        q: shape (n, nq); v, a: shape (n, nv); det_A: det [K; J_task] per sample
        (type I measure, the sign identifies the side of the branch), shape (n,);
        A: the stacked [K; J_task], shape (n, m + n_task, nv), when computed;
        frames: the frames' placements, Jacobians and bias accelerations, when computed;
        lu: the LU factors of a square A (:func:`parallel_dyn.kernels.lu_factor`), kept
        by the tracking for the inverse dynamics' projection (which then factors no
        second time), when computed.
    """

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    det_A: np.ndarray
    A: np.ndarray | None = None
    frames: FrameBatch | None = None
    lu: object | None = None


def batched_solve(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve A[k] x[k] = rhs[k] for every k: A (n, r, c), rhs (n, r) or (n, r, p).

    Square systems use LU; others least squares (exact for consistent systems).
    """
    vec = rhs.ndim == 2
    b = rhs[..., None] if vec else rhs
    if A.shape[1] == A.shape[2]:
        x = np.linalg.solve(A, b)
    else:
        x = np.linalg.pinv(A) @ b
    return x[..., 0] if vec else x


def check_trajectory(robot: ParallelRobot, trajectory) -> None:
    """Raise TrajectoryError unless the trajectory has the robot's task coordinates."""
    want = list(robot.task.coordinates)
    have = list(getattr(trajectory, "coordinates", ()))
    n = len(trajectory.t)
    shapes = [np.shape(getattr(trajectory, k)) for k in ("x", "x_dot", "x_ddot")]
    if (have and have != want) or any(s != (n, len(want)) for s in shapes):
        raise TrajectoryError(
            f"robot '{robot.name}' has task coordinates {want} (end-effector frame "
            f"'{robot.task.frame}'), the trajectory has {have or [f'{s[1]} columns' for s in shapes[:1]]}: "
            f"give t and, per coordinate c, the columns c, vc, ac")


def _extrapolate(model: pin.Model, times: np.ndarray, qs: np.ndarray) -> np.ndarray:
    """Lagrange extrapolation of the last 2 or 3 configurations to times[-1].

    Done in the tangent space at the last configuration (pin.difference), so it
    also holds for joints whose configuration is not a vector space.
    """
    ts, target = times[:-1], times[-1]
    ys = [pin.difference(model, qs[-1], qi) for qi in qs]
    step = np.zeros(model.nv)
    for i, (ti, yi) in enumerate(zip(ts, ys)):
        L = np.prod([(target - tj) / (ti - tj) for j, tj in enumerate(ts) if j != i])
        step += L * yi
    return pin.integrate(model, qs[-1], step)


def track(robot: ParallelRobot, trajectory: TaskTrajectory, *, working_mode: str | None = None,
          analytic: bool = True,
          progress: Callable[..., object] | None = None) -> KinematicTrajectory:
    """Joint positions, velocities and accelerations along a task trajectory.

    Positions come from the robot's closed form when it declares one (and
    ``analytic``), else from Newton with continuation from the working mode; in both
    cases every sample's loop and task residual is checked (below 1e-12) and
    Newton repairs any sample that misses. Velocities and accelerations are then
    solved for all samples at once from ``[K; J_task]``.

    Args:
        trajectory: a :class:`~parallel_dyn.trajectories.base.TaskTrajectory` (t, x, x_dot, x_ddot).
        working_mode: name of the working mode (default: the robot's first).
        progress: optional callable(k) called after each sample's positions.
    Raises:
        TrajectoryError: the trajectory's coordinates are not the robot's task coordinates.
        UnreachableError: a sample is outside the workspace (with its distance).
        SingularityError: the path crosses a type I singularity (branch change).
    """
    q, checked = track_positions(robot, trajectory, working_mode=working_mode,
                                 analytic=analytic, progress=progress)
    return track_motion(robot, trajectory, q, checked=checked)


def track_positions(robot: ParallelRobot, trajectory, *, working_mode: str | None = None,
                    analytic: bool = True, progress=None) -> tuple[np.ndarray, bool]:
    """The positions step of :func:`track`: (q (n, nq), checked).

    With the closed form, q is its prediction and ``checked`` is False: the residual
    check and the Newton repair are :func:`track_motion`'s (sample by sample, so that
    a trajectory can be finished in slices). Without it, q is Newton's continuation,
    already checked.
    """
    require_robot(robot)
    require_trajectory(trajectory)
    require_callable("progress", progress)
    check_trajectory(robot, trajectory)
    model = robot.model
    mode = robot.working_mode(working_mode)
    t, x = np.asarray(trajectory.t, float), np.asarray(trajectory.x, float)
    n = len(t)
    predicted = None
    if analytic and robot.analytic_ik is not None:
        predicted = analytic_mod.inverse_kinematics(robot, x, working_mode)
    if predicted is not None and np.all(np.isfinite(predicted)):
        if progress is not None:
            progress(n - 1)
        return predicted, False
    q, start = np.zeros((n, model.nq)), 0
    fast = kernels.track_positions(model, robot.loops, robot.task, t, x, mode.q_guess,
                                   tol=POSITION_TOL, max_iter=30)
    if fast is not None:  # solved in C++ up to the first sample it misses (if any)
        q[:fast[1]], start = fast[0][:fast[1]], fast[1]
        if progress is not None and start:
            progress(start - 1)
    for k in range(start, n):
        if k == 0:
            guess = mode.q_guess
        elif k == 1:
            guess = q[0]
        else:  # polynomial extrapolation keeps Newton on the branch it follows
            guess = _extrapolate(model, t[max(k - 3, 0):k + 1], q[max(k - 3, 0):k])
        q[k] = _newton_sample(robot, k, float(t[k]), x[k], guess)
        if progress is not None:
            progress(k)
    return q, True


def _newton_sample(robot: ParallelRobot, k: int, tk: float, xk: np.ndarray,
                   guess: np.ndarray) -> np.ndarray:
    """Newton on sample k (time tk, task point xk) from guess; the errors name sample k."""
    qk, res, _ = _newton(robot, guess, True, xk, POSITION_TOL, 30)
    if res >= POSITION_TOL:
        dist, _ = distance_to_workspace(robot, xk, qk)
        if dist > 1e-9:
            raise UnreachableError(k, tk, dist, xk)
        raise SingularityError(
            f"inverse kinematics does not converge at {list(xk)} "
            f"(residual {res:.3e}): the point is on a type I singularity",
            sample=k, t=tk, kind="type I")
    return qk


def track_motion(robot: ParallelRobot, trajectory, q: np.ndarray, *, checked: bool,
                 start: int = 0, stop: int | None = None,
                 det_before: float | None = None,
                 check_crossings: bool = True) -> KinematicTrajectory:
    """The motion step of :func:`track` on the samples [start, stop) of a trajectory.

    Args:
        q: the positions of :func:`track_positions` for the whole trajectory, shape
            (n, nq); with ``checked`` False, the samples of the slice are checked and
            repaired here (in place).
        det_before: det [K; J_task] of sample start - 1 (the previous slice's last), so
            that a type I crossing between two slices is found as within one;
        check_crossings: False leaves the check of det's signs to the caller
            (:func:`check_type_one_crossings` on the whole trajectory's det).
    Every sample is computed alone: slices give the same bits as the whole.
    """
    model, m = robot.model, robot.loops.rows
    sampler = robot.frame_sampler
    stop = len(q) if stop is None else stop
    sl = slice(start, stop)
    t = np.asarray(trajectory.t, float)[sl]
    x = np.asarray(trajectory.x, float)[sl]
    x_dot, x_ddot = trajectory.x_dot[sl], trajectory.x_ddot[sl]
    n = len(t)
    qs = q[sl]
    fb = sampler.sample_positions(model, robot.data, qs)
    if not checked:
        res = np.linalg.norm(np.concatenate(
            [robot.loops.residual_batch(fb), robot.task.error_batch(fb, x)], axis=1), axis=1)
        bad = np.nonzero(~(res < POSITION_TOL))[0]
        for k in bad:
            qs[k] = _newton_sample(robot, start + int(k), float(t[k]), x[k], qs[k])
        if bad.size:
            fb = sampler.sample_positions(model, robot.data, qs)
    A = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
    square, v, lu = A.shape[1] == A.shape[2], None, None
    rhs_v = np.concatenate([np.zeros((n, m)), x_dot], axis=1)
    if square:  # one LU per sample for det A, the velocities and the accelerations
        try:
            lu, det_A = kernels.lu_factor(A, det=True)
            v = kernels.lu_solve_factored(lu, rhs_v)
        except np.linalg.LinAlgError:  # exactly singular: the checks below say where
            det_A = np.linalg.det(A)
    else:
        det_A = np.linalg.svd(A, compute_uv=False)[:, -1]
    if check_crossings:
        check_type_one_crossings(t, det_A, start=start, det_before=det_before)
    if v is None:
        v = batched_solve(A, rhs_v)
    sampler.sample_accelerations(model, robot.data, qs, v, fb)
    gam = robot.loops.drift_batch(fb)
    gt = robot.task.drift_batch(fb)
    rhs_a = np.concatenate([-gam, x_ddot - gt], axis=1)
    a = kernels.lu_solve_factored(lu, rhs_a) if lu is not None else batched_solve(A, rhs_a)
    return KinematicTrajectory(t, x, x_dot, x_ddot, qs, v, a, det_A, A, fb, lu)


def check_type_one_crossings(t: np.ndarray, det_A: np.ndarray, *, start: int = 0,
                             det_before: float | None = None) -> None:
    """SingularityError at the first sign change of det [K; J_task] between samples.

    Args:
        t, det_A: times [s] and dets of samples start, start + 1, ..., shape (n,);
        det_before: det of sample start - 1, if any.
    """
    signs = np.sign(det_A) if det_before is None else np.sign(np.concatenate([[det_before], det_A]))
    flips = np.nonzero(signs[1:] != signs[:-1])[0]
    if flips.size:
        k = int(flips[0]) + (1 if det_before is None else 0)  # in the slice
        raise SingularityError(
            "the trajectory crosses a type I singularity between samples "
            f"{start + k - 1} and {start + k}: the working mode would change", sample=start + k,
            t=float(t[k]), kind="type I", measure=float(det_A[k]))
