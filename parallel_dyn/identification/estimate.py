"""Least-squares estimates of the base parameters, their deviations, the excitation check.

Per sample k the measured side ``y_k = N_k tau_k`` (dof rows) equals ``Wb_k beta``
(the base regressor). A torque error ``e_k`` with per-actuator variances ``s_i^2``
gives ``y_k`` the covariance ``C_k = N_k diag(s^2) N_k^T``:

- ordinary least squares (OLS) solves the stacked rows as they are; its deviations
  ``sigma^2 (Wb^T Wb)^-1`` with ``sigma^2 = |res|^2 / (rows - r)`` assume equal,
  independent rows, which the projection breaks (N varies with the configuration);
- weighted least squares (WLS) whitens each sample by ``L_k^-1`` (``L_k L_k^T = C_k``),
  with the actuator variances estimated from the OLS residuals (``E[res res^T] =
  N diag(s^2) N^T``, linear in s^2, solved by least squares over the samples, each
  sample whitened by the previous estimate's ``L_k``: :func:`actuator_variances`) and
  refined from the WLS residuals with the fit's leverage added back
  (``E[res res^T] = C - Wb cov(beta) Wb^T``). For a non-redundant set this is the per-actuator
  weighting ``tau_i = (N^-1 Wb beta)_i`` with weights ``1/s_i``; for a redundant set
  it weights the projected equations by their covariance. Its deviations are
  ``sigma_w^2 (Ww^T Ww)^-1`` (``sigma_w`` near 1 when the weights are right).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import IdentificationError
from ..tolerances import BASE_RANK_TOL, EXCITATION_COND_MAX, EXCITATION_MIN_COLUMN


@dataclass
class Estimate:
    """One least-squares estimate.

    Attributes:
        method: 'ols' or 'wls'; beta: base parameters (r,); std: their standard
        deviations (r,); cov: covariance (r, r); sigma_tau: the actuators' torque
        noise estimated from the residuals [N*m or N], shape (n_act,) (WLS; NaN for OLS);
        residual_rms: RMS of the projected residuals y - Wb beta, shape (dof,);
        cond: condition number of the column-scaled (weighted) base regressor.
    """

    method: str
    beta: np.ndarray
    std: np.ndarray
    cov: np.ndarray
    sigma_tau: np.ndarray
    residual_rms: np.ndarray
    cond: float

    @property
    def rel_std(self) -> np.ndarray:
        """Relative standard deviations |std / beta| (inf where beta is 0), shape (r,)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.beta != 0, np.abs(self.std / self.beta), np.inf)


#: Largest block of a blocked QR [matrix entries]: OpenBLAS runs a LAPACK QR whose
#: matrix-vector and matrix-matrix products are smaller than about this on one thread;
#: larger ones on its thread pool, which on two busy cores waits more than it computes
#: (a 20,000 x 31 QR: 0.09 s on one thread, 1.7-2.8 s on two threads under load).
QR_BLOCK_ENTRIES = 8192


