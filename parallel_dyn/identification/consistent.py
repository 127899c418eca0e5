"""Physically consistent standard parameters: the fit of the base parameters with bodies
a rigid body can be (cvxpy, the optional extra ``parallel-dyn[identification]``).

A body's 10 parameters (m, h = m c, inertia I about the joint origin) are those of a
mass distribution iff its pseudo-inertia ``J = [[tr(I)/2 1 - I, h], [h^T, m]]`` (the
second moments ``int [r; 1][r; 1]^T dm``) is positive semi-definite (Wensing, Kim,
Slotine 2017). The problem, convex (an SDP)::

    min |Rw (B theta) - zw|^2 + eps |D (theta - theta_0)|^2
    s.t. J_b(theta) >= 0 for every body, viscous and Coulomb friction >= 0

where ``Ww = Qw Rw`` is the whitened base regressor (so the first term is the weighted
least-squares residual up to a constant), ``zw = Qw^T yw``, ``theta_0`` the nominal
parameters and ``D`` a scaling of each parameter: the small ``eps`` term chooses, among
the standard parameters with the fitted base values, those nearest the nominal ones.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linprog

from ..errors import IdentificationError

#: Weight of the pull towards the nominal parameters, relative to the fit [-].
NOMINAL_WEIGHT = 1e-6


def available() -> str | None:
    """None when cvxpy can be imported, else the reason it cannot."""
    try:
        import cvxpy  # noqa: F401 - deferred: cvxpy is optional and slow to import
    except ImportError as exc:
        return f"cvxpy is not installed ({exc}); pip install 'parallel-dyn[identification]'"
    return None


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """The 4x4 pseudo-inertia of a body's 10 parameters (Pinocchio's order)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = p
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = hx, hy, hz
    J[3, 3] = m
    return J


def consistency_problems(pi: np.ndarray, bodies: list[str], *, rtol: float = 1e-10) -> list[str]:
    """Bodies whose parameters no mass distribution has (pseudo-inertia not PSD)."""
    out = []
    for b, name in enumerate(bodies):
        J = pseudo_inertia(pi[10 * b:10 * b + 10])
        ev = np.linalg.eigvalsh(J)
        if ev[0] < -rtol * max(1.0, abs(ev[-1])):
            out.append(f"{name} (pseudo-inertia eigenvalue {ev[0]:.3g})")
    return out


def consistent_estimate(Ww: np.ndarray | None, yw: np.ndarray | None, B: np.ndarray,
                        theta0: np.ndarray, n_bodies: int, n_friction_joints: int, *,
                        beta: np.ndarray | None = None) -> np.ndarray:
    """Solve the problem of the module docstring.

    Args:
        Ww: whitened base regressor, stacked (rows, r); yw: whitened measured side (rows,);
        B: base combination matrix (r, p); theta0: nominal parameters (p,);
        n_bodies: bodies (10 parameters each, first in theta); n_friction_joints: one-dof
        joints (their viscous then Coulomb coefficients follow the bodies');
        beta: instead of the fit, the base parameters to keep exactly (``B theta =
        beta`` as a constraint; Ww, yw unused): the rigid bodies nearest the nominal
        ones with these base parameters.
    Returns:
        theta (p,).
    Raises:
        IdentificationError: cvxpy missing, the solver fails, or no rigid bodies have
        the base parameters ``beta``.
    """
    why = available()
    if why:
        raise IdentificationError(f"the physically consistent estimate needs {why}")
    import cvxpy as cp  # deferred: cvxpy is optional and slow to import
    p = B.shape[1]
    scale = np.maximum(np.abs(theta0), 1e-3 * max(np.abs(theta0).max(), 1e-12))
    x = cp.Variable(p)
    theta = cp.multiply(scale, x) + theta0
    cons = []
    if beta is None:
        Q, R = np.linalg.qr(Ww)
        z = Q.T @ yw
        fit_scale = max(np.linalg.norm(z), 1e-12)
        resid = R @ (B @ theta) - z
        cost = cp.sum_squares(resid) / fit_scale ** 2 + NOMINAL_WEIGHT * cp.sum_squares(x)
    else:
        bs = np.maximum(np.abs(B) @ scale, 1e-300)   # each row in units of its size
        cons.append(cp.multiply(1 / bs, B @ theta - beta) == 0)
        cost = cp.sum_squares(x)
    for b in range(n_bodies):
        m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = (theta[10 * b + i] for i in range(10))
        tr = 0.5 * (ixx + iyy + izz)
        J = cp.bmat([[tr - ixx, -ixy, -ixz, hx], [-ixy, tr - iyy, -iyz, hy],
                     [-ixz, -iyz, tr - izz, hz], [hx, hy, hz, m]])
        cons.append(0.5 * (J + J.T) >> 0)
    f0 = 10 * n_bodies
    if n_friction_joints and beta is None:
        cons.append(theta[f0:f0 + 2 * n_friction_joints] >= 0)
    prob = cp.Problem(cp.Minimize(cost), cons)
    try:   # an interior-point solver: SCS's first-order accuracy is too loose here
        prob.solve(solver="CLARABEL" if "CLARABEL" in cp.installed_solvers() else None)
    except cp.error.SolverError as exc:
        raise IdentificationError(f"the physically consistent estimate failed: {exc}") from None
    if prob.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise IdentificationError(f"the physically consistent estimate failed (solver status "
                                  f"{prob.status}" + (": no rigid bodies have these base "
                                                      "parameters" if beta is not None else "")
                                  + ")")
    out = scale * x.value + theta0
    if beta is not None:   # the solver's tolerance off: the base parameters exactly
        out = out + np.linalg.pinv(B) @ (beta - B @ out)
    for b in range(n_bodies):  # a massless body stays massless (not -1e-16 kg)
        if out[10 * b] < 0 and out[10 * b] > -1e-9 * max(np.abs(theta0[0::10]).max(), 1e-300):
            out[10 * b] = 0.0
    return out


