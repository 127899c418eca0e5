"""Rotation offsets about a start orientation, in the task convention of parallel_dyn.

Task rotation coordinates are components of the rotation vector ``r = log3(R)``
[rad], while their velocities and accelerations are the world angular velocity and
acceleration (see :mod:`parallel_dyn.model.tasks`). A builder that moves rotation
coordinates by offsets ``y(t)`` (a rotation vector, world axes) therefore defines

    R(t) = exp3(y(t)) R0,   omega = Jl(y) y_dot,   alpha = d(omega)/dt

with Jl the left Jacobian of SO(3), ``Jl(y) = I + a(th) [y]x + b(th) [y]x^2``,
``a = (1 - cos th)/th^2``, ``b = (th - sin th)/th^3``, ``th = |y|``. When y keeps
a fixed direction (every planar robot, any single-axis motion), omega = y_dot and
alpha = y_ddot: the offsets add to the angle.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

_SERIES = 0.05  # below this angle [rad] the coefficients use their Taylor series


def _coefficients(th: np.ndarray):
    """a, b and ca = a'(th)/th, cb = b'(th)/th, shape th.shape."""
    small = th < _SERIES
    t = np.where(small, 1.0, th)
    c, s = np.cos(t), np.sin(t)
    a = np.where(small, 0.5 - th**2 / 24 + th**4 / 720, (1 - c) / t**2)
    b = np.where(small, 1 / 6 - th**2 / 120 + th**4 / 5040, (t - s) / t**3)
    ca = np.where(small, -1 / 12 + th**2 / 180 - th**4 / 6720, (t * s - 2 * (1 - c)) / t**4)
    cb = np.where(small, -1 / 60 + th**2 / 1260 - th**4 / 60480,
                  (1 - c) / t**4 - 3 * (t - s) / t**5)
    return a, b, ca, cb


def left_perturbation(r0: np.ndarray, y: np.ndarray, y_dot: np.ndarray, y_ddot: np.ndarray):
    """Rotation vectors, angular velocities and accelerations of R = exp3(y) exp3(r0).

    Args:
        r0: start rotation vector [rad], shape (3,);
        y, y_dot, y_ddot: offsets and their time derivatives, shape (n, 3)
            [rad, rad/s, rad/s^2].
    Returns:
        (r, omega, alpha), shapes (n, 3): ``r = log3(R)`` [rad], world angular
        velocity [rad/s] and acceleration [rad/s^2].
    """
    y, yd, ydd = (np.asarray(v, float) for v in (y, y_dot, y_ddot))
    R0 = pin.exp3(np.asarray(r0, float))
    r = np.array([pin.log3(pin.exp3(yk) @ R0) for yk in y]).reshape(len(y), 3)
    th = np.linalg.norm(y, axis=1)
    a, b, ca, cb = (v[:, None] for v in _coefficients(th))
    yxd = np.cross(y, yd)
    y_yxd = np.cross(y, yxd)
    omega = yd + a * yxd + b * y_yxd
    ydot_y = np.sum(y * yd, axis=1)[:, None]
    alpha = (ydd + ca * ydot_y * yxd + a * np.cross(y, ydd) + cb * ydot_y * y_yxd
             + b * (np.cross(yd, yxd) + np.cross(y, np.cross(y, ydd))))
    return r, omega, alpha


def vector_rates_to_angular(coordinates, x: np.ndarray, x_dot: np.ndarray,
                            x_ddot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations in the task convention from derivatives of x.

    Where ``x_dot, x_ddot`` are time derivatives of the coordinates themselves (a
    spline through a file's positions), the rotation columns of each frame are
    converted, ``R = exp3(r)`` with the frame's listed components of r (the others
    zero, as the task's own error function takes them), into world angular velocity
    and acceleration; position columns are returned unchanged.

    Args:
        coordinates: task coordinate names, shape (n_task,); x, x_dot, x_ddot: shape (n, n_task).
    Returns:
        (velocities, accelerations), shape (n, n_task) each.
    """
    from .context import coordinate_parts, is_rotation
    names = list(coordinates)
    xd, xdd = np.array(x_dot, float), np.array(x_ddot, float)
    groups: dict[str, dict[int, int]] = {}
    for i, c in enumerate(names):
        if is_rotation(c):
            prefix, base = coordinate_parts(c)
            groups.setdefault(prefix, {})["xyz".index(base[1])] = i
    n = len(x)
    for listed in groups.values():
        Y, Yd, Ydd = (np.zeros((n, 3)) for _ in range(3))
        for k, i in listed.items():
            Y[:, k], Yd[:, k], Ydd[:, k] = x[:, i], x_dot[:, i], x_ddot[:, i]
        _, w, al = left_perturbation(np.zeros(3), Y, Yd, Ydd)
        for k, i in listed.items():
            xd[:, i], xdd[:, i] = w[:, k], al[:, k]
    return xd, xdd
