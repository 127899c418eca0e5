"""The control-rate API (dynamics.controller): one sample per call equals the batch.

Called sample by sample along a trajectory, an InverseDynamicsController gives the
torques and joint wrenches :func:`parallel_dyn.inverse_dynamics` gives for the whole
trajectory (1e-10 relative, or max(1e-10, 10 eps cond) where the conditioning is
worse), for every objective, on the paper's 3-RRR and the other built-in robots
(planar redundant with a rotation coordinate, 3-D deltas with point loops, a
6-UPS whose task has roll-pitch-yaw coordinates, ...), through both of its paths
(task coordinates and joint q, v, a) and both of its implementations (C++ and
Python); and on the compiled path for every catalog robot (Cassie's two-foot task and
the imported Gepetto robots' subspace closures included) and the cut-joint models
(revolute, universal, prismatic, frame closures), so that every closure kind and
multi-frame tasks run compiled.
Independent of the batch: the constrained equations of motion
``M a + h = S^T tau + K^T lam`` hold with Pinocchio's own RNEA and loop Jacobian.
"""
from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from conftest import require_thirdparty, thirdparty_param, thirdparty_reason
from parallel_dyn import kernels
from parallel_dyn.dynamics.controller import InverseDynamicsController
from parallel_dyn.dynamics.distribution import OBJECTIVES
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import (DistributionError, InfeasibleLimitsError, InvalidArgumentError,
                                 UnknownNameError, UnreachableError)
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.catalog import entries
from parallel_dyn.kinematics.solvers import POSITION_TOL, constraint_jacobian
from parallel_dyn.studies.checks import actuated_motion
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral
from test_cut_joints import MODELS as CUT_MODELS
from test_cut_joints import quintic_motion, write_mechanism

#: The compiled step is had where the compiled kernels are in use.
COMPILED = kernels.BACKEND == "compiled"
BACKENDS = ["python"] + (["compiled"] if COMPILED else [])
REL = 1e-10
EPS = np.finfo(float).eps
#: Robots beyond the 3-RRR: redundant planar with rz, 3-D point loops, rpy task rows, and
#: the other built-in robots whose actuated_motion assembles (not 8ups).
OTHERS = ("4rrr_platform", "delta", "6ups", "3prr", "3rrr_platform", "5bar", "linear_delta")
_NAMES = {e.name for e in entries()}
#: The rest of the catalog (third-party robots skip visibly where absent; 8ups has no
#: actuated_motion that assembles, kangaroo_like does not assemble at all): on the
#: compiled path only (the Python path is the one tested above).
THIRDPARTY = ("cassie", "gepetto/5bar_linkage_iso6d", "gepetto/cassie_like",
              "gepetto/digit_like", "gepetto/disney_like", "gepetto/robot_delta",
              "gepetto/talos_like")
REST = [thirdparty_param(n, n in _NAMES, thirdparty_reason(n)) for n in THIRDPARTY]


def _motion(name):
    """(robot, task trajectory, true joint motion) of a small actuated motion."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(name)
        mo = actuated_motion(robot, samples=7)
    tt = TaskTrajectory(mo.t, mo.x, mo.x_dot, mo.x_ddot, tuple(robot.task.coordinates))
    return robot, tt, mo


@pytest.fixture(scope="module")
def cases():
    out = {"3rrr": None}
    rrr = load_robot("3rrr")
    out["3rrr"] = (rrr, reference_spiral(25), None)
    for name in OTHERS:
        out[name] = _motion(name)
    return out


def _tolerance(res) -> float:
    """max(1e-10, 10 eps cond) over the samples' [K; J_task] (see tests/test_kernels.py)."""
    return max(REL, 10 * EPS * np.linalg.cond(res.motion.A).max()) if res.motion.A is not None \
        else REL


def _close(got, want, tol, what, floor=1e-300):
    scale = max(np.abs(want).max(), floor)
    err = np.abs(got - want).max() / scale
    assert err <= tol, f"{what}: relative difference {err:.3e} > {tol:.1e}"


