"""The distribution's kernels, its closed form, and inverse dynamics in chunks (issue 10).

- ``kernels.distribution_reduce`` / ``reduced_solve``: compiled equal to the NumPy
  reference (the null-space basis Z is not unique, so Z is compared through what
  does not depend on the basis: Z Z^T, Z Hr Z^T, Z gr, Z xi);
- the closed form of a sample with no active limit is the QP's solution: checked
  against ProxSuite on the unreduced problem (x = tau, the equality kept), an
  independent derivation, and by its optimality conditions;
- chunks and threads change no bit of the outputs (every sample is computed alone),
  the errors are the unchunked run's, and the CLI writes the same bytes with a chunk
  of 7 samples on two threads as in one chunk.
"""
from __future__ import annotations

import filecmp
import os
import subprocess
import sys

import numpy as np
import proxsuite
import pytest

from parallel_dyn import kernels
from parallel_dyn.dynamics.chunked import chunk_size, inverse_dynamics_chunked
from parallel_dyn.dynamics.distribution import build_problem, solve
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import (InfeasibleLimitsError, InvalidArgumentError, SingularityError,
                                 SingularityWarning)
from parallel_dyn.report.tables import write_csv
from parallel_dyn.trajectories.base import reference_spiral

from test_singular_paths import across, xs  # noqa: F401  (xs: a fixture)

COMPILED = kernels.compiled_or_none()
needs_compiled = pytest.mark.skipif(COMPILED is None and not os.environ.get(
    "PARALLEL_DYN_REQUIRE_COMPILED"), reason="compiled kernels unavailable")
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def spiral():
    return reference_spiral(300)


@pytest.fixture(scope="module")
def problem(rrr, spiral):
    return inverse_dynamics(rrr, spiral, "min-force").problem


def random_problem(n, dof, na, seed=0):
    rng = np.random.default_rng(seed)
    N = rng.normal(size=(n, dof, na))
    D = rng.normal(size=(n, na + 2, na))
    H = np.swapaxes(D, 1, 2) @ D
    return N, rng.normal(size=(n, dof)), H, rng.normal(size=(n, na))


def invariants(tau_p, Z, Hr, gr, P):
    Zt = np.swapaxes(Z, 1, 2)
    return {"tau_p": tau_p, "P": P, "Z Z^T": Z @ Zt, "Z Hr Z^T": Z @ Hr @ Zt,
            "Z gr": np.einsum("kar,kr->ka", Z, gr)}


@needs_compiled
@pytest.mark.parametrize("dof, na", [(2, 3), (3, 4), (2, 4), (3, 3)])
def test_distribution_kernels_equal_reference(dof, na):
    N, r, H, g = random_problem(200, dof, na)
    ref = kernels.python.distribution_reduce(N, r, H, g)
    got = COMPILED.distribution_reduce(N, r, H, g, threads=1)
    cond = max(np.linalg.cond(N).max(), np.linalg.cond(H).max())
    tol = max(1e-12, 10 * EPS * cond)
    for (what, x), y in zip(invariants(*ref).items(), invariants(*got).values()):
        scale = np.abs(x).max(axis=tuple(range(1, x.ndim)), keepdims=True) + 1e-300
        if what == "Z gr":  # H tau_p + g may cancel: relative to its terms
            scale = np.abs(ref[0]).max() * np.abs(H).max() + np.abs(g).max()
        assert np.abs(x - y).max() / scale.max() <= tol, what
        assert np.all(np.abs(x - y) <= tol * scale), what
    tau_p, Z, Hr, gr, P = ref
    tau0, y0, ok0 = kernels.python.distribution_free(tau_p, Z, Hr, gr, H, g, P)
    tau1, y1, ok1 = COMPILED.distribution_free(tau_p, Z, Hr, gr, H, g, P, threads=1)
    assert ok0.all() and ok1.all()
    for what, x, y in (("tau", tau0, tau1), ("y", y0, y1)):
        assert np.abs(x - y).max() <= tol * np.abs(x).max(), what
    # y solves the stationarity N^T y = -(H tau + g) (N has full row rank)
    stat = np.einsum("kab,kb->ka", H, tau1) + g + np.einsum("kda,kd->ka", N, y1)
    assert np.abs(stat).max() <= 1e-10 * (np.abs(H).max() * np.abs(tau1).max() + np.abs(g).max())
    H0, g0 = kernels.python.gram(N, r)
    H1, g1 = COMPILED.gram(N, r, threads=1)
    assert np.abs(H0 - H1).max() <= 1e-14 * np.abs(H0).max()
    assert np.abs(g0 - g1).max() <= 1e-14 * np.abs(g0).max()
    # threads change no bit
    for a, b in zip(got, COMPILED.distribution_reduce(N, r, H, g, threads=3)):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("impl", ["python", "compiled"])
