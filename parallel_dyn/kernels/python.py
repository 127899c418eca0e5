"""The Python reference implementation of the kernels (Pinocchio's Python module).

Every function loops over the samples in Python and reads Pinocchio's results one by
one: this is the reference the compiled kernels are tested against, and the path
used where they are not built. Same signatures as :mod:`parallel_dyn.kernels.compiled`;
``data`` is the pin.Data to work in (a fresh one when None), ``threads`` is ignored.
"""
from __future__ import annotations

import io
import numpy as np
import pinocchio as pin

NAME = "python"
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def frame_placements(model: pin.Model, Q: np.ndarray, frame_ids: list[int], *,
                     rotations: bool = True, jacobians: bool = True, data: pin.Data | None = None,
                     threads: int | None = None):
    """Frame placements (and LOCAL_WORLD_ALIGNED Jacobians) of every configuration.

    Args:
        Q: configurations, shape (n, nq); frame_ids: F frame ids.
    Returns:
        (p (n, F, 3) [m], R (n, F, 3, 3) or None, J (n, F, 6, nv) or None).
    """
    data = model.createData() if data is None else data
    fs, upd, jac = frame_ids, pin.updateFramePlacement, pin.getFrameJacobian
    n, F = len(Q), len(fs)
    T, J = [], []
    for q in Q:
        if jacobians:
            pin.computeJointJacobians(model, data, q)
        else:
            pin.forwardKinematics(model, data, q)
        # .homogeneous returns a fresh 4x4 array: one cheap copy out of data
        T.append([upd(model, data, f).homogeneous for f in fs])
        if jacobians:
            J.append([jac(model, data, f, LWA) for f in fs])
    T = np.array(T, dtype=float).reshape(n, F, 4, 4)
    return (T[:, :, :3, 3].copy(), T[:, :, :3, :3].copy() if rotations else None,
            np.array(J, dtype=float).reshape(n, F, 6, model.nv) if jacobians else None)


def frame_bias(model: pin.Model, Q: np.ndarray, V: np.ndarray, frame_ids: list[int], *,
               angular_velocity: bool = True, linear_velocity: bool = False,
               data: pin.Data | None = None, threads: int | None = None):
    """Classical bias accelerations (a = 0) of the frames for every (q, v).

    Returns:
        (acc (n, F, 6) [m/s^2, rad/s^2] (linear, angular, world axes),
        w (n, F, 3) [rad/s] angular velocities or None,
        v (n, F, 3) [m/s] linear velocities of the frames' origins or None).
    """
    data = model.createData() if data is None else data
    fs, cla, vel = frame_ids, pin.getFrameClassicalAcceleration, pin.getFrameVelocity
    zero = np.zeros(model.nv)
    n, F = len(Q), len(fs)
    A, W, L = [], [], []
    for q, v in zip(Q, V):
        pin.forwardKinematics(model, data, q, v, zero)
        A.append([cla(model, data, f, LWA).vector for f in fs])
        if angular_velocity:
            W.append([vel(model, data, f, LWA).angular.copy() for f in fs])
        if linear_velocity:
            L.append([vel(model, data, f, LWA).linear.copy() for f in fs])
    return (np.array(A, dtype=float).reshape(n, F, 6),
            np.array(W, dtype=float).reshape(n, F, 3) if angular_velocity else None,
            np.array(L, dtype=float).reshape(n, F, 3) if linear_velocity else None)


def rnea(model: pin.Model, Q: np.ndarray, V: np.ndarray, A: np.ndarray, joint_ids: list[int], *,
         data: pin.Data | None = None, threads: int | None = None):
    """RNEA of every sample; the wrenches and placements of the chosen joints.

    Returns:
        b (n, nv) [N, N*m]; f (n, J, 6) joint wrenches (linear, angular) in the joint
        frames; R (n, J, 3, 3) and p (n, J, 3) [m] the joint placements in the world.
    """
    data = model.createData() if data is None else data
    B, Fw, T = [], [], []
    oMi, f = data.oMi, data.f
    for q, v, a in zip(Q, V, A):
        B.append(pin.rnea(model, data, q, v, a))
        pin.forwardKinematics(model, data, q)  # rnea works in local frames: oMi is not set
        Fw.append([f[j].vector.copy() for j in joint_ids])  # views of data: copy
        T.append([oMi[j].homogeneous for j in joint_ids])  # a fresh array
    n, nj = len(Q), len(joint_ids)
    T = np.array(T, dtype=float).reshape(n, nj, 4, 4)
    return (np.array(B, dtype=float).reshape(n, model.nv), np.array(Fw, dtype=float).reshape(n, nj, 6),
            T[:, :, :3, :3], T[:, :, :3, 3])


