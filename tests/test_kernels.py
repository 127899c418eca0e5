"""The compiled kernels equal the Python reference on every catalog robot.

Both implementations of :mod:`parallel_dyn.kernels` run the same Pinocchio
computations (the Python one through Pinocchio's Python module, one sample at a
time; the compiled one in C++ on a copy of the model made from its serialisation),
so they must agree to rounding: 1e-12 relative to each array's largest entry (the
reason for not asking for bit equality: the C++ copy is compiled separately and may
order floating-point operations differently). Threads must not change any bit.

Results that go through a linear solve (the loop projection, and everything
downstream of it in the pipeline) are computed by Eigen's LU/SVD on one side and
LAPACK's (NumPy) on the other: two correct solvers agree only to about
cond * eps, and the loop forces solve K K^T, whose condition number is cond(K)^2
(1.2e6 on Cassie). Those comparisons allow max(1e-12, 10 * eps * cond), cond the
largest condition number of the matrices solved (1e-12 for the paper's 3-RRR, whose
K K^T has cond 1e2).

Without the compiled kernels (no C++ compiler at install) the comparisons skip,
unless $PARALLEL_DYN_REQUIRE_COMPILED is set (as .ci/run does): then they fail.
"""
from __future__ import annotations

import os
import warnings

import numpy as np
import pinocchio as pin
import pytest

from conftest import thirdparty_param
from parallel_dyn import kernels
from parallel_dyn.importers.catalog import GEPETTO_PREFIX, entries, thirdparty_hint
from parallel_dyn.importers.loader import load_entry
from parallel_dyn.studies.checks import actuated_motion, start_configuration
from parallel_dyn.dynamics.pipeline import inverse_dynamics

pytestmark = pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning")
REQUIRE_COMPILED_ENV = "PARALLEL_DYN_REQUIRE_COMPILED"
COMPILED = kernels.compiled_or_none()
#: Catalog entries that cannot load (tests/test_catalog.py KNOWN_FAILURES).
CANNOT_LOAD = {"gepetto/kangaroo_like"}
NAMES = [e.name for e in entries() if e.name not in CANNOT_LOAD]
#: The catalog must hold the third-party robots too (skipped visibly when absent).
EXPECTED = ["cassie"] + [GEPETTO_PREFIX + n for n in ("5bar_linkage_iso6d", "cassie_like",
                                                       "digit_like", "disney_like",
                                                       "robot_delta", "talos_like")]
PARAMS = NAMES + [thirdparty_param(n, False, f"{n}: {thirdparty_hint()}")
                  for n in EXPECTED if n not in NAMES]
REL = 1e-12
EPS = np.finfo(float).eps


def solve_tolerance(robot, A_kt):
    """max(1e-12, 10 eps cond) over the samples' [K; J_task] and K K^T (module docstring)."""
    K = A_kt[:, :robot.loops.rows]
    conds = [np.linalg.cond(A_kt).max()]
    if K.shape[1]:
        conds.append(np.linalg.cond(K @ np.swapaxes(K, 1, 2)).max())
    return max(REL, 10 * EPS * max(conds))


@pytest.fixture(scope="module")
def compiled():
    if COMPILED is None:
        why = kernels.reason or "not built"
        if os.environ.get(REQUIRE_COMPILED_ENV, "") not in ("", "0"):
            pytest.fail(f"${REQUIRE_COMPILED_ENV} is set but the compiled kernels are "
                        f"unavailable: {why}")
        pytest.skip(f"compiled kernels unavailable: {why}")
    return COMPILED


@pytest.fixture(scope="module")
def robots():
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = load_entry(name)
        return cache[name]
    return get


def assert_close(ref, got, what, rel=REL):
    if ref is None:
        assert got is None, what
        return
    ref, got = np.asarray(ref), np.asarray(got)
    assert ref.shape == got.shape, (what, ref.shape, got.shape)
    scale = max(float(np.abs(ref).max(initial=0.0)), 1e-300)
    err = float(np.abs(ref - got).max(initial=0.0))
    assert err <= rel * scale, (f"{what}: max difference {err:.3e}, scale {scale:.3e}, "
                                f"allowed {rel:.1e} relative")


