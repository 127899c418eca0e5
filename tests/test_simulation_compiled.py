"""The simulator's compiled loop (src/simulator.cpp) against its Python loop.

The Python loop of ``ClosedLoopSimulator`` is the reference: the C++ loop must give
the same states (1e-12 relative, 1e-13 m at the end effector) on robots of every
closure kind it takes (planar_point: 3-RRR; point with a free-flyer platform, the
Lie-group RKMK path: delta; universal, revolute, frame, prismatic: the cut-joint
mechanisms of test_cut_joints.py under gravity; subspace with a spherical joint: a Gepetto robot),
the same SimulationError (message and time) on every failure, and it must fall back
to the Python loop where it cannot run. Independent of both loops: the compiled replay
of the min-force torques reproduces the planned motion (the paper's check).
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import spiral_for, thirdparty_param
from parallel_dyn import kernels
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import SimulationError
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.catalog import entries, thirdparty_hint
from parallel_dyn.simulation.engine import ClosedLoopSimulator
from parallel_dyn.simulation.simulate import rest_state, simulate
from parallel_dyn.simulation.torques import TorqueFunction, TorqueTable
from parallel_dyn.trajectories.base import reference_spiral

pytestmark = [pytest.mark.skipif(kernels.compiled_or_none() is None,
                                 reason="the compiled kernels are not built"),
              pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning")]
REL = 1e-12
EE_ABS = 1e-13  # [m]
GEPETTO = "gepetto/5bar_linkage_iso6d"  # a subspace closure and a spherical joint


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    """The compiled kernels in use here, whatever $PARALLEL_DYN_KERNELS chose."""
    previous = kernels.use("compiled")
    yield
    kernels.use(previous)


@pytest.fixture(scope="module")
def rrr_min_force():
    robot = load_robot("3rrr")
    res = inverse_dynamics(robot, reference_spiral(1000), "min-force")
    return robot, res, TorqueTable(res.t, res.tau, res.actuated)


def both(robot, table, q0, v0, **options):
    """(Python loop's result, compiled loop's result) of the same run."""
    out = []
    for compiled in (False, True):
        sim = ClosedLoopSimulator(robot, table.joints, compiled=compiled)
        out.append(sim.run(table, q0, v0, **options))
        assert sim.last_loop == ("compiled" if compiled else "python")
    return out


def assert_same(py, cc):
    """States equal to 1e-12 relative, end effector to 1e-13 m, the same bookkeeping."""
    assert np.array_equal(py.t, cc.t) and py.steps == cc.steps
    assert np.abs(cc.q - py.q).max() <= REL * max(1.0, np.abs(py.q).max())
    assert np.abs(cc.v - py.v).max() <= REL * max(1.0, np.abs(py.v).max())
    assert np.abs(cc.x - py.x).max() <= EE_ABS
    assert np.array_equal(cc.tau, py.tau)
    assert cc.settings == py.settings and cc.engine == py.engine == "pinocchio"


def test_3rrr_min_force_replay_equals_the_python_loop(rrr_min_force):
    robot, res, table = rrr_min_force
    py, cc = both(robot, table, res.motion.q[0], res.motion.v[0], t_end=0.1)
    assert_same(py, cc)
    assert np.abs(py.v).max() > 0.1  # a real motion (rad/s)
    assert cc.max_loop_residual <= 1e-12


def test_3rrr_substeps_and_records(rrr_min_force):
    """Steps shorter than the table's interval, records at chosen times between knots."""
    robot, res, table = rrr_min_force
    py, cc = both(robot, table, res.motion.q[0], res.motion.v[0], t_end=0.05, dt=1.7e-4,
                  t_out=np.linspace(0.0, 0.05, 7))
    assert_same(py, cc)
    assert cc.steps > 6


def test_delta_free_flyer_equals_the_python_loop():
    """Point closures and a free-flyer platform: the RKMK (dIntegrate) path."""
    robot = load_robot("delta")
    res = inverse_dynamics(robot, spiral_for(robot, 200), "non-redundant")
    table = TorqueTable(res.t, res.tau, res.actuated)
    py, cc = both(robot, table, res.motion.q[0], res.motion.v[0], t_end=0.05)
    assert_same(py, cc)
    assert cc.max_loop_residual <= 1e-12
    assert np.abs(cc.x - res.motion.x[:len(cc.t)]).max() <= 1e-9  # it follows the plan


