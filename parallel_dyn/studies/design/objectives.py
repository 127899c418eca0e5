"""What a design study measures: objectives and constraints, their units and formulas.

Objectives (all SI; ``mode`` is a torque-distribution objective of
:mod:`parallel_dyn.dynamics.distribution`, the study's ``distribution`` by default):

======================  ======  ========  ===================================================
name                    unit    sense     value
======================  ======  ========  ===================================================
``peak_torque``         N*m     minimise  max over samples and actuators of abs(tau) (mode)
``rms_torque``          N*m     minimise  max over actuators of sqrt(mean over samples tau^2)
``peak_passive_force``  N       minimise  max over passive joints and samples of the
                                          reaction-force norm (summary.json's value)
``peak_power``          W       minimise  max over samples of sum_i abs(tau_i * qdot_i)
``energy``              J       minimise  integral over t of sum_i abs(tau_i * qdot_i)
                                          (trapezoids; no regeneration)
``conditioning``        -       maximise  worst (smallest) inverse condition number of the
                                          actuated-rate map S G over the motion, or over the
                                          region (``over: region``), for an actuation set
``moving_mass``         kg      minimise  sum of the masses of every body but the base
``cycle_time``          s       minimise  the time-optimal duration along the study's path
                                          (its geometry; :func:`parallel_dyn.time_optimal`)
                                          with every actuator of the set within +-effort
                                          [N*m] (``effort``; default the robot's limits),
                                          the mode picking the torques
======================  ======  ========  ===================================================

Constraints, each recorded as a *margin* (>= 0 when met):

- ``reachable`` (always on): every trajectory sample reachable in the working mode
  without crossing a type I singularity; margin 0, or minus the distance of the first
  unreachable sample to the workspace [m]. With a region, ``region`` is the fraction of
  its grid points reached minus 1.
- ``type_II: {min: B}``: the type II measure (sigma_min / sigma_max of [K; S], as in
  :mod:`parallel_dyn.kinematics.singularity`) stays above B along the motion (or over
  the region); margin = min measure - B.
- ``torque_limit: {effort: E}``: the torques of the mode stay within +-E [N*m];
  margin = E - peak torque. (A check of the chosen distribution, whose torques are
  computed without bounds; the robot's own robot.yaml limits, when it has some, are
  always imposed in the distribution as ``inverse-dynamics`` does.)

The measures along a motion are computed here for whole trajectories at once from the
stacked Jacobians ``A = [K; J_task]`` the tracking returns; the per-configuration
functions of :mod:`parallel_dyn.kinematics.singularity` compute the same numbers one
sample at a time (the tests compare them).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...dynamics.time_optimal import time_optimal
from ...kernels.python import inverse_condition
from ...kinematics.solvers import batched_solve

#: name -> (unit, sense (+1 minimise, -1 maximise), needs: 'trajectory', 'any' or 'none',
#: uses a distribution mode)
OBJECTIVE_INFO = {
    "peak_torque": ("N*m", 1, "trajectory", True),
    "rms_torque": ("N*m", 1, "trajectory", True),
    "peak_passive_force": ("N", 1, "trajectory", True),
    "peak_power": ("W", 1, "trajectory", True),
    "energy": ("J", 1, "trajectory", True),
    "conditioning": ("-", -1, "any", False),
    "moving_mass": ("kg", 1, "none", False),
    "cycle_time": ("s", 1, "trajectory", True),
}
CONSTRAINT_NAMES = ("reachable", "type_II", "torque_limit")


@dataclass(frozen=True)
class Objective:
    """One objective of a study.

    Attributes:
        label: its column name; name: a key of :data:`OBJECTIVE_INFO`;
        mode: distribution mode (torque objectives) or None; over: 'motion' or 'region';
        actuation: actuation set name, or None for the mode's set; effort: the
        per-actuator torque limit of ``cycle_time`` [N*m], None for the robot's limits.
    """

    label: str
    name: str
    mode: str | None = None
    over: str = "motion"
    actuation: str | None = None
    effort: float | None = None

    @property
    def unit(self) -> str:
        return OBJECTIVE_INFO[self.name][0]

    @property
    def sense(self) -> int:
        """+1 to minimise, -1 to maximise."""
        return OBJECTIVE_INFO[self.name][1]


@dataclass(frozen=True)
class Constraint:
    """One constraint of a study (besides reachability, always on).

    Attributes:
        label: margin column name (``margin_<label>``); name: 'type_II' or 'torque_limit';
        bound: the type II bound [-] or the effort limit [N*m]; mode: distribution mode
        (torque_limit); over: 'motion' or 'region' (type_II); actuation: set name or None.
    """

    label: str
    name: str
    bound: float
    mode: str | None = None
    over: str = "motion"
    actuation: str | None = None


def inverse_condition_batch(M: np.ndarray) -> np.ndarray:
    """sigma_min / sigma_max of each matrix of a stack, shape (n, r, c) -> (n,) (0 if null;
    NumPy's SVD, :func:`parallel_dyn.kernels.python.inverse_condition`)."""
    return inverse_condition(M)


def _type_II_of(robot, A: np.ndarray, joints) -> np.ndarray:
    """sigma_min / sigma_max of ``[K; S]`` for stacked ``A = [K; J_task]``, (k, r, nv) -> (k,)."""
    m = robot.loops.rows
    S = robot.selection(tuple(joints))
    B = np.concatenate([A[:, :m], np.broadcast_to(S, (len(A),) + S.shape)], axis=1)
    return inverse_condition_batch(B)


def type_II_along(robot, motion, joints) -> np.ndarray:
    """Type II measure of an actuation set along a tracked motion, shape (n,).

    sigma_min / sigma_max of ``[K; S]`` per sample (``K`` from the motion's stacked
    ``A``), the quantity of :func:`parallel_dyn.kinematics.singularity.measures`.
    """
    return _type_II_of(robot, motion.A, joints)


#: Relative and absolute slack on a screened lower bound before a sample is ruled out of
#: the minimum (for the rounding of the SVD's value, about 1e-15 of sigma_max).
_SCREEN_SLACK = (1e-6, 1e-12)
#: Multiple of eps * |B|_F^2 that bounds the error of the Gram matrix and of its
#: symmetric eigenvalues (r + p(n) eps in the textbook bounds; generous for n <= 64).
_GRAM_ERROR = 256.0


def type_II_lower_bound(robot, A: np.ndarray, joints) -> np.ndarray:
    """A rigorous lower bound on the type II measure of each sample, shape (n,), from
    the symmetric eigenvalues of the Gram matrix of ``B = [K; S]`` (about twice cheaper
    than its SVD, and tight: within 1e-12 for measures above 1e-6).

    The eigenvalues lambda of the computed Gram matrix are within
    ``delta = _GRAM_ERROR * eps * |B|_F^2`` of sigma^2 (Weyl's theorem with the errors of
    the product and of a backward-stable eigensolver), so that
    ``sigma_min / sigma_max >= sqrt(max(lambda_min - delta, 0) / (lambda_max + delta))``.
    """
    m = robot.loops.rows
    S = robot.selection(tuple(joints))
    B = np.concatenate([A[:, :m], np.broadcast_to(S, (len(A),) + S.shape)], axis=1)
    Bt = np.swapaxes(B, 1, 2)
    G = B @ Bt if B.shape[1] < B.shape[2] else Bt @ B  # the smaller one: min(r, c) values
    lam = np.linalg.eigvalsh(G)
    delta = _GRAM_ERROR * np.finfo(float).eps * np.einsum("kii->k", G)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.sqrt(np.maximum(lam[:, 0] - delta, 0.0) / (lam[:, -1] + delta))


def min_type_II_along(robot, motion, joints) -> float:
    """``type_II_along(robot, motion, joints).min()``, to the bit, from SVDs at few samples.

    The exact measure (NumPy's SVD, as in :func:`type_II_along`) is computed at the
    sample of the smallest lower bound (:func:`type_II_lower_bound`), m0, then at every
    sample whose bound (less a slack for the SVD's rounding) does not exceed m0: a
    sample whose bound is above m0 has a measure above m0, so the minimum is among those
    computed (along a smooth path, the few samples around it). A non-finite bound is
    computed.
    """
    rel, tiny = _SCREEN_SLACK
    bound = type_II_lower_bound(robot, motion.A, joints)
    lower = np.where(np.isfinite(bound), bound * (1.0 - rel) - tiny, -np.inf)
    k0 = int(np.argmin(lower))
    m0 = float(_type_II_of(robot, motion.A[[k0]], joints)[0])
    near = np.flatnonzero(lower <= m0)
    if not np.isfinite(m0) or near.size == 0:  # NaN in the motion: as type_II_along
        return float(type_II_along(robot, motion, joints).min())
    return float(_type_II_of(robot, motion.A[near], joints).min())


def conditioning_along(robot, motion, joints) -> np.ndarray:
    """Conditioning index of an actuation set along a tracked motion, shape (n,).

    The inverse condition number of ``S G`` with ``v = G x_dot`` (``A G = [0; I]``),
    as in :func:`parallel_dyn.kinematics.singularity.measures`.
    """
    n, m, dof = len(motion.t), robot.loops.rows, robot.dof
    rhs = np.zeros((n, motion.A.shape[1], dof))
    rhs[:, m:, :] = np.eye(dof)
    G = batched_solve(motion.A, rhs)
    iv = [robot.v_index(j) for j in joints]
    return inverse_condition_batch(G[:, iv, :])


def moving_mass(robot) -> float:
    """Sum of the masses of every body of the tree but the base [kg]."""
    return float(sum(robot.model.inertias[i].mass for i in range(1, robot.model.njoints)))


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def cycle_time(robot, motion, set_name: str, objective: Objective) -> float:
    """The time-optimal duration [s] along a tracked motion's path (its geometry) for an
    actuation set, within +-effort on every actuator (the robot's limits without one)."""
    limits = None if objective.effort is None else \
        {j: (-objective.effort, objective.effort) for j in robot.actuation(set_name)}
    return time_optimal(robot, motion, actuation=set_name, distribution=objective.mode,
                        torque_limits=limits).duration


def dynamic_objective(name: str, result) -> float:
    """A torque objective of an :class:`~parallel_dyn.dynamics.pipeline.InverseDynamicsResult`.

    ``peak_torque`` and ``peak_passive_force`` are the numbers of
    :func:`parallel_dyn.report.tables.peaks` (``inverse-dynamics``'s summary.json), to
    the bit (tests/test_design.py compares them).
    """
    return dynamic_objectives((name,), result)[name]


def dynamic_objectives(names, result) -> dict:
    """{name: value} of several torque objectives of one result, computing only what
    they need, once: the joint wrenches (one product for every passive joint, not one
    per joint as ``result.joint_force`` does) only for ``peak_passive_force``, the
    power only for ``peak_power`` and ``energy``.

    Raises:
        KeyError: an unknown name.
    """
    tau = result.tau
    out, power = {}, None
    for name in names:
        if name == "peak_torque":  # as tables.peaks: per joint, then over joints
            out[name] = float(np.abs(tau).max(axis=0).max())
        elif name == "peak_passive_force":
            if result.passive_joints:
                W = result.joint_wrenches
                out[name] = max(float(np.linalg.norm(
                    W[:, result.dynamics.joint_index(j), :3], axis=1).max())
                    for j in result.passive_joints)
            else:
                out[name] = 0.0
        elif name == "rms_torque":
            out[name] = float(np.sqrt(np.mean(tau**2, axis=0)).max())
        elif name in ("peak_power", "energy"):
            if power is None:
                power = np.abs(tau * result.dynamics.actuated_rates).sum(axis=1)
            out[name] = float(power.max()) if name == "peak_power" else _trapezoid(power, result.t)
        else:
            raise KeyError(name)
    return out
