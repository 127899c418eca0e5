"""The compiled kernels (C++ on Pinocchio, :mod:`parallel_dyn.kernels._core`).

Same signatures and results as :mod:`parallel_dyn.kernels.python`. Each call runs a
whole batch in C++ with the GIL released, split over ``threads`` threads (default:
:func:`parallel_dyn.kernels.default_threads`), into NumPy arrays allocated here;
results do not depend on the number of threads (every sample is computed alone).

The pin.Model crosses once, as its text serialisation (``model.saveToString()``
loaded by ``Model::loadFromString`` in C++), into a copy cached per model object.
A loaded robot's model is immutable except for its gravity, which is copied again
whenever it changed (tests and studies set it on loaded robots).
"""
from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin  # first: the extension uses the libpinocchio pin has loaded

from . import python as _python
from ._core import CoreModel  # the extension module (src/module.cpp)
from ._core import joint_wrench_maps as _core_joint_wrench_maps
from ._core import lu_solve as _core_lu_solve
from ._core import projection as _core_projection

NAME = "compiled"
_lock = threading.Lock()
_cache: dict[int, tuple[pin.Model, "CoreModel", list]] = {}
_CACHE_SIZE = 64


def core_model(model: pin.Model, *, gravity: bool = True) -> "CoreModel":
    """The C++ copy of ``model`` (made at first use, then cached per model object);
    with ``gravity``, its gravity is brought up to date with the model's."""
    key = id(model)
    hit = _cache.get(key)
    if hit is not None and hit[0] is model:
        core, g_last = hit[1], hit[2]
    else:
        with _lock:
            core = CoreModel(model.saveToString())
            g_last = [None]
            if len(_cache) >= _CACHE_SIZE:
                _cache.pop(next(iter(_cache)))
            _cache[key] = (model, core, g_last)  # the model is kept: its id stays unique
    if not gravity:
        return core
    g = model.gravity.vector
    if g_last[0] is None or not np.array_equal(g, g_last[0]):
        core.set_gravity(np.ascontiguousarray(g, dtype=float))
        g_last[0] = g.copy()
    return core


def _threads(threads: int | None) -> int:
    if threads is None:
        from .settings import default_threads
        return default_threads()
    return max(1, int(threads))


def _c(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float)


