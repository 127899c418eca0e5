"""The feasible (u, x) polygons of a path by LPs, where the elimination would grow too
much (:mod:`.path_constraints` for the notation).

At each grid point the polygon is the projection on (u, x) of the polytope
``G [u, x, xi] <= h`` (with the box ``0 <= x <= CAP``, ``|u| <= CAP`` in scaled units).
Its vertices are found exactly (to the LP's tolerance) by support LPs (SciPy's
``linprog``, HiGHS): the extreme points in the four axis directions, then, for every
edge found, the extreme point in the edge's outward normal, until no edge moves
(the classic 2-D projection by edge refinement). About 2 LPs per vertex, 1-2 ms each.
"""
from __future__ import annotations

import numpy as np

#: HiGHS tolerances for the support LPs (scaled units).
LP_TOL = 1e-10


def _support(A, b, bounds, d, nz):
    from scipy.optimize import linprog  # deferred: scipy.optimize is slow to import
    res = linprog(-np.r_[d, np.zeros(nz)], A_ub=A, b_ub=b, bounds=bounds, method="highs",
                  options={"primal_feasibility_tolerance": LP_TOL,
                           "dual_feasibility_tolerance": LP_TOL})
    return None if res.status != 0 else res.x[:2]


def polygon(A, b, cap: float, x_cap: float) -> list:
    """Vertices (u_hat, x_hat) in counter-clockwise order of one point's projection
    (empty when infeasible)."""
    nz = A.shape[1] - 2
    bounds = [(-cap, cap), (0.0, x_cap)] + [(None, None)] * nz
    first = [_support(A, b, bounds, np.array(d, float), nz)
             for d in ((1, 0), (0, 1), (-1, 0), (0, -1))]
    if any(p is None for p in first):
        return []
    verts = []
    for p in first:
        if not any(np.allclose(p, v, rtol=1e-12, atol=1e-12) for v in verts):
            verts.append(p)
    k, guard = 0, 0
    while k < len(verts) and len(verts) > 1 and guard < 200:
        a, c = verts[k], verts[(k + 1) % len(verts)]
        normal = np.array([c[1] - a[1], a[0] - c[0]])     # outward for counter-clockwise
        size = np.linalg.norm(normal)
        guard += 1
        if size < 1e-14 * (1 + np.abs(a).max()):
            k += 1
            continue
        normal /= size
        p = _support(A, b, bounds, normal, nz)
        if p is not None and normal @ p > normal @ a + 1e-9 * (1 + np.abs(p).max()):
            verts.insert(k + 1, p)
        else:
            k += 1
    return verts


def _rows(p: list) -> list:
    """Half-planes (unit row, rhs) of a convex polygon, segment or point."""
    if len(p) > 2:
        out = []
        for i in range(len(p)):
            a, c = p[i], p[(i + 1) % len(p)]
            nrm = np.array([c[1] - a[1], a[0] - c[0]])
            size = np.linalg.norm(nrm)
            if size > 0:
                out.append((nrm / size, float(nrm @ a / size)))
        return out
    a, c = p[0], p[-1]
    d = c - a
    if np.linalg.norm(d) == 0:
        d = np.array([1.0, 0.0])
    d = d / np.linalg.norm(d)
    nrm = np.array([d[1], -d[0]])
    return [(nrm, float(nrm @ a)), (-nrm, float(-nrm @ a)), (d, float(d @ c)),
            (-d, float(-d @ a))]


def project(G: np.ndarray, h: np.ndarray, cap: float, x_max: float | None):
    """(scale X, F (n, m, 2), g (n, m)): every grid point's polygon by :func:`polygon` as
    unit half-planes in scaled units (G, h unscaled; an empty polygon is 0 <= -1)."""
    n = G.shape[0]
    A = [G[k].copy() for k in range(n)]
    # scale: the median of a few points' largest x
    probe = [polygon(A[k], h[k], 1e12, 1e12) for k in np.linspace(0, n - 1, 5).astype(int)]
    tops = [max(v[1] for v in p) for p in probe if p]
    tops = [t for t in tops if 0 < t < 1e11]
    scale = float(np.median(tops)) if tops else 1.0
    x_cap = cap if x_max is None else min(cap, x_max / scale)
    polys = []
    for k in range(n):
        Ak = A[k]
        Ak[:, :2] *= scale
        polys.append(polygon(Ak, h[k], cap, x_cap))
    m = max([max(len(p), 4) for p in polys] + [4])
    F = np.zeros((n, m, 2))
    g = np.ones((n, m))
    for k, p in enumerate(polys):
        if not p:
            g[k, 0] = -1.0           # 0 <= -1: no state
            continue
        for i, (row, rhs) in enumerate(_rows(p)):
            F[k, i], g[k, i] = row, rhs
    return scale, F, g