@pytest.fixture(scope="module")
def cut_models(tmp_path_factory):
    from test_cut_joints import quintic_motion, write_mechanism
    out = {}
    for name in ("universal", "universal_as_revolute", "universal_as_frame", "prismatic"):
        robot = load_robot(write_mechanism(tmp_path_factory.mktemp(name), name))
        amplitude = 0.02 if name == "prismatic" else 0.01
        res = inverse_dynamics(robot, quintic_motion(robot, amplitude, n=51), "non-redundant")
        out[name] = robot, res
    return out


@pytest.mark.parametrize("name,kind", [("universal", "universal"),
                                       ("universal_as_revolute", "revolute"),
                                       ("universal_as_frame", "frame"),
                                       ("prismatic", "prismatic")])
def test_spatial_cut_joints_equal_the_python_loop(cut_models, name, kind):
    """Universal, revolute, frame and prismatic closures, under gravity, replaying
    their torques."""
    robot, res = cut_models[name]
    assert [c.kind for c in robot.loops.closures] == [kind]
    table = TorqueTable(res.t, res.tau, res.actuated)
    py, cc = both(robot, table, res.motion.q[0], res.motion.v[0], t_end=0.2)
    assert_same(py, cc)
    assert cc.max_loop_residual <= 1e-12
    assert np.abs(cc.x - res.motion.x[:len(cc.t)]).max() <= 1e-8  # 10 ms steps: 2.3e-9 m


_GEPETTO_PRESENT = GEPETTO in [e.name for e in entries()]


@pytest.mark.parametrize("name", [thirdparty_param(GEPETTO, _GEPETTO_PRESENT,
                                                   f"{GEPETTO}: {thirdparty_hint()}")])
def test_subspace_closure_and_spherical_joint(name):
    """An imported robot: a subspace closure and a spherical joint (RKMK), at rest under
    constant torques."""
    robot = load_robot(name)
    assert {c.kind for c in robot.loops.closures} == {"subspace"}
    q0, v0 = rest_state(robot)
    joints = robot.actuation()
    table = TorqueTable([0.0, 0.05], np.full((2, len(joints)), 0.02), joints)
    py, cc = both(robot, table, q0, v0, dt=5e-4)
    assert_same(py, cc)
    assert np.abs(cc.v).max() > 1e-3
    assert cc.max_loop_residual <= 1e-12


@pytest.mark.parametrize("name", ["3rrr", "delta", "universal", "universal_as_frame",
                                  "prismatic"])
def test_one_acceleration_equals_the_python_one(cut_models, name):
    """The compiled evaluation (its own mass matrix and bias forces, the closures' K and
    gamma, the KKT solve) against ClosedLoopSimulator.acceleration at random closed
    states, gravity included (the delta and the cut-joint mechanisms have it)."""
    from parallel_dyn.simulation.compiled_loop import CompiledLoop
    from test_forward import free_state
    robot = cut_models[name][0] if name in cut_models else load_robot(name)
    sim = ClosedLoopSimulator(robot, robot.actuation(), compiled=True)
    core = CompiledLoop(sim).core
    core.set_gravity(np.ascontiguousarray(robot.model.gravity.vector))
    rng = np.random.default_rng(7)
    for seed in range(3):
        q, v = free_state(robot, seed)
        tau = rng.standard_normal(len(sim.actuated))
        a = np.empty(robot.model.nv)
        core.acceleration(q, v, tau, a)
        ref = sim.acceleration(q, v, tau)
        assert np.abs(a - ref).max() <= REL * max(1.0, np.abs(ref).max())


#: Catalog entries that cannot load (tests/test_catalog.py KNOWN_FAILURES).
CANNOT_LOAD = {"gepetto/kangaroo_like"}
CATALOG = [e.name for e in entries() if e.name not in CANNOT_LOAD]