def projection(A: np.ndarray, b: np.ndarray, m: int, iv: list[int], *, factors=None,
               threads: int | None = None):
    """The loop projection of inverse dynamics for every sample (see dynamics.inverse).

    Args:
        A: [K; J_task], shape (n, m + d, nv); b: RNEA terms, shape (n, nv);
        m: loop rows; iv: velocity indices of the actuated joints (na);
        factors: :func:`lu_factor`'s factors of a square A, when the caller has them
            (here they are A itself: the solve is the same).
    Returns:
        G (n, nv, d): velocity basis A^-1 [0; I] (LU when A is square, else pinv);
        N (n, d, na) = G[:, iv]^T; r (n, d) = G^T b; lam0 (n, m), Lam (n, m, na): the
        loop forces lam = lam0 + Lam tau; sigma (n,): smallest singular value of N.
    """
    n, rows, nv = A.shape
    d = rows - m
    rhs = np.zeros((n, rows, d))
    rhs[:, m:, :] = np.eye(d)
    if rows == nv:
        G = np.linalg.solve(A, rhs)
    else:
        G = np.linalg.pinv(A) @ rhs
    N = np.swapaxes(G[:, iv, :], 1, 2)
    r = np.einsum("kvd,kv->kd", G, b)
    K = A[:, :m]
    if m:
        KKt = K @ np.swapaxes(K, 1, 2)
        lam0 = np.linalg.solve(KKt, (K @ b[..., None]))[..., 0]
        Lam = -np.linalg.solve(KKt, K[:, :, iv])
    else:
        lam0, Lam = np.zeros((n, 0)), np.zeros((n, 0, len(iv)))
    sigma = np.linalg.svd(N, compute_uv=False)[:, -1]
    return G, N, r, lam0, Lam, sigma


def inverse_condition(M: np.ndarray, *, threads: int | None = None) -> np.ndarray:
    """sigma_min / sigma_max of every matrix M[k] (np.linalg.svd), 0 where sigma_max is 0.

    Args:
        M: shape (n, r, c). Returns: shape (n,), in [0, 1].
    """
    s = np.linalg.svd(M, compute_uv=False)
    top = s[:, 0]
    return np.where(top > 0, s[:, -1] / np.where(top > 0, top, 1.0), 0.0)


def _each(factor, M: np.ndarray, fill: float) -> np.ndarray:
    """``factor`` (a stacked NumPy linalg function) of every matrix of (n, k, k), all at
    once; where that raises LinAlgError, one by one with ``fill`` for those that fail."""
    try:
        return factor(M)
    except np.linalg.LinAlgError:
        out = np.full_like(M, fill)
        for k, Mk in enumerate(M):
            try:
                out[k] = factor(Mk)
            except np.linalg.LinAlgError:
                pass
        return out


def _inverses(M: np.ndarray) -> np.ndarray:
    """np.linalg.inv of every matrix of (n, k, k); inf where one is exactly singular."""
    return _each(np.linalg.inv, M, np.inf)


def _screen(M: np.ndarray):
    """(1 / (|M|_F |M^+|_F), det M or NaN) of every matrix of (n, r, c)."""
    n, r, c = M.shape
    if n == 0 or r == 0 or c == 0:
        return np.zeros(n), np.full(n, np.nan)
    nf = np.linalg.norm(M, axis=(1, 2))
    if r == c:
        det, inv = np.linalg.det(M), _inverses(M)
    else:  # |M^+|_F = |L^-1|_F, L L^T = M^T M (or M M^T when wide)
        det = np.full(n, np.nan)
        inv = _inverses(_choleskys(M.transpose(0, 2, 1) @ M if r > c else
                                   M @ M.transpose(0, 2, 1)))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        b = 1.0 / (nf * np.linalg.norm(inv, axis=(1, 2)))
    return np.where(np.isfinite(b) & (nf > 0), b, 0.0), det


def _choleskys(G: np.ndarray) -> np.ndarray:
    """np.linalg.cholesky of every matrix of (n, k, k); zeros where one is not positive
    definite to working precision (then its inverse is inf: bound 0)."""
    return _each(np.linalg.cholesky, G, 0.0)


