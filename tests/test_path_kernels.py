"""The singular-path measures in one kernel call (issue 17, part 4).

``kinematics.singularity.path_measures`` screens every sample with
``kernels.path_screen`` (the bound 1 / (|M|_F |M^+|_F) <= sigma_min / sigma_max of
A_I = [K; J_task] and A_II = [K; S] from an LU or a QR, and their determinants) and
computes the exact inverse condition numbers (``kernels.inverse_condition``) where the
bound is small and wherever a finding can quote them. Python kernels: NumPy (LAPACK);
compiled: Eigen and one-sided Jacobi in C++. Checked here: both agree on every catalog
robot and actuation set (inverse condition numbers in [0, 1]: LAPACK's and Jacobi's
singular values both have an absolute error of about eps * sigma_max, so they agree to
10 eps cond absolute; the bounds and determinants to the solve tolerance); the bound
is a lower bound within a factor min(r, c); the measures are the SVD's wherever
exact, and the path check finds exactly what an SVD at every sample finds (crossings,
dips, samples at a singularity, with the same quoted values; none on the library's
paths); threads change no bit.
"""
from __future__ import annotations

import numpy as np
import pytest

from parallel_dyn import kernels
from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import InvalidArgumentError, SingularityError
from parallel_dyn.kinematics.singularity import (SINGULAR_TOL, check_path,
                                                 find_path_singularities, path_measures)
from parallel_dyn.kinematics.solvers import track
from parallel_dyn.trajectories.base import reference_spiral

from test_bad_input import type_ii_point
from test_kernels import PARAMS, compiled, robots, samples, solve_tolerance  # noqa: F401
from test_singular_paths import across, path

EPS = np.finfo(float).eps


def _stacked(robot, Q):
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, Q)
    return np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)],
                          axis=1)


def _close_measure(ref, got, what, cond):
    """Inverse condition numbers: absolute 10 eps cond (at least 1e-12)."""
    tol = max(1e-12, 10 * EPS * cond)
    err = float(np.abs(ref - got).max(initial=0.0))
    assert err <= tol, f"{what}: max difference {err:.3e}, allowed {tol:.1e}"


def _svd_measure(M):
    s = np.linalg.svd(M, compute_uv=False)
    return np.where(s[:, 0] > 0, s[:, -1] / np.where(s[:, 0] > 0, s[:, 0], 1.0), 0.0)


@pytest.mark.parametrize("name", PARAMS)
def test_path_kernels_equal_reference(name, robots, compiled):  # noqa: F811
    robot = robots(name)
    Q, _, _ = samples(robot, 9)
    A = _stacked(robot, Q)
    m = robot.loops.rows
    tol = solve_tolerance(robot, A)
    for set_name in robot.actuation_sets:
        iv = [robot.v_index(j) for j in robot.actuation(set_name)]
        B = kernels.python.stack_selection(A, m, iv)
        cond = max(float(np.linalg.cond(A).max()), float(np.linalg.cond(B).max()))
        for M in (A, B):
            _close_measure(kernels.python.inverse_condition(M),
                           compiled.inverse_condition(M, threads=1), f"{name} {set_name}", cond)
        ref = kernels.python.path_screen(A, m, iv)
        got = compiled.path_screen(A, m, iv, threads=1)
        # the bounds of a non-square M come from M^T M: agreement to eps cond^2
        for what, r, c, rel in zip(("bound_I", "det_I", "bound_II", "det_II"), ref, got,
                                   (10 * EPS * cond**2, tol, 10 * EPS * cond**2, tol)):
            assert np.array_equal(np.isnan(r), np.isnan(c)), (name, what)
            ok = ~np.isnan(r)
            scale = max(float(np.abs(r[ok]).max(initial=0.0)), 1e-300)
            assert np.abs(r[ok] - c[ok]).max(initial=0.0) <= 10 * max(rel, 1e-12) * scale, \
                (name, set_name, what)
        # the screen is a lower bound within a factor min(r, c)
        for bound, M in ((got[0], A), (got[2], B)):
            exact, k = _svd_measure(M), min(M.shape[1:])
            slack = 1 + max(1e-12, 10 * EPS * cond**2)
            assert np.all(bound <= exact * slack) and np.all(exact <= k * bound * slack)
        assert compiled.path_screen(A, m, iv, det_I=False)[1] is None


