"""Roll-pitch-yaw coordinates of a frame's orientation, vectorised over samples.

Task rotation coordinates ``rx, ry, rz`` are the roll, pitch and yaw of the frame's
orientation relative to a reference orientation R_ref (default: the world axes)::

    R_ref^T R = Rz(rz) Ry(ry) Rx(rx)          (URDF's convention, Pinocchio's rpy)

so every subset of them is a function of q with an exact derivative. With omega the
frame's angular velocity in world axes and ``E(rpy)`` Pinocchio's
``computeRpyJacobian(rpy, WORLD)`` (``omega_ref = E rpy_dot``, omega_ref the angular
velocity in the reference's axes, ``R_ref^T omega``)::

    rpy_dot  = E^-1 R_ref^T omega
    rpy_ddot = E^-1 (R_ref^T omega_dot - E_dot rpy_dot)

``E_dot`` is Pinocchio's ``computeRpyJacobianTimeDerivative(rpy, rpy_dot, WORLD)``. The
functions below are the same closed forms written for stacks of samples (a test
compares them with Pinocchio's).

Singularity: E is singular at pitch ``ry = +-pi/2`` (gimbal lock: roll and yaw turn
about the same axis). :func:`inverse_rpy_jacobian` raises
:class:`~parallel_dyn.errors.TaskSingularityError` when ``|cos ry|`` falls below
:data:`GIMBAL_LOCK_COS` (pitch within 0.06 degree of +-90); choose a reference
orientation that keeps the motion away from it. Ranges: roll and yaw in (-pi, pi]
(errors are wrapped), pitch in [-pi/2, pi/2]. For a rotation about one fixed axis
(planar mechanisms) the coordinate of that axis is the rotation angle.
"""
from __future__ import annotations

import numpy as np

from ..errors import TaskSingularityError

#: Smallest |cos(pitch)| accepted before the roll-pitch-yaw Jacobian counts as singular.
GIMBAL_LOCK_COS = 1e-6


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) [rad] of rotations, shape (n, 3, 3) -> (n, 3).

    ``R = Rz(yaw) Ry(pitch) Rx(roll)``; pitch from atan2(-R20, hypot(R00, R10)), so it
    stays accurate near +-pi/2 (where roll and yaw are then split arbitrarily).
    """
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = np.arctan2(-R[:, 2, 0], np.hypot(R[:, 0, 0], R[:, 1, 0]))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.stack([roll, pitch, yaw], axis=1)


def rpy_jacobian(rpy: np.ndarray) -> np.ndarray:
    """E(rpy), shape (n, 3) -> (n, 3, 3): the angular velocity in the parent (reference)
    axes is ``E rpy_dot`` (Pinocchio's computeRpyJacobian with WORLD)."""
    p, y = rpy[:, 1], rpy[:, 2]
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    E = np.zeros((len(rpy), 3, 3))
    E[:, 0, 0], E[:, 0, 1] = cy * cp, -sy
    E[:, 1, 0], E[:, 1, 1] = sy * cp, cy
    E[:, 2, 0], E[:, 2, 2] = -sp, 1.0
    return E


def inverse_rpy_jacobian(rpy: np.ndarray, *, frame: str = "") -> np.ndarray:
    """E(rpy)^-1, shape (n, 3) -> (n, 3, 3).

    Raises:
        TaskSingularityError: a sample is at gimbal lock (|cos pitch| < GIMBAL_LOCK_COS).
    """
    p, y = rpy[:, 1], rpy[:, 2]
    cp = np.cos(p)
    bad = np.nonzero(np.abs(cp) < GIMBAL_LOCK_COS)[0]
    if bad.size:
        k = int(bad[0])
        raise TaskSingularityError(frame, k, float(p[k]))
    tp, cy, sy = np.tan(p), np.cos(y), np.sin(y)
    Ei = np.zeros((len(rpy), 3, 3))
    Ei[:, 0, 0], Ei[:, 0, 1] = cy / cp, sy / cp
    Ei[:, 1, 0], Ei[:, 1, 1] = -sy, cy
    Ei[:, 2, 0], Ei[:, 2, 1], Ei[:, 2, 2] = cy * tp, sy * tp, 1.0
    return Ei


def rpy_jacobian_derivative(rpy: np.ndarray, rpy_dot: np.ndarray) -> np.ndarray:
    """dE/dt along rpy_dot, shapes (n, 3), (n, 3) -> (n, 3, 3) (Pinocchio's
    computeRpyJacobianTimeDerivative with WORLD)."""
    p, y = rpy[:, 1], rpy[:, 2]
    dp, dy = rpy_dot[:, 1], rpy_dot[:, 2]
    cp, sp, cy, sy = np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    D = np.zeros((len(rpy), 3, 3))
    D[:, 0, 0] = -sy * cp * dy - cy * sp * dp
    D[:, 0, 1] = -cy * dy
    D[:, 1, 0] = cy * cp * dy - sy * sp * dp
    D[:, 1, 1] = -sy * dy
    D[:, 2, 0] = -cp * dp
    return D


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles in (-pi, pi] [rad], any shape."""
    return np.arctan2(np.sin(a), np.cos(a))
