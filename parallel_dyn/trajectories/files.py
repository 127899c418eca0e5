"""Trajectory CSV files with or without derivatives, checked against their positions.

A file holds ``t`` [s] and, per task coordinate ``c``, the column ``c`` [m or rad],
optionally with ``vc`` and ``ac`` (its velocity and acceleration: the time derivatives
of the coordinate, rotation coordinates included, as everywhere in parallel_dyn):

- positions only: an interpolating spline (degree 5 by default, SciPy's
  ``make_interp_spline``) gives the velocities and accelerations;
- positions with derivatives: the derivatives are checked against the positions
  before use. The velocities must agree with the spline derivative of the
  positions, and the accelerations with the spline derivative of the velocities, at
  every sample, within ``RTOL`` of the column's largest magnitude plus a few times
  the spline's own error there (estimated by the difference between the degree-5
  and degree-3 derivatives). The first sample where they disagree is named. A file
  sampled too coarsely for the check to mean anything is refused as such. A sample the
  spline comparison refuses is accepted when the samples around it are those of a
  motion smooth between samples whose acceleration jumps at them (a bang-bang law:
  :func:`piecewise_residual`).

``derivatives='trust'`` (``--trust-derivatives``) takes a file's derivatives as they are.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import TrajectoryError
from ..fileio import read_time_table
from ..tolerances import COLUMN_SCALE_FLOOR
from .base import TaskTrajectory, header_coordinates

#: Relative tolerance of the derivative check (of each column's largest magnitude) [-].
RTOL = 1e-3
#: Safety factor on the estimated spline error [-].
ESTIMATE_FACTOR = 4.0
#: Largest estimated spline error, relative to the column's scale, for a meaningful check [-].
COARSE_LIMIT = 1e-2
TRUST_HINT = "pass --trust-derivatives (derivatives=trust) to use them unchecked"


def _spline_derivatives(t: np.ndarray, y: np.ndarray, degree: int, rest: bool = False,
                        order: int = 2) -> list[np.ndarray]:
    """Derivatives 1..order of the interpolating spline of y (n, k) at t."""
    from scipy.interpolate import make_interp_spline  # deferred: SciPy, rates of a CSV only
    bc = None
    if rest:
        zero = np.zeros(y.shape[1])
        ends = [(1, zero), (2, zero)] if degree == 5 else [(1, zero)]
        bc = (ends, ends)
    spl = make_interp_spline(t, y, k=degree, bc_type=bc)
    return [spl.derivative(m)(t) for m in range(1, order + 1)]


def spline_trajectory(t: np.ndarray, x: np.ndarray, coordinates, *, degree: int = 5,
                      rest: bool = False) -> TaskTrajectory:
    """Velocities and accelerations of sampled positions by an interpolating spline.

    Args:
        t: [s], shape (n,); x: positions, shape (n, n_task) [m, rad];
        degree: 3 (cubic) or 5 (quintic, the default: continuous accelerations and jerk);
        rest: impose zero velocity (and, for degree 5, acceleration) at both ends.
    Raises:
        TrajectoryError: a degree other than 3 or 5, or too few samples for it.
    """
    if degree not in (3, 5):
        raise TrajectoryError(f"spline degree must be 3 or 5, got {degree}")
    need = degree + 1 - (2 if rest and degree == 5 else 1 if rest else 0)
    if len(t) < max(need, 2):
        raise TrajectoryError(f"a degree-{degree} spline needs at least {need} samples, the "
                              f"trajectory has {len(t)}")
    xd, xdd = _spline_derivatives(t, x, degree, rest)
    return TaskTrajectory(t, x, xd, xdd, tuple(coordinates))


def _window_max(a: np.ndarray, half: int = 2) -> np.ndarray:
    out = a.copy()
    for s in range(1, half + 1):
        out[s:] = np.maximum(out[s:], a[:-s])
        out[:-s] = np.maximum(out[:-s], a[s:])
    return out


def _references(t: np.ndarray, y: np.ndarray, convert=None):
    """Degree-5 and degree-3 spline derivatives of y (n, k); ``convert(y, d1, d2)`` maps
    them to the task convention (angular rates) when given."""
    out = []
    for degree in (5, 3):
        d1, d2 = _spline_derivatives(t, y, degree, order=2)
        out.append(convert(y, d1, d2)[0] if convert is not None else d1)
    return out


def derivative_mismatch(t: np.ndarray, y: np.ndarray, dy: np.ndarray, *, rtol: float = RTOL,
                        convert=None, accept: np.ndarray | None = None):
    """Where ``dy`` disagrees with the spline derivative of ``y`` (all shape (n, k)),
    except where ``accept`` (n, k) of bool is true.

    Returns:
        (first bad (sample, column) or None, reference (n, k), tolerance (n, k),
        first (sample, column) where the spline is too uncertain to decide, or None).
    """
    d5, d3 = _references(t, y, convert)
    flat = np.ptp(y, axis=0) == 0  # a coordinate that does not move: its derivative is 0
    d5[:, flat] = 0.0
    d3[:, flat] = 0.0
    est = _window_max(np.abs(d5 - d3))
    scale = np.maximum(np.abs(d5).max(axis=0), np.abs(dy).max(axis=0))
    # a column that does not move is judged on the scale of those that do (its own
    # scale is rounding noise); a trajectory where nothing moves, on 1
    scale = np.maximum(scale, COLUMN_SCALE_FLOOR * scale.max(initial=0.0))
    scale = np.where(scale > 0, scale, 1.0)
    tol = rtol * scale + ESTIMATE_FACTOR * est
    wrong, uncertain = np.abs(dy - d5) > tol, est > COARSE_LIMIT * scale
    if accept is not None:
        wrong, uncertain = wrong & ~accept, uncertain & ~accept
    bad, coarse = np.argwhere(wrong), np.argwhere(uncertain)
    return (tuple(bad[0]) if bad.size else None, d5, tol,
            tuple(coarse[0]) if coarse.size else None)


#: A step between two samples this many times the column's median step is a jump.
JUMP_FACTOR = 20.0


def _jump(y: np.ndarray):
    """(j, step, ratio) of the largest step y[j] -> y[j+1] of a column when it is a jump
    (:data:`JUMP_FACTOR` times the median step: a spline rings far around one), else None."""
    steps = np.abs(np.diff(y))
    if not steps.size:
        return None
    j = int(np.argmax(steps))
    typical = float(np.median(steps))
    if steps[j] > 0 and steps[j] > JUMP_FACTOR * typical:
        return j, float(steps[j]), float(steps[j] / typical) if typical > 0 else float("inf")
    return None


def piecewise_residual(t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, *,
                       rtol: float = RTOL) -> tuple[np.ndarray, np.ndarray]:
    """How far samples are from a motion smooth between them whose acceleration may
    jump at them, ``a`` being the acceleration just after each sample.

    On an interval of length h, Taylor's formula to the snap S gives
    ``v_{k+1} - v_k = h a_k + h^2/2 j + h^3/6 S`` and
    ``x_{k+1} - x_k = h v_k + h^2/2 a_k + h^3/6 j + h^4/24 S`` (j the jerk at t_k^+):
    the first gives the jerk the velocities imply, and the residual of the second,
    ``E_k = x_{k+1} - x_k - h (2 v_k + v_{k+1})/3 - h^2 a_k/6 = -h^4 S/72``, vanishes
    to fourth order for any such motion, whatever its jumps at the samples. S is
    estimated by the change of the implied jerk between neighbouring intervals (a
    jump's own effect cancels: each interval's jerk is implied by its own ends).

    Args:
        t: [s], shape (n,); x, v, a: positions, velocities, accelerations, shape (n, k).
    Returns:
        (E, tolerance), shape (n - 1, k) [m or rad]: the tolerance is
        ``h^2/6 rtol A`` (an acceleration error of ``rtol`` times the column's largest
        acceleration A, the smooth check's own tolerance), plus
        ``ESTIMATE_FACTOR h^4 S_est / 72`` (S_est the largest change within two intervals) and the rounding of the positions. A wrong
        acceleration (error e) moves E by ``h^2 e / 6`` and the snap term by at most
        ``h^2 e / 9`` (``ESTIMATE_FACTOR`` = 4); a wrong velocity (error d), E by
        ``2 h d / 3`` and the snap term by at most ``4 h d / 9``: both are caught beyond
        the relative tolerance.
    """
    h = np.diff(t)[:, None]
    jerk = 2.0 * (np.diff(v, axis=0) - h * a[:-1]) / h**2
    E = np.diff(x, axis=0) - h * (2.0 * v[:-1] + v[1:]) / 3.0 - h**2 * a[:-1] / 6.0
    if len(h) > 1:
        dj = np.abs(np.diff(jerk, axis=0)) / (0.5 * (h[1:] + h[:-1]))
        snap = _window_max(np.maximum(np.vstack([dj[:1], dj]), np.vstack([dj, dj[-1:]])))
    else:
        snap = np.zeros_like(E)
    eps = np.finfo(float).eps
    rounding = 64 * eps * (np.abs(x[1:]) + np.abs(x[:-1]) + h * (np.abs(v[1:]) + np.abs(v[:-1]))
                           + h**2 * np.abs(a[:-1]))
    scale = np.abs(a).max(axis=0)
    scale = np.maximum(scale, COLUMN_SCALE_FLOOR * scale.max(initial=0.0))
    return E, (h**2 / 6.0 * rtol * scale + ESTIMATE_FACTOR * h**4 * snap / 72.0 + rounding)


def piecewise_consistent(t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray, *,
                         rtol: float = RTOL) -> np.ndarray:
    """Per sample, shape (n, k) of bool: both intervals beside it pass
    :func:`piecewise_residual` (the last sample's acceleration, which starts no
    interval, is not constrained by it)."""
    E, tol = piecewise_residual(t, x, v, a, rtol=rtol)
    ok = np.abs(E) <= tol
    return np.vstack([ok[:1], ok[:-1] & ok[1:], ok[-1:]]) if len(ok) > 1 else \
        np.vstack([ok, ok])


def check_derivatives(path, traj: TaskTrajectory, *, rtol: float = RTOL) -> None:
    """Raise TrajectoryError at the first sample where v or a contradicts the positions.

    Velocities are compared with the spline derivative of the positions, and
    accelerations with the spline derivative of the velocities (rotation coordinates
    too: their rates are their time derivatives). A sample where the splines disagree
    is still accepted when the samples around it are those of a motion whose
    acceleration jumps there (:func:`piecewise_consistent`: a bang-bang law such as
    ``time-optimal``'s, whose acceleration is given just after each sample).
    """
    t, coords = traj.t, list(traj.coordinates)
    if len(t) < 6:
        raise TrajectoryError(f"trajectory {path}: {len(t)} samples are too few to check its "
                              f"derivatives (at least 6); {TRUST_HINT}")
    jumps = piecewise_consistent(t, traj.x, traj.x_dot, traj.x_ddot, rtol=rtol)
    E, etol = piecewise_residual(t, traj.x, traj.x_dot, traj.x_ddot, rtol=rtol)

    def piecewise_note(k: int, c: int) -> str:
        i = max(0, min(k - 1, len(E) - 1))
        i = i if abs(E[i, c]) > etol[i, c] or i + 1 >= len(E) else i + 1
        return (f"nor are the samples around it those of a motion smooth between samples "
                f"whose acceleration jumps at them (over samples {i} to {i + 1}: residual "
                f"{E[i, c]:.3g}, tolerance {etol[i, c]:.3g})")
    for what, of, y, dy, conv in (("velocities", "positions", traj.x, traj.x_dot, None),
                                  ("accelerations", "velocities", traj.x_dot, traj.x_ddot, None)):
        bad, ref, tol, coarse = derivative_mismatch(t, y, dy, rtol=rtol, convert=conv,
                                                    accept=jumps)
        for hit in (bad, coarse):  # a jump of the samples is named as such, first
            jump = _jump(y[:, hit[1]]) if hit is not None else None
            if jump is not None:
                j, step, ratio = jump
                col = ("" if what == "velocities" else "v") + coords[hit[1]]
                raise TrajectoryError(
                    f"trajectory {path}: its {of} jump between samples {j} and {j + 1} (t = "
                    f"{t[j]:.6g} to {t[j + 1]:.6g} s): column '{col}' changes by {step:.6g}, "
                    f"{ratio:.3g} times its median step; the samples do not follow a smooth "
                    f"motion (a typing error, a unit, a lost sample?): fix the file, or "
                    f"{TRUST_HINT}")
        if bad is not None:
            k, c = bad
            col = ("v" if what == "velocities" else "a") + coords[c]
            raise TrajectoryError(
                f"trajectory {path}: its {what} disagree with its {of} from sample {k} "
                f"(t = {t[k]:.6g} s): {col} = {dy[k, c]:.9g}, the derivative of the {of} is "
                f"{ref[k, c]:.9g} (tolerance {tol[k, c]:.3g}), {piecewise_note(k, c)}; fix the "
                f"file, or {TRUST_HINT}")
        if coarse is not None:
            k, c = coarse
            raise TrajectoryError(
                f"trajectory {path}: too few samples to check its {what} against its {of} "
                f"(the spline derivative is uncertain by more than {COARSE_LIMIT:.0%} near sample "
                f"{k}, t = {t[k]:.6g} s, column '{coords[c]}'), and its positions, velocities "
                f"and accelerations disagree: {piecewise_note(k, c)}; fix the file or add "
                f"samples, or {TRUST_HINT}")


def load_trajectory_file(path: str | Path, coordinates, *, derivatives: str = "auto",
                         degree: int = 5, rest: bool = False) -> TaskTrajectory:
    """Read a trajectory CSV with or without derivatives (see the module docstring).

    Args:
        coordinates: the robot's task coordinate names.
        derivatives: 'auto', 'check', 'trust' or 'spline'.
        degree, rest: of the spline used when the positions are differentiated.
    Raises:
        TrajectoryError: unreadable file, missing columns (named), derivatives that
        contradict the positions (first sample named), or a bad option.
    """
    modes = ("auto", "check", "trust", "spline")
    if derivatives not in modes:
        raise TrajectoryError(f"derivatives must be one of {', '.join(modes)}, got {derivatives!r}")
    coords = list(coordinates)
    pos = ["t"] + coords
    full = pos + [f"v{c}" for c in coords] + [f"a{c}" for c in coords]
    chosen: dict = {}

    def select(header):
        missing = [c for c in pos if c not in header]
        if missing:
            raise TrajectoryError(f"trajectory {path} lacks column(s) {missing}; it has {header}; "
                                  f"required: t and the task coordinates {coords} (SI units), "
                                  "optionally with v<c>, a<c> for each")
        extra = [c for c in header_coordinates(header) if c not in coords]
        if extra:
            raise TrajectoryError(f"trajectory {path} has task coordinate(s) {extra} beyond the "
                                  f"robot's {coords}: they would be ignored; remove their columns "
                                  "or use a robot whose task includes them")
        deriv = [c for c in full[len(pos):] if c in header]
        use_full = derivatives != "spline" and len(deriv) == 2 * len(coords)
        if derivatives in ("check", "trust") and not use_full or \
                derivatives == "auto" and deriv and not use_full:
            lack = [c for c in full[len(pos):] if c not in header]
            raise TrajectoryError(f"trajectory {path} lacks derivative column(s) {lack}; give all "
                                  "of them, or none (derivatives=spline differentiates the positions)")
        chosen["full"] = use_full
        return full if use_full else pos

    _, data = read_time_table(path, "trajectory", TrajectoryError, select)
    n = len(coords)
    t, x = data[:, 0], data[:, 1:1 + n]
    if not chosen["full"]:
        return spline_trajectory(t, x, coords, degree=degree, rest=rest)
    traj = TaskTrajectory(t, x, data[:, 1 + n:1 + 2 * n], data[:, 1 + 2 * n:], tuple(coords))
    if derivatives != "trust":
        check_derivatives(path, traj)
    return traj