def _reference(robot, traj, mo, objective, **kw):
    """The batch result: on the task trajectory for the 3-RRR (closed-form IK), on the
    true joint motion for the others (its q, v, a from forward kinematics)."""
    return inverse_dynamics(robot, traj if mo is None else mo, objective, **kw)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ("3rrr",) + OTHERS)
def test_sample_by_sample_equals_batch(cases, name, backend):
    robot, traj, mo = cases[name]
    assert _equal_to_batch(name, robot, traj, mo, backend) >= (4 if name == "3rrr" else 1)


@pytest.mark.skipif(not COMPILED, reason="the compiled kernels are not in use")
@pytest.mark.parametrize("name", REST)
def test_every_catalog_robot_runs_compiled(name):
    """Subspace closures (of points and frames), multi-frame tasks: the compiled step,
    equal to the batch for every objective."""
    robot, traj, mo = _motion(name)
    assert _equal_to_batch(name, robot, traj, mo, "compiled", task_twin=True) == len(OBJECTIVES)


@pytest.mark.skipif(not COMPILED, reason="the compiled kernels are not in use")
@pytest.mark.parametrize("name", CUT_MODELS)
def test_cut_joint_models_run_compiled(name, tmp_path):
    """Revolute, universal, prismatic and frame closures (tests/test_cut_joints.py's
    crank-rocker-slider models): the compiled step equals the batch on the tracked motion."""
    robot = load_robot(write_mechanism(tmp_path, name))
    traj = quintic_motion(robot, 0.02 if name.startswith("prismatic") else 0.01, n=9)
    assert _equal_to_batch(name, robot, traj, None, "compiled") >= 1


def _equal_to_batch(name, robot, traj, mo, backend, task_twin=False) -> int:
    """Every objective the robot's sets allow: the controller, sample by sample on both
    of its paths, against the batch; returns how many objectives were checked.

    With ``task_twin``, the task path's torques and wrenches are held to the Python
    implementation's task path (the same Newton from the same start) instead of the
    batch on the true motion: on Cassie and the imported robots the task path's q
    stops within the Newton tolerance of the true motion's (1e-10 apart, cond(A) up to
    4e3), which moves the wrenches by up to 3e-9 relative on both implementations
    alike; the joint path, which gets the batch's own q, v, a, is held to the batch."""
    checked = 0
    for objective in OBJECTIVES:
        try:
            res = _reference(robot, traj, mo, objective)
        except DistributionError:  # e.g. 'non-redundant' on a set that is redundant
            continue
        tol = _tolerance(res)
        kin_tol = max(1e-9, 10 * POSITION_TOL * np.linalg.cond(res.motion.A).max())
        ctl = InverseDynamicsController(robot, objective, backend=backend)
        twin = InverseDynamicsController(robot, objective, backend="python") if task_twin \
            else None
        assert ctl.backend == backend
        assert ctl.actuated == res.actuated and ctl.wrench_joints == res.dynamics.joint_names
        for k in range(len(traj.t)):
            tau, w = ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
            if twin is None:
                ref_tau, ref_w, ref_lam = res.tau[k], res.joint_wrenches[k], res.loop_forces[k]
            else:
                ref_tau, ref_w = (x.copy() for x in twin(traj.x[k], traj.x_dot[k], traj.x_ddot[k]))
                ref_lam = twin.loop_forces
                _close(tau, res.tau[k], max(tol, kin_tol), f"{name} {objective} task tau[{k}]")
            _close(tau, ref_tau, tol, f"{name} {objective} task path tau[{k}]")
            _close(w, ref_w, tol, f"{name} {objective} task path wrenches[{k}]")
            _close(ctl.loop_forces, ref_lam, tol, f"{name} {objective} lam[{k}]")
            q, v, a = ctl.q.copy(), ctl.v.copy(), ctl.a.copy()
            tau2, w2 = ctl.from_joints(res.motion.q[k], res.motion.v[k], res.motion.a[k])
            _close(tau2, res.tau[k], tol, f"{name} {objective} joint path tau[{k}]")
            _close(w2, res.joint_wrenches[k], tol, f"{name} {objective} joint path wrenches[{k}]")
            # the task path's own kinematics is the true motion's (q in m or rad: at
            # least absolute; both Newton solves stop within about cond(A) 1e-12)
            _close(q, res.motion.q[k], kin_tol, f"{name} q[{k}]", floor=1.0)
            _close(v, res.motion.v[k], kin_tol, f"{name} v[{k}]")
            _close(a, res.motion.a[k], kin_tol, f"{name} a[{k}]")
        checked += 1
    return checked