def tall_r(M: np.ndarray) -> np.ndarray:
    """The R factor of a tall matrix M (rows, c), shape (min(rows, c), c), by a blocked
    (tall-skinny, TSQR) Householder QR: the R factors of blocks of at most
    ``QR_BLOCK_ENTRIES / c`` rows (at least 2 c) are stacked and factored again until
    one block is left. Mathematically the R of ``numpy.linalg.qr(M, mode="r")`` (up to
    the signs of its rows; as backward stable), each LAPACK call small enough for
    OpenBLAS to run it on one thread: no oversubscription of shared cores."""
    M = np.asarray(M, float)
    c = M.shape[1]
    b = max(2 * c + 2, QR_BLOCK_ENTRIES // max(c, 1))
    while M.shape[0] > b:
        k = -(-M.shape[0] // b)
        padded = np.zeros((k * b, c))
        padded[:M.shape[0]] = M
        M = np.linalg.qr(padded.reshape(k, b, c), mode="r").reshape(-1, c)
    return np.linalg.qr(M, mode="r")


def tall_lstsq(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Least squares of a tall A (rows, c) and y (rows,) through :func:`tall_r` of
    ``[A y]``: (the solution (c,) (minimum-norm if A is rank-deficient), the R of A
    (c, c), the residual norm |A x - y|)."""
    c = A.shape[1]
    Ra = tall_r(np.column_stack([A, y]))
    R, z = Ra[:c, :c], Ra[:c, c]
    x = np.linalg.lstsq(R, z, rcond=None)[0]
    rest = float(abs(Ra[c, c])) if Ra.shape[0] > c else 0.0
    return x, R, rest


def scaled_cond(M: np.ndarray) -> float:
    """Condition number of M (rows, r) with its columns scaled to unit norm."""
    norms = np.linalg.norm(M, axis=0)
    if np.any(norms == 0):
        return float("inf")
    s = np.linalg.svd(M / norms, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def check_excitation(Wb: np.ndarray, names: list[str], *, max_cond: float = EXCITATION_COND_MAX,
                     tol: float = BASE_RANK_TOL, reference_rms: np.ndarray | None = None) -> float:
    """Raise IdentificationError naming the base parameters a stacked base regressor
    (rows, r) cannot see: a column below ``EXCITATION_MIN_COLUMN`` times its
    ``reference_rms`` (r,) (or zero), rank-deficient (pivoted QR, ``tol``), or condition
    number of the column-scaled matrix above ``max_cond``. Returns the condition number."""
    rows, r = Wb.shape
    if rows < r:
        raise IdentificationError(f"the log has {rows} equations for {r} base parameters: "
                                  "record a longer motion", parameters=names)
    norms = np.linalg.norm(Wb, axis=0)
    floor = 0.0 if reference_rms is None else \
        EXCITATION_MIN_COLUMN * np.asarray(reference_rms) * np.sqrt(rows)
    dead = [names[i] for i in np.nonzero(norms <= floor)[0]]
    if dead:
        raise IdentificationError(f"the log does not excite the base parameter(s) {dead} "
                                  "(their columns vanish on it): record a motion that moves "
                                  "every joint", parameters=dead)
    Ws = Wb / norms
    # the pivoted QR of Ws's R factor: the pivots and R of Ws's own (Q keeps the norms)
    R, piv = scipy.linalg.qr(tall_r(Ws), mode="r", pivoting=True)
    R = R[:r]
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > tol * d[0]))
    if rank < r:
        unseen = [names[i] for i in piv[rank:]]
        raise IdentificationError(f"the log does not excite every base parameter (rank "
                                  f"{rank} of {r}): it cannot see {unseen}; record a richer "
                                  "motion (parallel-dyn excite designs one)", parameters=unseen)
    _, s, Vt = np.linalg.svd(R)          # Ws P = Q R: the singular values of Ws
    cond = float(s[0] / s[-1])
    if cond > max_cond:
        v = np.zeros(r)
        v[piv] = np.abs(Vt[-1])             # back to the unpivoted columns
        weak = [names[i] for i in np.argsort(-v) if v[i] > 0.3] or [names[int(np.argmax(v))]]
        raise IdentificationError(
            f"the log excites the base parameters poorly: condition number {cond:.3g} of the "
            f"scaled base regressor, above {max_cond:g}; the weakest direction is mostly "
            f"{weak}; record a richer motion (parallel-dyn excite) or raise --max-cond",
            parameters=weak)
    return cond


def _solve(Wm: np.ndarray, y: np.ndarray):
    """Least squares of stacked rows: (beta, residuals, (Wm^T Wm)^-1, the condition
    number of the column-scaled Wm), by one blocked QR of the scaled matrix and y
    (:func:`tall_lstsq`)."""
    norms = np.linalg.norm(Wm, axis=0)
    beta, R, _ = tall_lstsq(Wm / norms, y)
    beta = beta / norms
    Rinv = np.linalg.inv(R) / norms[:, None]
    s = np.linalg.svd(R, compute_uv=False)
    cond = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    return beta, y - Wm @ beta, Rinv @ Rinv.T, cond


def ols(Wb: np.ndarray, y: np.ndarray) -> Estimate:
    """Ordinary least squares: Wb (n, dof, r), y (n, dof) -> :class:`Estimate`."""
    n, dof, r = Wb.shape
    Wm = Wb.reshape(-1, r)
    beta, res, P, cond = _solve(Wm, y.reshape(-1))
    sigma2 = float(res @ res) / max(len(res) - r, 1)
    cov = sigma2 * P
    return Estimate("ols", beta, np.sqrt(np.diag(cov)), cov, np.full(0, np.nan),
                    np.sqrt(np.mean(res.reshape(n, dof) ** 2, axis=0)), cond)


def actuator_variances(res: np.ndarray, N: np.ndarray,
                       leverage: np.ndarray | None = None, prior: np.ndarray | None = None,
                       passes: int = 2) -> np.ndarray:
    """Per-actuator torque variances s^2 (n_act,) from projected residuals res (n, dof):
    the moment fit ``res_k res_k^T + leverage_k = N_k diag(s^2) N_k^T`` over the
    samples, each sample's equations whitened by ``L_k^-1 . L_k^-T`` with
    ``L_k L_k^T = N_k diag(prior) N_k^T`` (``prior`` (n_act,), default all 1; ``passes``
    times, each with the previous pass's s^2 as prior), clipped to 1e-6 of the largest
    (all 1 when the residuals vanish).

    The whitening makes the fit the per-actuator mean square of the torque residuals
    ``N_k^-1 res_k`` for a non-redundant set (``L_k^-1 N_k`` is then orthogonal up to
    the prior's scaling), and weights a redundant set's equations by their covariance.
    Unwhitened, the moments of samples with large ``N_k`` dominate and, where the
    columns of N are alike (the Gough-Stewart platform's legs), the six variances come
    out anywhere from 0.001 to 100 times the truth from one noise draw to the next.

    ``leverage`` (n, dof, dof): ``Wb_k cov(beta) Wb_k^T``, what the fit takes out of
    each sample's residual covariance (``E[res res^T] = C - Wb cov(beta) Wb^T`` for
    generalised least squares); without it the variances are low by about the share
    p / rows of the equations the parameters use up."""
    n, dof, na = N.shape
    outer = np.einsum("ka,kb->kab", res, res)
    if leverage is not None:
        outer = outer + leverage
    s2 = np.ones(na) if prior is None else np.asarray(prior, float)
    scale = float(np.mean(outer[:, np.arange(dof), np.arange(dof)])) or 1.0
    for _ in range(max(1, passes)):
        L = np.linalg.cholesky(np.einsum("kai,i,kbi->kab", N, s2 / s2.max(), N))
        G = np.linalg.solve(L, N)                                   # (n, dof, na)
        Lo = np.linalg.solve(L, np.linalg.solve(L, outer).transpose(0, 2, 1))
        D = np.einsum("kai,kbi->kabi", G, G).reshape(-1, na)        # (n dof dof, na)
        new = tall_lstsq(D, Lo.reshape(-1) / scale)[0] * scale
        top = new.max() if new.size else 0.0
        if not np.isfinite(top) or top <= 0:
            return np.ones(na)
        s2 = np.maximum(new, 1e-6 * top)
    return s2


def whiten(Wb: np.ndarray, y: np.ndarray, N: np.ndarray, s2: np.ndarray):
    """Per-sample whitening by L_k^-1, L_k L_k^T = N_k diag(s2) N_k^T: (Ww, yw)."""
    C = np.einsum("kai,i,kbi->kab", N, s2, N)
    L = np.linalg.cholesky(C)
    Ww = np.linalg.solve(L, Wb)
    yw = np.linalg.solve(L, y[..., None])[..., 0]
    return Ww, yw


def wls(Wb: np.ndarray, y: np.ndarray, N: np.ndarray, *, first: Estimate | None = None,
        refinements: int = 3) -> Estimate:
    """Weighted least squares (module docstring): Wb (n, dof, r), y (n, dof), N (n, dof, n_act)."""
    n, dof, r = Wb.shape
    est = first if first is not None else ols(Wb, y)
    res = y - Wb @ est.beta
    lev, s2 = None, None
    for _ in range(max(1, refinements)):
        s2 = actuator_variances(res, N, lev, prior=s2)
        Ww, yw = whiten(Wb, y, N, s2)
        Wm = Ww.reshape(-1, r)
        beta, resw, P, cond = _solve(Wm, yw.reshape(-1))
        res = y - Wb @ beta
        lev = (Wb @ P) @ Wb.transpose(0, 2, 1)      # cov(beta) = P at these weights
    sigma2 = float(resw @ resw) / max(len(resw) - r, 1)
    cov = sigma2 * P
    return Estimate("wls", beta, np.sqrt(np.diag(cov)), cov, np.sqrt(s2 * sigma2),
                    np.sqrt(np.mean(res ** 2, axis=0)), cond)


def predict_torques(Wb: np.ndarray, beta: np.ndarray, N: np.ndarray,
                    tau: np.ndarray | None = None) -> np.ndarray:
    """Torques the identified model predicts, shape (n, n_act): the torques nearest the
    measured ``tau`` (n, n_act) that satisfy N tau = Wb beta, i.e.
    ``tau + pinv(N) (Wb beta - N tau)``; for a non-redundant set ``N^-1 Wb beta``
    whatever ``tau`` (zeros when it is None: the minimum-norm torques)."""
    rhs = Wb @ beta
    n, dof, na = N.shape
    base = np.zeros((n, na)) if tau is None else np.asarray(tau, float)
    gap = rhs - np.einsum("kda,ka->kd", N, base)
    if dof == na:
        return base + np.linalg.solve(N, gap[..., None])[..., 0]
    return base + np.einsum("kad,kd->ka", np.linalg.pinv(N), gap)
