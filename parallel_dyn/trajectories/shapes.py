"""Figures in a few coordinates, as offsets from a start point, with exact derivatives.

Pure functions of time: each returns ``(y, y_dot, y_ddot)``, shapes (n, k), for the k
coordinates that move (metres or radians alike), starting at zero offset at t = 0
and at rest (see :mod:`parallel_dyn.trajectories.timing`). The builders of
:mod:`parallel_dyn.trajectories.builders` place them around a robot's working mode.
"""
from __future__ import annotations

import numpy as np

from ..errors import TrajectoryError
from .timing import quintic_blend, there_and_back


def _as_rows(values, k: int, what: str) -> np.ndarray:
    arr = np.asarray(values, float).reshape(-1)
    if arr.size == 1:
        arr = np.full(k, float(arr[0]))
    if arr.shape != (k,) or not np.all(np.isfinite(arr)):
        raise TrajectoryError(f"{what} needs {k} finite value(s), got {list(np.atleast_1d(values))}")
    return arr


def lissajous(t: np.ndarray, duration: float, amplitudes, frequencies, phases):
    """``y_i = A_i (sin(n_i theta + phi_i) - sin(phi_i))`` with ``theta = 2 pi s(t/T)``.

    A closed figure (theta runs once over [0, 2 pi] with the rest-to-rest quintic s),
    starting and ending at zero offset, at rest.

    Args:
        t: times [s], shape (n,); duration: T [s];
        amplitudes: A_i [m or rad], shape (k,); frequencies: n_i (whole numbers keep
            the figure closed), shape (k,); phases: phi_i [rad], shape (k,).
    Returns:
        (y, y_dot, y_ddot), shapes (n, k) [m, m/s, m/s^2 or rad, rad/s, rad/s^2].
    """
    A = np.atleast_1d(np.asarray(amplitudes, float))
    k = len(A)
    nf = _as_rows(frequencies, k, "frequencies")
    ph = _as_rows(phases, k, "phases")
    s, ds, dds = quintic_blend(np.asarray(t, float) / duration)
    th = 2 * np.pi * s
    th_d = 2 * np.pi * ds / duration
    th_dd = 2 * np.pi * dds / duration**2
    arg = th[:, None] * nf + ph
    sin, cos = np.sin(arg), np.cos(arg)
    y = A * (sin - np.sin(ph))
    y_d = A * nf * cos * th_d[:, None]
    y_dd = -A * nf**2 * sin * (th_d**2)[:, None] + A * nf * cos * th_dd[:, None]
    return y, y_d, y_dd


def circle(t: np.ndarray, duration: float, radius) -> tuple:
    """A circle through the start point, counter-clockwise in the (first, second)
    coordinates: ``y = r (cos theta - 1, sin theta)``; ``radius`` [m or rad], one
    value or one per coordinate (an ellipse when they differ)."""
    r = _as_rows(radius, 2, "radius")
    return lissajous(t, duration, r, (1, 1), (np.pi / 2, 0.0))


def line(t: np.ndarray, duration: float, lengths, *, back: bool = True) -> tuple:
    """A straight line of offsets ``lengths`` (shape (k,)) [m or rad] from the start.

    With ``back`` the motion goes there on [0, T/2] and back on [T/2, T]; otherwise
    it goes there once on [0, T]. Rest-to-rest quintic timing either way.
    """
    L = np.atleast_1d(np.asarray(lengths, float))
    u = np.asarray(t, float) / duration
    b, db, ddb = there_and_back(u) if back else quintic_blend(u)
    return (b[:, None] * L, (db / duration)[:, None] * L, (ddb / duration**2)[:, None] * L)


def waypoints(t: np.ndarray, duration: float, points, times=None) -> tuple:
    """Rest-to-rest quintic segments from the start (zero offset) through ``points``.

    Args:
        points: offsets of the waypoints visited after the start, shape (p, k)
            [m or rad]; the motion stops (zero velocity and acceleration) at each.
        times: arrival time at each waypoint [s], shape (p,), increasing, the last
            equal to ``duration`` (default: evenly spaced).
    Returns:
        (y, y_dot, y_ddot), shapes (n, k).
    """
    P = np.asarray(points, float)
    if P.ndim != 2 or len(P) < 1 or not np.all(np.isfinite(P)):
        raise TrajectoryError(f"waypoints need a list of points, each a list of finite offsets; "
                              f"got {points!r}")
    P = np.vstack([np.zeros((1, P.shape[1])), P])
    if times is None:
        knots = np.linspace(0.0, duration, len(P))
    else:
        knots = np.concatenate([[0.0], np.asarray(times, float)])
        if len(knots) != len(P) or np.any(np.diff(knots) <= 0) or \
                not np.isclose(knots[-1], duration, rtol=1e-12, atol=0):
            raise TrajectoryError(f"waypoint times must be {len(P) - 1} increasing values ending "
                                  f"at the duration {duration} s, got {list(times)}")
    t = np.asarray(t, float)
    seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(P) - 2)
    dt = knots[seg + 1] - knots[seg]
    s, ds, dds = quintic_blend(np.clip((t - knots[seg]) / dt, 0.0, 1.0))
    D = P[seg + 1] - P[seg]
    return (P[seg] + s[:, None] * D, (ds / dt)[:, None] * D, (dds / dt**2)[:, None] * D)
