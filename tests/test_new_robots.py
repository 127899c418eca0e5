"""The Gough-Stewart platforms (6-UPS, 8-UPS), the planar 3-PRR and the linear delta
against independent references, through the same code as every other robot.

References are derived here from the geometry, not from the library:
- n-UPS inverse kinematics: ``L_i = |x + R b_i - a_i|`` with R from SciPy's Euler angles
  (``Rotation.from_euler("ZYX", (yaw, pitch, roll))``, the task's roll-pitch-yaw) and the
  joint points recomputed from the parameters' angles;
- 3-PRR inverse kinematics: the larger root of the quadratic
  ``|s_i + rho u_i - C_i|^2 = l^2`` in rho;
- linear delta: ``h_i = z + sqrt(l^2 - |(R - r) e_i - (x, y)|^2)``, and the forward
  kinematics by intersecting three spheres (trilateration).
Tolerances: the generic solvers stop at a residual of 1e-12, so positions agree to
~1e-10; the round trip through ``pin.forwardDynamics`` to 1e-8 relative (as for every
catalog robot); energy balance with central differences, dt = 2.5 ms, O(dt^2) ~ 1e-5.
"""
from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation

from conftest import assert_same_generated, spiral_for
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.importers import entries
from parallel_dyn.importers.native import load_robot, robots_dir
from parallel_dyn.kinematics.solvers import loop_residual, solve_actuated, solve_task
from parallel_dyn.studies.checks import actuated_motion, round_trip, start_configuration
from parallel_dyn.model.generators.linear_delta import (LinearDeltaParameters, linear_delta_urdf,
                                                        linear_delta_yaml)
from parallel_dyn.model.generators.prr import PRRParameters, prr_urdf, prr_yaml
from parallel_dyn.model.generators.spatial import dump_yaml
from parallel_dyn.model.generators.stewart import BUILTIN_STEWART, stewart_urdf, stewart_yaml

ROBOTS = robots_dir()
NEW = ("6ups", "8ups", "3prr", "linear_delta")
PRR = PRRParameters()
LIN = LinearDeltaParameters()
EE_TARGET, LOOP_TARGET = 1e-6, 1e-9  # as tests/test_mujoco.py: 1e-3 mm, and rad


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in NEW}


def _q(robot, q, joint):
    jm = robot.model.joints[robot.joint_id(joint)]
    return q[jm.idx_q] if jm.nq == 1 else q[jm.idx_q: jm.idx_q + jm.nq]


# -- independent references ------------------------------------------------------------------

def stewart_leg_lengths_reference(p, pose) -> np.ndarray:
    """|x + R b_i - a_i| from the parameters' angles (zig-zag pairing), R by SciPy."""
    R = Rotation.from_euler("ZYX", pose[3:][::-1]).as_matrix()
    out = []
    for k in range(p.pairs):
        c = 2 * math.pi * k / p.pairs
        for s in (-1, 1):
            a = p.base_radius * np.array([math.cos(c + s * p.base_half_angle),
                                          math.sin(c + s * p.base_half_angle), 0.0])
            ang = c + s * (math.pi / p.pairs - p.platform_half_angle)
            b = p.platform_radius * np.array([math.cos(ang), math.sin(ang), 0.0])
            out.append(np.linalg.norm(pose[:3] + R @ b - a))
    return np.array(out)


def prr_sliders_reference(p, pose) -> np.ndarray:
    """The larger root rho of |s + rho u - C|^2 = l^2 for each guide."""
    x, y, phi = pose
    out = []
    for i in range(3):
        th = math.pi / 2 + 2 * math.pi * i / 3
        n = np.array([math.cos(th), math.sin(th)])
        s, u = p.guide_distance * n, np.array([-n[1], n[0]])
        C = np.array([x, y]) + p.platform_radius * np.array([math.cos(th + phi), math.sin(th + phi)])
        d = C - s
        # rho^2 - 2 (u.d) rho + |d|^2 - l^2 = 0
        b, c = -2 * u @ d, d @ d - p.rod_length**2
        out.append((-b + math.sqrt(b * b - 4 * c)) / 2)
    return np.array(out)