def _eom_residual(robot, ctl):
    """|M a + h - S^T tau - K^T lam| / |M a + h| at the controller's last sample."""
    model = robot.model
    data = model.createData()
    b = pin.rnea(model, data, ctl.q, ctl.v, ctl.a)
    K = constraint_jacobian(robot, ctl.q)
    St = np.zeros(model.nv)
    St[[robot.v_index(j) for j in ctl.actuated]] = ctl.tau
    return np.abs(b - St - K.T @ ctl.loop_forces).max() / max(np.abs(b).max(), 1e-300)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ("3rrr", "delta", "6ups"))
def test_equations_of_motion_hold(cases, name, backend):
    """Independent of the batch: Pinocchio's RNEA and K, the loops closed, the task met."""
    robot, traj, _ = cases[name]
    objective = "min-force" if name == "3rrr" else "non-redundant"
    ctl = InverseDynamicsController(robot, objective, backend=backend)
    data = robot.model.createData()
    for k in range(len(traj.t)):
        ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
        assert _eom_residual(robot, ctl) < 1e-10
        pin.framesForwardKinematics(robot.model, data, ctl.q)
        assert np.abs(robot.loops.residual(data)).max() < 1e-11
        K = constraint_jacobian(robot, ctl.q)
        assert np.abs(K @ ctl.v).max() < 1e-10 * max(1.0, np.abs(ctl.v).max())


#: How close the batch's ProxSuite solution comes to a binding bound (relative): its
#: eps_abs = 1e-13 is met in the scaled reduced QP, and the torque on an active bound
#: still sits up to 1e-8 inside it (9.3e-9 measured on the 3-RRR spiral).
BATCH_QP_REL = 2e-8


