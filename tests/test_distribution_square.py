"""The square (non-redundant) distribution path: LU in place of the full SVD.

``distribution_reduce`` of a square N (na == dof) takes tau_p = N^-1 r and P = N^-T
from one LU (both kernels). Checked here: it equals the SVD path (the general one,
``python._reduce_svd``) within max(1e-12, 10 eps cond(N)) relative, on both backends;
and independently of either, N tau = r to rounding and the equality multipliers
satisfy the KKT stationarity H tau + g + N^T y = 0, on random matrices and on a
robot's non-redundant set.
"""
from __future__ import annotations

import numpy as np
import pytest

from parallel_dyn import kernels
from parallel_dyn.kernels import python as pyk
from parallel_dyn.dynamics.distribution import build_problem, solve
from parallel_dyn.dynamics.inverse import closed_loop_dynamics
from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.trajectories.base import reference_spiral

EPS = np.finfo(float).eps
COMPILED = kernels.compiled_or_none()
BACKENDS = ["python"] + (["compiled"] if COMPILED is not None else [])


def backend(name):
    return pyk if name == "python" else COMPILED


def random_problem(n, dof, *, seed, cond=1e3):
    """n square N (dof x dof) of condition number about cond, r, SPD H, g."""
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.normal(size=(n, dof, dof)))[0]
    V = np.linalg.qr(rng.normal(size=(n, dof, dof)))[0]
    s = np.logspace(0, -np.log10(cond), dof) * rng.uniform(0.5, 2.0, size=(n, 1))
    N = U * s[:, None, :] @ np.swapaxes(V, 1, 2)
    B = rng.normal(size=(n, dof, dof))
    H = B @ np.swapaxes(B, 1, 2) + np.eye(dof)
    return N, rng.normal(size=(n, dof)), H, rng.normal(size=(n, dof))


def tolerance(N):
    return max(1e-12, 10 * EPS * float(np.linalg.cond(N).max()))


def assert_close(ref, got, tol, what):
    scale = max(float(np.abs(ref).max(initial=0.0)), 1e-300)
    err = float(np.abs(ref - got).max(initial=0.0))
    assert err <= tol * scale, f"{what}: {err:.3e} > {tol:.1e} * {scale:.3e}"


@pytest.mark.parametrize("impl", BACKENDS)
@pytest.mark.parametrize("dof,cond", [(1, 1.0), (2, 10.0), (6, 1e3), (8, 1e6)])
def test_square_path_equals_the_svd_path(impl, dof, cond):
    N, r, H, g = random_problem(40, dof, seed=dof, cond=cond)
    ref = pyk._reduce_svd(N, r, H, g)
    got = backend(impl).distribution_reduce(N, r, H, g)
    tol = tolerance(N)
    for name, a, b in zip(("tau_p", "Z", "Hr", "gr", "P"), ref, got):
        assert a.shape == b.shape, (name, a.shape, b.shape)
        assert_close(a, b, tol, name)
    # the closed-form torques and multipliers too
    ref_free = pyk.distribution_free(ref[0], ref[1], ref[2], ref[3], H, g, ref[4])
    got_free = backend(impl).distribution_free(got[0], got[1], got[2], got[3], H, g, got[4])
    assert_close(ref_free[0], got_free[0], tol, "tau")
    assert_close(ref_free[1], got_free[1], tol, "y")
    assert np.all(got_free[2] == 1)


@pytest.mark.parametrize("impl", BACKENDS)
def test_square_path_solves_the_equality_and_kkt(impl):
    """Independent of the SVD: N tau = r and H tau + g + N^T y = 0 to rounding."""
    N, r, H, g = random_problem(50, 6, seed=7, cond=1e4)
    k = backend(impl)
    tau_p, Z, Hr, gr, P = k.distribution_reduce(N, r, H, g)
    tau, y, ok = k.distribution_free(tau_p, Z, Hr, gr, H, g, P)
    cond = np.linalg.cond(N)
    normN = np.linalg.norm(N, 2, axis=(1, 2))
    res = np.linalg.norm(np.einsum("kij,kj->ki", N, tau) - r, axis=1)
    assert np.all(res <= 50 * EPS * normN * np.linalg.norm(tau, axis=1))
    grad = np.einsum("kab,kb->ka", H, tau) + g
    stat = np.linalg.norm(grad + np.einsum("kda,kd->ka", N, y), axis=1)
    assert np.all(stat <= 50 * EPS * cond * np.linalg.norm(grad, axis=1))


@pytest.mark.parametrize("impl", BACKENDS)
def test_exactly_singular_sample_falls_back_to_the_svd(impl):
    """An exactly singular N (ruled out upstream by check_solvable) takes the SVD path;
    the other samples of the batch are unaffected."""
    N, r, H, g = random_problem(20, 3, seed=3)
    alone = backend(impl).distribution_reduce(N, r, H, g)
    N[5] = 0.0
    N[5, 0, 0] = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        got = backend(impl).distribution_reduce(N, r, H, g)
    keep = np.arange(20) != 5
    for a, b in zip(alone, got):
        assert_close(a[keep], b[keep], tolerance(N[keep]), "regular samples")


@pytest.mark.parametrize("impl", BACKENDS)
def test_robot_non_redundant_set_kkt(rrr, impl):
    """The 3-RRR's non-redundant set (A1, A2) on the spiral: N tau = r, stationarity,
    and sigma_N untouched (the projection's smallest singular value of N)."""
    old = kernels.use(impl)
    try:
        motion = kin.track(rrr, reference_spiral(41))
        dyn = closed_loop_dynamics(rrr, motion, ("A1", "A2"))
        prob = build_problem(dyn, "non-redundant")
        sol = solve(prob)
    finally:
        kernels.use(old)
    assert prob.Z.shape[2] == 0
    N, r = dyn.N, dyn.r
    tol = tolerance(N)
    assert_close(r, np.einsum("kij,kj->ki", N, sol.tau), tol, "N tau = r")
    grad = np.einsum("kab,kb->ka", prob.H, sol.tau) + prob.g
    assert_close(-grad, np.einsum("kda,kd->ka", N, sol.y), tol, "stationarity")
    np.testing.assert_allclose(dyn.sigma_N, np.linalg.svd(N, compute_uv=False)[:, -1],
                               rtol=tol, atol=0)