def path_screen(A: np.ndarray, m: int, iv: list[int], *, det_I: bool = True,
                threads: int | None = None):
    """The singular-path screen of every sample
    (:func:`parallel_dyn.kinematics.singularity.path_measures`): for A_I = A and
    A_II = [K; S], the bound 1 / (|M|_F |M^+|_F) of the inverse condition number
    sigma_min / sigma_max (a lower bound, within a factor min(r, c) of it: the exact
    value is computed, by :func:`inverse_condition`, only where it matters) and det M.
    |M^+|_F is |M^-1|_F from an LU for a square M, else |L^-1|_F for the Cholesky factor
    L of M^T M (M M^T when wide): accurate to eps cond^2, enough for a screen.

    Args:
        A: [K; J_task], shape (n, m + d, nv); m: loop rows; iv: velocity indices of
            the actuated joints (na); det_I: whether to compute det A.
    Returns:
        (bound_I (n,), det_I (n,) or None (NaN where A is not square), bound_II (n,),
        det_II (n,) (NaN where [K; S] is not square)).
    """
    bI, dI = _screen(A)
    bII, dII = _screen(stack_selection(A, m, iv))
    return bI, (dI if det_I else None), bII, dII


def stack_selection(A: np.ndarray, m: int, iv: list[int]) -> np.ndarray:
    """[K; S] of every sample: K = A[:, :m], S the rows e_iv; shape (n, m + na, nv)."""
    n, _, nv = A.shape
    S = np.zeros((len(iv), nv))
    S[np.arange(len(iv)), list(iv)] = 1.0
    return np.concatenate([A[:, :m], np.broadcast_to(S, (n,) + S.shape)], axis=1)


def track_positions(model: pin.Model, loops, task, t: np.ndarray, X: np.ndarray,
                    q_guess: np.ndarray, *, tol: float, max_iter: int,
                    threads: int | None = None):
    """Newton positions along a task trajectory: None here, meaning "use the caller's
    loop": the reference is :func:`parallel_dyn.kinematics.solvers.track`'s own
    Newton continuation (the compiled kernel is its port)."""
    return None


def newton_points(model: pin.Model, loops, task, Q0: np.ndarray, X: np.ndarray, *,
                  tol: float, max_iter: int, threads: int | None = None):
    """Newton inverse kinematics of independent task points, each from its own start:
    None here, meaning "use the caller's loop": the reference is
    :func:`parallel_dyn.kinematics.workspace.newton_batch` (the compiled kernel is its
    port for one-frame tasks and every closure with a compiled form).

    Args:
        Q0: starts, shape (n, nq); X: task targets, shape (n, n_task); tol: residual
            norm at which a point stops; max_iter: most steps per point.
    Returns:
        (Q (n, nq), residual norms (n,), A = [K; J_task] at Q (n, m + n_task, nv),
        iterations (n,)) from the compiled kernel; None from this one.
    """
    return None


def joint_wrench_maps(f: np.ndarray, Rj: np.ndarray, pj: np.ndarray, Wl: np.ndarray,
                      pa: np.ndarray, sign: np.ndarray, lam0: np.ndarray, Lam: np.ndarray, *,
                      threads: int | None = None):
    """Reaction wrenches at joints, affine in the torques: w = w0 + W tau.

    Args:
        f: RNEA's joint wrenches in the joint frames, shape (n, J, 6); Rj, pj: the
            joints' world rotations (n, J, 3, 3) and origins (n, J, 3) [m];
        Wl: the loops' wrench maps stacked by rows (lam -> wrench on body a about
            frame a's origin), shape (n, 6, m); pa: frame a's origin of each row's loop,
            shape (n, m, 3) [m]; sign: +1 when only body a of the row's loop is below
            joint j, -1 when only body b is, 0 otherwise, shape (J, m);
        lam0, Lam: the loop forces lam = lam0 + Lam tau, shapes (n, m), (n, m, na).
    Returns:
        w0 (n, J, 6), W (n, J, 6, na) [N, N*m]: force and moment about each joint's
        origin in world axes, transmitted from the parent body to the child body.
    """
    n, J = f.shape[:2]
    m = Wl.shape[2]
    # RNEA's joint wrenches (no loop forces) in world axes, about each joint origin
    w0 = np.concatenate([np.einsum("kjab,kjb->kja", Rj, f[..., :3]),
                         np.einsum("kjab,kjb->kja", Rj, f[..., 3:])], axis=2)
    # C: loop wrenches on the subtree below each joint, about its origin: (n, J, 6, m)
    C = np.zeros((n, J, 6, m))
    Wlin = np.swapaxes(Wl[:, :3], 1, 2)                          # (n, m, 3)
    for i in range(J):
        if not sign[i].any():
            continue
        s = sign[i][None, None, :]
        # W's moment is about frame A's origin, for the wrench on body a and for its
        # opposite on body b alike
        arm = pa - pj[:, i, None, :]                              # (n, m, 3)
        C[:, i, :3] = s * Wl[:, :3]
        C[:, i, 3:] = s * (Wl[:, 3:] + np.swapaxes(np.cross(arm, Wlin), 1, 2))
    w0 = w0 - (C @ lam0[:, None, :, None])[..., 0]
    return w0, -(C @ Lam[:, None])


