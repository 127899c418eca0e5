"""The feasible (path acceleration, squared path speed) of every grid point of a path.

At grid point i the torques that move the robot with path acceleration u = sdd and
squared path speed x = sd^2 are the solutions of ``N tau = a u + b x + c``
(:mod:`.path_dynamics`). With the SVD of N (``P = pinv(N^T)``, Z an orthonormal basis
of its null space, from :func:`parallel_dyn.kernels.distribution_reduce`, the same
elimination the distribution uses), every solution is::

    tau = P^T (a u + b x + c) + Z xi        (xi: the n_act - dof free torques)

so the torque limits, the passive joints' force limits (``F = F_c + F_a u + F_b x +
W_F tau``, per world component) and the actuated joints' rate limits
(``|dq_act/ds| sd <= vmax``, i.e. ``x <= (vmax / |q'_act|)^2``) are linear in
(u, x, xi). The redundancy is a decision variable: the feasible (u, x) is the
projection of that polytope on (u, x), obtained exactly by eliminating each free
torque in turn (Fourier-Motzkin; none for a square set, where tau is fixed by
(u, x)), vectorised over the grid; where that would grow beyond
:data:`MAX_FM_ROWS` rows (two or more free torques, many force rows) the polygons are
found by SciPy HiGHS's LPs over (u, x, xi) instead (:mod:`.polygon_lp`, slower). The result is a set of half-planes
``F_i [u, x] <= g_i`` per grid point, pruned to those that bound the polygon, and
the polygon's vertices (every feasible pairwise intersection), which the
reachability passes of :mod:`.reachability` use.

Variables are scaled (``u = X u_hat``, ``x = X x_hat``, X a typical squared speed)
and rows normalised, so that the tolerances are relative.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import kernels
from .path_dynamics import PathDynamics

#: Feasibility tolerance of the scaled, normalised half-planes (relative).
FEAS_TOL = 1e-9
#: Box that keeps every polygon bounded, in scaled units (|u_hat|, x_hat below it).
CAP = 1e6
#: Rows beyond which the elimination stops and the polygons are found by LPs instead
#: (:mod:`.polygon_lp`): two or more free torques, or many passive-force rows.
MAX_FM_ROWS = 40


@dataclass
class PathConstraints:
    """Half-planes ``F [u_hat, x_hat] <= g`` per grid point, with the polygons' vertices.

    Attributes:
        scale: X [1/s^2] (u = X u_hat, x = X x_hat); F: shape (n, m, 2); g: shape (n, m)
        (trivial rows are 0 <= 1); V: vertices, shape (n, p, 2); valid: shape (n, p);
        x_max: the largest feasible x_hat per point (the maximum velocity curve, MVC,
        squared and scaled), shape (n,), -inf where the point has no feasible state.
    """

    scale: float
    F: np.ndarray
    g: np.ndarray
    V: np.ndarray
    valid: np.ndarray
    x_max: np.ndarray


def linear_rows(pd_: PathDynamics, lower: np.ndarray, upper: np.ndarray, *,
                vmax: np.ndarray | None = None, force_limits: dict | None = None,
                task_speed: np.ndarray | None = None, task_acceleration: np.ndarray | None = None):
    """The constraints as rows ``G [u, x, xi] <= h`` (unscaled) per grid point.

    Args:
        lower, upper: torque bounds [N*m or N], shape (n_act,) (finite);
        vmax: actuated joint rate limits [rad/s or m/s], shape (n_act,) (inf: none);
        force_limits: {passive joint: Fmax [N]}: |F_x|, |F_y|, |F_z| <= Fmax;
        task_speed, task_acceleration: per task coordinate bounds on |x_dot| = |x'| sd and
        |x_ddot| = |x' u + x'' x| [m/s, m/s^2 or rad], shape (n_task,) (inf: none).
    Returns:
        (G (n, m, 2 + r), h (n, m), Tc (n, n_act), Ta, Tx, Z (n, n_act, r)).
    """
    n, dof, na = pd_.N.shape
    Tc, Ta, Tx, Z = _split(pd_)
    r = Z.shape[2]
    lin = np.concatenate([Ta[..., None], Tx[..., None], Z], axis=2)     # tau - Tc = lin @ z
    G = [lin, -lin]
    upper, lower = np.broadcast_to(upper, (n, na)), np.broadcast_to(lower, (n, na))
    h = [upper - Tc, Tc - lower]
    if vmax is not None:
        rate = np.abs(pd_.rates)
        with np.errstate(divide="ignore"):
            bound = np.where(rate > 0, (vmax[None, :] / np.where(rate > 0, rate, 1)) ** 2, np.inf)
        row = np.zeros((n, na, 2 + r))
        row[:, :, 1] = 1.0
        G.append(row)
        h.append(np.where(np.isfinite(bound), bound, 1e300))
    if task_speed is not None:
        xs = np.abs(pd_.path.x_dot)
        with np.errstate(divide="ignore"):
            bound = np.where(xs > 0, (task_speed[None, :] / np.where(xs > 0, xs, 1)) ** 2, np.inf)
        row = np.zeros((n, xs.shape[1], 2 + r))
        row[:, :, 1] = 1.0
        G.append(row)
        h.append(np.where(np.isfinite(bound), bound, 1e300))
    if task_acceleration is not None:
        ok = np.isfinite(task_acceleration)
        lin_t = np.zeros((n, int(ok.sum()), 2 + r))
        lin_t[:, :, 0], lin_t[:, :, 1] = pd_.path.x_dot[:, ok], pd_.path.x_ddot[:, ok]
        G += [lin_t, -lin_t]
        h += [np.broadcast_to(task_acceleration[ok], (n, lin_t.shape[1]))] * 2
    for joint, fmax in (force_limits or {}).items():
        j = pd_.joint_names.index(joint)
        WF = pd_.W[:, j, :3, :]                                            # (n, 3, na)
        f0 = pd_.w_c[:, j, :3] + np.einsum("kca,ka->kc", WF, Tc)
        fl = np.concatenate([(pd_.w_a[:, j, :3] + np.einsum("kca,ka->kc", WF, Ta))[..., None],
                             (pd_.w_b[:, j, :3] + np.einsum("kca,ka->kc", WF, Tx))[..., None],
                             np.einsum("kca,kar->kcr", WF, Z)], axis=2)
        G += [fl, -fl]
        h += [fmax - f0, fmax + f0]
    return np.concatenate(G, axis=1), np.concatenate(h, axis=1), Tc, Ta, Tx, Z


def _split(pd_: PathDynamics):
    """(Tc, Ta, Tx (n, n_act), Z (n, n_act, r)): tau = Tc + Ta u + Tx x + Z xi."""
    n, dof, na = pd_.N.shape
    eye = np.broadcast_to(np.eye(na), (n, na, na))
    Tc, Z, _, _, P = kernels.distribution_reduce(pd_.N, pd_.c, eye, np.zeros((n, na)))
    return Tc, np.einsum("kda,kd->ka", P, pd_.a), np.einsum("kda,kd->ka", P, pd_.b), Z


def limit_ratio(pd_: PathDynamics, lower: np.ndarray, upper: np.ndarray, u: np.ndarray,
                x: np.ndarray) -> np.ndarray:
    """The smallest scaling lam of the torque limits with which some torques realise the
    path acceleration u [1/s^2] and squared speed x [1/s^2] (shape (n,)) at every point:
    ``N tau = a u + b x + c``, ``lam lower <= tau <= lam upper``; shape (n,).

    A square set's torques are unique (lam = max(tau/upper, tau/lower)); a redundant
    set's free torques are eliminated exactly (Fourier-Motzkin) from the rows in
    (xi, lam), leaving lower bounds on lam.
    """
    Tc, Ta, Tx, Z = _split(pd_)
    r0 = Tc + Ta * u[:, None] + Tx * x[:, None]                        # (n, na)
    n, na = r0.shape
    lower, upper = np.broadcast_to(lower, (n, na)), np.broadcast_to(upper, (n, na))
    # rows over (xi, lam): Z xi - lam upper <= -r0 ; -Z xi + lam lower <= r0
    G = np.concatenate([np.concatenate([Z, -upper[..., None]], axis=2),
                        np.concatenate([-Z, lower[..., None]], axis=2)], axis=1)
    h = np.concatenate([-r0, r0], axis=1)
    for col in range(Z.shape[2] - 1, -1, -1):
        G, h = _eliminate(G, h, col)
    c = G[:, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = np.where(c < 0, h / np.where(c < 0, c, 1.0), -np.inf)
    return np.maximum(lam.max(axis=1), 0.0)


def _eliminate(G: np.ndarray, h: np.ndarray, col: int) -> tuple[np.ndarray, np.ndarray]:
    """Fourier-Motzkin elimination of variable ``col`` from ``G z <= h`` (every point).

    Rows without the variable stay; each pair of rows with opposite signs gives one
    row (their positive combination that cancels it); others become 0 <= 1.
    """
    n, m, _ = G.shape
    alpha = G[:, :, col]
    size = np.abs(G).max(axis=2)
    tiny = np.abs(alpha) <= 1e-13 * np.maximum(size, 1e-300)
    pos, neg = (alpha > 0) & ~tiny, (alpha < 0) & ~tiny
    keep_G = np.where(tiny[..., None], G, 0.0)
    keep_h = np.where(tiny, h, 1.0)
    # pairs (i, j): (-alpha_j) row_i + alpha_i row_j, for alpha_i > 0 > alpha_j
    ai, aj = alpha[:, :, None], alpha[:, None, :]
    PG = -aj[..., None] * G[:, :, None, :] + ai[..., None] * G[:, None, :, :]
    Ph = -aj * h[:, :, None] + ai * h[:, None, :]
    ok = pos[:, :, None] & neg[:, None, :]
    PG = np.where(ok[..., None], PG, 0.0).reshape(n, m * m, -1)
    Ph = np.where(ok, Ph, 1.0).reshape(n, m * m)
    G2 = np.concatenate([keep_G, PG], axis=1)
    h2 = np.concatenate([keep_h, Ph], axis=1)
    G2[:, :, col] = 0.0
    return _compact(np.delete(G2, col, axis=2), h2, np.any(G2 != 0, axis=2) | (h2 < 0))


def _compact(G: np.ndarray, h: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rows ``keep`` (n, m) of every point first, cut to the largest count; the rest
    of a point's rows become 0 <= 1."""
    order = np.argsort(~keep, axis=1, kind="stable")
    m = max(int(keep.sum(axis=1).max()), 1)
    idx = order[:, :m]
    kept = np.take_along_axis(keep, idx, axis=1)
    G2 = np.where(kept[..., None], np.take_along_axis(G, idx[..., None], axis=1), 0.0)
    return G2, np.where(kept, np.take_along_axis(h, idx, axis=1), 1.0)