def test_non_convex_samples_are_left_to_the_solver(impl):
    if impl == "compiled" and COMPILED is None:
        pytest.skip("compiled kernels unavailable")
    mod = kernels.python if impl == "python" else COMPILED
    Hr = np.array([[[2.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, -1.0]],
                   [[1.0, 1.0], [1.0, 1.0]], [[4.0, 1.0], [1.0, 3.0]]])
    gr = np.array([[1.0, 2.0], [1.0, 1.0], [1.0, 0.0], [1.0, -1.0]])
    n, na = 4, 3  # dof = 1: N's null space is the first two axes
    Z = np.broadcast_to(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]), (n, na, 2)).copy()
    tau_p = np.tile([0.0, 0.0, 5.0], (n, 1))
    H = np.broadcast_to(np.eye(na), (n, na, na)).copy()
    P = np.tile([[0.0, 0.0, 1.0]], (n, 1, 1))
    tau, y, ok = mod.distribution_free(tau_p, Z, Hr, gr, H, np.zeros((n, na)), P)
    assert ok.tolist() == [1, 0, 0, 1]
    assert np.allclose(tau[0], [-0.5, -2.0, 5.0]) and np.all(tau[1:3] == tau_p[1:3])
    assert np.allclose(Hr[3] @ tau[3, :2], -gr[3]) and np.allclose(y, -5.0)


def test_closed_form_is_the_qp_solution(problem):
    """Against ProxSuite on the unreduced QP (tau, with N tau = r), and the KKT conditions."""
    p = problem
    sol = solve(p)
    assert np.all(sol.iterations == 0)  # every sample in closed form: no limits here
    for k in range(0, len(p.t), 37):
        qp = proxsuite.proxqp.dense.QP(p.H.shape[1], p.A.shape[1], 0)
        qp.settings.eps_abs = 1e-12
        s = np.abs(p.H[k]).max()
        qp.init(p.H[k] / s, p.g[k] / s, p.A[k], p.b[k], None, None, None)
        qp.solve()
        assert np.abs(qp.results.x - sol.tau[k]).max() <= 1e-9 * np.abs(sol.tau[k]).max()
    assert np.abs(np.einsum("kda,ka->kd", p.A, sol.tau) - p.b).max() <= 1e-12 * np.abs(p.b).max()
    stat = np.einsum("kab,kb->ka", p.H, sol.tau) + p.g + np.einsum("kda,kd->ka", p.A, sol.y)
    assert np.abs(stat).max() <= 1e-10 * np.abs(p.g).max()


def test_only_samples_at_a_limit_go_to_proxsuite(rrr, problem):
    free = solve(problem)
    cap = 0.8 * np.abs(free.tau[:, 0]).max()
    q = build_problem(inverse_dynamics(rrr, reference_spiral(300), "min-force").dynamics,
                      "min-force", passive_joints=rrr.passive_joints, limits={"A1": (-cap, cap)})
    sol = solve(q)
    inside = np.abs(free.tau[:, 0]) <= cap
    assert 0 < inside.sum() < len(inside)
    assert np.array_equal(sol.tau[inside], free.tau[inside])  # the closed form stands
    assert np.all(sol.iterations[inside] == 0) and np.all(sol.iterations[~inside] > 0)
    assert np.abs(sol.tau[:, 0]).max() <= cap * (1 + 1e-9)
    assert np.all(np.abs(np.abs(sol.tau[~inside, 0]) - cap) <= 1e-9 * cap)  # at the limit
    per = solve(q, method="per-sample")
    assert np.abs(per.tau - sol.tau).max() <= 1e-9 * np.abs(sol.tau).max()