@pytest.mark.parametrize("name", CATALOG)
def test_every_catalog_robot_evaluates_and_steps_as_the_python_loop(name):
    """Every catalog robot: one constrained acceleration at its rest configuration with a
    random admissible velocity and random torques, and the first steps of a run under
    constant torques, compiled against Python, to max(1e-12, 10 eps cond(KKT)) relative
    (two correct solves of the KKT system differ by up to its conditioning; 1e-12 for
    most robots, 2e-11 on digit_like and cassie_like, 5e-10 on robot_delta, whose
    tiny inertias give 1e5 rad/s^2). Longer runs of the stiffest (robot_delta, cassie)
    amplify the rounding: see docs/simulation.md."""
    import pinocchio as pin

    from parallel_dyn.kinematics.solvers import update_kinematics
    from parallel_dyn.simulation.compiled_loop import CompiledLoop
    robot = load_robot(name)
    q0, v_rest = rest_state(robot)
    joints = robot.actuation()
    update_kinematics(robot, q0)
    K = robot.loops.jacobian(robot.model, robot.data)
    M = pin.crba(robot.model, robot.model.createData(), q0)
    M = np.triu(M) + np.triu(M, 1).T
    kkt = np.block([[M, K.T], [K, np.zeros((len(K), len(K)))]])
    tol = max(REL, 10 * np.finfo(float).eps * np.linalg.cond(kkt))
    rng = np.random.default_rng(11)
    _, sv, vt = np.linalg.svd(K)
    v = vt[len(sv):].T @ rng.standard_normal(robot.model.nv - len(sv))
    tau = rng.standard_normal(len(joints))
    sim = ClosedLoopSimulator(robot, joints, compiled=True)
    core = CompiledLoop(sim).core
    core.set_gravity(np.ascontiguousarray(robot.model.gravity.vector))
    a = np.empty(robot.model.nv)
    core.acceleration(q0, v, tau, a)
    ref = sim.acceleration(q0, v, tau)
    assert np.abs(a - ref).max() <= tol * max(1.0, np.abs(ref).max())
    table = TorqueTable([0.0, 2e-3], np.full((2, len(joints)), 0.05), joints)
    py, cc = both(robot, table, q0, v_rest, dt=5e-4)
    assert cc.steps == 4 and np.abs(cc.v).max() > 0
    assert np.abs(cc.q - py.q).max() <= tol * max(1.0, np.abs(py.q).max())
    assert np.abs(cc.v - py.v).max() <= tol * max(1.0, np.abs(py.v).max())
    assert cc.max_loop_residual <= 1e-12


# -- the same failures --------------------------------------------------------------------------
def same_error(robot, table, q0, v0, *, sim_options=(), **run):
    errors = []
    for compiled in (False, True):
        sim = ClosedLoopSimulator(robot, table.joints, compiled=compiled, **dict(sim_options))
        with pytest.raises(SimulationError) as info:
            sim.run(table, q0, v0, **run)
        errors.append(info.value)
    py, cc = errors
    assert str(cc) == str(py) and cc.t == py.t and cc.engine == py.engine == "pinocchio"
    return cc


def test_drift_error_is_the_same(rrr_min_force):
    robot, res, table = rrr_min_force
    err = same_error(robot, table, res.motion.q[0], res.motion.v[0], dt=0.05)
    assert "the loops opened by" in err.reason and 0.0 < err.t <= 0.5


def test_runaway_speed_error_is_the_same(rrr_min_force):
    robot, res, table = rrr_min_force
    err = same_error(robot, table, res.motion.q[0], res.motion.v[0],
                     sim_options={"max_speed": 1.0})
    assert "a joint speed exceeds 1" in err.reason and 0.0 < err.t < 0.5


def test_projection_failure_is_the_same(rrr_min_force):
    """No Gauss-Newton iteration allowed: a residual above 1e3 * position_tol fails."""
    robot, res, table = rrr_min_force
    err = same_error(robot, table, res.motion.q[0], res.motion.v[0], dt=2e-3,
                     sim_options={"max_newton": 0})
    assert "does not converge" in err.reason and "after 0 Gauss-Newton" in err.reason


def test_non_finite_state_is_the_same(rrr_min_force):
    """A torque that becomes NaN inside the table (written past its validation)."""
    robot, res, _ = rrr_min_force
    table = TorqueTable(res.t, res.tau, res.actuated)
    table._coef[40, 0, 1] = np.nan
    err = same_error(robot, table, res.motion.q[0], res.motion.v[0], t_end=0.1)
    assert "non-finite" in err.reason
    assert res.t[39] < err.t <= res.t[41] + 1e-12


