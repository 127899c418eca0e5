"""Optional closed-form inverse kinematics (fast path and test oracle).

A robot declares one in robot.yaml under ``analytic_ik``. The only type so far is
``planar_rr_chains``: planar RR chains whose distal tips meet the end-effector
point (x, y), as in the paper's 3-RRR (eqs 5-6) and the 5-bar::

    analytic_ik:
      type: planar_rr_chains
      point_joints: [Px, Py]      # joints that equal (x, y), if any
      chains:
        - {proximal: A1, distal: B1, pivot: [0, 0.289], l1: 0.244, l2: 0.244, sign: 1}

The distal joint coordinate is relative: q_B = beta - alpha. The closed form never
replaces the generic solver: :func:`parallel_dyn.kinematics.solvers.track` uses it as the
predictor and the generic Newton still checks every sample.
"""
from __future__ import annotations

import numpy as np

from .robot import ParallelRobot

ANALYTIC_TYPES = ("planar_rr_chains",)


def rr_chain_angles(pivot, l1: float, l2: float, points: np.ndarray, sign: int):
    """Vectorised paper eqs (5)-(6) for one chain.

    Args:
        pivot: (x, y) [m]; l1, l2 [m]; points: end points [m], shape (n, 2); sign: +1/-1.
    Returns:
        (alpha, beta) [rad], each shape (n,); NaN where the point is out of reach.
    """
    d = points - np.asarray(pivot, float)
    dist = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (l1**2 + dist**2 - l2**2) / (2 * l1 * dist)
        alpha = np.arctan2(d[:, 1], d[:, 0]) + sign * np.arccos(c)
    beta = np.arctan2(d[:, 1] - l1 * np.sin(alpha), d[:, 0] - l1 * np.cos(alpha))
    return alpha, beta


def rr_chain_point(pivot, l1: float, l2: float, point, sign: int) -> tuple[float, float]:
    """Paper eqs (5)-(6) for one chain and one point: (alpha, beta) [rad].

    Raises:
        ValueError: the point is out of reach of the chain.
    """
    alpha, beta = rr_chain_angles(pivot, l1, l2, np.array([point[:2]], float), sign)
    if not np.isfinite(alpha[0]):
        raise ValueError(f"point {tuple(point)} is out of reach of the chain at {tuple(pivot)}")
    return float(alpha[0]), float(beta[0])


def wrap_angle(a: float) -> float:
    """An angle in (-pi, pi] [rad]."""
    return float(np.arctan2(np.sin(a), np.cos(a)))


def inverse_kinematics(robot: ParallelRobot, x: np.ndarray,
                       working_mode: str | None = None) -> np.ndarray | None:
    """Closed-form configurations for task points x, shape (n, n_task) -> (n, nq).

    Returns None when the robot has no closed form for this working mode.
    Rows are NaN where a point is out of reach.
    """
    spec = robot.analytic_ik
    if spec is None or spec.get("type") not in ANALYTIC_TYPES:
        return None
    first_mode = next(iter(robot.working_modes))
    if (working_mode or first_mode) != spec.get("working_mode", first_mode):
        return None
    mode = robot.working_mode(working_mode)
    x = np.atleast_2d(np.asarray(x, float))
    pts = x[:, :2]
    q = np.tile(mode.q_guess, (len(x), 1))
    model = robot.model
    for j, col in zip(spec.get("point_joints", []), range(2)):
        q[:, model.joints[robot.joint_id(j)].idx_q] = pts[:, col]
    for ch in spec["chains"]:
        alpha, beta = rr_chain_angles(ch["pivot"], ch["l1"], ch["l2"], pts, ch["sign"])
        ia = model.joints[robot.joint_id(ch["proximal"])].idx_q
        ib = model.joints[robot.joint_id(ch["distal"])].idx_q
        # keep the angles on the same 2*pi sheet as the working mode's guess
        q[:, ia] = alpha + 2 * np.pi * np.round((mode.q_guess[ia] - alpha) / (2 * np.pi))
        rel = np.arctan2(np.sin(beta - alpha), np.cos(beta - alpha))
        q[:, ib] = rel + 2 * np.pi * np.round((mode.q_guess[ib] - rel) / (2 * np.pi))
    return q
