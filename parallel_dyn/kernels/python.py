"""The Python reference implementation of the kernels (Pinocchio's Python module).

Every function loops over the samples in Python and reads Pinocchio's results one by
one: this is the reference the compiled kernels are tested against, and the path
used where they are not built. Same signatures as :mod:`parallel_dyn.kernels.compiled`;
``data`` is the pin.Data to work in (a fresh one when None), ``threads`` is ignored.
"""
from __future__ import annotations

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


def projection(A: np.ndarray, b: np.ndarray, m: int, iv: list[int], *,
               threads: int | None = None):
    """The loop projection of inverse dynamics for every sample (see dynamics.inverse).

    Args:
        A: [K; J_task], shape (n, m + d, nv); b: RNEA terms, shape (n, nv);
        m: loop rows; iv: velocity indices of the actuated joints (na).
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
    port for one-frame tasks and the closure kinds of ``compiled.CLOSURE_KINDS``).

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