def linear_delta_fk_reference(p, h) -> np.ndarray:
    """Platform position from carriage heights: the lower of two sphere intersections."""
    centres = [np.array([(p.tower_radius - p.platform_radius) * math.cos(phi),
                         (p.tower_radius - p.platform_radius) * math.sin(phi), hi])
               for phi, hi in zip((0, 2 * math.pi / 3, 4 * math.pi / 3), h)]
    c1, c2, c3 = centres
    ex = (c2 - c1) / np.linalg.norm(c2 - c1)
    i = ex @ (c3 - c1)
    ey = c3 - c1 - i * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    d, j, r = np.linalg.norm(c2 - c1), ey @ (c3 - c1), p.rod_length
    x = d / 2
    y = (i * i + j * j - 2 * i * x) / (2 * j)
    z = math.sqrt(r * r - x * x - y * y)
    return min((c1 + x * ex + y * ey + s * z * ez for s in (1, -1)), key=lambda c: c[2])


# -- committed files, catalog, generate -----------------------------------------------------

def test_committed_files_are_generated():
    written = [(name, stewart_urdf(p), dump_yaml(stewart_yaml(p), "parallel_dyn.model.generators.stewart"))
               for name, p in BUILTIN_STEWART.items()]
    written += [("3prr", prr_urdf(PRR), dump_yaml(prr_yaml(PRR), "parallel_dyn.model.generators.prr")),
                ("linear_delta", linear_delta_urdf(LIN),
                 dump_yaml(linear_delta_yaml(LIN), "parallel_dyn.model.generators.linear_delta"))]
    for name, urdf, yaml_text in written:  # as values: 0.0 and -0.0 are one number
        assert_same_generated((ROBOTS / name / "robot.urdf").read_text(), urdf, f"{name}/robot.urdf")
        assert_same_generated((ROBOTS / name / "robot.yaml").read_text(), yaml_text, f"{name}/robot.yaml")
        assert "-0.0" not in yaml_text
    assert set(NEW) <= {e.name for e in entries()}


def test_structure(robots):
    sizes = {"6ups": (6, 24, 18), "8ups": (6, 30, 24), "3prr": (3, 9, 6), "linear_delta": (3, 21, 18)}
    for name, (dof, nv, rows) in sizes.items():
        r = robots[name]
        assert (r.dof, r.model.nv, r.loops.rows) == (dof, nv, rows), name
        for j in r.actuation():  # prismatic actuators
            assert r.model.joints[r.joint_id(j)].shortname().startswith("JointModelP"), j
    assert robots["8ups"].actuation_sets == {
        "redundant": tuple(f"P{i}" for i in range(1, 9)),
        "non_redundant": ("P1", "P2", "P3", "P5", "P6", "P8")}


def test_cli_generate_new_kinds(tmp_path):
    r = cli("generate", "stewart", "--legs", "8", "-o", tmp_path / "s8")
    assert r.returncode == 0, r.stderr
    for f in ("robot.urdf", "robot.yaml"):
        assert_same_generated((ROBOTS / "8ups" / f).read_text(), (tmp_path / "s8" / f).read_text(), f)
    r = cli("generate", "linear_delta", "-o", tmp_path / "ld", "--set", "rod_length=0.35")
    assert r.returncode == 0, r.stderr
    robot = load_robot(tmp_path / "ld")
    q = start_configuration(robot)
    h = [_q(robot, q, f"A{i}") for i in (1, 2, 3)]
    np.testing.assert_allclose(linear_delta_fk_reference(LinearDeltaParameters(rod_length=0.35), h),
                               LIN.home, atol=1e-10)
    for args, text in [(("stewart", "--set", "rod=1"), "no numeric parameter 'rod'; valid: "),
                       (("stewart", "--legs", "7"), "even number of at least 6"),
                       (("3prr", "--l1", "0.3"), "applies to 3rrr and 5bar only"),
                       (("3prr", "--set", "rod_length=0.1"), "do not assemble")]:
        r = cli("generate", *args, "-o", tmp_path / "bad")
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / "bad").exists()


# -- kinematics against the closed forms ----------------------------------------------------

@pytest.mark.parametrize("name", sorted(BUILTIN_STEWART))
def test_stewart_inverse_and_forward_kinematics(robots, name):
    robot, p = robots[name], BUILTIN_STEWART[name]
    legs = [f"P{i}" for i in range(1, p.legs + 1)]
    rng = np.random.default_rng(4)
    q = robot.working_mode().q_guess
    for _ in range(10):
        pose = np.array(p.home) + np.concatenate([rng.uniform(-0.04, 0.04, 3),
                                                  rng.uniform(-0.15, 0.15, 3)])
        q = solve_task(robot, pose, q)
        assert np.abs(loop_residual(robot, q)).max() < 1e-10
        L = np.array([_q(robot, q, j) for j in legs])
        np.testing.assert_allclose(L, stewart_leg_lengths_reference(p, pose), atol=1e-10)
        # forward kinematics from the six (or first six) leg lengths gives the pose back
        six = robot.actuation("non_redundant")
        q_fk = solve_actuated(robot, np.array([L[legs.index(j)] for j in six]), six,
                              robot.working_mode().q_guess)
        plat = _q(robot, q_fk, "platform_joint")
        np.testing.assert_allclose(plat[:3], pose[:3], atol=1e-10)
        np.testing.assert_allclose(Rotation.from_quat(plat[3:]).as_euler("ZYX")[::-1], pose[3:],
                                   atol=1e-10)