def lu_solve(A: np.ndarray, rhs: np.ndarray, *, det: bool = False, threads: int | None = None):
    """Square solves A[k] x[k] = rhs[k] (LU with partial pivoting) and, with ``det``,
    the determinants.

    Args:
        A: shape (n, r, r); rhs: shape (n, r) or (n, r, p).
    Returns:
        (x, shape of rhs; det (n,) or None).
    Raises:
        numpy.linalg.LinAlgError: a matrix is exactly singular (as np.linalg.solve).
    """
    d = np.linalg.det(A) if det else None
    vec = rhs.ndim == 2
    x = np.linalg.solve(A, rhs[..., None] if vec else rhs)
    return (x[..., 0] if vec else x), d


def loop_terms(loops, fb, *, residual: bool = False, jacobian: bool = False,
               drift: bool = False, threads: int | None = None):
    """None: on the Python kernels the closures' own ``*_batch`` methods are the
    computation (see :func:`parallel_dyn.kernels.compiled.loop_terms`)."""
    return None


def task_terms(task, fb, *, jacobian: bool = False, drift: bool = False,
               threads: int | None = None):
    """None: on the Python kernels the task's own ``*_batch`` methods are the
    computation (see :func:`parallel_dyn.kernels.compiled.task_terms`)."""
    return None


# ---- distribution kernels (dynamics.distribution) ----
def distribution_reduce(N: np.ndarray, r: np.ndarray, H: np.ndarray, g: np.ndarray, *,
                        threads: int | None = None):
    """The elimination of the equality N tau = r of every sample's distribution QP.

    Args:
        N: shape (n, dof, na) (na >= dof, full row rank); r: shape (n, dof);
        H, g: the objective 1/2 tau^T H tau + g^T tau, shapes (n, na, na), (n, na).
    Returns:
        tau_p (n, na): minimum-norm solutions of N tau = r; Z (n, na, na - dof): an
        orthonormal basis of N's null space (from the SVD; the basis, not only its
        span, may differ between implementations); Hr = Z^T H Z (n, nr, nr);
        gr = Z^T (H tau_p + g) (n, nr); P = pinv(N^T) (n, dof, na).

    A square N (na == dof, a non-redundant set) has no null space: tau_p = N^-1 r and
    P = N^-T by LU (:func:`_reduce_square`), not by the SVD; the same values to
    rounding (eps * cond(N)).
    """
    n, dof, na = N.shape
    if na == dof and dof:
        square = _reduce_square(N, r)
        if square is not None:
            return square
    return _reduce_svd(N, r, H, g)


def _reduce_square(N: np.ndarray, r: np.ndarray):
    """distribution_reduce of a square N (n, dof, dof) by LU: tau_p = N^-1 r, P = N^-T,
    empty Z (n, dof, 0), Hr (n, 0, 0), gr (n, 0); None when some N is exactly singular
    or the result is not finite (the caller then takes the SVD path)."""
    n, dof, _ = N.shape
    try:
        Ninv = np.linalg.inv(N)
    except np.linalg.LinAlgError:
        return None
    tau_p = np.einsum("kad,kd->ka", Ninv, r)
    P = np.ascontiguousarray(np.swapaxes(Ninv, 1, 2))
    if not (np.isfinite(tau_p).all() and np.isfinite(P).all()):
        return None
    return tau_p, np.zeros((n, dof, 0)), np.zeros((n, 0, 0)), np.zeros((n, 0)), P


