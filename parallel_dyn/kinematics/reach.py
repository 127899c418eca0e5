"""Where a robot can go from a working mode: the home configuration and a reach estimate.

The reach of a coordinate is found by a continuation sweep: starting at the working
mode's assembled configuration ("home"), the coordinate is stepped away from its
home value by growing steps (x1.5 each), each solved from the previous solution,
the other coordinates held, until a solve fails, the assembly branch changes (a
sign change of ``det [K; J]``, a type I singularity for task coordinates, type II
of the actuation set for joints), the matrix becomes nearly singular, or the cap is
reached; the last failing step is then bisected three times. The figures are lower
bounds of the true range along that axis (the sweep stops at the first obstacle)
and the trajectory builders size their figures as fractions of them.

Caps: twice the robot's bounding size for positions [m], pi/2 for rotations and
revolute joints [rad].
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import ParallelDynError
from ..model.robot import ParallelRobot
from ..trajectories.context import Reach, is_rotation
from .solvers import assemble, solve_actuated, solve_task

#: Growth factor of the sweep's steps, and its first step as a fraction of the cap.
GROWTH = 1.5
FIRST_STEP = 5e-3
BISECTIONS = 3
#: Largest configuration change of one accepted step [rad or m in the tangent space].
JUMP_LIMIT = 0.5
#: Smallest singular value, relative to the largest, that still counts as regular.
SINGULAR_RTOL = 1e-7


def home_configuration(robot: ParallelRobot, working_mode: str | None = None) -> np.ndarray:
    """The closed configuration of a working mode, shape (nq,): the inverse
    kinematics at its task point when it declares one, else its guess assembled."""
    mode = robot.working_mode(working_mode)
    if mode.task is not None:
        return solve_task(robot, mode.task, mode.q_guess)
    return assemble(robot, mode.q_guess)


def task_values(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    """Task coordinates of a configuration, shape (n_task,) [m, rad]."""
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, np.asarray(q)[None])
    return robot.task.value_batch(fb)[0]


def bounding_size(robot: ParallelRobot, q: np.ndarray) -> float:
    """Diagonal of the box around every joint origin and frame origin at q [m]."""
    pin.framesForwardKinematics(robot.model, robot.data, q)
    pts = [robot.data.oMi[j].translation for j in range(robot.model.njoints)]
    pts += [robot.data.oMf[f].translation for f in range(robot.model.nframes)]
    P = np.array(pts)
    return float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))


def _measure(A: np.ndarray) -> tuple[float, float]:
    """(sign of det A, smallest/largest singular value) of one stacked Jacobian."""
    sv = np.linalg.svd(A, compute_uv=False)
    sign = float(np.sign(np.linalg.det(A))) if A.shape[0] == A.shape[1] else 1.0
    return sign, float(sv[-1] / max(sv[0], 1e-300))


def _task_matrix(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[None])
    return np.vstack([robot.loops.jacobian_batch(fb)[0], robot.task.jacobian_batch(fb)[0]])


def _joint_matrix(robot: ParallelRobot, q: np.ndarray, S: np.ndarray) -> np.ndarray:
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q[None])
    return np.vstack([robot.loops.jacobian_batch(fb)[0], S])


def sweep(solve, matrix, model: pin.Model, q0: np.ndarray, cap: float) -> float:
    """Largest distance d <= cap such that every step on the way solved on q0's branch.

    Args:
        solve(d, q_guess) -> q: the configuration at distance d (raises on failure);
        matrix(q) -> the stacked Jacobian whose determinant sign marks the branch;
        q0: start, shape (nq,); cap: the largest distance tried.
    """
    sign0, _ = _measure(matrix(q0))

    def attempt(d, q_prev):
        try:
            q = solve(d, q_prev)
        except (ParallelDynError, np.linalg.LinAlgError, FloatingPointError):
            return None
        if not np.all(np.isfinite(q)) or \
                np.linalg.norm(pin.difference(model, q_prev, q)) > JUMP_LIMIT:
            return None
        sign, rel = _measure(matrix(q))
        return q if sign == sign0 and rel > SINGULAR_RTOL else None

    ok, q = 0.0, q0
    d = FIRST_STEP * cap
    while True:
        d = min(d, cap)
        q_new = attempt(d, q)
        if q_new is None:
            break
        ok, q = d, q_new
        if d >= cap:
            return cap
        d *= GROWTH
    lo, hi = ok, d
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        q_new = attempt(mid, q)
        if q_new is None:
            hi = mid
        else:
            lo, q = mid, q_new
    return lo


def _sweeps(x0: np.ndarray, solve_at, matrix, model, q0: np.ndarray, caps: np.ndarray):
    """How far each coordinate of ``x0`` (shape (k,)) moves down and up from it, the
    others held: one :func:`sweep` per coordinate and sign, up to ``caps`` (shape (k,)).

    ``solve_at(x, guess)`` is the configuration at coordinates x from a guess (raises on
    failure); ``matrix(q)`` the stacked Jacobian whose determinant sign marks the branch.
    Returns (minus, plus), shape (k,) each, in the coordinates' units.
    """
    minus, plus = np.zeros(len(x0)), np.zeros(len(x0))
    for i in range(len(x0)):
        for sgn, out in ((-1.0, minus), (1.0, plus)):
            def solve(d, guess, i=i, sgn=sgn):
                x = x0.copy()
                x[i] += sgn * d
                return solve_at(x, guess)
            out[i] = sweep(solve, matrix, model, q0, caps[i])
    return minus, plus


def task_reach(robot: ParallelRobot, working_mode: str | None = None, *,
               q_home: np.ndarray | None = None) -> Reach:
    """Reach of every task coordinate around a working mode (see the module docstring)."""
    q0 = home_configuration(robot, working_mode) if q_home is None else np.asarray(q_home, float)
    x0 = task_values(robot, q0)
    size = bounding_size(robot, q0)
    coords = tuple(robot.task.coordinates)
    caps = np.array([math.pi / 2 if is_rotation(c) else 2 * size for c in coords])
    minus, plus = _sweeps(x0, lambda x, guess: solve_task(robot, x, guess),
                          lambda q: _task_matrix(robot, q), robot.model, q0, caps)
    return Reach(coords, x0, minus, plus, caps, size,
                 "continuation sweep per task coordinate, the others held at home")


def joint_reach(robot: ParallelRobot, joints: tuple[str, ...], working_mode: str | None = None,
                *, q_home: np.ndarray | None = None) -> Reach:
    """Reach of every actuated joint of a (non-redundant) set around a working mode,
    the other joints of the set held (see the module docstring)."""
    model = robot.model
    q0 = home_configuration(robot, working_mode) if q_home is None else np.asarray(q_home, float)
    size = bounding_size(robot, q0)
    iq = [model.joints[robot.joint_id(j)].idx_q for j in joints]
    S = robot.selection(joints)
    prismatic = [robot.joint_kind(j) == "prismatic" for j in joints]
    caps = np.array([2 * size if p else math.pi / 2 for p in prismatic])
    qa0 = q0[iq]
    minus, plus = _sweeps(qa0, lambda qa, guess: solve_actuated(robot, qa, joints, guess),
                          lambda q: _joint_matrix(robot, q, S), model, q0, caps)
    return Reach(tuple(joints), qa0, minus, plus, caps, size,
                 "continuation sweep per actuated joint, the others of the set held")