def test_prr_inverse_and_forward_kinematics(robots):
    robot = robots["3prr"]
    rng = np.random.default_rng(5)
    q = robot.working_mode().q_guess
    assert robot.task.coordinates == ["x", "y", "rz"]
    for _ in range(10):
        pose = np.array([*rng.uniform(-0.04, 0.04, 2), rng.uniform(-0.25, 0.25)])
        q = solve_task(robot, pose, q)
        rho = np.array([_q(robot, q, f"P{i}") for i in (1, 2, 3)])
        np.testing.assert_allclose(rho, prr_sliders_reference(PRR, pose), atol=1e-10)
        q_fk = solve_actuated(robot, rho, ("P1", "P2", "P3"), robot.working_mode().q_guess)
        np.testing.assert_allclose([_q(robot, q_fk, j) for j in ("Px", "Py", "Pr")], pose, atol=1e-10)


def test_linear_delta_inverse_and_forward_kinematics(robots):
    robot = robots["linear_delta"]
    rng = np.random.default_rng(6)
    q = robot.working_mode().q_guess
    for _ in range(10):
        x = np.array(LIN.home) + rng.uniform(-0.06, 0.06, 3)
        q = solve_task(robot, x, q)
        h = np.array([_q(robot, q, f"A{i}") for i in (1, 2, 3)])
        horizontal = [np.hypot((LIN.tower_radius - LIN.platform_radius) * math.cos(phi) - x[0],
                               (LIN.tower_radius - LIN.platform_radius) * math.sin(phi) - x[1])
                      for phi in (0, 2 * math.pi / 3, 4 * math.pi / 3)]
        np.testing.assert_allclose(h, x[2] + np.sqrt(LIN.rod_length**2 - np.square(horizontal)),
                                   atol=1e-10)
        np.testing.assert_allclose(np.abs(_q(robot, q, "platform_joint")[3:]), [0, 0, 0, 1], atol=1e-10)
        q_fk = solve_actuated(robot, h, ("A1", "A2", "A3"), robot.working_mode().q_guess)
        np.testing.assert_allclose(_q(robot, q_fk, "platform_joint")[:3],
                                   linear_delta_fk_reference(LIN, h), atol=1e-10)
        np.testing.assert_allclose(linear_delta_fk_reference(LIN, h), x, atol=1e-10)


# -- dynamics -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", NEW)
def test_round_trip_through_pinocchio_forward_dynamics(robots, name):
    """Inverse dynamics, then pin.forwardDynamics with the loop Jacobian and drift, gives
    back the accelerations and loop forces (1e-8 relative); for the 8-leg platform with
    every distribution mode, each meeting N tau = r."""
    robot = robots[name]
    motion = actuated_motion(robot, amplitude=0.02, samples=9)
    objectives = ("non-redundant", "min-force", "min-power", "min-norm") if name == "8ups" \
        else ("non-redundant",)
    out = {}
    for objective in objectives:
        res = inverse_dynamics(robot, motion, objective)
        rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
        assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8, (objective, rt)
        out[objective] = res
    if name == "8ups":
        assert out["min-norm"].tau.shape[1] == 8 and out["non-redundant"].tau.shape[1] == 6
        assert np.all(np.linalg.norm(out["min-norm"].tau, axis=1)
                      <= np.linalg.norm(out["non-redundant"].tau, axis=1) + 1e-12)


@pytest.mark.parametrize("name", ["6ups", "linear_delta"])
def test_energy_balance(robots, name):
    """Actuator power = d/dt (kinetic + potential energy), central differences."""
    robot = robots[name]
    motion = actuated_motion(robot, amplitude=0.03, duration=0.5, samples=201)
    res = inverse_dynamics(robot, motion, "non-redundant")
    power = np.sum(res.tau * res.dynamics.actuated_rates, axis=1)
    E = np.array([pin.computeMechanicalEnergy(robot.model, robot.data, q, v)
                  for q, v in zip(motion.q, motion.v)])
    dt = motion.t[1] - motion.t[0]
    scale = np.abs(power).max()
    assert scale > 1e-3
    np.testing.assert_allclose(power[1:-1], (E[2:] - E[:-2]) / (2 * dt), atol=2e-4 * scale)