def samples(robot, n, seed=0):
    """n configurations near the robot's start (loops not closed: the kernels do not care),
    random velocities and accelerations."""
    model = robot.model
    rng = np.random.default_rng(seed)
    q0 = start_configuration(robot)
    Q = np.array([pin.integrate(model, q0, 0.3 * rng.normal(size=model.nv)) for _ in range(n)])
    return Q, rng.normal(size=(n, model.nv)), rng.normal(size=(n, model.nv))


def test_model_crosses_intact_as_its_serialisation(compiled):
    robot = load_entry("3rrr")
    copy = pin.Model()
    copy.loadFromString(robot.model.saveToString())
    assert copy == robot.model
    core = compiled.core_model(robot.model)
    assert (core.nq, core.nv, core.njoints, core.nframes, core.name) == (
        robot.model.nq, robot.model.nv, robot.model.njoints, robot.model.nframes,
        robot.model.name)


@pytest.mark.parametrize("name", PARAMS)
def test_kernels_equal_reference(name, robots, compiled):
    """Every frame and joint of the model, on 9 samples, with gravity set."""
    robot = robots(name)
    model = robot.model
    Q, V, A = samples(robot, 9)
    frames = list(range(model.nframes))
    joints = list(range(model.njoints))
    g0 = model.gravity.copy()
    try:
        model.gravity = pin.Motion(np.array([0.3, -9.81, -2.0]), np.zeros(3))
        for fn, args, kw in (
                ("frame_placements", (Q, frames), {"rotations": True, "jacobians": True}),
                ("frame_placements", (Q, frames), {"rotations": False, "jacobians": False}),
                ("frame_bias", (Q, V, frames), {"angular_velocity": True,
                                                "linear_velocity": True}),
                ("frame_bias", (Q, V, frames), {"angular_velocity": False}),
                ("rnea", (Q, V, A, joints), {})):
            ref = getattr(kernels.python, fn)(model, *args, **kw)
            got = getattr(compiled, fn)(model, *args, **kw, threads=1)
            for i, (r, c) in enumerate(zip(ref, got)):
                assert_close(r, c, f"{name} {fn} {kw} output {i}")
        # the loop projection, on the robot's own [K; J_task] at these samples
        fb = robot.frame_sampler.sample_positions(model, robot.data, Q)
        A_kt = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)],
                              axis=1)
        b = kernels.python.rnea(model, Q, V, A, [])[0]
        tol = solve_tolerance(robot, A_kt)
        for set_name in robot.actuation_sets:
            iv = [robot.v_index(j) for j in robot.actuation(set_name)]
            ref = kernels.python.projection(A_kt, b, robot.loops.rows, iv)
            got = compiled.projection(A_kt, b, robot.loops.rows, iv, threads=1)
            for what, r, c in zip(("G", "N", "r", "lam0", "Lam", "sigma_N"), ref, got):
                assert_close(r, c, f"{name} projection {set_name} {what}", tol)
    finally:
        model.gravity = g0


@pytest.mark.parametrize("name", PARAMS)
def test_joint_wrench_maps_equal_reference(name, robots, compiled):
    """Random inputs of the robot's sizes, with signs of every kind."""
    robot = robots(name)
    rng = np.random.default_rng(3)
    n, J, m, na = 6, robot.model.njoints - 1, robot.loops.rows, len(robot.actuation())
    args = (rng.normal(size=(n, J, 6)), rng.normal(size=(n, J, 3, 3)), rng.normal(size=(n, J, 3)),
            rng.normal(size=(n, 6, m)), rng.normal(size=(n, m, 3)),
            rng.integers(-1, 2, size=(J, m)).astype(float), rng.normal(size=(n, m)),
            rng.normal(size=(n, m, na)))
    ref = kernels.python.joint_wrench_maps(*args)
    got = compiled.joint_wrench_maps(*args, threads=1)
    for what, r, c in zip(("w0", "W"), ref, got):
        assert_close(r, c, f"{name} joint wrench map {what}")


