"""The built-in trajectory builders (see :mod:`parallel_dyn.trajectories.registry`).

Task-space figures start at the working mode's task point (``context.home``), move
some coordinates and hold the others; their size is absolute (``radius``,
``length``, ``amplitude`` in metres for positions and radians for rotations) or a
fraction ``size`` of the robot's reach in each moving coordinate (the smallest
reach among the moving coordinates of the same unit, so that a circle in x, y stays
round). Joint-space motions drive the actuated joints and let the loops decide the
rest. Velocities and accelerations are exact (analytic), never differenced.

Adding a builder: write ``@register("name")`` on a function in a new module of
this package and import that module at the end of this file.
"""
from __future__ import annotations

import numpy as np

from ..errors import TrajectoryError
from . import shapes
from .base import TaskTrajectory, reference_spiral
from .context import BuildContext, is_rotation
from .registry import register
from .timing import sample_times, there_and_back
from .files import load_trajectory_file

#: Default fraction of the reach when no absolute size is given.
DEFAULT_SIZE = 0.2


def pick_coordinates(ctx: BuildContext, names: list[str] | None, count: int | None) -> list[str]:
    """The moving coordinates: ``names`` checked against the robot's, or by default the
    first ``count`` position coordinates (then rotations if there are too few).

    Raises:
        TrajectoryError: an unknown name (the valid ones listed), a repeated one, or a
        robot with fewer than ``count`` task coordinates.
    """
    have = list(ctx.coordinates)
    if names is None:
        order = [c for c in have if not is_rotation(c)] + [c for c in have if is_rotation(c)]
        if count is not None and len(order) < count:
            raise TrajectoryError(f"this figure moves {count} coordinates; the robot has "
                                  f"{len(have)}: {have}")
        return order[:count or 1]
    bad = [c for c in names if c not in have]
    if bad:
        raise TrajectoryError(f"unknown task coordinate(s) {bad}; the robot's are {have}")
    if len(set(names)) != len(names):
        raise TrajectoryError(f"coordinates {names} name one twice")
    if count is not None and len(names) != count:
        raise TrajectoryError(f"this figure moves exactly {count} coordinates, got {names}")
    return list(names)


def amplitudes(ctx: BuildContext, coords: list[str], absolute, size: float | None,
               what: str) -> np.ndarray:
    """Per moving coordinate, the figure's size [m or rad].

    Args:
        absolute: a number or one per coordinate [m or rad], or None;
        size: fraction of the reach (used when ``absolute`` is None; default
            :data:`DEFAULT_SIZE`); what: the absolute parameter's name, for messages.
    """
    if absolute is not None and size is not None:
        raise TrajectoryError(f"give either '{what}' (absolute, m or rad) or 'size' (a fraction "
                              "of the reach), not both")
    if absolute is not None:
        arr = np.atleast_1d(np.asarray(absolute, float))
        if arr.size == 1:
            arr = np.full(len(coords), float(arr[0]))
        if arr.shape != (len(coords),) or not np.all(np.isfinite(arr)):
            raise TrajectoryError(f"'{what}' needs one finite value or {len(coords)}, got {absolute}")
        return arr
    size = DEFAULT_SIZE if size is None else size
    if not (np.isfinite(size) and size > 0):
        raise TrajectoryError(f"'size' is a positive fraction of the reach, got {size}")
    reach = ctx.reach()
    per = np.array([reach.of(c) for c in coords])
    zero = [c for c, r in zip(coords, per) if not r > 0]
    if zero:
        raise TrajectoryError(f"coordinate(s) {zero} cannot move from the working mode (reach 0); "
                              f"choose other coordinates or give '{what}' in m or rad")
    rot = np.array([is_rotation(c) for c in coords])
    out = np.empty(len(coords))
    for kind in (False, True):
        if np.any(rot == kind):
            out[rot == kind] = size * per[rot == kind].min()
    return out


def task_figure(ctx: BuildContext, t: np.ndarray, coords: list[str], y, y_dot, y_ddot) -> TaskTrajectory:
    """Place offsets (shapes (n, k), in ``coords``) around home as a TaskTrajectory.

    Every coordinate, position or rotation, adds its offset: task coordinates are true
    coordinates (rotations: roll, pitch, yaw, see :mod:`parallel_dyn.model.tasks`), whose
    velocities and accelerations are their time derivatives.
    """
    names = list(ctx.coordinates)
    n, nt = len(t), len(names)
    x = np.repeat(np.asarray(ctx.home, float)[None], n, axis=0)
    xd = np.zeros((n, nt))
    xdd = np.zeros((n, nt))
    for j, c in enumerate(coords):
        i = names.index(c)
        x[:, i] += y[:, j]
        xd[:, i] = y_dot[:, j]
        xdd[:, i] = y_ddot[:, j]
    return TaskTrajectory(t, x, xd, xdd, tuple(names))


