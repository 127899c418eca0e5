"""TOPP-RA: the time-optimal path parameterisation by reachability analysis.

Pham and Pham, "A new approach to time-optimal path parameterization based on
reachability analysis", IEEE T-RO 34(3), 2018. On the grid s_0 < ... < s_{n-1}
the state is x_i = sd_i^2 and the control u_i = sdd on [s_i, s_{i+1}], with
``x_{i+1} = x_i + 2 delta_i u_i`` (constant path acceleration on each interval). The
discretisation is the paper's interpolation scheme: ``(u_i, x_i)`` in the feasible
polygon of point i and ``(u_i, x_{i+1})`` in point i+1's, so that the torques just
after and just before every grid point are within the limits
(:func:`.path_constraints.interpolated`; the collocation scheme, point i's polygon
alone, let the torques jump beyond the limits at the grid points' left sides).

- Backward pass: the controllable sets ``K_{n-1} = {x_end}``,
  ``K_i = {x : exists u, (u, x) feasible at i, x + 2 delta_i u in K_{i+1}}``, two
  two-variable LPs per point (max and min x);
- forward pass: from x_0 = x_start, the greedy ``u_i = max u`` with ``(u, x_i)``
  feasible and ``x_i + 2 delta_i u in K_{i+1}``, which is time-optimal.

The LPs have two variables and a few half-planes (the free torques are already
eliminated), so they are solved exactly: an LP optimum is at a vertex, and the
candidates are the polygon's vertices inside the strip ``lo <= x + 2 delta u <= hi``
and the crossings of the strip's two lines with the polygon's edges, the polygon
being precomputed per point (:func:`polygons`). (HiGHS costs 0.1-1.4 ms per LP of this
size through highspy or SciPy's linprog, 3n LPs per path; here a step is a few float
operations on a polygon of about five vertices; tests/test_time_optimal.py checks the
sets against SciPy HiGHS's LPs over (u, x, tau).)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .path_constraints import FEAS_TOL, PathConstraints, interpolated


@dataclass
class Parameterisation:
    """The result of the two passes (scaled units of the constraints: x = X x_hat).

    Attributes:
        K: controllable sets [lo, hi] per point, shape (n, 2) (nan where empty);
        x: squared path speeds chosen, shape (n,); u: path accelerations of the
        intervals, shape (n,) (the last one: the feasible u at the end closest to the
        previous interval's); limited_by_set: True where u_i was cut by K_{i+1} (the
        point's own constraints allowed more), shape (n,).
    """

    K: np.ndarray
    x: np.ndarray
    u: np.ndarray
    limited_by_set: np.ndarray


def polygons(C: PathConstraints) -> list[list[tuple[float, float]]]:
    """Every entry's feasible polygon as its vertices (u_hat, x_hat) in angular order
    about their centroid (a segment or a point when degenerate; empty when infeasible).
    The passes take the intervals' polygons: ``polygons(interpolated(C, s))``."""
    V, valid = C.V, C.valid
    cnt = valid.sum(axis=1)
    cen = np.where(valid[..., None], V, 0.0).sum(axis=1) / np.maximum(cnt, 1)[:, None]
    d = (V - cen[:, None, :]) / np.maximum(np.abs(V).max(axis=1, keepdims=True), 1e-300)
    ang = np.where(valid, np.arctan2(d[..., 1], d[..., 0]), np.inf)
    top = int(cnt.max()) if cnt.size else 0
    order = np.argsort(ang, axis=1)[:, :top]
    Vs = np.take_along_axis(V, order[..., None], axis=1).tolist()
    return [row[:c] for row, c in zip(Vs, cnt.tolist())]


def _cross(y0: float, y1: float, z0: float, z1: float, h: float) -> float:
    """z where y = h on the segment from (y0, z0) to (y1, z1), interpolated from the
    nearer end (an edge may reach the polygons' far cap: no cancellation)."""
    if abs(h - y0) > abs(h - y1):
        y0, y1, z0, z1 = y1, y0, z1, z0
    return z0 + (h - y0) / (y1 - y0) * (z1 - z0)


def controllable_step(poly, two_delta: float, lo: float, hi: float):
    """K_i = (min x, max x) over the polygon cut by lo <= x + two_delta u <= hi, or None.

    The optimum of a linear objective over a convex polygon is at a vertex: here the
    polygon's vertices inside the strip and the points where the strip's lines cross
    its edges."""
    if not poly:
        return None
    tol = FEAS_TOL * (1.0 + max(abs(lo), abs(hi)))
    ys = [two_delta * u + x for u, x in poly]
    xs = [p[1] for p, y in zip(poly, ys) if lo - tol <= y <= hi + tol]
    n = len(poly)
    for k in range(n if n > 2 else n - 1):
        (_, x0), (_, x1) = poly[k], poly[(k + 1) % n]
        y0, y1 = ys[k], ys[(k + 1) % n]
        for h in (lo, hi):
            if (y0 - h) * (y1 - h) < 0:
                xs.append(_cross(y0, y1, x0, x1, h))
    if not xs:
        return None
    return max(min(xs), 0.0), max(xs)


def backward(C: PathConstraints, s: np.ndarray, x_end: float, polys=None
             ) -> tuple[np.ndarray, int]:
    """The controllable sets K (n, 2) (scaled); the last point whose set is empty, or -1.

    ``polys``: the intervals' polygons (default ``polygons(interpolated(C, s))``)."""
    n = len(s)
    polys = polygons(interpolated(C, s)) if polys is None else polys
    K = np.full((n, 2), np.nan)
    if controllable_step(polys[-1], 0.0, x_end, x_end) is None:
        return K, n - 1
    K[-1] = x_end, x_end
    two_d = (2.0 * np.diff(s)).tolist()
    lo = hi = x_end
    for i in range(n - 2, -1, -1):
        k = controllable_step(polys[i], two_d[i], lo, hi)
        if k is None:
            return K, i
        K[i] = lo, hi = k
    return K, -1


def u_interval(poly, x: float) -> tuple[float, float]:
    """The feasible u at a given x in a polygon: (lo, hi), lo > hi if none (a state just
    above the polygon by rounding takes its highest vertex's u)."""
    if not poly:
        return np.inf, -np.inf
    tol = FEAS_TOL * (1.0 + abs(x))
    us = [u for u, xv in poly if abs(xv - x) <= tol]
    n = len(poly)
    for k in range(n if n > 2 else n - 1):
        (u0, x0), (u1, x1) = poly[k], poly[(k + 1) % n]
        if (x0 - x) * (x1 - x) < 0:
            us.append(_cross(x0, x1, u0, u1, x))
    if not us:
        top = max(poly, key=lambda p: p[1])
        if x > top[1]:
            us = [top[0]]
        else:
            return np.inf, -np.inf
    return min(us), max(us)


def forward(C: PathConstraints, s: np.ndarray, K: np.ndarray, x_start: float, polys=None
            ) -> Parameterisation:
    """The greedy pass from x_start (scaled): the largest u at each point that keeps the
    next state controllable."""
    n = len(s)
    polys = polygons(interpolated(C, s)) if polys is None else polys
    two_d = (2.0 * np.diff(s)).tolist()
    Kl = K.tolist()
    x, u = [0.0] * n, [0.0] * n
    cut = [False] * n
    x[0] = min(max(x_start, Kl[0][0]), Kl[0][1])
    for i in range(n - 1):
        lo, hi = u_interval(polys[i], x[i])
        klo, khi = Kl[i + 1]
        ulo, uhi = (klo - x[i]) / two_d[i], (khi - x[i]) / two_d[i]
        cut[i] = uhi < hi
        ui = min(hi, uhi)
        if ui < max(ulo, lo):  # rounding at a boundary
            ui = max(ulo, lo)
        xn = min(max(x[i] + two_d[i] * ui, klo), khi)
        x[i + 1] = xn
        u[i] = (xn - x[i]) / two_d[i]  # x_{i+1} = x_i + 2 delta u_i exactly
    lo, hi = u_interval(polys[-1], x[-1])
    prev = u[-2] if n > 1 else 0.0
    u[-1] = min(max(prev, lo), hi) if lo <= hi else prev
    return Parameterisation(K, np.array(x), np.array(u), np.array(cut))