OUTPUTS = ("tau", "q", "v", "a", "sigma")


def outputs(res):
    m = res.motion
    out = {"tau": res.tau, "q": m.q, "v": m.v, "a": m.a, "sigma": res.dynamics.sigma_N}
    out.update({j: res.joint_force(j) for j in res.passive_joints})
    return out


@pytest.mark.parametrize("impl", ["python", "compiled"])
def test_chunks_and_threads_change_no_bit(rrr, spiral, impl):
    if impl == "compiled" and COMPILED is None:
        pytest.skip("compiled kernels unavailable")
    old = kernels.use(impl)
    try:
        for obj in ("min-force", "min-power", "non-redundant"):
            whole = outputs(inverse_dynamics(rrr, spiral, obj))
            reg = inverse_dynamics(rrr, spiral, obj).problem.regularisation
            for size, threads in ((300, 1), (41, 1), (64, 2), (7, 3)):
                res = inverse_dynamics_chunked(rrr, spiral, obj, chunk_size=size, threads=threads)
                for key, ref in whole.items():
                    assert np.array_equal(ref, outputs(res)[key]), (obj, size, threads, key)
                assert res.problem.regularisation == reg  # samples at rest summed
    finally:
        kernels.use(old)


def test_newton_robot_in_chunks():
    """A robot without the closed form (the 5-bar's task, Newton's continuation): the
    positions are solved on the whole trajectory, the rest in chunks, bit for bit."""
    from parallel_dyn.importers import load_robot
    from parallel_dyn.kinematics.motions import resolve_trajectory
    robot = load_robot("3rrr_platform")
    traj = resolve_trajectory(robot, "auto")
    whole = outputs(inverse_dynamics(robot, traj, "non-redundant"))
    res = inverse_dynamics_chunked(robot, traj, "non-redundant", chunk_size=13, threads=2)
    for key, ref in whole.items():
        assert np.array_equal(ref, outputs(res)[key]), key


def test_errors_are_the_unchunked_ones(rrr, xs):  # noqa: F811
    traj = across(xs, 50)  # a type II crossing of the non-redundant set
    with pytest.raises(SingularityError) as whole:
        inverse_dynamics(rrr, traj, "non-redundant")
    k = whole.value.samples[1]
    with pytest.raises(SingularityError) as chunked:  # the chunk boundary between the two
        inverse_dynamics_chunked(rrr, traj, "non-redundant", chunk_size=k)
    assert str(chunked.value) == str(whole.value)
    with pytest.warns(SingularityWarning):
        flagged = inverse_dynamics_chunked(rrr, traj, "non-redundant", chunk_size=k,
                                           singular="warn").singular_samples
    assert flagged.tolist() == [k - 1, k]
    spiral = reference_spiral(200)
    tiny = 1e-3 * np.abs(inverse_dynamics(rrr, spiral, "min-force").tau).max()
    lim = {j: (-tiny, tiny) for j in rrr.actuation("redundant")}
    with pytest.raises(InfeasibleLimitsError) as whole:
        inverse_dynamics(rrr, spiral, "min-force", limits=lim)
    with pytest.raises(InfeasibleLimitsError) as chunked:
        inverse_dynamics_chunked(rrr, spiral, "min-force", limits=lim, chunk_size=17, threads=2)
    assert str(chunked.value) == str(whole.value)


def test_chunk_size_setting(monkeypatch):
    monkeypatch.delenv("PARALLEL_DYN_CHUNK", raising=False)
    assert chunk_size() == 4096 and chunk_size(10) == 10
    monkeypatch.setenv("PARALLEL_DYN_CHUNK", "33")
    assert chunk_size() == 33
    for bad in ("0", "x", "-3"):
        monkeypatch.setenv("PARALLEL_DYN_CHUNK", bad)
        with pytest.raises(InvalidArgumentError, match="PARALLEL_DYN_CHUNK"):
            chunk_size()
    with pytest.raises(InvalidArgumentError, match="chunk_size"):
        chunk_size(0)