def frame_placements(model: pin.Model, Q: np.ndarray, frame_ids: list[int], *,
                     rotations: bool = True, jacobians: bool = True, data: pin.Data | None = None,
                     threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.frame_placements` (``data`` is not used)."""
    core = core_model(model, gravity=False)
    Q = _c(Q)
    n, F, fs = len(Q), len(frame_ids), [int(f) for f in frame_ids]
    p = np.empty((n, F, 3))
    R = np.empty((n, F, 3, 3)) if rotations else None
    J = np.empty((n, F, 6, model.nv)) if jacobians else None
    core.frame_placements(Q, fs, p, R, J, _threads(threads))
    return p, R, J


def frame_bias(model: pin.Model, Q: np.ndarray, V: np.ndarray, frame_ids: list[int], *,
               angular_velocity: bool = True, linear_velocity: bool = False,
               data: pin.Data | None = None, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.frame_bias` (``data`` is not used)."""
    core = core_model(model, gravity=False)
    Q, V = _c(Q), _c(V)
    n, F, fs = len(Q), len(frame_ids), [int(f) for f in frame_ids]
    acc = np.empty((n, F, 6))
    w = np.empty((n, F, 3)) if angular_velocity else None
    v = np.empty((n, F, 3)) if linear_velocity else None
    core.frame_bias(Q, V, fs, acc, w, v, _threads(threads))
    return acc, w, v


def rnea(model: pin.Model, Q: np.ndarray, V: np.ndarray, A: np.ndarray, joint_ids: list[int], *,
         data: pin.Data | None = None, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.rnea` (``data`` is not used)."""
    core = core_model(model)
    Q, V, A = _c(Q), _c(V), _c(A)
    n, nj, js = len(Q), len(joint_ids), [int(j) for j in joint_ids]
    b = np.empty((n, model.nv))
    f = np.empty((n, nj, 6))
    R = np.empty((n, nj, 3, 3))
    p = np.empty((n, nj, 3))
    core.rnea(Q, V, A, js, b, f, R, p, _threads(threads))
    return b, f, R, p


# -- the workspace map's point solves (src/newton_points.cpp) ------------------------------
_points: dict[int, tuple[pin.Model, object]] = {}


def newton_points(model: pin.Model, loops, task, Q0: np.ndarray, X: np.ndarray, *,
                  tol: float, max_iter: int, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.newton_points`: (Q, res, A, iterations),
    or None when a closure is of a kind the C++ does not know, the task is not a
    one-frame TaskMap, or a point reached gimbal lock (then the caller solves in Python,
    which raises TaskSingularityError there)."""
    from ._core import PointNewton
    spec = newton_spec(loops, task)
    if spec is None:
        return None
    kinds, fa, fb, E, tf, rows = spec
    reference = getattr(task, "reference", None)
    if any(k not in (0, 1, 2, 3) for k in kinds) or reference is None:
        return None
    hit = _points.get(id(model))
    if hit is None or hit[0] is not model:
        with _lock:
            if len(_points) >= _CACHE_SIZE:
                _points.pop(next(iter(_points)))
            hit = _points[id(model)] = (model, PointNewton(model.saveToString()))
    Q0, X = _c(Q0), _c(np.asarray(X, float).reshape(len(Q0), len(rows)))
    n, m = len(Q0), sum((2, 3, 5, 6)[k] for k in kinds)
    Q, res = np.empty((n, model.nq)), np.empty(n)
    A = np.empty((n, m + len(rows), model.nv))
    its = np.empty(n, dtype=np.int32)
    hit[1].solve(Q0, X, kinds, fa, fb, _c(E), tf, rows, _c(reference), float(tol),
                 int(max_iter), Q, res, A, its, _threads(threads))
    if np.any(its < 0):
        return None
    return Q, res, A, its


def projection(A: np.ndarray, b: np.ndarray, m: int, iv: list[int], *,
               threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.projection`."""
    A, b = _c(A), _c(b)
    n, rows, nv = A.shape
    d, na, iv = rows - m, len(iv), [int(i) for i in iv]
    G, N, r = np.empty((n, nv, d)), np.empty((n, d, na)), np.empty((n, d))
    lam0, Lam, sigma = np.empty((n, m)), np.empty((n, m, na)), np.empty(n)
    _core_projection(A, b, int(m), iv, G, N, r, lam0, Lam, sigma, _threads(threads))
    return G, N, r, lam0, Lam, sigma


#: LoopClosure kinds the compiled Newton knows (their codes in src/kernels.hpp).
CLOSURE_KINDS = {"planar_point": 0, "point": 1, "revolute": 2, "frame": 3}


def newton_spec(loops, task):
    """The compiled Newton's description of a robot's loops and task, or None when a
    closure or the task map is of a type it does not know (then Python solves).

    Closure types are recognised by their registered name (``type_name``); the
    planar basis E comes from the closure's row selector ``[E^T, 0]``.
    """
    closures = getattr(loops, "closures", None)
    if closures is None or getattr(task, "frame_ids", None) is not None:
        return None  # multi-frame tasks: Python
    kinds, fa, fb, E = [], [], [], np.zeros((len(closures), 3, 2))
    for i, c in enumerate(closures):
        kind = getattr(c, "type_name", getattr(c, "kind", None))
        if kind not in CLOSURE_KINDS:
            return None  # subspace, universal, prismatic, new types: Python
        kinds.append(CLOSURE_KINDS[kind])
        fa.append(int(c.frame_a_id))
        fb.append(int(c.frame_b_id))
        if kind == "planar_point":
            S = np.asarray(c.selector, float)
            if S.shape != (2, 6) or np.any(S[:, 3:]):
                return None
            E[i] = S[:, :3].T
    rows = [int(r) for r in task.rows]
    return kinds, fa, fb, E, int(task.frame_id), rows


def track_positions(model: pin.Model, loops, task, t: np.ndarray, X: np.ndarray,
                    q_guess: np.ndarray, *, tol: float, max_iter: int,
                    threads: int | None = None):
    """Newton positions along a task trajectory (the port of kinematics.solvers.track's
    continuation): (Q (n, nq), samples solved), or None when the robot's closures or
    task are not of the kinds the C++ knows. Q rows from ``solved`` on are not valid:
    the caller continues (and reports the failure) in Python."""
    spec = newton_spec(loops, task)
    if spec is None:
        return None
    kinds, fa, fb, E, tf, rows = spec
    core = core_model(model, gravity=False)
    t, X = _c(t), _c(X)
    Q = np.zeros((len(t), model.nq))
    its = np.zeros(len(t), dtype=np.int32)
    solved, _ = core.track_positions(t, X, _c(q_guess), kinds, fa, fb, E, tf, rows,
                                     float(tol), int(max_iter), Q, its)
    return Q, int(solved)


def joint_wrench_maps(f: np.ndarray, Rj: np.ndarray, pj: np.ndarray, Wl: np.ndarray,
                      pa: np.ndarray, sign: np.ndarray, lam0: np.ndarray, Lam: np.ndarray, *,
                      threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.joint_wrench_maps`."""
    f, Rj, pj, Wl, pa, sign, lam0, Lam = (_c(x) for x in (f, Rj, pj, Wl, pa, sign, lam0, Lam))
    n, J = f.shape[:2]
    na = Lam.shape[2]
    w0, W = np.empty((n, J, 6)), np.empty((n, J, 6, na))
    _core_joint_wrench_maps(f, Rj, pj, Wl, pa, sign, lam0, Lam, w0, W, _threads(threads))
    return w0, W


def lu_solve(A: np.ndarray, rhs: np.ndarray, *, det: bool = False, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.lu_solve` (an exactly singular matrix is
    handed to the Python one, which raises as NumPy does)."""
    A = _c(A)
    vec = rhs.ndim == 2
    b = _c(rhs[..., None] if vec else rhs)
    x = np.empty(b.shape)
    d = np.empty(len(A)) if det else None
    if not _core_lu_solve(A, b, x, d, _threads(threads)):
        return _python.lu_solve(A, rhs, det=det)
    return (x[..., 0] if vec else x), d