def test_gravity_change_reaches_the_copy(compiled):
    robot = load_entry("delta")
    model = robot.model
    Q, V, A = samples(robot, 3)
    g0 = model.gravity.copy()
    try:
        for g in ([0.0, 0.0, -9.81], [1.0, 2.0, 3.0]):
            model.gravity = pin.Motion(np.array(g), np.zeros(3))
            b_ref = kernels.python.rnea(model, Q, V, A, [])[0]
            b = compiled.rnea(model, Q, V, A, [])[0]
            assert_close(b_ref, b, f"rnea with gravity {g}")
    finally:
        model.gravity = g0


def test_threads_change_no_bit(compiled):
    robot = load_entry("3rrr_platform")
    model = robot.model
    Q, V, A = samples(robot, 203)  # not a multiple of the chunk: uneven chunks
    frames, joints = list(range(model.nframes)), list(range(model.njoints))
    fb = robot.frame_sampler.sample_positions(model, robot.data, Q)
    A_kt = np.concatenate([robot.loops.jacobian_batch(fb), robot.task.jacobian_batch(fb)], axis=1)
    iv = [robot.v_index(j) for j in robot.actuation()]
    for fn, args in (("frame_placements", (model, Q, frames)),
                     ("frame_bias", (model, Q, V, frames)),
                     ("rnea", (model, Q, V, A, joints)),
                     ("projection", (A_kt, A, robot.loops.rows, iv)),
                     ("joint_wrench_maps", (np.ones((203, 2, 6)), np.ones((203, 2, 3, 3)),
                                            Q[:, :6].reshape(203, 2, 3).copy(),
                                            np.ones((203, 6, robot.loops.rows)),
                                            np.ones((203, robot.loops.rows, 3)),
                                            np.ones((2, robot.loops.rows)),
                                            A[:, :robot.loops.rows].copy(),
                                            np.ones((203, robot.loops.rows, 3))))):
        one = getattr(compiled, fn)(*args, threads=1)
        many = getattr(compiled, fn)(*args, threads=3)
        for a, b in zip(one, many):
            assert np.array_equal(a, b), fn


def test_bad_input_is_named(compiled):
    robot = load_entry("3rrr")
    model = robot.model
    Q, V, A = samples(robot, 2)
    with pytest.raises(ValueError, match="frame id 9999 out of range"):
        compiled.frame_placements(model, Q, [9999])
    with pytest.raises(ValueError, match="Q has shape"):
        compiled.frame_placements(model, Q[:, :-1], [0])
    with pytest.raises(ValueError, match="joint id -1 out of range"):
        compiled.rnea(model, Q, V, A, [-1])


def test_unknown_implementation_is_named():
    with pytest.raises(kernels.KernelsUnavailableError, match="valid: python, compiled"):
        kernels.use("fortran")


@pytest.mark.parametrize("name", PARAMS)
def test_pipeline_equal_on_both_paths(name, robots, compiled):
    """q, v, a of a motion of the actuators, torques of every objective, loop forces and
    every joint's wrench: the same through the Python and the compiled kernels."""
    robot = robots(name)
    objectives = ["non-redundant"]
    redundant = robot.actuation_name("redundant")
    if len(robot.actuation(redundant)) > robot.dof:
        objectives += ["min-force", "min-norm"]
    out = {}
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            motion = actuated_motion(robot, amplitude=0.03, samples=7)
            res = {}
            for obj in objectives:
                act = robot.actuation_name("non_redundant" if obj == "non-redundant"
                                           else "redundant")
                r = inverse_dynamics(robot, motion, obj, actuation=act, wrench_joints="all")
                res[obj] = (r.tau, r.loop_forces, r.joint_wrenches)
            out[impl] = (motion.q, motion.v, motion.a, res)
        finally:
            kernels.use(old)
    (q0, v0, a0, r0), (q1, v1, a1, r1) = out["python"], out["compiled"]
    for what, x, y in (("q", q0, q1), ("v", v0, v1), ("a", a0, a1)):
        assert_close(x, y, f"{name} {what}")
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, q0)
    tol = solve_tolerance(robot, np.concatenate([robot.loops.jacobian_batch(fb),
                                                 robot.task.jacobian_batch(fb)], axis=1))
    for obj in objectives:
        for what, x, y in zip(("tau", "loop forces", "joint wrenches"), r0[obj], r1[obj]):
            assert_close(x, y, f"{name} {obj} {what}", tol)