def dissipative_friction(B: np.ndarray, theta: np.ndarray, names: list[str],
                         n_inertial: int, negligible: np.ndarray | None = None
                         ) -> tuple[np.ndarray, list[str]]:
    """Standard parameters with the same base parameters as ``theta`` and viscous and
    Coulomb friction >= 0 (what robot.yaml accepts), nearest ``theta`` in the L1 sense.

    The minimum-norm correction spreads a regrouped friction parameter (the viscous
    friction of joints whose rates are tied by the loops) over its group, some members
    negative. Among the friction and offset values ``x`` with ``B_f x = B_f x_0`` (the
    base parameters unchanged), SciPy's HiGHS (``linprog``) finds the nearest to
    ``x_0`` with every viscous and Coulomb value >= 0; the free values are then solved
    again exactly on those equations (HiGHS holds them to its tolerance only).

    Args:
        B: the combination matrix (r, p); theta: standard parameters (p,); names: their
        names (p) (``fv_``, ``fc_``, ``off_`` after ``n_inertial`` inertial ones);
        negligible: per parameter (p,), the magnitude below which a negative value is
        rounding and set to 0 directly (default: 1e-12 of the largest friction value).
    Returns:
        (theta with the friction replaced, the names still negative: set to 0 when no
        dissipative friction gives the base parameters, e.g. a negative estimate of a
        friction parameter identifiable alone).
    """
    theta = np.array(theta, float)
    f = np.arange(n_inertial, len(names))
    diss = np.array([names[i].startswith(("fv_", "fc_")) for i in f], dtype=bool)
    x0 = theta[f]
    # rounding (a friction identified alone as -1e-17): 0, the base parameters unchanged
    # to that rounding
    floor = 1e-12 * max(float(np.abs(x0).max(initial=0.0)), 1e-300) if negligible is None \
        else np.asarray(negligible, float)[f]
    tiny = diss & (x0 < 0) & (x0 >= -floor)
    x0[tiny] = 0.0
    theta[f] = x0
    if not np.any(x0[diss] < 0):
        return theta, []
    Bf = B[:, f]
    rows = np.any(Bf != 0, axis=1)
    Bf = Bf[rows]
    scale = max(float(np.abs(x0).max()), 1e-300)
    target = Bf @ x0 / scale
    n = len(f)
    eye = np.eye(n)
    res = linprog(np.r_[np.zeros(n), np.ones(n)],
                  A_ub=np.block([[eye, -eye], [-eye, -eye]]),
                  b_ub=np.r_[x0, -x0] / scale,
                  A_eq=np.hstack([Bf, np.zeros_like(Bf)]), b_eq=target,
                  bounds=[(0, None) if d else (None, None) for d in diss] + [(0, None)] * n,
                  method="highs", options={"primal_feasibility_tolerance": 1e-10})
    if res.status != 0:
        bad = [names[f[i]] for i in np.nonzero(diss & (x0 < 0))[0]]
        x = np.where(diss, np.maximum(x0, 0.0), x0)
        theta[f] = x
        return theta, bad
    x = res.x[:n]
    free = ~(diss & (x <= 1e-12))
    x[~free] = 0.0
    # the equations again, exactly: the minimum-norm change of the free values
    x[free] += np.linalg.lstsq(Bf[:, free], target - Bf @ x, rcond=None)[0]
    x = x * scale
    bad = [names[f[i]] for i in np.nonzero(diss & (x < 0))[0]]
    x[diss] = np.maximum(x[diss], 0.0)
    theta[f] = x
    return theta, bad
