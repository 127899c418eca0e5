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

from . import _core

NAME = "compiled"
_lock = threading.Lock()
_cache: dict[int, tuple[pin.Model, "_core.CoreModel", list]] = {}
_CACHE_SIZE = 64


def core_model(model: pin.Model, *, gravity: bool = True) -> "_core.CoreModel":
    """The C++ copy of ``model`` (made at first use, then cached per model object);
    with ``gravity``, its gravity is brought up to date with the model's."""
    key = id(model)
    hit = _cache.get(key)
    if hit is not None and hit[0] is model:
        core, g_last = hit[1], hit[2]
    else:
        with _lock:
            core = _core.CoreModel(model.saveToString())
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
        from . import default_threads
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
               angular_velocity: bool = True, data: pin.Data | None = None,
               threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.frame_bias` (``data`` is not used)."""
    core = core_model(model, gravity=False)
    Q, V = _c(Q), _c(V)
    n, F, fs = len(Q), len(frame_ids), [int(f) for f in frame_ids]
    acc = np.empty((n, F, 6))
    w = np.empty((n, F, 3)) if angular_velocity else None
    core.frame_bias(Q, V, fs, acc, w, _threads(threads))
    return acc, w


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


def projection(A: np.ndarray, b: np.ndarray, m: int, iv: list[int], *,
               threads: int | None = None):
    """See :func:`parallel_dyn.kernels.python.projection`."""
    A, b = _c(A), _c(b)
    n, rows, nv = A.shape
    d, na, iv = rows - m, len(iv), [int(i) for i in iv]
    G, N, r = np.empty((n, nv, d)), np.empty((n, d, na)), np.empty((n, d))
    lam0, Lam, sigma = np.empty((n, m)), np.empty((n, m, na)), np.empty(n)
    _core.projection(A, b, int(m), iv, G, N, r, lam0, Lam, sigma, _threads(threads))
    return G, N, r, lam0, Lam, sigma