@pytest.mark.parametrize("name", ["6ups", "linear_delta"])
def test_static_forces_symmetric(robots, name):
    """At the centred home pose every actuator holds the same share of the weight (the
    hexapod's legs are mirror images in pairs and the pairs repeat every 120 degrees)."""
    robot = robots[name]
    res = inverse_dynamics(robot, actuated_motion(robot, amplitude=0.0, samples=2), "non-redundant")
    tau = res.tau[0]
    np.testing.assert_allclose(tau, tau[0], rtol=1e-9)
    # the hexapod's legs push the platform up; the linear delta's motors hold the
    # carriages up (both along the joint's positive axis)
    assert tau[0] > 0


# -- both engines, workspace, view ----------------------------------------------------------

@pytest.mark.parametrize("name,objective,mujoco_dt", [
    ("6ups", "non-redundant", None), ("8ups", "min-force", None), ("8ups", "non-redundant", 5e-5),
    ("3prr", "non-redundant", None), ("linear_delta", "non-redundant", None)])
def test_verify_in_both_engines(robots, name, objective, mujoco_dt):
    """The spiral's torques replayed open loop in our simulator and in MuJoCo (exported
    MJCF: slide joints for the prismatic actuators) follow the plan within 1e-3 mm (or
    mrad), and MuJoCo's projected dynamics balance the torques. The 8-leg platform with
    two of its legs passive needs MuJoCo's step at 5e-5 s (1.1e-6 rad at 1e-4 s)."""
    pytest.importorskip("mujoco")
    from parallel_dyn.studies.verify import mujoco_id_agreement, replay
    robot = robots[name]
    res = inverse_dynamics(robot, spiral_for(robot), objective)
    mode = replay(robot, res, id_samples=0, mujoco_dt=mujoco_dt)
    ours, mj = mode.runs["pinocchio"], mode.runs["mujoco"]
    assert np.abs(ours.x - res.motion.x).max() <= EE_TARGET
    assert np.abs(mj.x - res.motion.x).max() <= EE_TARGET
    assert max(ours.max_loop_residual, mj.max_loop_residual) <= LOOP_TARGET
    check = mujoco_id_agreement(robot, res, samples=5)
    assert check["meets_target"] and check["tree_terms_relative_max"] <= 1e-10, check


@pytest.mark.parametrize("name", NEW)
def test_exported_mjcf_has_slide_actuators_and_pinocchio_dynamics(robots, name):
    """MuJoCo's mass matrix and bias forces of the exported model equal Pinocchio's at
    random states (free-joint velocities mapped as in tests/test_mujoco.py)."""
    mujoco = pytest.importorskip("mujoco")
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    robot = robots[name]
    sim = MujocoSimulator(robot)
    m, d = sim.model, sim.data
    assert m.nu == len(robot.actuation())
    for k in range(m.nu):
        assert m.jnt_type[m.actuator_trnid[k, 0]] == mujoco.mjtJoint.mjJNT_SLIDE
    rng = np.random.default_rng(2)
    data = robot.model.createData()
    for _ in range(3):
        q = pin.integrate(robot.model, start_configuration(robot), 0.1 * rng.standard_normal(robot.model.nv))
        v = rng.standard_normal(robot.model.nv)
        sim.set_state(q, v)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        T, Tdv = sim.velocity_map(q, v)
        M_pin = pin.crba(robot.model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        np.testing.assert_allclose(T.T @ M @ T, M_pin, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(T.T @ (np.asarray(d.qfrc_bias) + M @ Tdv),
                                   pin.nonLinearEffects(robot.model, data, q, v), rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("name", NEW)
def test_workspace_slice_and_view(robots, name, tmp_path):
    from parallel_dyn.kinematics.workspace import workspace_map
    robot = robots[name]
    wmap = workspace_map(robot, resolution=5, u_range=(-0.02, 0.02), v_range=(-0.02, 0.02))
    assert wmap.reachable.all()
    for s in robot.actuation_sets:
        assert np.isfinite(wmap.type_II[s]).all() and np.nanmin(wmap.type_II[s]) > 0
    r = cli("view", name, "--html", tmp_path / "view.html", "--frames", "5")
    assert r.returncode == 0, r.stderr
    assert "end effector platform" in (tmp_path / "view.html").read_text()