def _reduce_svd(N: np.ndarray, r: np.ndarray, H: np.ndarray, g: np.ndarray):
    """distribution_reduce by the full SVD of N (any na >= dof)."""
    n, dof, na = N.shape
    U, sv, Vt = np.linalg.svd(N)  # N = U diag(sv) Vt[:, :dof]
    V1 = np.swapaxes(Vt[:, :dof, :], 1, 2)  # (n, na, dof)
    tau_p = np.einsum("kad,kd->ka", V1, np.einsum("kjd,kj->kd", U, r) / sv)
    Z = np.swapaxes(Vt[:, dof:, :], 1, 2)  # (n, na, nr)
    Hr = np.swapaxes(Z, 1, 2) @ (H @ Z)
    gr = np.einsum("kar,ka->kr", Z, np.einsum("kab,kb->ka", H, tau_p) + g)
    P = np.linalg.pinv(np.swapaxes(N, 1, 2))
    return tau_p, Z, Hr, gr, P


def distribution_free(tau_p: np.ndarray, Z: np.ndarray, Hr: np.ndarray, gr: np.ndarray,
                      H: np.ndarray, g: np.ndarray, P: np.ndarray, *, threads: int | None = None):
    """The closed-form distribution of the samples whose reduced QP needs no solver.

    Args:
        tau_p, Z, Hr, gr, P: as returned by :func:`distribution_reduce`;
        H, g: the objective, shapes (n, na, na), (n, na).
    Returns:
        (tau (n, na), y (n, dof), ok (n,) uint8): where ok is 1 (Hr positive definite
        with its smallest Cholesky pivot squared above 1e-12 max|Hr|), tau = tau_p + Z xi
        with xi = -Hr^-1 gr, the unconstrained minimiser; where ok is 0, tau = tau_p (the
        sample is left to the QP solver); y = -P (H tau + g), the equality multipliers.
    """
    n, na, nr = Z.shape
    ok = np.ones(n, dtype=np.uint8)
    tau = tau_p.copy()
    if nr:
        L = np.zeros_like(Hr)
        try:
            L = np.linalg.cholesky(Hr)
        except np.linalg.LinAlgError:  # some sample is not positive definite: one by one
            for k in range(n):
                try:
                    L[k] = np.linalg.cholesky(Hr[k])
                except np.linalg.LinAlgError:
                    ok[k] = 0
        d2 = np.diagonal(L, axis1=1, axis2=2) ** 2
        ok &= (d2.min(axis=1) > 1e-12 * np.abs(Hr).max(axis=(1, 2))).astype(np.uint8)
        good = ok.astype(bool)
        if good.any():
            xi = -np.linalg.solve(Hr[good], gr[good][..., None])[..., 0]
            tau[good] += np.einsum("kar,kr->ka", Z[good], xi)
    y = -np.einsum("kda,ka->kd", P, np.einsum("kab,kb->ka", H, tau) + g)
    return tau, y, ok


def gram(D: np.ndarray, F0: np.ndarray, *, threads: int | None = None):
    """H = D^T D (n, na, na) and g = D^T F0 (n, na) of every sample (the min-force
    objective), D (n, m, na), F0 (n, m)."""
    return np.einsum("kia,kib->kab", D, D), np.einsum("kia,ki->ka", D, F0)


def lu_factor(A: np.ndarray, *, det: bool = False, threads: int | None = None):
    """Factors of the square matrices A (n, r, r) for :func:`lu_solve_factored`, and
    with ``det`` their determinants: (factors, det (n,) or None).

    Here the factors are A itself (each solve factors again, as :func:`lu_solve`,
    which raises numpy.linalg.LinAlgError for an exactly singular matrix); the
    compiled kernels keep Eigen's LU (and raise here).
    """
    return A, (np.linalg.det(A) if det else None)


def lu_solve_factored(factors, rhs: np.ndarray, *, threads: int | None = None) -> np.ndarray:
    """Solve A[k] x[k] = rhs[k] (rhs (n, r) or (n, r, p)) with :func:`lu_factor`'s factors."""
    return lu_solve(factors, rhs)[0]


def csv_rows(table: np.ndarray) -> bytes:
    """The CSV text of a table's rows (no header), as UTF-8 bytes.

    Values separated by ',', each row ended by '\\n', each value at ``%.17g`` (17
    significant digits: parses back to the same double; ``-0``, ``inf``, ``-inf``, and
    ``nan`` for any NaN), as :func:`numpy.savetxt` writes them. The compiled kernel
    writes the shortest text of each value instead: other digits, the same doubles.

    Args:
        table: the values, shape (n_rows, n_cols) (or (n_rows,): one value per row).
    """
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", fmt="%.17g")
    return buf.getvalue().encode("utf-8")