@pytest.mark.parametrize("backend", BACKENDS)
def test_limits_that_bind(cases, backend):
    """Limits tighter than the unbounded torques: the QP path. The controller's torques
    lie on the bound to rounding (the exact solution on ProxSuite's active set), equal
    the batch's to the batch's QP accuracy, and the two implementations agree to 1e-10."""
    robot, traj, _ = cases["3rrr"]
    free = inverse_dynamics(robot, traj, "min-force")
    cap = 0.6 * np.abs(free.tau[:, 0]).max()
    limits = {"A1": (-cap, cap)}
    res = inverse_dynamics(robot, traj, "min-force", limits=limits)
    binds = np.abs(free.tau[:, 0]) > cap
    assert binds.any()  # the limit binds somewhere
    ctl = InverseDynamicsController(robot, "min-force", limits=limits, backend=backend)
    ref = InverseDynamicsController(robot, "min-force", limits=limits, backend="python")
    for k in range(len(traj.t)):
        tau, w = ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
        tol = BATCH_QP_REL if binds[k] else REL
        _close(tau, res.tau[k], tol, f"bounded tau[{k}]")
        _close(w, res.joint_wrenches[k], tol, f"bounded wrenches[{k}]")
        if binds[k]:
            assert abs(abs(tau[0]) - cap) <= 1e-12 * cap, f"tau[{k}] is not on the bound"
        if backend != "python":
            tau_ref, w_ref = ref(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
            _close(tau, tau_ref, REL, f"bounded tau[{k}], compiled vs Python")
            _close(w, w_ref, REL, f"bounded wrenches[{k}], compiled vs Python")
    if backend == "compiled":
        assert ctl.qp_solves == int(binds.sum())  # ProxSuite exactly where a bound is active


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_limits_and_unreachable_targets(cases, backend):
    robot, traj, _ = cases["3rrr"]
    k = 12
    free = inverse_dynamics(robot, traj, "min-force")
    cap = 1e-3 * np.abs(free.tau[k]).max()
    ctl = InverseDynamicsController(robot, "min-force", backend=backend,
                                    limits={j: (-cap, cap) for j in robot.actuation("redundant")})
    with pytest.raises(InfeasibleLimitsError):
        ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
    ctl = InverseDynamicsController(robot, "min-force", backend=backend)
    ctl(traj.x[3], traj.x_dot[3], traj.x_ddot[3])
    with pytest.raises(UnreachableError):
        ctl(np.array([5.0, 5.0]), np.zeros(2), np.zeros(2))
    # the previous solution stays the next start: the trajectory goes on
    tau, _ = ctl(traj.x[4], traj.x_dot[4], traj.x_ddot[4])
    _close(tau, free.tau[4], REL, "after an error")


def test_bad_input_gives_the_library_errors(cases):
    robot, traj, _ = cases["3rrr"]
    with pytest.raises(DistributionError, match="unknown distribution objective"):
        InverseDynamicsController(robot, "max-speed")
    with pytest.raises(UnknownNameError):
        InverseDynamicsController(robot, "min-force", actuation="nonexistent")
    with pytest.raises(DistributionError, match="as many actuators"):
        InverseDynamicsController(robot, "non-redundant", actuation="redundant")
    with pytest.raises(UnknownNameError):
        InverseDynamicsController(robot, "min-force", passive_joints=("nope",))
    with pytest.raises(InvalidArgumentError):
        InverseDynamicsController("3rrr")
    with pytest.raises(InvalidArgumentError):
        InverseDynamicsController(robot, backend="fortran")
    ctl = InverseDynamicsController(robot, "min-force")
    with pytest.raises(InvalidArgumentError, match="shape"):
        ctl(np.zeros(3), np.zeros(2), np.zeros(2))
    with pytest.raises(InvalidArgumentError, match="shape"):
        ctl(np.zeros((1, 2)), np.zeros(2), np.zeros(2))
    with pytest.raises(InvalidArgumentError, match="shape"):
        ctl.from_joints(np.zeros(robot.model.nq + 1), np.zeros(robot.model.nv),
                        np.zeros(robot.model.nv))
    tau, _ = ctl([traj.x[5][0], traj.x[5][1]], list(traj.x_dot[5]), tuple(traj.x_ddot[5]))
    assert tau.shape == (3,)


def test_defaults_follow_the_kernels_in_use(cases):
    """Without the compiled kernels the controller runs on the Python path."""
    robot, traj, _ = cases["3rrr"]
    old = kernels.use("python")
    try:
        assert InverseDynamicsController(robot, "min-force").backend == "python"
    finally:
        kernels.use(old)
    if COMPILED:
        ctl = InverseDynamicsController(robot, "min-force")
        assert ctl.backend == "compiled"
        twin = ctl.copy()
        a = ctl(traj.x[2], traj.x_dot[2], traj.x_ddot[2])[0].copy()
        b = twin(traj.x[2], traj.x_dot[2], traj.x_ddot[2])[0]
        assert np.array_equal(a, b)


def test_face_exports_the_controller():
    import parallel_dyn as pd
    assert pd.InverseDynamicsController is InverseDynamicsController


def test_a_closure_type_without_compiled_form_runs_on_the_python_path(cases, monkeypatch):
    """A closure type whose compiled_form() is None (one added without a C++
    counterpart): one KernelsWarning naming it, the Python path with the batch's
    results, and backend='compiled' refused with the reason."""
    from parallel_dyn.kernels import KernelsWarning
    from parallel_dyn.model.closures.planar_point import PlanarPointClosure
    if COMPILED:
        from parallel_dyn.kernels import compiled
        monkeypatch.setattr(compiled, "_reported", set())
    monkeypatch.setattr(PlanarPointClosure, "compiled_form", lambda self: None)
    robot, traj, _ = cases["3rrr"]
    res = inverse_dynamics(robot, traj, "min-force")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        ctl = InverseDynamicsController(robot, "min-force")
        InverseDynamicsController(robot, "min-norm")
    said = [w for w in seen if issubclass(w.category, KernelsWarning)]
    assert ctl.backend == "python"
    if COMPILED:  # said once, naming the type
        assert len(said) == 1 and "planar_point" in str(said[0].message), said
        with pytest.raises(kernels.KernelsUnavailableError, match="no compiled form"):
            InverseDynamicsController(robot, "min-force", backend="compiled")
    for k in range(0, len(traj.t), 6):
        tau, w = ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
        _close(tau, res.tau[k], _tolerance(res), f"tau[{k}]")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_jump_to_the_other_branch_is_a_type_I_crossing(backend):
    """The 5-bar at its working mode's task point on two assembly branches (det [K; J]
    of opposite signs): going from one to the other between two calls raises; reset()
    accepts the new branch."""
    from parallel_dyn.errors import SingularityError
    from parallel_dyn.kinematics.solvers import solve_task
    robot = load_robot("5bar")
    mode = robot.working_mode()
    q1 = solve_task(robot, mode.task, mode.q_guess)
    g = mode.q_guess.copy()
    g[robot.model.joints[robot.joint_id("B1")].idx_q] *= -1  # the other elbow of leg 1
    q2 = solve_task(robot, mode.task, g)
    zero = np.zeros(robot.model.nv)
    ctl = InverseDynamicsController(robot, "non-redundant", backend=backend)
    ctl.from_joints(q1, zero, zero)
    with pytest.raises(SingularityError, match="type I"):
        ctl.from_joints(q2, zero, zero)
    ctl.reset()
    tau2 = ctl.from_joints(q2, zero, zero)[0].copy()
    assert np.all(np.isfinite(tau2))
    # the task path follows the branch it is on: from q2 it stays there
    ctl.reset(q2)
    ctl(mode.task, np.zeros(2), np.zeros(2))
    assert np.abs(ctl.q - q2).max() < 1e-9


@pytest.mark.parametrize("backend", BACKENDS)
def test_gravity_in_the_plane_and_the_buffers(backend):
    """The 3-RRR with gravity in its plane (the model's gravity copied at construction):
    the batch's torques; every call returns the object's own buffers."""
    robot = load_robot("3rrr")
    robot.model.gravity.linear = np.array([0.0, -9.81, 0.0])
    traj = reference_spiral(9)
    res = inverse_dynamics(robot, traj, "min-force")
    ctl = InverseDynamicsController(robot, "min-force", backend=backend)
    robot.model.gravity.linear = np.zeros(3)  # not seen by the controller
    for k in range(len(traj.t)):
        tau, w = ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
        assert tau is ctl.tau and w is ctl.wrenches
        _close(tau, res.tau[k], REL, f"gravity tau[{k}]")
        _close(w, res.joint_wrenches[k], REL, f"gravity wrenches[{k}]")
    assert np.abs(res.tau[0]).max() > 1e-3  # at rest: the torques hold the weight


@pytest.mark.parametrize("backend", BACKENDS)
def test_non_finite_input_is_refused_and_leaves_the_state(cases, backend):
    robot, traj, _ = cases["3rrr"]
    ref = inverse_dynamics(robot, traj, "min-force")
    ctl = InverseDynamicsController(robot, "min-force", backend=backend)
    ctl(traj.x[3], traj.x_dot[3], traj.x_ddot[3])
    bad = np.array([np.nan, 0.0])
    for args in ((bad, traj.x_dot[4], traj.x_ddot[4]), (traj.x[4], bad, traj.x_ddot[4]),
                 (traj.x[4], traj.x_dot[4], np.array([np.inf, 0.0]))):
        with pytest.raises(InvalidArgumentError, match="finite"):
            ctl(*args)
    with pytest.raises(InvalidArgumentError, match="finite"):
        ctl.from_joints(np.full(robot.model.nq, np.nan), np.zeros(robot.model.nv),
                        np.zeros(robot.model.nv))
    tau, _ = ctl(traj.x[4], traj.x_dot[4], traj.x_ddot[4])
    _close(tau, ref.tau[4], REL, "after refused input")
    # without limits (nothing to violate) and without redundancy (no QP) too
    for objective in ("min-norm", "non-redundant"):
        free = InverseDynamicsController(robot, objective, limits={}, backend=backend)
        with pytest.raises(InvalidArgumentError, match="finite"):
            free(traj.x[4], np.array([0.0, np.nan]), traj.x_ddot[4])
        with pytest.raises(InvalidArgumentError, match="finite"):
            free.from_joints(ref.motion.q[4], ref.motion.v[4], np.full(robot.model.nv, np.inf))


def test_an_objective_registered_later_runs_on_the_python_path(cases, monkeypatch):
    """dynamics.objectives is a registry: a new objective needs no C++ to be used (and
    distribution.OBJECTIVES lists it once registered)."""
    import parallel_dyn.dynamics.distribution as dist
    from parallel_dyn.dynamics import objectives
    robot, traj, _ = cases["3rrr"]
    monkeypatch.setattr(objectives, "OBJECTIVE_TYPES", dict(objectives.OBJECTIVE_TYPES))

    @objectives.objective("test-weighted-norm")
    def weighted(dyn, passive_joints=()):
        """Least sum of i * tau_i^2 (a test objective)."""
        n, _, na = dyn.N.shape
        H = np.broadcast_to(np.diag(np.arange(1.0, na + 1.0)), (n, na, na)).copy()
        return H, np.zeros((n, na)), {}
    assert "test-weighted-norm" in dist.OBJECTIVES
    res = inverse_dynamics(robot, traj, "test-weighted-norm")
    ctl = InverseDynamicsController(robot, "test-weighted-norm")
    assert ctl.backend == "python"
    for k in (3, 10):
        ctl.reset(res.motion.q[k - 1])
        tau, _ = ctl(traj.x[k], traj.x_dot[k], traj.x_ddot[k])
        _close(tau, res.tau[k], REL, f"registered objective tau[{k}]")


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["3rrr", "delta"])
def test_a_joint_motion_that_opens_the_loops_is_refused(cases, backend, name):
    """from_joints takes a motion of the closed mechanism only: a q off the loops, or a v
    that opens them, would give torques of some other mechanism (silently wrong)."""
    robot, traj, mo = cases[name]
    if mo is None:
        mo = inverse_dynamics(robot, traj, "min-force").motion
    ctl = InverseDynamicsController(robot, "min-force" if name == "3rrr" else "non-redundant",
                                    backend=backend)
    q, v, a = mo.q[3].copy(), mo.v[3].copy(), mo.a[3].copy()
    tau, _ = ctl.from_joints(q, v, a)  # closed: accepted
    tau = tau.copy()
    joint = robot.model.joints[robot.joint_id(robot.actuation(ctl.actuation)[0])]
    iq, iv = joint.idx_q, joint.idx_v
    q_off = q.copy()
    q_off[iq] += 1e-4
    with pytest.raises(InvalidArgumentError, match="does not close the loops"):
        ctl.from_joints(q_off, v, a)
    v_off = v.copy()
    v_off[iv] += 1e-3
    with pytest.raises(InvalidArgumentError, match="does not close the loops"):
        ctl.from_joints(q, v_off, a)
    again, _ = ctl.from_joints(q, v, a)  # the refusals left the object as it was
    _close(again, tau, REL, "after a refused motion")
