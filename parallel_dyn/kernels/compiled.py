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
import warnings

import numpy as np
import pinocchio as pin  # first: the extension uses the libpinocchio pin has loaded

from . import python as _python
from ._core import CoreModel  # the extension module (src/module.cpp)
from ._core import joint_wrench_maps as _core_joint_wrench_maps
from ._core import lu_solve as _core_lu_solve
from ._core import projection as _core_projection
from ._core import closure_terms as _core_closure_terms
from ._core import task_terms as _core_task_terms
from ._core import track_closures as _core_track_closures
from .settings import KernelsWarning, default_threads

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
    or None when a closure is of a type the C++ does not know (general_spec), the task
    has more than one frame, or a point reached gimbal lock (then the caller solves in Python,
    which raises TaskSingularityError there)."""
    from ._core import PointNewton  # deferred: an older _core build may lack it
    spec = general_spec(loops, task)  # every closure type (src/closures.cpp)
    if spec is None or len(spec[1]) != 1:  # one task frame
        return None
    (kinds, fa, fb, E, r, B), parts = spec
    tf, rows, reference = parts[0][0], parts[0][1], np.asarray(parts[0][2], float).reshape(3, 3)
    hit = _points.get(id(model))
    if hit is None or hit[0] is not model:
        with _lock:
            if len(_points) >= _CACHE_SIZE:
                _points.pop(next(iter(_points)))
            hit = _points[id(model)] = (model, PointNewton(model.saveToString()))
    Q0, X = _c(Q0), _c(np.asarray(X, float).reshape(len(Q0), len(rows)))
    n, m = len(Q0), int(loops.rows)
    Q, res = np.empty((n, model.nq)), np.empty(n)
    A = np.empty((n, m + len(rows), model.nv))
    its = np.empty(n, dtype=np.int32)
    hit[1].solve(Q0, X, kinds, fa, fb, _c(E), r, _c(B), tf, rows, _c(reference), float(tol),
                 int(max_iter), Q, res, A, its, _threads(threads))
    if np.any(its < 0):
        return None
    return Q, res, A, its


def projection(A: np.ndarray, b: np.ndarray, m: int, iv: list[int], *, factors=None,
               threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.projection`: with ``factors`` (lu_factor's,
    of a square A), G = A^-1 [0; I] is solved with them (the same bits as factoring A
    again: lu_solve_factored does PartialPivLU::solve's operations)."""
    A, b = _c(A), _c(b)
    n, rows, nv = A.shape
    d, na, iv = rows - m, len(iv), [int(i) for i in iv]
    given = isinstance(factors, tuple) and rows == nv  # (the Python kernels' are A itself)
    if given:
        rhs = np.zeros((n, rows, d))
        rhs[:, m:, :] = np.eye(d)
        G = lu_solve_factored(factors, rhs, threads=threads)
    else:
        G = np.empty((n, nv, d))
    N, r = np.empty((n, d, na)), np.empty((n, d))
    lam0, Lam, sigma = np.empty((n, m)), np.empty((n, m, na)), np.empty(n)
    _core_projection(A, b, int(m), iv, G, N, r, lam0, Lam, sigma, _threads(threads), given)
    return G, N, r, lam0, Lam, sigma


