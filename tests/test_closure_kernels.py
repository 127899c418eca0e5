"""Every closure type and task type in C++ (src/closures.cpp) against the Python
mathematics of parallel_dyn.model.closures / model.tasks and against finite differences.

The catalog's robots cover planar_point, point and the importers' subspace closures (of
a point: Cassie; of a frame: the Gepetto robots) and both task types (TaskMap with
roll-pitch-yaw rows, MultiFrameTask); the cut-joint mechanisms of test_cut_joints.py
cover universal, revolute, frame and prismatic. For each: the compiled
``loop_terms`` / ``task_terms`` equal the closures' own ``*_batch`` methods to 1e-12
relative at arbitrary configurations, and at configurations on the loops (a tracked
motion, admissible velocities) K is the derivative of phi and gamma that of K along v
(central differences on the configuration manifold, 1e-6 relative).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import thirdparty_param
from parallel_dyn import kernels
from parallel_dyn.errors import TaskSingularityError
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.catalog import entries, thirdparty_hint
from parallel_dyn.importers.loader import load_entry
from parallel_dyn.kinematics.motions import resolve_trajectory
from parallel_dyn.kinematics.solvers import KinematicTrajectory, track
from parallel_dyn.studies.checks import start_configuration
from test_cut_joints import MODELS as CUT_MODELS
from test_cut_joints import write_mechanism

pytestmark = pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning")
COMPILED = kernels.compiled_or_none()
NAMES = [e.name for e in entries()]
#: One catalog robot per closure type it holds (third-party ones skip visibly when absent).
CATALOG = ["3rrr", "delta", "6ups"] + [
    n if n in NAMES else thirdparty_param(n, False, f"{n}: {thirdparty_hint()}")
    for n in ("cassie", "gepetto/talos_like", "gepetto/digit_like")]
REL = 1e-12
FD_REL = 1e-6


@pytest.fixture(scope="module")
def compiled():
    if COMPILED is None:
        pytest.skip(f"compiled kernels unavailable: {kernels.reason or 'not built'}")
    return COMPILED


@pytest.fixture(scope="module")
def robot_of(tmp_path_factory):
    cache = {}

    def get(name):
        if name not in cache:
            if name in CUT_MODELS:
                cache[name] = load_robot(write_mechanism(tmp_path_factory.mktemp(name), name))
            else:
                cache[name] = load_entry(name)
        return cache[name]
    return get


def close(ref, got, what, rel=REL):
    scale = max(float(np.abs(ref).max(initial=0.0)), 1e-300)
    err = float(np.abs(np.asarray(ref) - np.asarray(got)).max(initial=0.0))
    assert err <= rel * scale, f"{what}: max difference {err:.3e}, scale {scale:.3e}"


def batch(robot, Q, V):
    s = robot.frame_sampler
    fb = s.sample_positions(robot.model, robot.data, Q)
    s.sample_accelerations(robot.model, robot.data, Q, V, fb)
    return fb


def python_terms(robot, fb):
    """The closures' and task's own Python mathematics (what the Python kernels run)."""
    L = robot.loops
    phi = np.concatenate([c.residual_batch(fb) for c in L.closures], axis=1)
    K = np.concatenate([c.jacobian_batch(fb) for c in L.closures], axis=1)
    gam = np.concatenate([c.drift_batch(fb) for c in L.closures], axis=1)
    old = kernels.use("python")
    try:
        Jt, dt = robot.task.jacobian_batch(fb), robot.task.drift_batch(fb)
    finally:
        kernels.use(old)
    return phi, K, gam, Jt, dt


def on_loops_motion(robot):
    """A few samples on the loops with admissible velocities: a tracked task motion, or a
    motion of the actuators where the task cannot move."""
    traj = resolve_trajectory(robot, "auto:samples=60")
    motion = traj if isinstance(traj, KinematicTrajectory) else track(robot, traj)
    return motion.q[::20], motion.v[::20]


@pytest.mark.parametrize("name", list(CUT_MODELS) + CATALOG)
def test_compiled_terms_equal_python(name, robot_of, compiled):
    """phi, K, gamma of the loops and the task's Jacobian and drift: C++ = Python, at
    configurations off the loops too (random velocities)."""
    robot = robot_of(name)
    model = robot.model
    rng = np.random.default_rng(1)
    q0 = start_configuration(robot)
    Q = np.array([pin.integrate(model, q0, 0.3 * rng.normal(size=model.nv)) for _ in range(6)])
    V = rng.normal(size=(6, model.nv))
    fb = batch(robot, Q, V)
    spec = compiled.closure_spec(robot.loops)
    assert spec is not None and compiled.task_parts(robot.task) is not None
    phi, K, gam = compiled.loop_terms(robot.loops, fb, residual=True, jacobian=True, drift=True)
    Jt, dt = compiled.task_terms(robot.task, fb, jacobian=True, drift=True)
    for what, ref, got in zip(("phi", "K", "gamma", "task J", "task drift"),
                              python_terms(robot, fb), (phi, K, gam, Jt, dt)):
        close(ref, got, f"{name} {what}")
    # the stack's own methods go through the C++ on the compiled kernels
    close(phi, robot.loops.residual_batch(fb), f"{name} residual_batch")
    close(K, robot.loops.jacobian_batch(fb), f"{name} jacobian_batch")


def test_every_closure_kind_is_covered(robot_of, compiled):
    """The models above hold every closure type of the registry."""
    from parallel_dyn.model.closures.registry import CLOSURE_TYPES
    seen = set()
    for name in list(CUT_MODELS) + ["3rrr", "delta"]:
        seen |= {c.type_name for c in robot_of(name).loops.closures}
    if "cassie" in NAMES:
        seen |= {c.type_name for c in robot_of("cassie").loops.closures}
    assert set(CLOSURE_TYPES) - {"subspace"} <= seen
    # and every closure of those models has a compiled form (its own, not a name table)
    for name in list(CUT_MODELS) + ["3rrr", "delta"]:
        assert all(c.compiled_form() is not None for c in robot_of(name).loops.closures)


@pytest.mark.parametrize("name", list(CUT_MODELS) + CATALOG)
def test_compiled_terms_are_derivatives(name, robot_of, compiled):
    """On the loops: K dq = d phi along dq and gamma = d(K v)/dt at a = 0 (central
    differences on the configuration manifold), and the same for the task."""
    robot = robot_of(name)
    model = robot.model
    Q, V = on_loops_motion(robot)
    rng = np.random.default_rng(2)
    h = 1e-6
    for q, v in zip(Q, V):
        fb = batch(robot, q[None], v[None])
        _, K, gam = compiled.loop_terms(robot.loops, fb, jacobian=True, drift=True)
        Jt, dt = compiled.task_terms(robot.task, fb, jacobian=True, drift=True)
        dq = rng.normal(size=model.nv)
        qp, qm = pin.integrate(model, q, h * dq), pin.integrate(model, q, -h * dq)
        fp, fm = (robot.frame_sampler.sample_positions(model, robot.data, x[None]) for x in (qp, qm))
        lp = compiled.loop_terms(robot.loops, fp, residual=True, jacobian=True)
        lm = compiled.loop_terms(robot.loops, fm, residual=True, jacobian=True)
        close((lp[0] - lm[0])[0] / (2 * h), K[0] @ dq, f"{name} K", FD_REL)
        dx = (robot.task.value_batch(fp) - robot.task.value_batch(fm))[0] / (2 * h)
        close(dx, Jt[0] @ dq, f"{name} task J", FD_REL)
        # along the motion: gamma = dK/dt v
        vp, vm = pin.integrate(model, q, h * v), pin.integrate(model, q, -h * v)
        fvp, fvm = (robot.frame_sampler.sample_positions(model, robot.data, x[None]) for x in (vp, vm))
        Kp = compiled.loop_terms(robot.loops, fvp, jacobian=True)[1][0]
        Km = compiled.loop_terms(robot.loops, fvm, jacobian=True)[1][0]
        scale = max(np.abs(K[0]).max() * np.abs(v).max() ** 2, 1e-12)
        err = np.abs((Kp - Km) @ v / (2 * h) - gam[0]).max()
        assert err <= FD_REL * scale, f"{name} gamma: {err:.3e} (scale {scale:.3e})"
        Jp = compiled.task_terms(robot.task, fvp, jacobian=True)[0][0]
        Jm = compiled.task_terms(robot.task, fvm, jacobian=True)[0][0]
        scale = max(np.abs(Jt[0]).max() * np.abs(v).max() ** 2, 1e-12)
        err = np.abs((Jp - Jm) @ v / (2 * h) - dt[0]).max()
        assert err <= FD_REL * scale, f"{name} task drift: {err:.3e} (scale {scale:.3e})"


def test_gimbal_lock_goes_back_to_python(robot_of, compiled):
    """At pitch +-90 degrees the C++ gives up and the Python path names the error."""
    robot = robot_of("6ups")
    assert any(r >= 3 for r in robot.task.rows)
    q = start_configuration(robot)
    fb = batch(robot, q[None], np.zeros((1, robot.model.nv)))
    i = fb.ids[robot.task.frame_id]
    fb.R[0, i] = robot.task.reference @ pin.rpy.rpyToMatrix(0.1, np.pi / 2, 0.2)
    assert compiled.task_terms(robot.task, fb, jacobian=True) is None
    with pytest.raises(TaskSingularityError):
        robot.task.jacobian_batch(fb)


@pytest.mark.parametrize("name", list(CUT_MODELS))
def test_cut_joint_newton_on_both_paths(name, robot_of, compiled):
    """track(analytic=False) of the universal / revolute / frame / prismatic mechanisms:
    the C++ Newton (kinds 2-5) gives the Python one's positions, and the motion's
    velocities and accelerations agree."""
    from parallel_dyn.kinematics.solvers import POSITION_TOL
    from test_kernels import newton_tolerance
    robot = robot_of(name)
    traj = resolve_trajectory(robot, "auto:samples=20")
    out = {}
    for impl in ("python", "compiled"):
        old = kernels.use(impl)
        try:
            out[impl] = track(robot, traj, analytic=False)
        finally:
            kernels.use(old)
    ref, got = out["python"], out["compiled"]
    q_tol = max(REL, newton_tolerance(robot, ref, POSITION_TOL) / np.abs(ref.q).max())
    close(ref.q, got.q, f"{name} q", q_tol)
    for what in ("v", "a"):
        close(getattr(ref, what), getattr(got, what), f"{name} {what}", max(q_tol, 1e-10))


def test_newton_solves_the_roll_pitch_yaw_task(robot_of, compiled):
    """Regression: the compiled Newton's rotation rows are model.tasks' roll-pitch-yaw
    coordinates (they were log3(R exp3(r*)^T), which differ for combined rotations: the
    Stewart platform then missed its roll + pitch targets by 3e-3 rad)."""
    from parallel_dyn.trajectories.base import TaskTrajectory
    robot = robot_of("6ups")
    x0 = np.asarray(robot.working_mode().task, float)
    n = 20
    t = np.linspace(0.0, 0.2, n)
    x = np.tile(x0, (n, 1))
    x[:, 3] += 0.4 * t
    x[:, 4] += 0.4 * t
    xd = np.zeros_like(x)
    xd[:, 3:5] = 0.4
    traj = TaskTrajectory(t, x, xd, np.zeros_like(x), tuple(robot.task.coordinates))
    Q, solved = compiled.track_positions(robot.model, robot.loops, robot.task, t, x,
                                         robot.working_mode().q_guess, tol=1e-12, max_iter=30)
    assert solved == n
    fb = robot.frame_sampler.sample_positions(robot.model, robot.data, Q)
    assert np.abs(robot.task.error_batch(fb, x)).max() < 1e-12
    assert np.abs(robot.loops.residual_batch(fb)).max() < 1e-12
    old = kernels.use("python")
    try:
        ref = track(robot, traj, analytic=False).q
    finally:
        kernels.use(old)
    close(ref, Q, "6ups q", 1e-10)


@pytest.mark.parametrize("shape", [(1, 1), (3, 3), (6, 6), (10, 10), (3, 7), (7, 3), (2, 9)])
def test_smallest_singular_value_against_lapack(shape, compiled):
    """sigma_N's one-sided Jacobi (src/singular.cpp) against NumPy's LAPACK SVD: random
    matrices with prescribed singular values, well conditioned, graded (1e-8 to 1) and
    rank deficient; within 10 eps cond (absolute error eps * sigma_max, as LAPACK's)."""
    from parallel_dyn.kernels import _core
    rng = np.random.default_rng(sum(shape))
    r, c = shape
    k = min(r, c)
    for spectrum in (np.linspace(1.0, 2.0, k), np.logspace(-8, 0, k),
                     np.r_[np.zeros(1), np.linspace(0.5, 3.0, k - 1)]):
        U = np.linalg.qr(rng.normal(size=(r, r)))[0][:, :k]
        V = np.linalg.qr(rng.normal(size=(c, c)))[0][:, :k]
        N = U @ np.diag(spectrum) @ V.T
        ref = np.linalg.svd(N, compute_uv=False)[-1]
        got = _core.smallest_singular_value(np.ascontiguousarray(N))
        assert abs(got - ref) <= 10 * np.finfo(float).eps * max(spectrum.max(), 1e-300) * k, \
            (shape, spectrum.min(), got, ref)
    assert _core.smallest_singular_value(np.zeros((0, 3))) == 0.0
