"""Excitation motions: a periodic finite Fourier series in actuated-joint space that
minimises the condition number of the base regressor.

Each joint i of the robot's non-redundant set moves as (Swevers' finite Fourier series,
period T = 1 / f, L harmonics)::

    q_i(t) = q0_i + sum_l a_il sin(2 pi l f t) + b_il (cos(2 pi l f t) - 1)

from the working mode's home q0 (so it starts there). With every coefficient bounded by
``REACH_FRACTION * reach_i / (3 L)`` (``reach_i`` the joint's reach from home, the
smaller of both sides, :func:`parallel_dyn.kinematics.reach.joint_reach`), the motion
stays within that fraction of the reach by construction. A candidate whose loops do
not close, that crosses a type II singularity of the set (sign of ``det [K; S]``), or
comes within ``SINGULAR_MARGIN`` of one (smallest over largest singular value of N) is
rejected (a large cost). The cost is ``log10 cond`` of the column-scaled base regressor
at ``eval_samples`` samples per period, minimised by SciPy's bounded Powell method
from the best of ``starts`` random starts, within ``max_evaluations``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ..errors import ParallelDynError
from ..kinematics.motions import joint_space_motion
from ..kinematics.reach import home_configuration
from ..kinematics.solvers import KinematicTrajectory
from ..model.robot import ParallelRobot
from ..validation import check_int, check_number
from .base import BaseParameters, base_parameters, cached_joint_reach
from .estimate import scaled_cond
from .regressor import regressor

#: Fraction of each joint's reach the motion may use.
REACH_FRACTION = 0.7
#: Smallest singular value of N relative to its largest along an accepted motion.
SINGULAR_MARGIN = 1e-2
#: Cost of a rejected candidate.
REJECTED = 1e3


@dataclass
class Excitation:
    """An optimised excitation motion.

    Attributes:
        joints: the driving joints (non-redundant set); q0: home positions (k,);
        frequency_hz: f; harmonics: L; a, b: coefficients, shape (k, L) [rad or m];
        cond: condition number reached; cond_start: that of the best random start;
        evaluations: cost evaluations made.
    """

    joints: tuple[str, ...]
    q0: np.ndarray
    frequency_hz: float
    harmonics: int
    a: np.ndarray
    b: np.ndarray
    cond: float
    cond_start: float
    evaluations: int

    def joint_motion(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, v, a) of the driving joints at times t (n,): each shape (n, k)."""
        return fourier(t, self.q0, self.a, self.b, self.frequency_hz)


def fourier(t, q0, a, b, f):
    """The series of the module docstring and its two derivatives, shapes (n, k)."""
    t = np.asarray(t, float)[:, None, None]
    w = 2 * np.pi * f * np.arange(1, a.shape[1] + 1)[None, None, :]
    s, c = np.sin(w * t), np.cos(w * t)
    q = q0 + np.sum(a * s + b * (c - 1), axis=2)
    v = np.sum(w * (a * c - b * s), axis=2)
    acc = np.sum(-w ** 2 * (a * s + b * c), axis=2)
    return q, v, acc


def closed_motion(robot: ParallelRobot, t, q, v, a, joints, q_home) -> KinematicTrajectory:
    """The closed-loop motion the driving joints give (joint_space_motion)."""
    return joint_space_motion(robot, t, q, v, a, joints, q_start=q_home)


def excite(robot: ParallelRobot, *, harmonics: int = 3, frequency_hz: float = 0.5,
           eval_samples: int = 48, starts: int = 8, max_evaluations: int = 200,
           seed: int = 0, working_mode: str | None = None,
           base: BaseParameters | None = None, progress=None) -> Excitation:
    """Optimise an excitation motion (module docstring).

    Args:
        harmonics: L; frequency_hz: the fundamental f [Hz] (period 1/f);
        eval_samples: samples per period the cost evaluates; starts: random starts;
        max_evaluations: most cost evaluations of the local search (bounded iterations);
        seed: the random starts' seed; base: base parameters (default: computed).
    Raises:
        ParallelDynError: no start closes the loops away from a singularity.
    """
    check_int("harmonics", harmonics, minimum=1, maximum=20)
    check_number("frequency_hz", frequency_hz, positive=True)
    check_int("eval_samples", eval_samples, minimum=8)
    check_int("starts", starts, minimum=1)
    check_int("max_evaluations", max_evaluations, minimum=0)
    joints = robot.actuation(robot.actuation_name("non_redundant"))
    q_home, reach = cached_joint_reach(robot, joints, working_mode)
    q0 = reach.home
    bound = REACH_FRACTION * np.minimum(reach.minus, reach.plus) / (3 * harmonics)
    if not np.all(bound > 0):
        raise ParallelDynError(f"robot '{robot.name}': joints {list(joints)} have no reach "
                               f"from the working mode ({reach.minus}, {reach.plus})")
    bp = base if base is not None else base_parameters(robot, working_mode=working_mode)
    t = np.arange(eval_samples) / (eval_samples * frequency_hz)
    k = len(joints)
    ub = np.tile(bound[:, None], (1, 2 * harmonics)).reshape(-1)
    count = [0]

    def unpack(x):
        x = x.reshape(k, 2 * harmonics)
        return x[:, :harmonics], x[:, harmonics:]

    def cost(x):
        count[0] += 1
        if progress is not None:
            progress()
        a, b = unpack(np.clip(x, -ub, ub))
        q, v, acc = fourier(t, q0, a, b, frequency_hz)
        try:
            motion = closed_motion(robot, t, q, v, acc, joints, q_home)
        except (ParallelDynError, np.linalg.LinAlgError):
            return REJECTED
        reg = regressor(robot, motion, joints)
        sv = np.linalg.svd(reg.N, compute_uv=False)
        if np.min(sv[:, -1] / sv[:, 0]) < SINGULAR_MARGIN:
            return REJECTED
        c = scaled_cond(bp.base_columns(reg.W).reshape(-1, bp.rank))
        return float(np.log10(c)) if np.isfinite(c) else REJECTED

    rng = np.random.default_rng(seed)
    cands = [rng.uniform(-ub, ub) * 0.7 for _ in range(starts)]
    costs = [cost(x) for x in cands]
    best = int(np.argmin(costs))
    if costs[best] >= REJECTED:
        raise ParallelDynError(f"robot '{robot.name}': none of {starts} random excitation "
                               "starts closes the loops away from singularities; lower the "
                               "amplitude (fewer harmonics) or change the working mode")
    x0, c0 = cands[best], costs[best]
    x = x0
    if max_evaluations > 0:
        res = minimize(cost, x0, method="Powell", bounds=list(zip(-ub, ub)),
                       options={"maxfev": max_evaluations, "xtol": 1e-3, "ftol": 1e-4})
        if res.fun < c0:
            x = np.clip(res.x, -ub, ub)
    a, b = unpack(x)
    return Excitation(tuple(joints), q0, float(frequency_hz), harmonics, a, b,
                      float(10 ** min(cost(x), c0)), float(10 ** c0), count[0])


def excitation_motion(robot: ParallelRobot, exc: Excitation, *, periods: int = 2,
                      rate_hz: float = 200.0, working_mode: str | None = None) -> KinematicTrajectory:
    """The closed motion of an excitation over ``periods`` periods at ``rate_hz``."""
    n = int(round(periods * rate_hz / exc.frequency_hz)) + 1
    t = np.arange(n) / rate_hz
    q, v, a = exc.joint_motion(t)
    return closed_motion(robot, t, q, v, a, exc.joints, home_configuration(robot, working_mode))