def test_path_measures_are_the_definitions(rrr):
    """On the 3-RRR's spiral, on both kernels: sigma_min / sigma_max of [K; J_task] and
    [K; S] where the measures are exact (everywhere with exact_below=inf), the screen
    within a factor 8 below them elsewhere; det [K; S]; det A_I reused from the tracking
    or computed."""
    motion = track(rrr, reference_spiral(60))
    A, m = motion.A, rrr.loops.rows
    for set_name in rrr.actuation_sets:
        B = kernels.python.stack_selection(A, m, [rrr.v_index(j) for j in rrr.actuation(set_name)])
        eA, eB = _svd_measure(A), _svd_measure(B)
        for impl in ("python", "compiled") if kernels.compiled_or_none() else ("python",):
            old = kernels.use(impl)
            try:
                pm = path_measures(rrr, motion, rrr.actuation(set_name), det_I=motion.det_A)
                full = path_measures(rrr, motion, rrr.actuation(set_name), exact_below=np.inf)
            finally:
                kernels.use(old)
            assert np.allclose(full.type_I, eA, rtol=0, atol=1e-13)
            assert np.allclose(full.type_II, eB, rtol=0, atol=1e-13)
            for got, ref in ((pm.type_I, eA), (pm.type_II, eB)):
                exact = np.isclose(got, ref, rtol=0, atol=1e-13)
                assert np.all(exact | ((got <= ref) & (got >= ref / 8) &
                                       (got >= pm.exact_below / 8)))
            assert np.all(np.isclose(pm.type_II, eB, rtol=0, atol=1e-13)[[0, 1, -2, -1]])
            if B.shape[1] == B.shape[2]:
                assert np.allclose(pm.det_II, np.linalg.det(B), rtol=1e-12, atol=0)
            else:
                assert np.all(np.isnan(pm.det_II))
            assert np.array_equal(pm.det_I, motion.det_A)
            assert np.allclose(full.det_I, np.linalg.det(A), rtol=1e-12, atol=0)


def test_a_singular_matrix_is_singular_on_both(compiled):  # noqa: F811
    """Rank-deficient and zero matrices: bound and measure below the path check's
    tolerance on both kernels (0 for the zero matrix), and det is 0."""
    rng = np.random.default_rng(5)
    A = rng.normal(size=(4, 8, 8))
    A[0, 3] = A[0, 1] - 2 * A[0, 5]          # a row combination
    A[1, :, 2] = 0.5 * A[1, :, 7]             # a column combination
    A[2] = 0.0
    A[3, 6:] = 0.0                            # the S rows below replace them
    iv = [0, 4]
    tiny = 1e-12 * max(1.0, np.abs(A).max()) ** 8  # a determinant that is zero
    B = kernels.python.stack_selection(A, 6, iv)
    for impl in (kernels.python, compiled):
        b1, d1, b2, d2 = impl.path_screen(A, 6, iv)
        t1, t2 = impl.inverse_condition(A), impl.inverse_condition(B)
        assert np.all(t1 < SINGULAR_TOL) and np.all(b1 < SINGULAR_TOL)
        assert t1[2] == b1[2] == t2[2] == b2[2] == 0.0
        assert np.all(np.abs(d1) < tiny)
        assert t2[1] < SINGULAR_TOL and b2[1] < SINGULAR_TOL and abs(d2[1]) < tiny
        assert t2[3] > 1e-6 and b2[3] > 1e-6 / 8  # the zero rows of A are not in [K; S]
        tall = impl.path_screen(A[:, :, :7], 6, iv)  # 8 x 7 and [K; S] 8 x 7: QR
        assert np.all(np.isnan(tall[1])) and np.all(np.isnan(tall[3])) and tall[0][2] == 0.0


def test_threads_change_no_bit(rrr, compiled):  # noqa: F811
    motion = track(rrr, reference_spiral(300))
    iv = [rrr.v_index(j) for j in rrr.actuation("redundant")]
    B = kernels.python.stack_selection(motion.A, rrr.loops.rows, iv)
    one = compiled.path_screen(motion.A, rrr.loops.rows, iv, threads=1) + \
        (compiled.inverse_condition(B, threads=1),)
    two = compiled.path_screen(motion.A, rrr.loops.rows, iv, threads=2) + \
        (compiled.inverse_condition(B, threads=2),)
    for a, b in zip(one, two):
        assert np.array_equal(a, b, equal_nan=True)