# -- where the compiled loop does not run --------------------------------------------------------
@pytest.mark.parametrize("options", [{"method": "ab4"}, {"dynamics": "rigid"}])
def test_other_schemes_fall_back_to_python(rrr_min_force, options):
    robot, res, table = rrr_min_force
    sim = ClosedLoopSimulator(robot, table.joints, **options)
    sim.run(table, res.motion.q[0], res.motion.v[0], t_end=0.01)
    assert sim.last_loop == "python"
    with pytest.raises(SimulationError, match="compiled loop cannot run"):
        ClosedLoopSimulator(robot, table.joints, compiled=True, **options)


def test_torque_function_and_python_kernels_fall_back(rrr_min_force):
    robot, res, table = rrr_min_force
    fn = TorqueFunction(table, table.joints)
    sim = ClosedLoopSimulator(robot, table.joints)
    sim.run(fn, res.motion.q[0], res.motion.v[0], t_end=0.01, dt=5e-4)
    assert sim.last_loop == "python"
    sim.run(table, res.motion.q[0], res.motion.v[0], t_end=0.01)
    assert sim.last_loop == "compiled"
    with pytest.raises(SimulationError, match="as a function"):
        ClosedLoopSimulator(robot, table.joints, compiled=True).run(
            fn, res.motion.q[0], res.motion.v[0], t_end=0.01, dt=5e-4)
    previous = kernels.use("python")
    try:
        sim = ClosedLoopSimulator(robot, table.joints)
        sim.run(table, res.motion.q[0], res.motion.v[0], t_end=0.01)
        assert sim.last_loop == "python"
    finally:
        kernels.use(previous)
    with pytest.raises(SimulationError, match="compiled must be"):
        ClosedLoopSimulator(robot, table.joints, compiled="yes")


# -- physics: the compiled replay reproduces the plan ----------------------------------------------
def test_compiled_replay_reproduces_the_planned_motion(rrr_min_force):
    """The min-force torques replayed open loop on the compiled path follow the planned
    spiral to 1e-6 mm over the whole 0.5 s with the loops closed to 1e-12 m."""
    robot, res, table = rrr_min_force
    sim = simulate(robot, table, q0=res.motion.q[0], v0=res.motion.v[0], compiled=True)
    assert sim.steps == len(res.t) - 1
    assert np.abs(sim.x - res.motion.x).max() <= 1e-9  # m
    assert sim.max_loop_residual <= 1e-12


def test_unknown_closure_class_falls_back(rrr_min_force):
    """A closure class the C++ does not know (here a subclass, which may change the
    mathematics) keeps the simulation on the Python loop, and says so."""
    import dataclasses
    from types import SimpleNamespace

    from parallel_dyn.model.closures import PlanarPointClosure
    from parallel_dyn.simulation.compiled_loop import has_counterpart, why_not

    class MyPlanar(PlanarPointClosure):
        pass

    robot = rrr_min_force[0]
    c = robot.loops.closures[0]
    mine = MyPlanar(**{f.name: getattr(c, f.name) for f in dataclasses.fields(c)})
    assert has_counterpart(c) and not has_counterpart(mine)
    sim = SimpleNamespace(method="rk4", dynamics="kkt", loops=SimpleNamespace(closures=[mine]))
    assert f"'{c.name}' (planar_point) have no compiled counterpart" in why_not(sim)


def test_simulations_in_threads_give_the_same_results(rrr_min_force):
    """The C++ loop runs with the GIL released and keeps its scratch per run: replays in
    two threads at once (one simulator each, sharing the robot) equal a lone replay."""
    from concurrent.futures import ThreadPoolExecutor
    robot, res, table = rrr_min_force

    def replay(_):
        sim = ClosedLoopSimulator(robot, table.joints, compiled=True)
        return sim.run(table, res.motion.q[0], res.motion.v[0], t_end=0.1)

    alone = replay(None)
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(replay, range(2)))
    for run in runs:
        assert np.array_equal(run.q, alone.q) and np.array_equal(run.v, alone.v)
        assert np.array_equal(run.x, alone.x)