@register("spiral")
def spiral(ctx: BuildContext, *, samples: int = 1000, duration: float = 0.5, at: str = "origin",
           coordinates: list[str] | None = None) -> TaskTrajectory:
    """The paper's reference spiral (Archimedean, quintic timing).

    Args:
        samples: number of samples.
        duration: length [s].
        at: 'origin' (the paper's: x, y from (0, 0), for robots whose task is x, y) or
            'home' (the same offsets from the working mode's task point).
        coordinates: the two coordinates it moves with at=home (default: the first two positions).
    """
    sp = reference_spiral(samples, duration=duration)
    if at == "origin":
        if coordinates is not None:
            raise TrajectoryError("spiral: 'coordinates' applies only with at=home")
        return sp
    if at != "home":
        raise TrajectoryError(f"spiral: 'at' is 'origin' or 'home', got {at!r}")
    coords = pick_coordinates(ctx, coordinates, 2)
    return task_figure(ctx, sp.t, coords, sp.x, sp.x_dot, sp.x_ddot)


@register("circle")
def circle(ctx: BuildContext, *, radius: float | list[float] | None = None, size: float | None = None,
           coordinates: list[str] | None = None, samples: int = 500,
           duration: float = 1.0) -> TaskTrajectory:
    """A circle through the working mode's task point, once round, rest to rest.

    Args:
        radius: [m, or rad for a rotation coordinate]; one value, or one per coordinate.
        size: radius as a fraction of the reach (default 0.2 when no radius is given).
        coordinates: the two moving coordinates (default: the first two positions).
        samples: number of samples.
        duration: length [s].
    """
    t = sample_times(samples, duration)
    coords = pick_coordinates(ctx, coordinates, 2)
    r = amplitudes(ctx, coords, radius, size, "radius")
    return task_figure(ctx, t, coords, *shapes.circle(t, duration, r))


@register("line")
def line(ctx: BuildContext, *, length: float | list[float] | None = None, size: float | None = None,
         coordinates: list[str] | None = None, back: bool = True, samples: int = 500,
         duration: float = 1.0) -> TaskTrajectory:
    """A straight line from the working mode's task point (and back), rest to rest.

    Args:
        length: offset along each moving coordinate [m or rad]; negative goes the other way.
        size: length as a fraction of the reach (default 0.2 when no length is given).
        coordinates: the moving coordinates, all by the same length (default: the first position).
        back: return to the start (there on the first half, back on the second).
        samples: number of samples.
        duration: length [s].
    """
    t = sample_times(samples, duration)
    coords = pick_coordinates(ctx, coordinates, None)
    L = amplitudes(ctx, coords, length, size, "length")
    return task_figure(ctx, t, coords, *shapes.line(t, duration, L, back=back))


@register("lissajous")
def lissajous(ctx: BuildContext, *, amplitude: float | list[float] | None = None, size: float | None = None,
              coordinates: list[str] | None = None, frequencies: list[float] | None = None,
              phases: list[float] | None = None, samples: int = 500,
              duration: float = 1.0) -> TaskTrajectory:
    """A Lissajous figure y_i = A (sin(n_i theta + phi_i) - sin phi_i) from the task point.

    Args:
        amplitude: A [m or rad].
        size: A as a fraction of the reach (default 0.2 when no amplitude is given).
        coordinates: the moving coordinates (default: the first two positions).
        frequencies: n_i, one per coordinate (default 1, 2, 3, ...: a figure eight in two).
        phases: phi_i [rad], one per coordinate (default 0).
        samples: number of samples.
        duration: length [s].
    """
    t = sample_times(samples, duration)
    coords = pick_coordinates(ctx, coordinates, 2 if coordinates is None else None)
    k = len(coords)
    nf = np.arange(1, k + 1, dtype=float) if frequencies is None else np.asarray(frequencies, float)
    ph = np.zeros(k) if phases is None else np.asarray(phases, float)
    if nf.shape != (k,) or ph.shape != (k,):
        raise TrajectoryError(f"lissajous: 'frequencies' and 'phases' need {k} values each "
                              f"(one per coordinate {coords})")
    A = amplitudes(ctx, coords, amplitude, size, "amplitude")
    return task_figure(ctx, t, coords, *shapes.lissajous(t, duration, A, nf, ph))


@register("quintic")
def quintic(ctx: BuildContext, *, points: list[list[float]] | None = None,
            times: list[float] | None = None, amplitude: float | list[float] | None = None,
            size: float | None = None, coordinates: list[str] | None = None,
            samples: int = 500, duration: float = 1.0) -> TaskTrajectory:
    """Rest-to-rest quintic segments from the task point through waypoints.

    Args:
        points: waypoint offsets, one list per waypoint with one value per coordinate,
            multiplied by the amplitude (default: the square [[1,0],[1,1],[0,1],[0,0]]).
        times: arrival time of each waypoint [s] (default: evenly spaced; the last is the duration).
        amplitude: scale of the points [m or rad] (1 makes the points absolute offsets).
        size: scale as a fraction of the reach (default 0.2 when no amplitude is given).
        coordinates: the moving coordinates (default: the first two positions).
        samples: number of samples.
        duration: length [s].
    """
    pts = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]) if points is None \
        else np.asarray(points, float)
    if pts.ndim != 2:
        raise TrajectoryError(f"quintic: 'points' is a list of waypoints, each a list of offsets; "
                              f"got {points}")
    coords = pick_coordinates(ctx, coordinates, pts.shape[1] if coordinates is None else None)
    if pts.shape[1] != len(coords):
        raise TrajectoryError(f"quintic: each waypoint needs {len(coords)} values (coordinates "
                              f"{coords}), got {pts.shape[1]}")
    t = sample_times(samples, duration)
    A = amplitudes(ctx, coords, amplitude, size, "amplitude")
    return task_figure(ctx, t, coords, *shapes.waypoints(t, duration, pts * A, times))


