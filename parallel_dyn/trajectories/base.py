"""Task-space trajectories: the paper's reference spiral and CSV files.

CSV format (SI units, one header line): ``t`` [s], then for each task coordinate
``c`` of the robot (``x, y`` for a planar point) the columns ``c``, ``vc``, ``ac``,
e.g. ``t, x, y, vx, vy, ax, ay`` [m, m/s, m/s^2]; angles in rad. Column order is
free; extra columns are ignored. Time must be strictly increasing.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TrajectoryError
from ..model.robot import ParallelRobot
from ..fileio import read_time_table
from ..resources import check_samples
from ..validation import (BOUNDS, as_array, check_int, check_number, require_path, require_robot,
                          string_tuple)
from ..model.tasks import TASK_COORDINATES

# Reference spiral (docs/paper-study.md): P(theta) = c*theta*(cos, sin), quintic timing.
SPIRAL_END = (-14.42e-3, 36.15e-3)  # [m]
SPIRAL_DURATION = 0.5  # [s]


@dataclass
class TaskTrajectory:
    """A sampled task-space trajectory.

    Attributes:
        t: times [s], shape (n,); x, x_dot, x_ddot: shape (n, n_task) [m, m/s, m/s^2];
        coordinates: task coordinate names, length n_task.
    """

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    coordinates: tuple[str, ...] = ("x", "y")

    def __post_init__(self) -> None:
        try:
            self.t = np.asarray(self.t, float)
        except (TypeError, ValueError):
            raise TrajectoryError(f"trajectory 't' must be an array of times [s], got "
                                  f"{type(self.t).__name__}") from None
        if self.t.ndim != 1:
            raise TrajectoryError(f"trajectory 't' must have shape (n,), got {self.t.shape}")
        n = len(self.t)
        if isinstance(self.coordinates, str) or not all(
                isinstance(c, str) for c in np.atleast_1d(self.coordinates)):
            raise TrajectoryError(f"trajectory coordinates must be a sequence of names such as "
                                  f"('x', 'y'), got {self.coordinates!r}")
        self.coordinates = tuple(self.coordinates)
        # plausible magnitudes (validation.BOUNDS): beyond them the squares overflow
        kinds = {"x": ("length", "m or rad"), "x_dot": ("velocity", "m/s or rad/s"),
                 "x_ddot": ("acceleration", "m/s^2 or rad/s^2")}
        for name in ("x", "x_dot", "x_ddot"):
            try:
                arr = np.asarray(getattr(self, name), float)
            except (TypeError, ValueError):
                raise TrajectoryError(f"trajectory '{name}' must be an array of numbers of shape "
                                      f"(n, n_task)") from None
            setattr(self, name, arr)
            if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] != len(self.coordinates):
                raise TrajectoryError(f"trajectory '{name}' must have shape (n, n_task) = "
                                      f"({n}, {len(self.coordinates)}) for the coordinates "
                                      f"{list(self.coordinates)}, got {arr.shape}")
            bad = np.argwhere(~np.isfinite(arr))
            if bad.size:
                k, c = bad[0]
                raise TrajectoryError(f"trajectory sample {k} (t = {self.t[k]:.6g} s): {name}"
                                      f"[{c}] is {arr[k, c]}; every value must be finite")
            kind, unit = kinds[name]
            big = np.argwhere(np.abs(arr) > BOUNDS[kind])
            if big.size:
                k, c = big[0]
                raise TrajectoryError(
                    f"trajectory sample {k} (t = {self.t[k]:.6g} s): {name}[{c}] is "
                    f"{arr[k, c]:.6g}, beyond the plausible magnitude {BOUNDS[kind]:.0e} {unit} "
                    "(check the units)")
        if not np.all(np.isfinite(self.t)) or np.any(np.abs(self.t) > BOUNDS["time"]):
            raise TrajectoryError(f"trajectory times must be finite, of magnitude at most "
                                  f"{BOUNDS['time']:.0e} s")
        dec = np.nonzero(np.diff(self.t) <= 0)[0]
        if dec.size:
            k = int(dec[0]) + 1
            raise TrajectoryError(f"trajectory times must be strictly increasing [s]: sample {k} "
                                  f"(t = {self.t[k]:.9g} s) follows t = {self.t[k - 1]:.9g} s")

    def __len__(self) -> int:
        return len(self.t)

    def to_csv_rows(self) -> tuple[list[str], np.ndarray]:
        """(header, table) in the CSV layout of this module."""
        header = ["t"] + list(self.coordinates) + [f"v{c}" for c in self.coordinates] + \
                 [f"a{c}" for c in self.coordinates]
        return header, np.column_stack([self.t, self.x, self.x_dot, self.x_ddot])


def _quintic(u):
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = 30 * u**2 - 60 * u**3 + 30 * u**4
    dds = 60 * u - 180 * u**2 + 120 * u**3
    return s, ds, dds


def reference_spiral(n: int = 1000, *, end: tuple[float, float] = SPIRAL_END, duration: float = SPIRAL_DURATION,
                     t: np.ndarray | None = None) -> TaskTrajectory:
    """The reference spiral of docs/paper-study.md, sampled at n instants on [0, T].

    Archimedean P(theta) = c*theta*(cos theta, sin theta) from (0, 0) to ``end`` [m],
    theta_f = atan2(end) + 2*pi, c = |end|/theta_f, theta(t) = theta_f*s(t/T) with the
    quintic s(u) = 10u^3 - 15u^4 + 6u^5. Derivatives are exact (analytic).

    Args:
        n: number of samples (t = linspace(0, T, n)) unless ``t`` is given [s].
    Raises:
        InvalidArgumentError: n not an integer >= 2, a non-positive duration, an end
        point that is not 2 finite lengths; ResourceLimitError: more samples than the
        ``samples`` limit.
    """
    duration = check_number("duration", duration, "time", positive=True)
    end = as_array("end", end, (2,), "length")
    if t is None:
        check_samples(check_int("n", n, minimum=2), what="the reference spiral")
    theta_f = math.atan2(end[1], end[0]) + 2 * math.pi
    c = math.hypot(*end) / theta_f
    t = np.linspace(0.0, duration, n) if t is None else np.asarray(t, float)
    s, ds, dds = _quintic(t / duration)
    th = theta_f * s
    dth = theta_f * ds / duration
    ddth = theta_f * dds / duration**2
    cos, sin = np.cos(th), np.sin(th)
    r = c * th
    x = np.column_stack([r * cos, r * sin])
    # d/dth of c*th*(cos, sin) = c*(cos - th sin, sin + th cos)
    d1 = c * np.column_stack([cos - th * sin, sin + th * cos])
    d2 = c * np.column_stack([-2 * sin - th * cos, 2 * cos - th * sin])
    x_dot = d1 * dth[:, None]
    x_ddot = d2 * (dth**2)[:, None] + d1 * ddth[:, None]
    return TaskTrajectory(t, x, x_dot, x_ddot, ("x", "y"))


def required_columns(coordinates) -> list[str]:
    """CSV columns a trajectory for these task coordinates must have."""
    return ["t"] + list(coordinates) + [f"v{c}" for c in coordinates] + [f"a{c}" for c in coordinates]


def header_coordinates(header) -> list[str]:
    """Task coordinates a CSV header carries: a task coordinate name (x, y, z, rx, ry,
    rz), or any column c with a vc or an ac column beside it."""
    names = set(header)
    derivative = {c for c in header if c[:1] in "va" and c[1:] in names}
    return [c for c in header if c != "t" and c not in derivative
            and (c in TASK_COORDINATES or f"v{c}" in names or f"a{c}" in names)]


def load_trajectory_csv(path: str | Path, coordinates: Sequence[str] | None = None, *,
                        robot: ParallelRobot | None = None) -> TaskTrajectory:
    """Read a trajectory CSV (see the module docstring).

    Args:
        path: the CSV file.
        coordinates: the task coordinates to read, e.g. ("x", "y", "rz"); default: the
            robot's (``robot.task.coordinates``) when ``robot`` is given, else every
            coordinate the header carries (c with vc and ac).
        robot: the robot the trajectory is for (its task coordinates are required).
    Raises:
        TrajectoryError: unreadable file, missing columns (named), a task coordinate
        in the file that the robot or ``coordinates`` would drop (named), non-numeric
        or NaN values (row and column named), fewer than 2 samples, or time not
        strictly increasing.
    """
    path = require_path("path", path)
    if robot is not None:
        require_robot(robot)
    if isinstance(coordinates, str):
        raise TrajectoryError(f"coordinates must be a sequence of task coordinate names such "
                              f"as ('x', 'y'), got the string {coordinates!r}")
    if coordinates is None and robot is not None:
        coordinates = tuple(robot.task.coordinates)
    if coordinates is not None:
        coordinates = string_tuple("coordinates", coordinates, single=False)
    chosen = None if coordinates is None else tuple(coordinates)

    def select(header):
        coords = chosen if chosen is not None else tuple(header_coordinates(header))
        if not coords:
            raise TrajectoryError(f"trajectory {path} has no task coordinate: a coordinate c "
                                  f"needs the columns c, vc and ac (SI units); it has {header}")
        need = required_columns(coords)
        missing = [c for c in need if c not in header]
        if missing:
            raise TrajectoryError(f"trajectory {path} lacks column(s) {missing}; it has {header}; "
                                  f"required: {need} (SI units)")
        dropped = [c for c in header_coordinates(header) if c not in coords]
        if dropped:
            whose = "the robot's" if robot is not None and coordinates == tuple(
                robot.task.coordinates) else "the requested"
            raise TrajectoryError(f"trajectory {path} has task coordinate(s) {dropped} beyond "
                                  f"{whose} {list(coords)}: they would be ignored; remove their "
                                  f"columns or use a robot whose task includes them")
        select.coordinates = coords
        return need

    _, data = read_time_table(path, "trajectory", TrajectoryError, select)
    coords = select.coordinates
    n = len(coords)
    return TaskTrajectory(data[:, 0], data[:, 1:1 + n], data[:, 1 + n:1 + 2 * n], data[:, 1 + 2 * n:],
                          tuple(coords))
