"""Workspace and singularity maps on a 2-D slice of the task space, for any robot.

The map is filled by continuation (a flood fill from the working mode's task
point): each grid point's inverse kinematics starts from a solved neighbour, and a
point is reachable in the working mode when Newton converges there without the
sign of det [K; J_task] changing (crossing a type I singularity changes the
working mode). Every reachable point gets the type I / type II measures of
:mod:`singularity` and the conditioning index of each actuation set.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParallelDynError
from .solvers import POSITION_TOL, _newton, task_velocity_matrix
from ..model.robot import ParallelRobot
from .singularity import measures


@dataclass
class WorkspaceMap:
    """Maps on a grid of two task coordinates.

    Attributes:
        axes: the two coordinate names; u, v: grid values, shapes (nu,), (nv,);
        fixed: values of the other task coordinates; reachable: bool, shape (nv, nu);
        type_I: shape (nv, nu); type_II, det_II, conditioning: {set: (nv, nu)}
        (NaN where unreachable); actuated: {set: joint names}.
    """

    axes: tuple[str, str]
    u: np.ndarray
    v: np.ndarray
    fixed: dict
    reachable: np.ndarray
    type_I: np.ndarray
    type_II: dict
    det_II: dict
    conditioning: dict
    actuated: dict = field(default_factory=dict)

    def table(self) -> tuple[list[str], np.ndarray]:
        """(header, rows) for a CSV: one row per grid point."""
        U, V = np.meshgrid(self.u, self.v)
        header = [self.axes[0], self.axes[1], "reachable", "type_I"]
        cols = [U.ravel(), V.ravel(), self.reachable.ravel().astype(float), self.type_I.ravel()]
        for s in self.type_II:
            header += [f"type_II_{s}", f"det_II_{s}", f"conditioning_{s}"]
            cols += [self.type_II[s].ravel(), self.det_II[s].ravel(), self.conditioning[s].ravel()]
        return header, np.column_stack(cols)


def workspace_map(robot: ParallelRobot, *, axes=None, u_range=None, v_range=None,
                  resolution: int = 81, fixed: dict | None = None,
                  working_mode: str | None = None, sets=None, progress=None) -> WorkspaceMap:
    """Reachability and singularity measures on a grid.

    Args:
        axes: two task coordinate names (default: the first two).
        u_range, v_range: (min, max) of each axis [m or rad] (default: +-1.2 times
            the robot's reach estimate around the working mode's task point).
        resolution: grid points per axis; fixed: values of the other coordinates.
    """
    from ..resources import check_samples
    from ..validation import as_array, check_int, check_number, require_callable, require_robot
    require_robot(robot)
    require_callable("progress", progress)
    resolution = check_int("resolution", resolution, minimum=2)
    check_samples(resolution * resolution, what="the workspace grid")
    for name, rng in (("u_range", u_range), ("v_range", v_range)):
        if rng is not None:
            lo, hi = as_array(name, rng, (2,), "length")
            if not lo < hi:
                raise ParallelDynError(f"{name}: min must be less than max, got {lo!r} {hi!r}")
    coords = robot.task.coordinates
    if fixed is not None and not isinstance(fixed, dict):
        raise ParallelDynError(f"fixed must map task coordinates to values, got {fixed!r}")
    for c, val in (fixed or {}).items():
        if c not in coords:
            raise ParallelDynError(f"fixed: unknown task coordinate {c!r}; valid: {list(coords)}")
        check_number(f"fixed[{c!r}]", val, "length")
    axes = tuple(axes or coords[:2])
    if len(axes) != 2 or any(a not in coords for a in axes):
        raise ParallelDynError(f"workspace axes must be two of the task coordinates {coords}, "
                               f"got {list(axes)}")
    mode = robot.working_mode(working_mode)
    x0 = mode.task if mode.task is not None else _task_of(robot, mode.q_guess)
    ia, ib = coords.index(axes[0]), coords.index(axes[1])
    if u_range is None or v_range is None:
        span = _reach(robot, mode.q_guess)
        u_range = u_range or (x0[ia] - span, x0[ia] + span)
        v_range = v_range or (x0[ib] - span, x0[ib] + span)
    u = np.linspace(*u_range, resolution)
    v = np.linspace(*v_range, resolution)
    fixed = dict(fixed or {})
    base = np.array(x0, float)
    for c, val in fixed.items():
        base[coords.index(c)] = val
    sets = list(robot.actuation_sets) if sets is None else list(sets)
    shape = (len(v), len(u))
    reach = np.zeros(shape, bool)
    tI = np.full(shape, np.nan)
    t2 = {s: np.full(shape, np.nan) for s in sets}
    d2 = {s: np.full(shape, np.nan) for s in sets}
    cond = {s: np.full(shape, np.nan) for s in sets}
    qs = {}
    start = (int(np.argmin(np.abs(v - base[ib]))), int(np.argmin(np.abs(u - base[ia]))))
    sign0 = None
    queue = deque([(start, mode.q_guess)])
    seen = {start}
    done = 0
    while queue:
        (i, j), guess = queue.popleft()
        x = base.copy()
        x[ia], x[ib] = u[j], v[i]
        q, res, _ = _newton(robot, guess, True, x, POSITION_TOL * 100, 30)
        done += 1
        if progress is not None:
            progress(done - 1)  # the index of the point just done
        if res >= POSITION_TOL * 100:
            continue
        A = task_velocity_matrix(robot)
        det = np.linalg.det(A) if A.shape[0] == A.shape[1] else 1.0
        if sign0 is None:
            sign0 = np.sign(det)
        if np.sign(det) != sign0:
            continue
        qs[(i, j)] = q
        reach[i, j] = True
        mm = measures(robot, q, sets)
        tI[i, j] = mm.type_I
        for s in sets:
            t2[s][i, j], d2[s][i, j], cond[s][i, j] = mm.type_II[s], mm.det_II[s], mm.conditioning[s]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nb = (i + di, j + dj)
            if 0 <= nb[0] < shape[0] and 0 <= nb[1] < shape[1] and nb not in seen:
                seen.add(nb)
                queue.append((nb, q))
    return WorkspaceMap(axes, u, v, {c: base[coords.index(c)] for c in coords if c not in axes},
                        reach, tI, t2, d2, cond, {s: list(robot.actuation(s)) for s in sets})


def _task_of(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    from .solvers import update_kinematics
    update_kinematics(robot, q)
    return robot.task.value(robot.data)


def _reach(robot: ParallelRobot, q: np.ndarray) -> float:
    """A length scale of the robot: the largest joint-to-end-effector distance [m]."""
    from .solvers import update_kinematics
    update_kinematics(robot, q)
    p = robot.data.oMf[robot.task.frame_id].translation
    d = [np.linalg.norm(robot.data.oMi[j].translation - p) for j in range(1, robot.model.njoints)]
    return 1.2 * max(d + [0.1])
