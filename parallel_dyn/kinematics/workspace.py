"""Workspace and singularity maps on a 2-D slice of the task space, for any robot.

The map is filled by continuation (a flood fill from the working mode's task
point): each grid point's inverse kinematics starts from a solved neighbour, and a
point is reachable in the working mode when Newton converges there without the
sign of det [K; J_task] changing (crossing a type I singularity changes the
working mode). Every reachable point gets the type I / type II measures of
:mod:`singularity` and the conditioning index of each actuation set.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .. import kernels
from ..errors import ParallelDynError
from ..model.robot import ParallelRobot
from .singularity import measures_batch
from .solvers import POSITION_TOL, update_kinematics
from ..resources import check_samples
from ..validation import as_array, check_int, check_number, require_callable, require_robot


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

    def cut_sides(self) -> list[dict]:
        """The sides of the sampled range that the reachable set touches: there the map
        is cut by its range, and the workspace may continue beyond it.

        Returns:
            one dict per such side, ``{"axis": name, "side": "min" or "max", "at": the
            side's coordinate [m or rad], "points": reachable grid points on it}``, in
            the order u-min, u-max, v-min, v-max; empty when the reachable set lies
            inside the range (or nothing is reachable).
        """
        r = np.asarray(self.reachable, bool)
        if r.ndim != 2 or not r.any():
            return []
        edges = (((0, "min"), r[:, 0], self.u[0]), ((0, "max"), r[:, -1], self.u[-1]),
                 ((1, "min"), r[0, :], self.v[0]), ((1, "max"), r[-1, :], self.v[-1]))
        return [{"axis": self.axes[k], "side": side, "at": float(at), "points": int(hit.sum())}
                for (k, side), hit, at in edges if hit.any()]


def workspace_map(robot: ParallelRobot, *, axes: Sequence[str] | None = None,
                  u_range: tuple[float, float] | None = None,
                  v_range: tuple[float, float] | None = None,
                  resolution: int = 81, fixed: dict | None = None,
                  working_mode: str | None = None, sets: Sequence[str] | None = None,
                  progress: Callable[..., object] | None = None) -> WorkspaceMap:
    """Reachability and singularity measures on a grid.

    Args:
        axes: two task coordinate names (default: the first two).
        u_range, v_range: (min, max) of each axis [m or rad] (default: +-1.2 times
            the robot's reach estimate around the working mode's task point).
        resolution: grid points per axis; fixed: values of the other coordinates.
    """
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
    for s in sets:
        robot.actuation(s)  # unknown names: UnknownNameError listing the sets
    shape = (len(v), len(u))
    start = (int(np.argmin(np.abs(v - base[ib]))), int(np.argmin(np.abs(u - base[ia]))))
    reach = np.zeros(shape, bool)
    tI = np.full(shape, np.nan)
    t2, d2, cond = ({s: np.full(shape, np.nan) for s in sets} for _ in range(3))

    def measure(pending):  # the measures of a few layers at once (bounded memory)
        cells = np.concatenate([c for c, _ in pending])
        mm = measures_batch(robot, np.concatenate([a for _, a in pending]), sets)
        i, j = cells[:, 0], cells[:, 1]
        reach[i, j] = True
        tI[i, j] = mm["type_I"]
        for s in sets:
            for out, key in ((t2, "type_II"), (d2, "det_II"), (cond, "conditioning")):
                out[s][i, j] = mm[key][s]
    pending, count = [], 0
    for cells, A in _flood_fill(robot, base, (ia, ib), u, v, start,
                                np.asarray(mode.q_guess, float), progress):
        pending.append((cells, A))
        count += len(cells)
        if count >= MEASURE_CHUNK:
            measure(pending)
            pending, count = [], 0
    if pending:
        measure(pending)
    if progress is not None:  # the points the fill never queued are unreachable: done too
        progress(len(u) * len(v) - 1)
    return WorkspaceMap(axes, u, v, {c: base[coords.index(c)] for c in coords if c not in axes},
                        reach, tI, t2, d2, cond, {s: list(robot.actuation(s)) for s in sets})


#: Newton's stopping residual and iteration cap at each grid point [m, rad].
MAP_TOL = POSITION_TOL * 100
MAP_MAX_ITER = 30
#: Reachable points whose measures are computed together (larger: fewer NumPy calls).
MEASURE_CHUNK = 4096
#: The four neighbours of a grid point (rows, columns), in the order they are queued.
_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1))


def _flood_fill(robot: ParallelRobot, base: np.ndarray, cols: tuple[int, int], u: np.ndarray,
                v: np.ndarray, start: tuple[int, int], q_start: np.ndarray,
                progress):
    """The continuation of the module docstring, one breadth-first layer at a time.

    A breadth-first flood fill pops its queue layer by layer: every point of a layer
    starts from the configuration of the neighbour that queued it, and the next layer
    is the not yet queued neighbours of the layer's reachable points, queued in the
    layer's order (rows +1, -1, columns +1, -1). Solving each layer as one batch is
    therefore the point-by-point fill itself, with the same start of every Newton solve.

    Args:
        base: task point whose two mapped coordinates (columns ``cols``) the grid
            replaces, shape (n_task,); u, v: grid values; start: (row, column) of the
            first point; q_start: its Newton start, shape (nq,).
    Yields:
        per layer, (cells, shape (k, 2): (row, column) of its reachable points;
        A = [K; J_task] there, shape (k, m + n_task, nv)).
    """
    shape = (len(v), len(u))
    ia, ib = cols
    seen = np.zeros(shape, bool)
    seen[start] = True
    cells = np.array([start])
    guesses = q_start[None]
    sign0, done = None, 0
    while len(cells):
        X = np.repeat(base[None], len(cells), axis=0)
        X[:, ia], X[:, ib] = u[cells[:, 1]], v[cells[:, 0]]
        Q, res, A = newton_batch(robot, guesses, X, tol=MAP_TOL, max_iter=MAP_MAX_ITER)
        done += len(cells)
        if progress is not None:
            progress(done - 1)  # the index of the last point done
        det = np.linalg.det(A) if A.shape[1] == A.shape[2] else np.ones(len(A))
        ok = ~(res >= MAP_TOL)  # as the point-by-point test: a NaN residual passes here
        if sign0 is None and ok.any():
            sign0 = np.sign(det[np.argmax(ok)])
        ok &= np.sign(det) == sign0  # and fails here (NaN determinant)
        yield cells[ok], A[ok]
        cells, parent = _next_layer(cells, ok, seen)
        guesses = Q[parent]


def _next_layer(cells: np.ndarray, ok: np.ndarray, seen: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The points the reachable points of a layer queue, in queue order.

    Point by point, each reachable point (in layer order) queues its neighbours in
    the order of ``_NEIGHBOURS`` that are on the grid and not yet queued, and marks
    them queued. Here: all candidates in that order at once, the first occurrence of
    each kept. ``seen`` is updated.

    Returns:
        (cells (k, 2); parent: index in the layer of the point that queued each, (k,)).
    """
    parents = np.nonzero(ok)[0]
    cand = (cells[parents, None, :] + np.array(_NEIGHBOURS)[None]).reshape(-1, 2)
    parent = np.repeat(parents, len(_NEIGHBOURS))
    shape = seen.shape
    on = (cand[:, 0] >= 0) & (cand[:, 0] < shape[0]) & (cand[:, 1] >= 0) & (cand[:, 1] < shape[1])
    cand, parent = cand[on], parent[on]
    new = ~seen[cand[:, 0], cand[:, 1]]
    cand, parent = cand[new], parent[new]
    _, first = np.unique(cand[:, 0] * shape[1] + cand[:, 1], return_index=True)
    first.sort()  # queue order: the first time each point is met
    cand, parent = cand[first], parent[first]
    seen[cand[:, 0], cand[:, 1]] = True
    return cand.reshape(-1, 2), parent


def newton_batch(robot: ParallelRobot, Q0: np.ndarray, X: np.ndarray, *, tol: float,
                 max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse kinematics of many task points at once, each from its own start.

    Every point runs :func:`~parallel_dyn.kinematics.solvers._newton`'s iteration
    (Newton on ``[phi(q); x(q) - x*] = 0``, steps longer than 0.5 scaled to 0.5) and
    stops on its own when its residual norm is below ``tol`` or after ``max_iter``
    steps; the points still running are solved together at every step. The compiled
    kernel :func:`parallel_dyn.kernels.newton_points` does the same in C++ when it
    knows the robot's closures and its task is a one-frame TaskMap.

    Args:
        Q0: starts, shape (n, nq); X: targets, shape (n, n_task) [m, rad].
    Returns:
        (q (n, nq); residual norms (n,); A = [K; J_task] at q, shape (n, m + n_task, nv)).
    """
    model, data, sampler = robot.model, robot.data, robot.frame_sampler
    fast = kernels.newton_points(model, robot.loops, robot.task, Q0, X, tol=tol,
                                 max_iter=max_iter)
    if fast is not None:  # the compiled port (one-frame tasks, every closure type)
        return fast[0], fast[1], fast[2]
    n = len(Q0)
    Q = np.array(Q0, float)
    res = np.full(n, np.inf)
    A = np.zeros((n, robot.loops.rows + robot.task.size, model.nv))
    active = np.arange(n)
    euclidean = is_euclidean(model)
    for it in range(max_iter + 1):
        if not len(active):
            break
        fb = sampler.sample_positions(model, data, Q[active])
        r = np.concatenate([robot.loops.residual_batch(fb),
                            robot.task.error_batch(fb, X[active])], axis=1)
        J = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)],
                           axis=1)
        rn = np.sqrt(np.einsum("ij,ij->i", r, r))
        stop = rn < tol if it < max_iter else np.ones(len(active), bool)
        res[active], A[active] = rn, J
        keep = ~stop
        active, r, J = active[keep], r[keep], J[keep]
        if not len(active):
            break
        dq = -_step(J, r)
        step = np.sqrt(np.einsum("ij,ij->i", dq, dq))
        long = step > 0.5  # keep Newton near the branch it started on
        dq[long] *= (0.5 / step[long])[:, None]
        Q[active] = integrate_batch(model, Q[active], dq, euclidean=euclidean)
    return Q, res, A


def _step(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Newton steps J^-1 r (LU when square, else least squares), shapes (n, rows)."""
    if J.shape[1] == J.shape[2]:
        try:
            return np.linalg.solve(J, r[..., None])[..., 0]
        except np.linalg.LinAlgError:  # a singular one: each on its own, as _newton does
            out = np.zeros((len(J), J.shape[2]))
            for k in range(len(J)):
                try:
                    out[k] = np.linalg.solve(J[k], r[k])
                except np.linalg.LinAlgError:
                    out[k] = np.linalg.lstsq(J[k], r[k], rcond=None)[0]
            return out
    pinv = np.linalg.pinv(J, rcond=np.finfo(float).eps * max(J.shape[1:]))
    return (pinv @ r[..., None])[..., 0]


#: Joints whose configuration is a vector space (pin.integrate is q + v).
_EUCLIDEAN = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelPX", "JointModelPY",
              "JointModelPZ", "JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned",
              "JointModelTranslation"}


def is_euclidean(model) -> bool:
    """Whether every joint of the model integrates as q + v (see integrate_batch)."""
    return model.nq == model.nv and all(j.shortname() in _EUCLIDEAN for j in model.joints[1:])


def integrate_batch(model, Q: np.ndarray, V: np.ndarray, *,
                    euclidean: bool | None = None) -> np.ndarray:
    """pin.integrate of every row: Q (n, nq), V (n, nv) -> (n, nq).

    Args:
        euclidean: :func:`is_euclidean` of the model, when the caller knows it.
    """
    if is_euclidean(model) if euclidean is None else euclidean:
        return Q + V
    return np.array([pin.integrate(model, q, dq) for q, dq in zip(Q, V)]).reshape(Q.shape)


def _task_of(robot: ParallelRobot, q: np.ndarray) -> np.ndarray:
    update_kinematics(robot, q)
    return robot.task.value(robot.data)


def _reach(robot: ParallelRobot, q: np.ndarray) -> float:
    """A length scale of the robot: the largest joint-to-end-effector distance [m]."""
    update_kinematics(robot, q)
    p = robot.data.oMf[robot.task.frame_id].translation
    d = [np.linalg.norm(robot.data.oMi[j].translation - p) for j in range(1, robot.model.njoints)]
    return 1.2 * max(d + [0.1])