def newton_tolerance(robot, motion, tol):
    """How far apart two correct Newton solutions may be, per sample: each stops within
    ``tol`` of a zero residual, so within about ||A^-1||_2 tol of the exact solution
    (A = [K; J_task]); both at most twice that apart (absolute, [m, rad])."""
    inv_norm = 1.0 / np.linalg.svd(motion.A, compute_uv=False)[:, -1]
    return 2.0 * float(inv_norm.max()) * tol


@pytest.mark.parametrize("name", PARAMS)
def test_generic_newton_equal_on_both_paths(name, robots, compiled):
    """track without the closed form on every catalog robot (every closure type and
    task type in C++, src/closures.cpp): the C++ continuation gives the Python one's
    q (within the two Newton stops' distance, see newton_tolerance), v and a (to
    max(1e-12, 10 eps cond))."""
    from parallel_dyn.kinematics.motions import resolve_trajectory
    from parallel_dyn.kinematics.solvers import POSITION_TOL, KinematicTrajectory, track
    robot = robots(name)
    assert compiled.general_spec(robot.loops, robot.task) is not None  # not a fallback
    traj = resolve_trajectory(robot, "auto:samples=30")
    if isinstance(traj, KinematicTrajectory):
        pytest.skip(f"{name}: its task cannot move (joint-space default trajectory)")
    out = {}
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            out[impl] = track(robot, traj, analytic=False)
        finally:
            kernels.use(old)
    ref = out["python"]
    q_tol = max(REL, newton_tolerance(robot, ref, POSITION_TOL) / np.abs(ref.q).max())
    assert_close(ref.q, out["compiled"].q, f"{name} q", q_tol)
    tol = max(q_tol, solve_tolerance(robot, ref.A))
    for what in ("v", "a"):
        assert_close(getattr(ref, what), getattr(out["compiled"], what), f"{name} {what}", tol)


def test_generic_newton_hands_a_miss_back_to_python(robots, compiled):
    """A sample the C++ Newton misses is left to the Python path, which names the error."""
    from conftest import spiral_for
    from parallel_dyn.errors import UnreachableError
    from parallel_dyn.kinematics.solvers import track
    robot = robots("3rrr")
    traj = spiral_for(robot, n=20)
    traj.x[12] += 10.0  # 10 m away: out of reach
    Q, solved = compiled.track_positions(robot.model, robot.loops, robot.task, traj.t, traj.x,
                                         robot.working_mode().q_guess, tol=1e-12, max_iter=30)
    assert solved == 12
    with pytest.raises(UnreachableError) as err:
        track(robot, traj, analytic=False)
    assert err.value.sample == 12


def test_generic_newton_falls_back_on_other_closure_types(robots, compiled, monkeypatch):
    """A closure or task type without a compiled form (one added since) leaves the
    computation to Python: no spec, no loop or task terms, one KernelsWarning per type."""
    from types import SimpleNamespace
    from parallel_dyn.kernels import KernelsWarning
    monkeypatch.setattr(compiled, "_reported", set())
    robot = robots("3rrr")
    made_up = SimpleNamespace(closures=[SimpleNamespace(kind="made_up", frame_a_id=0,
                                                        frame_b_id=0)], rows=1)
    with pytest.warns(KernelsWarning, match="'made_up'.*no compiled form"):
        assert compiled.closure_spec(made_up) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # said once
        assert compiled.general_spec(made_up, robot.task) is None
    assert compiled.task_parts(SimpleNamespace(frame_id=0, rows=[0])) is None
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data,
                                              robot.working_mode().q_guess[None])
    assert compiled.loop_terms(made_up, fb, jacobian=True) is None