def _findings(robot, traj_or_motion, set_name):
    """The path check's findings (kind, samples, crossing, dip, measure) on both kernels,
    and on the reference: NumPy's SVD at every sample (what the check computed before)."""
    out = {}
    for label, impl, exact_below in (("reference", "python", np.inf), ("python", "python", None),
                                     ("compiled", "compiled", None)):
        old = kernels.use(impl)
        try:
            motion = traj_or_motion if hasattr(traj_or_motion, "A") else track(robot, traj_or_motion)
            kw = {} if exact_below is None else {"exact_below": exact_below}
            found = find_path_singularities(path_measures(robot, motion,
                                                          robot.actuation(set_name), **kw))
            out[label] = [(f.kind, f.samples, f.crossing, f.dip, f.measure) for f in found]
        finally:
            kernels.use(old)
    ref = out["reference"]
    for label in ("python", "compiled"):
        got = out[label]
        assert [f[:4] for f in got] == [f[:4] for f in ref], (label, got, ref)
        assert np.allclose([f[4] for f in got], [f[4] for f in ref], rtol=1e-9, atol=1e-14)
    return [f[:4] for f in ref]


@pytest.mark.parametrize("n", [10, 50, 1000])
def test_the_same_findings_as_an_svd_at_every_sample(rrr, n, compiled):  # noqa: F811
    """The hostile cases of tests/test_singular_paths.py: a crossing between two samples,
    a dip through the singularity and back, a path ending on the singularity; none with
    the redundant set."""
    xs = type_ii_point(rrr)
    got = _findings(rrr, across(xs, n), "non_redundant")
    assert len(got) == 1 and got[0][2] is True  # a crossing
    dip = path(10, lambda t: np.array([xs - 0.03 + 0.0301 * np.sin(np.pi * t / 0.5), 0.0]))
    assert any(f[3] for f in _findings(rrr, dip, "non_redundant"))
    on = path(11, lambda t: np.array([xs - 0.02 + 0.02 * t / 0.5, 0.0]))  # ends on it
    assert _findings(rrr, on, "non_redundant")
    assert _findings(rrr, across(xs, n), "redundant") == []


def test_no_finding_on_the_catalog_paths(robots, compiled):  # noqa: F811
    """The repository's robots on their automatic trajectory: the same findings as an SVD
    at every sample for every actuation set, and none for the sets inverse dynamics uses
    by default."""
    from parallel_dyn.dynamics.pipeline import resolve_actuation
    from parallel_dyn.kinematics.motions import resolve_trajectory
    for name in ("3rrr", "5bar", "3prr", "delta", "6ups", "linear_delta", "3rrr_platform",
                 "4rrr_platform", "8ups", "cassie"):
        robot = robots(name)
        motion = track(robot, resolve_trajectory(robot, "auto"))
        defaults = {resolve_actuation(robot, o, None) for o in ("min-force", "non-redundant")}
        for s in robot.actuation_sets:
            got = _findings(robot, motion, s)
            assert not (s in defaults and got), (name, s, got)


def test_a_crossing_between_chunks_gives_the_unchunked_error(rrr, compiled):  # noqa: F811
    """Chunks of 7 samples: the crossing falls between two chunks or inside one; the
    chunked run's error is the face's (samples, kind, measure), on both kernels."""
    xs = type_ii_point(rrr)
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            for n in (50, 51, 52, 53):
                traj = across(xs, n)
                with pytest.raises(SingularityError) as whole:
                    inverse_dynamics(rrr, traj, "non-redundant")
                with pytest.raises(SingularityError) as chunked:
                    inverse_dynamics_chunked(rrr, traj, "non-redundant", chunk_size=7)
                w, c = whole.value, chunked.value
                assert (w.samples, w.kind, w.measure, str(w)) == \
                    (c.samples, c.kind, c.measure, str(c))
        finally:
            kernels.use(old)


def test_a_tolerance_above_the_exact_range_is_refused(rrr):
    motion = track(rrr, reference_spiral(20))
    pm = path_measures(rrr, motion, rrr.actuation("redundant"))
    with pytest.raises(InvalidArgumentError, match="exact_below"):
        find_path_singularities(pm, tol=10 * pm.exact_below)
    assert check_path(rrr, motion, "redundant", tol=1e-2).size == 0  # computed exactly to it