@register("joints", kind="joint")
def joints(ctx: BuildContext, *, amplitude: float | list[float] | None = None, size: float | None = None,
           joints: list[str] | None = None, cycles: int = 1, samples: int = 200,
           duration: float = 1.0):
    """Actuated joints out and back from the working mode; the loops move the rest.

    Joint k of n moves by d_k = A (-1)^k (1 - 0.3 k / n) and back (rest-to-rest
    quintics), so the joints do not all move alike. For robots whose task
    coordinates are awkward to move by hand.

    Args:
        amplitude: A [rad, or m for a prismatic joint]; one value, or one per moving joint.
        size: A as a fraction of the smallest joint reach (default 0.2 when no amplitude is given).
        joints: the moving actuated joints (default: all of a non-redundant set).
        cycles: number of out-and-back cycles.
        samples: number of samples.
        duration: length [s].
    """
    t = sample_times(samples, duration)
    names = list(ctx.joints)
    moving = names if joints is None else list(joints)
    bad = [j for j in moving if j not in names]
    if bad:
        raise TrajectoryError(f"joints: {bad} are not actuated joints of the motion's set {names}")
    if cycles < 1:
        raise TrajectoryError(f"joints: 'cycles' must be at least 1, got {cycles}")
    if amplitude is not None and size is not None:
        raise TrajectoryError("joints: give either 'amplitude' [rad or m] or 'size', not both")
    n = len(moving)
    sign = np.array([(-1.0) ** k * (1.0 - 0.3 * k / max(n, 1)) for k in range(n)])
    if amplitude is not None:
        amp = np.atleast_1d(np.asarray(amplitude, float))
        if amp.size not in (1, n):
            raise TrajectoryError(f"joints: 'amplitude' needs one value or {n}, got {amplitude}")
        d = amp * sign
    else:
        size = DEFAULT_SIZE if size is None else size
        reach = ctx.joint_reach()
        per = np.array([reach.of(j) for j in moving])
        if np.any(~(per > 0)):
            raise TrajectoryError(f"joints: {[j for j, r in zip(moving, per) if not r > 0]} "
                                  "cannot move from the working mode; give 'amplitude'")
        d = size * per.min() * sign
    u = (t / duration * cycles) % 1.0
    u[-1] = 1.0
    b, db, ddb = there_and_back(u)
    rate = cycles / duration
    q = np.repeat(np.asarray(ctx.home_joints, float)[None], len(t), axis=0)
    v = np.zeros_like(q)
    a = np.zeros_like(q)
    for k, j in enumerate(moving):
        i = names.index(j)
        q[:, i] += d[k] * b
        v[:, i] = d[k] * db * rate
        a[:, i] = d[k] * ddb * rate**2
    return ctx.joint_motion(t, q, v, a)


@register("csv", kind="file")
def csv_file(ctx: BuildContext, *, file: str = "", derivatives: str = "auto",
             spline: int = 5, rest: bool = False) -> TaskTrajectory:
    """A CSV file: t and the task coordinates, with or without velocities and accelerations.

    Args:
        file: the CSV path (columns t, c and optionally vc, ac per task coordinate c; SI).
        derivatives: 'auto' (check them when present, else spline), 'check' (they must be
            present and agree with the positions), 'trust' (use them unchecked) or
            'spline' (ignore them: differentiate the positions).
        spline: degree of the interpolating spline that differentiates positions (3 or 5).
        rest: with a spline, impose zero velocity and acceleration at both ends.
    """
    if not file:
        raise TrajectoryError("csv: 'file' (the CSV path) is required")
    return load_trajectory_file(file, ctx.coordinates, derivatives=derivatives, degree=spline,
                                rest=rest)


@register("auto", kind="auto")
def auto(ctx: BuildContext, *, size: float = DEFAULT_SIZE, samples: int = 200,
         duration: float = 1.0):
    """A circle in the first two position coordinates when both can move, else 'joints'.

    The default trajectory of the catalog suite: something every robot can follow,
    sized to it. The circle needs a reach above zero in both coordinates (the task
    can be moved from the working mode); otherwise the actuated joints move.

    Args:
        size: fraction of the reach (task or joints).
        samples: number of samples.
        duration: length [s].
    """
    coords = pick_coordinates(ctx, None, 2) if len(ctx.coordinates) >= 2 else []
    if coords:
        reach = ctx.reach()
        if all(reach.of(c) > 0 for c in coords):
            return circle(ctx, size=size, coordinates=coords, samples=samples, duration=duration)
    return joints(ctx, size=size, samples=samples, duration=duration)