def test_cli_writes_the_same_bytes_in_chunks_of_seven_on_two_threads(tmp_path):
    f = tmp_path / "spiral.csv"
    write_csv(f, *reference_spiral(60).to_csv_rows())
    base = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr", "--trajectory",
            str(f), "--distribution", "min-force", "--no-plots", "-o"]
    env = {k: v for k, v in os.environ.items() if k != "PARALLEL_DYN_CHUNK"}
    r1 = subprocess.run(base + [str(tmp_path / "one"), "--threads", "1"], capture_output=True,
                        text=True, timeout=1800, env=env)
    r2 = subprocess.run(base + [str(tmp_path / "seven"), "--threads", "2"], capture_output=True,
                        text=True, timeout=1800, env={**env, "PARALLEL_DYN_CHUNK": "7"})
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    names = ["torques.csv", "joint_forces.csv", "joints.csv", "summary.json"]
    match, mismatch, errors = filecmp.cmpfiles(tmp_path / "one", tmp_path / "seven", names,
                                               shallow=False)
    assert match == names, (mismatch, errors)
    r3 = subprocess.run(base + [str(tmp_path / "bad"), "--chunk-size", "0"], capture_output=True,
                        text=True, timeout=1800, env=env)
    assert r3.returncode == 2 and "chunk" in r3.stderr and "Traceback" not in r3.stderr


def test_a_tracked_motion_in_chunks(rrr):
    """A joint-space trajectory (a KinematicTrajectory, what the joint builders give)."""
    from parallel_dyn.studies.checks import actuated_motion
    motion = actuated_motion(rrr, amplitude=0.03, samples=40)
    whole = outputs(inverse_dynamics(rrr, motion, "min-norm"))
    res = inverse_dynamics_chunked(rrr, motion, "min-norm", chunk_size=9, threads=2)
    for key, ref in whole.items():
        assert np.array_equal(ref, outputs(res)[key]), key


@needs_compiled
def test_lu_factor_solves_as_lu_solve(rrr, spiral):
    """One factorisation for two solves (track_motion): the same bits as lu_solve."""
    from parallel_dyn.kinematics.solvers import track
    A = track(rrr, spiral).A
    rng = np.random.default_rng(1)
    b1, b3 = rng.normal(size=A.shape[:2]), rng.normal(size=A.shape[:2] + (3,))
    fac, det = COMPILED.lu_factor(A, det=True, threads=2)
    for b in (b1, b3):
        x, d = COMPILED.lu_solve(A, b, det=True, threads=1)
        assert np.array_equal(COMPILED.lu_solve_factored(fac, b, threads=1), x)
        assert np.array_equal(det, d)
        ref = kernels.python.lu_solve_factored(kernels.python.lu_factor(A)[0], b)
        assert np.abs(ref - x).max() <= 1e-12 * np.abs(ref).max()
    S = A.copy()
    S[3] = 0.0
    with pytest.raises(np.linalg.LinAlgError):
        COMPILED.lu_factor(S)


def test_the_memory_budget_counts_what_a_chunked_run_keeps(rrr):
    """A budget too small for the whole-array pipeline holds the chunked run."""
    from parallel_dyn import resources
    from parallel_dyn.dynamics.chunked import kept_bytes_per_sample
    from parallel_dyn.errors import ResourceLimitError
    n, size = 2000, 100
    spiral = reference_spiral(n)
    budget = 2 * (n * kept_bytes_per_sample(rrr) + size * resources.robot_bytes_per_sample(rrr))
    assert budget < n * resources.robot_bytes_per_sample(rrr)
    with resources.limits(memory_gb=budget / 1e9):
        with pytest.raises(ResourceLimitError, match="memory"):
            inverse_dynamics(rrr, spiral, "min-norm")
        res = inverse_dynamics_chunked(rrr, spiral, "min-norm", chunk_size=size)
        assert res.tau.shape == (n, 3)
        with pytest.raises(ResourceLimitError, match="a chunk of"):
            inverse_dynamics_chunked(rrr, spiral, "min-norm", chunk_size=n)