def test_bad_kernel_setting_is_one_line_from_the_cli(tmp_path):
    """A wrong $PARALLEL_DYN_KERNELS leaves --help working and makes a command exit 2 with
    one line naming the variable and the valid values (no traceback)."""
    import subprocess
    import sys
    env = {**os.environ, kernels.KERNELS_ENV: "fortran"}
    run = [sys.executable, "-m", "parallel_dyn"]
    ok = subprocess.run(run + ["--help"], env=env, capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    bad = subprocess.run(run + ["inverse-dynamics", "3rrr", "--trajectory", "spiral",
                                "--distribution", "min-force", "-o", str(tmp_path / "out")],
                         env=env, capture_output=True, text=True)
    assert bad.returncode == 2, bad.stderr
    assert "Traceback" not in bad.stderr
    assert "PARALLEL_DYN_KERNELS='fortran'" in bad.stderr and "python, compiled" in bad.stderr


def test_lu_solve_equal_reference_and_singular_like_numpy(compiled):
    rng = np.random.default_rng(5)
    A = rng.normal(size=(40, 8, 8))
    rhs = rng.normal(size=(40, 8))
    x_ref, d_ref = kernels.python.lu_solve(A, rhs, det=True)
    x, d = compiled.lu_solve(A, rhs, det=True, threads=2)
    tol = max(REL, 10 * EPS * np.linalg.cond(A).max())
    assert_close(x_ref, x, "lu_solve x", tol)
    assert_close(d_ref, d, "lu_solve det", tol)
    A[7] = 0.0  # exactly singular: the same error as np.linalg.solve
    with pytest.raises(np.linalg.LinAlgError):
        compiled.lu_solve(A, rhs)


def test_an_install_without_the_extension_runs_on_python_and_warns_once(tmp_path):
    """What an install without a C++ compiler leaves: the package, no extension, and the
    status CMakeLists.txt writes. Everything runs (on the Python kernels) and the
    first import warns once, naming what was missing."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path
    import parallel_dyn
    src = Path(parallel_dyn.__file__).parent
    shutil.copytree(src, tmp_path / "parallel_dyn",
                    ignore=shutil.ignore_patterns("_core*.so", "_core_status.txt", "__pycache__"))
    (tmp_path / "parallel_dyn" / "kernels" / "_core_status.txt").write_text(
        "not built: no C++ compiler found (install g++ or clang++, or set CXX)\n")
    code = (
        "import warnings\n"
        "with warnings.catch_warnings(record=True) as seen:\n"
        "    warnings.simplefilter('always')\n"
        "    from parallel_dyn import kernels\n"
        "    import parallel_dyn.kernels\n"
        "    from parallel_dyn.importers import load_robot\n"
        "    from parallel_dyn.dynamics.pipeline import inverse_dynamics\n"
        "    from parallel_dyn.trajectories.base import reference_spiral\n"
        "    res = inverse_dynamics(load_robot('3rrr'), reference_spiral(20), 'min-force')\n"
        "mine = [w for w in seen if w.category.__name__ == 'KernelsWarning']\n"
        "print(kernels.BACKEND, len(mine), res.tau.shape)\n"
        "print(mine[0].message)\n")
    env = {k: v for k, v in os.environ.items() if k != kernels.KERNELS_ENV}
    env["PYTHONPATH"] = str(tmp_path)
    env["PARALLEL_DYN_ROBOTS"] = str(Path(parallel_dyn.__file__).resolve().parents[1] / "robots")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    first, message = out.stdout.splitlines()[:2]
    assert first == "python 1 (20, 3)", out.stdout
    assert "no C++ compiler found" in message and "Python kernels" in message
