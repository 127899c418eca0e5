"""Type I and type II singularity measures for any actuation set (paper section 3.3).

With the loop Jacobian K (m, nv), the task Jacobian J_task (n_task, nv) and the
selection S (n_act, nv) of an actuation set:

- type I (inverse-kinematic, "det J_in = 0": a chain is stretched or folded, the
  workspace boundary): the joint rates are not determined by the task rates, i.e.
  ``A_I = [K; J_task]`` loses column rank. It does not depend on the actuation.
- type II (direct-kinematic, "det J_out = 0"): the joint rates are not determined
  by the actuated rates, i.e. ``A_II = [K; S]`` loses column rank; the actuators
  cannot resist some end-effector force. Redundant actuation adds rows to A_II.

For square matrices the determinant is reported (its sign tells the side); in
every case the smallest singular value divided by the largest (the inverse
condition number, in [0, 1], independent of units' scale only up to the mixing
of m and rad in the rows) is the measure that vanishes at the singularity.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .solvers import task_velocity_matrix, update_kinematics
from ..model.robot import ParallelRobot


@dataclass(frozen=True)
class SingularityMeasures:
    """Measures at one configuration.

    Attributes:
        type_I: sigma_min/sigma_max of [K; J_task]; det_I: its determinant (square) or NaN;
        type_II: {set name: sigma_min/sigma_max of [K; S]}; det_II: {set: det or NaN};
        conditioning: {set: inverse condition number of the actuated-rate map J_act =
        S G (n_act, dof)}, the kinematic conditioning index.
    """

    type_I: float
    det_I: float
    type_II: dict
    det_II: dict
    conditioning: dict


def _inv_cond(M: np.ndarray) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


def _det(M: np.ndarray) -> float:
    return float(np.linalg.det(M)) if M.shape[0] == M.shape[1] else float("nan")


def measures(robot: ParallelRobot, q: np.ndarray, sets=None) -> SingularityMeasures:
    """Type I / type II measures and conditioning at configuration q, shape (nq,).

    Args:
        sets: actuation set names (default: all of the robot's).
    """
    update_kinematics(robot, q)
    A = task_velocity_matrix(robot)
    m = robot.loops.rows
    K = A[:m]
    sets = list(robot.actuation_sets) if sets is None else list(sets)
    tI = _inv_cond(A)
    rhs = np.vstack([np.zeros((m, robot.dof)), np.eye(robot.dof)])
    G = np.linalg.lstsq(A, rhs, rcond=None)[0]
    t2, d2, cond = {}, {}, {}
    for s in sets:
        S = robot.selection(robot.actuation(s))
        B = np.vstack([K, S])
        t2[s] = _inv_cond(B)
        d2[s] = _det(B)
        cond[s] = _inv_cond(S @ G) if tI > 1e-12 else 0.0
    return SingularityMeasures(tI, _det(A), t2, d2, cond)


def along(robot: ParallelRobot, q_traj: np.ndarray, sets=None) -> dict:
    """Measures along a motion, q_traj shape (n, nq).

    Returns:
        {'type_I': (n,), 'type_II': {set: (n,)}, 'conditioning': {set: (n,)}}.
    """
    sets = list(robot.actuation_sets) if sets is None else list(sets)
    out = {"type_I": np.zeros(len(q_traj)), "type_II": {s: np.zeros(len(q_traj)) for s in sets},
           "conditioning": {s: np.zeros(len(q_traj)) for s in sets}}
    for k, q in enumerate(q_traj):
        m = measures(robot, q, sets)
        out["type_I"][k] = m.type_I
        for s in sets:
            out["type_II"][s][k] = m.type_II[s]
            out["conditioning"][s][k] = m.conditioning[s]
    return out