def _dot(F: np.ndarray, V: np.ndarray) -> np.ndarray:
    """F_m . V_p for every point: F (n, m, 2), V (n, p, 2) -> (n, p, m)."""
    return np.matmul(V, F.transpose(0, 2, 1))


def _normalise(F: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of unit norm; a zero row stays 0 <= 1 if satisfied, becomes 0 <= -1 if not."""
    norm = np.linalg.norm(F, axis=2)
    zero = norm <= 1e-12 * np.maximum(np.abs(g), 1e-300)
    safe = np.where(zero, 1.0, norm)
    F = np.where(zero[..., None], 0.0, F / safe[..., None])
    g = np.where(zero, np.where(g >= 0, 1.0, -1.0), g / safe)
    return F, g


def vertices(F: np.ndarray, g: np.ndarray, *, chunk: int = 1024
             ) -> tuple[np.ndarray, np.ndarray]:
    """Every feasible pairwise intersection of the rows' lines: (V (n, p, 2), valid (n, p))
    (``chunk`` points at a time, for memory)."""
    n, m, _ = F.shape
    if n > chunk:
        parts = [vertices(F[k:k + chunk], g[k:k + chunk], chunk=chunk) for k in range(0, n, chunk)]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    i, j = np.triu_indices(m, 1)
    A = np.stack([F[:, i], F[:, j]], axis=2)                        # (n, p, 2, 2)
    det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    good = np.abs(det) > 1e-12
    d = np.where(good, det, 1.0)
    gi, gj = g[:, i], g[:, j]
    V = np.stack([(gi * A[..., 1, 1] - gj * A[..., 0, 1]) / d,
                  (A[..., 0, 0] * gj - A[..., 1, 0] * gi) / d], axis=2)
    slack = _dot(F, V) - g[:, None, :]
    valid = good & np.all(slack <= FEAS_TOL * (1.0 + np.abs(g[:, None, :])), axis=2)
    return V, valid


def build(pd_: PathDynamics, lower, upper, *, vmax=None, force_limits=None,
          task_speed=None, task_acceleration=None, x_max: float | None = None) -> PathConstraints:
    """The scaled half-planes and vertices of every grid point (module docstring).

    Args:
        lower, upper, vmax, force_limits, task_speed, task_acceleration: see
            :func:`linear_rows`;
        x_max: an upper bound on sd^2 [1/s^2] of its own.
    """
    G, h, *_ = linear_rows(pd_, np.asarray(lower, float), np.asarray(upper, float),
                           vmax=vmax, force_limits=force_limits, task_speed=task_speed,
                           task_acceleration=task_acceleration)
    for col in range(G.shape[2] - 1, 1, -1):
        if G.shape[1] > MAX_FM_ROWS:
            break
        G, h = _eliminate(G, h, col)
    if G.shape[1] > MAX_FM_ROWS:  # the elimination would grow too much: HiGHS
        from .polygon_lp import project  # deferred: off the CLI start-up path (rarely needed)
        scale, F, g = project(G, h, CAP, x_max)
        V, valid = vertices(F, g)
        xm = np.where(valid, V[..., 1], -np.inf).max(axis=1)
        return PathConstraints(scale, F, g, V, valid, xm)
    scale = _typical_x(G, h)
    F = G * scale
    n = F.shape[0]
    box = np.array([[0.0, -1.0], [0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])
    cap = np.array([0.0, CAP if x_max is None else min(CAP, x_max / scale), CAP, CAP])
    F = np.concatenate([F, np.broadcast_to(box, (n, 4, 2))], axis=1)
    g = np.concatenate([h, np.broadcast_to(cap, (n, 4))], axis=1)
    F2, g2, V, valid = _polygons(F, g)
    xm = np.where(valid, V[..., 1], -np.inf).max(axis=1) if V.shape[1] else np.full(n, -np.inf)
    return PathConstraints(scale, F2, g2, V, valid, xm)


def _polygons(F: np.ndarray, g: np.ndarray):
    """(F, g, V, valid): rows normalised and pruned to those active at some vertex (the
    others do not bound the polygon), with the polygons' vertices (valid ones first)."""
    F, g = _normalise(F, g)
    F, g = _compact(F, g, np.any(F != 0, axis=2) | (g < 0))
    V, valid = vertices(F, g)
    slack = _dot(F, V) - g[:, None, :]
    active = np.any(valid[..., None] & (np.abs(slack) <= 1e-7 * (1 + np.abs(g[:, None, :]))),
                    axis=1) | (g < 0)
    F2, g2 = _compact(F, g, active)
    # the polygon's vertices are the valid intersections found (the rows dropped bound none)
    top = max(int(valid.sum(axis=1).max()), 1) if valid.size else 1
    order = np.argsort(~valid, axis=1, kind="stable")[:, :top]
    V = np.take_along_axis(V, order[..., None], axis=1)
    return F2, g2, V, np.take_along_axis(valid, order, axis=1)


def interpolated(C: PathConstraints, s: np.ndarray) -> PathConstraints:
    """The constraints of the intervals in TOPP-RA's interpolation scheme.

    Interval i (path acceleration u_i constant on [s_i, s_{i+1}], x = sd^2) must keep
    both its ends within the limits: ``(u_i, x_i)`` in point i's polygon (the torques
    just after s_i) and ``(u_i, x_i + 2 delta_i u_i)`` in point i+1's (the torques
    just before s_{i+1}): point i+1's rows written in (u_i, x_i), stacked with point
    i's (Pham and Pham 2018's interpolation scheme; toppra's
    ``DiscretizationType.Interpolation``).
    The free torques of a redundant set are eliminated at each end on its own (the two
    ends are two instants, each with its own distribution). Entry n-1 is the last
    point's own polygon.

    Args:
        C: the points' constraints (:func:`build`); s: the grid, shape (n,).
    Returns:
        PathConstraints with one polygon per interval (``x_max``: the points' own).
    """
    F, g = C.F, C.g
    two_d = 2.0 * np.diff(np.asarray(s, float))
    ahead = F[1:].copy()
    ahead[..., 0] = F[1:, :, 0] + two_d[:, None] * F[1:, :, 1]
    Fi, gi = _normalise(np.concatenate([F[:-1], ahead], axis=1),
                        np.concatenate([g[:-1], g[1:]], axis=1))
    Vi, vi = vertices(Fi, gi)  # (rows not pruned: the passes use the vertices)
    m = max(Fi.shape[1], F.shape[1])
    p = max(Vi.shape[1], C.V.shape[1])

    def pad(a, size, value):
        width = [(0, 0)] * a.ndim
        width[1] = (0, size - a.shape[1])
        return np.pad(a, width, constant_values=value)
    Fs = np.concatenate([pad(Fi, m, 0.0), pad(F[-1:], m, 0.0)])
    gs = np.concatenate([pad(gi, m, 1.0), pad(g[-1:], m, 1.0)])
    Vs = np.concatenate([pad(Vi, p, 0.0), pad(C.V[-1:], p, 0.0)])
    vs = np.concatenate([pad(vi, p, False), pad(C.valid[-1:], p, False)])
    return PathConstraints(C.scale, Fs, gs, Vs, vs, C.x_max)


def _typical_x(G: np.ndarray, h: np.ndarray) -> float:
    """A typical squared path speed [1/s^2]: the median over the grid of the smallest
    bound on x at u = 0 (1 if none is finite)."""
    gx = G[:, :, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = np.where((gx > 0) & np.all(G[:, :, 2:] == 0, axis=2) & (h > 0), h / gx, np.inf)
    per = bound.min(axis=1)
    per = per[np.isfinite(per) & (per > 0)]
    return float(np.median(per)) if per.size else 1.0