def path_screen(A: np.ndarray, m: int, iv: list[int], *, det_I: bool = True,
                threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.path_screen` (plain-loop LU and Cholesky,
    src/singular.cpp)."""
    from ._core import path_screen as _screen  # deferred: an older _core build may lack it
    A = _c(A)
    n = len(A)
    b1, b2, d2 = np.empty(n), np.empty(n), np.empty(n)
    d1 = np.empty(n) if det_I else None
    _screen(A, int(m), [int(i) for i in iv], b1, d1, b2, d2, _threads(threads))
    return b1, d1, b2, d2


def inverse_condition(M: np.ndarray, *, threads: int | None = None) -> np.ndarray:
    """See :func:`parallel_dyn.kernels.python.inverse_condition` (one-sided Jacobi,
    src/singular.cpp: equal to LAPACK's to about eps * cond)."""
    from ._core import inverse_condition as _inv_cond  # deferred: an older _core build may lack it
    M = _c(M)
    out = np.empty(len(M))
    _inv_cond(M, out, _threads(threads))
    return out


#: The closure types already reported as having no compiled form (one warning each).
_reported: set[str] = set()


def _no_compiled_form(closure) -> None:
    """Say once per closure type that the compiled kernels leave it to Python."""
    name = type(closure).__name__
    if name in _reported:
        return
    _reported.add(name)
    warnings.warn(f"closure type {getattr(closure, 'kind', name)!r} ({name}) has no compiled "
                  "form (compiled_form() is None): robots with it run on the Python kernels "
                  "(same results, slower)", KernelsWarning, stacklevel=3)


def closure_spec(loops):
    """The compiled kernels' description of a robot's closures: (kinds, frames_a,
    frames_b, E (c, 3, 2), r (c,), B (c, 36)) as src/closures.hpp reads them, or None
    when a closure has no compiled form (then Python computes, and a KernelsWarning
    says so once per closure type).

    Each closure gives its own form (``compiled_form()``: code, E, r, B, see
    :meth:`parallel_dyn.model.closures.base.LoopClosure.compiled_form`); nothing here
    knows the closure types.
    """
    closures = getattr(loops, "closures", None)
    if closures is None:
        return None
    c_n = len(closures)
    kinds, fa, fb = [], [], []
    E, r, B = np.zeros((c_n, 3, 2)), [0] * c_n, np.zeros((c_n, 36))
    for i, c in enumerate(closures):
        form = getattr(c, "compiled_form", None)
        form = form() if callable(form) else None
        if form is None:
            _no_compiled_form(c)
            return None
        code, e, rows, data = form
        if e is not None:
            E[i] = e
        if data is not None:
            data = np.asarray(data, float).ravel()
            B[i, :data.size] = data
        kinds.append(int(code))
        r[i] = int(rows)
        fa.append(int(c.frame_a_id))
        fb.append(int(c.frame_b_id))
    return kinds, fa, fb, E, r, B


def task_parts(task):
    """[(frame id, rows, R_ref as 9 numbers)] (one part per frame, src/closures.hpp), as
    the task gives them (``compiled_parts()``, model.tasks), or None for a task without
    that method (then Python computes)."""
    parts = getattr(task, "compiled_parts", None)
    return parts() if callable(parts) else None


def general_spec(loops, task):
    """(closure_spec(loops), task_parts(task)): every closure type and both task types
    (what track_positions hands to src/closures.cpp), or None when either is None."""
    spec, parts = closure_spec(loops), task_parts(task)
    if spec is None or parts is None:
        return None
    return spec, parts


def track_positions(model: pin.Model, loops, task, t: np.ndarray, X: np.ndarray,
                    q_guess: np.ndarray, *, tol: float, max_iter: int,
                    threads: int | None = None):
    """Newton positions along a task trajectory (the port of kinematics.solvers.track's
    continuation): (Q (n, nq), samples solved), or None when the robot's closures or
    task are not of the types the C++ knows. Q rows from ``solved`` on are not valid:
    the caller continues (and reports the failure) in Python."""
    spec = general_spec(loops, task)
    if spec is None:
        return None
    (kinds, fa, fb, E, r, B), parts = spec
    core = core_model(model, gravity=False)
    t, X = _c(t), _c(X)
    Q = np.zeros((len(t), model.nq))
    its = np.zeros(len(t), dtype=np.int32)
    solved, _ = _core_track_closures(core, t, X, _c(q_guess), kinds, fa, fb, E, r, B, parts,
                                     float(tol), int(max_iter), Q, its)
    return Q, int(solved)


_spec_cache: dict[int, tuple] = {}


def _cached_spec(loops):
    """closure_spec(loops), cached per constraints object (they are immutable)."""
    hit = _spec_cache.get(id(loops))
    if hit is not None and hit[0] is loops:
        return hit[1]
    spec = closure_spec(loops)
    if len(_spec_cache) >= _CACHE_SIZE:
        _spec_cache.pop(next(iter(_spec_cache)))
    _spec_cache[id(loops)] = (loops, spec)  # the object is kept: its id stays unique
    return spec


def _velocities(fb, n: int, F: int) -> np.ndarray:
    """(linear, angular) velocities (n, F, 6) of a frame batch (zeros where not read)."""
    vel = np.zeros((n, F, 6))
    if fb.v is not None:
        vel[:, :, :3] = fb.v
    if fb.w is not None:
        vel[:, :, 3:] = fb.w
    return vel


def loop_terms(loops, fb, *, residual: bool = False, jacobian: bool = False,
               drift: bool = False, threads: int | None = None):
    """The stacked loop residuals phi (n, m), Jacobians K (n, m, nv) and drifts gamma
    (n, m) of a frame batch, computed in C++ for every closure type (src/closures.cpp),
    each None unless asked; None altogether when a closure is of a type the C++ does
    not know (the caller then uses the closures' own Python mathematics)."""
    spec = _cached_spec(loops)
    if spec is None:
        return None
    kinds, fa, fb_ids, E, r, B = spec
    try:
        ca, cb = [fb.ids[f] for f in fa], [fb.ids[f] for f in fb_ids]
    except KeyError:
        return None  # a batch without the loops' frames: the Python path says so
    if fb.p is None or (fb.R is None and any(k >= 2 for k in kinds)) or \
            (jacobian and fb.J is None) or (drift and fb.acc is None) or \
            (drift and fb.w is None and any(k in (2, 4, 5) for k in kinds)) or \
            (drift and fb.v is None and 5 in kinds):
        return None  # a batch without what the closures read: the Python path says so
    p = _c(fb.p)
    n, F = p.shape[:2]
    nv = fb.J.shape[-1] if fb.J is not None else 0
    m = loops.rows
    phi = np.empty((n, m)) if residual else None
    K = np.empty((n, m, nv)) if jacobian else None
    gam = np.empty((n, m)) if drift else None
    R = None if fb.R is None else _c(fb.R)
    J = _c(fb.J) if jacobian else None
    acc = _c(fb.acc) if drift else None
    vel = _velocities(fb, n, F) if drift else None
    _core_closure_terms(kinds, ca, cb, E, r, B, p, R, J, acc, vel, phi, K, gam,
                        _threads(threads))
    return phi, K, gam


def task_terms(task, fb, *, jacobian: bool = False, drift: bool = False,
               threads: int | None = None):
    """The Jacobian (n, nt, nv) and drift (n, nt) of a TaskMap or MultiFrameTask from a
    frame batch, in C++ (each None unless asked); None when the task is of another
    type or a sample is at gimbal lock (the caller's Python path then raises)."""
    parts = task_parts(task)
    if parts is None:
        return None
    try:
        parts = [(fb.ids[f], rows, ref) for f, rows, ref in parts]
    except KeyError:
        return None
    if (fb.R is None and any(r >= 3 for _, rows, _ in parts for r in rows)) or \
            (jacobian and fb.J is None) or (drift and fb.acc is None) or \
            (drift and fb.w is None and any(r >= 3 for _, rows, _ in parts for r in rows)):
        return None  # the Python path says what is missing
    base = fb.J if fb.J is not None else fb.acc
    n, F = base.shape[:2]
    nv = fb.J.shape[-1] if fb.J is not None else 0
    nt = sum(len(x[1]) for x in parts)
    Jt = np.empty((n, nt, nv)) if jacobian else None
    dt = np.empty((n, nt)) if drift else None
    R = None if fb.R is None else _c(fb.R)
    ok = _core_task_terms(parts, R, _c(fb.J) if jacobian else None,
                          _c(fb.acc) if drift else None,
                          _velocities(fb, n, F) if drift else None, Jt, dt, n, F, nv,
                          _threads(threads))
    return (Jt, dt) if ok else None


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


# ---- distribution kernels (src/distribution.cpp) ----
def distribution_reduce(N: np.ndarray, r: np.ndarray, H: np.ndarray, g: np.ndarray, *,
                        threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.distribution_reduce` (Eigen's Jacobi SVD)."""
    from ._core import distribution_reduce as _reduce  # deferred: an older _core build may lack it
    N, r, H, g = _c(N), _c(r), _c(H), _c(g)
    n, dof, na = N.shape
    nr = na - dof
    tau_p, Z, Hr = np.empty((n, na)), np.empty((n, na, nr)), np.empty((n, nr, nr))
    gr, P = np.empty((n, nr)), np.empty((n, dof, na))
    _reduce(N, r, H, g, tau_p, Z, Hr, gr, P, _threads(threads))
    return tau_p, Z, Hr, gr, P


def distribution_free(tau_p: np.ndarray, Z: np.ndarray, Hr: np.ndarray, gr: np.ndarray,
                      H: np.ndarray, g: np.ndarray, P: np.ndarray, *, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.distribution_free` (Eigen's Cholesky)."""
    from ._core import distribution_free as _free  # deferred: an older _core build may lack it
    tau_p, Z, Hr, gr, H, g, P = (_c(x) for x in (tau_p, Z, Hr, gr, H, g, P))
    n, dof = P.shape[:2]
    tau, y, ok = np.empty(tau_p.shape), np.empty((n, dof)), np.empty(n, dtype=np.uint8)
    _free(tau_p, Z, Hr, gr, H, g, P, tau, y, ok, _threads(threads))
    return tau, y, ok


def gram(D: np.ndarray, F0: np.ndarray, *, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.gram`."""
    from ._core import gram as _gram  # deferred: an older _core build may lack it
    D, F0 = _c(D), _c(F0)
    n, _, na = D.shape
    H, g = np.empty((n, na, na)), np.empty((n, na))
    _gram(D, F0, H, g, _threads(threads))
    return H, g


def lu_factor(A: np.ndarray, *, det: bool = False, threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.lu_factor`: the factors are Eigen's
    (LU (n, r*r), permutation (n, r)); an exactly singular matrix raises as NumPy."""
    from ._core import lu_factor as _factor  # deferred: an older _core build may lack it
    A = _c(A)
    n, r = A.shape[:2]
    LU, perm = np.empty((n, r * r)), np.empty((n, r), dtype=np.intc)
    d = np.empty(n) if det else None
    if not _factor(A, LU, perm, d, _threads(threads)):
        raise np.linalg.LinAlgError("Singular matrix")
    return (LU, perm), d


def lu_solve_factored(factors, rhs: np.ndarray, *, threads: int | None = None) -> np.ndarray:
    """See :func:`parallel_dyn.kernels.python.lu_solve_factored` (the same bits as
    :func:`lu_solve`)."""
    from ._core import lu_solve_factored as _solve  # deferred: an older _core build may lack it
    LU, perm = factors
    vec = rhs.ndim == 2
    b = _c(rhs[..., None] if vec else rhs)
    x = np.empty(b.shape)
    _solve(LU, perm, b, x, _threads(threads))
    return x[..., 0] if vec else x


def csv_rows(table: np.ndarray) -> bytes:
    """See :func:`parallel_dyn.kernels.python.csv_rows`: each value as the shortest
    text that parses back to the same double (``std::to_chars``, src/csv_format.cpp:
    e.g. ``0.1``, ``-0``, ``1e+20``, ``5e-324``, ``123``, a large integer value exactly;
    ``inf``, ``-inf``, and ``nan`` for any NaN, as the Python kernel): other text, the
    same values, 6-10x faster."""
    try:
        from ._core import csv_rows as _rows
    except ImportError:  # a compiled core built before the formatter (rebuild to use it)
        return _python.csv_rows(table)
    table = _c(table)
    if table.ndim == 1:  # one value per row, as numpy.savetxt
        table = table.reshape(-1, 1)
    if table.ndim != 2:
        return _python.csv_rows(table)  # numpy.savetxt's error
    return _rows(table)
