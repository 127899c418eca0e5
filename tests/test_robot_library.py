"""The delta and the planar RRR-with-platform robots against independent references.

References are derived here from the geometry, not from the library:
- delta inverse kinematics: the tangent-half-angle solution of each leg's
  ``E cos t + F sin t + G = 0`` (Clavel's delta, as in Zsombor-Murray's
  "Descriptive geometric kinematic analysis of Clavel's Delta robot", 2004);
- delta forward kinematics: intersection of three spheres (trilateration);
- planar RRR chains: the law of cosines.
Tolerances: the generic solvers stop at a residual of 1e-12, so positions agree
to ~1e-10 (Newton's last step is quadratic); energy balance uses central
differences with dt = 2.5 ms, whose truncation error is O(dt^2) ~ 1e-5 relative.
"""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import assert_same_generated
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.search_path import robots_dir
from parallel_dyn.studies.checks import actuated_motion, round_trip
from parallel_dyn.model.generators.platform import (BUILTIN_PLATFORMS, PlatformRRRParameters,
                                              platform_rrr_urdf, platform_rrr_yaml)
from parallel_dyn.model.generators.spatial import DeltaParameters, delta_urdf, delta_yaml, dump_yaml
from parallel_dyn.kinematics.solvers import loop_residual, solve_actuated, solve_task
from parallel_dyn.dynamics.pipeline import inverse_dynamics

ROBOTS = robots_dir()
P = DeltaParameters()
LEG = (0.0, 2 * math.pi / 3, 4 * math.pi / 3)


# -- independent references ------------------------------------------------------------------

def delta_ik_reference(p: DeltaParameters, point) -> np.ndarray:
    """Arm angles (positive down) by the tangent half-angle substitution."""
    x, y, z = point
    out = []
    for phi in LEG:
        # leg frame: rotate the target by -phi
        xl = math.cos(phi) * x + math.sin(phi) * y
        yl = -math.sin(phi) * x + math.cos(phi) * y
        # elbow (R + L c, 0, -L s); lower bar centre (xl + r, yl, z); |.|^2 = l^2
        # -> E c + F s + G = 0 with
        e = p.base_radius - p.platform_radius - xl
        E = 2 * p.arm_length * e
        F = 2 * p.arm_length * z
        G = e * e + z * z + yl * yl + p.arm_length**2 - p.rod_length**2
        # t = tan(theta/2): (G - E) t^2 + 2 F t + (G + E) = 0; elbow-out root
        disc = F * F - (G - E) * (G + E)
        assert disc >= 0, "target out of reach"
        roots = [(-F + s * math.sqrt(disc)) / (G - E) for s in (1, -1)]
        thetas = [2 * math.atan(t) for t in roots]
        # elbow out: the elbow farther from the vertical axis
        out.append(max(thetas, key=lambda th: p.base_radius + p.arm_length * math.cos(th)))
    return np.array(out)


def delta_fk_reference(p: DeltaParameters, theta) -> np.ndarray:
    """Platform position from arm angles: the lower of the two sphere intersections."""
    centers = []
    for phi, th in zip(LEG, theta):
        r = p.base_radius + p.arm_length * math.cos(th) - p.platform_radius
        centers.append(np.array([r * math.cos(phi), r * math.sin(phi), -p.arm_length * math.sin(th)]))
    c1, c2, c3 = centers
    ex = (c2 - c1) / np.linalg.norm(c2 - c1)
    i = ex @ (c3 - c1)
    ey = c3 - c1 - i * ex
    ey /= np.linalg.norm(ey)
    ez = np.cross(ex, ey)
    d = np.linalg.norm(c2 - c1)
    j = ey @ (c3 - c1)
    r = p.rod_length
    x = d / 2
    y = (i * i + j * j - 2 * i * x) / (2 * j)
    z = math.sqrt(r * r - x * x - y * y)
    cands = [c1 + x * ex + y * ey + s * z * ez for s in (1, -1)]
    return min(cands, key=lambda c: c[2])


def rr_chain_reference(pivot, l1, l2, point, sign):
    """(alpha, beta - alpha) of a planar RR chain by the law of cosines."""
    d = np.asarray(point, float) - np.asarray(pivot, float)
    r = np.hypot(*d)
    gamma = math.acos((l1 * l1 + r * r - l2 * l2) / (2 * l1 * r))  # angle at the pivot
    alpha = math.atan2(d[1], d[0]) + sign * gamma
    elbow = math.acos((l1 * l1 + l2 * l2 - r * r) / (2 * l1 * l2))  # interior angle at B
    return alpha, -sign * (math.pi - elbow)


def _q(robot, q, joint):
    jm = robot.model.joints[robot.joint_id(joint)]
    return q[jm.idx_q] if jm.nq == 1 else q[jm.idx_q: jm.idx_q + jm.nq]


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


# -- committed files ------------------------------------------------------------------------

def test_committed_files_are_generated():
    written = [("delta", delta_urdf(P), dump_yaml(delta_yaml(P), "parallel_dyn.model.generators.spatial"))]
    written += [(name, platform_rrr_urdf(p), dump_yaml(platform_rrr_yaml(p), "parallel_dyn.model.generators.platform"))
                for name, p in BUILTIN_PLATFORMS.items()]
    for name, urdf, yaml_text in written:  # as values: 0.0 and -0.0 are one number
        assert_same_generated((ROBOTS / name / "robot.urdf").read_text(), urdf, f"{name}/robot.urdf")
        assert_same_generated((ROBOTS / name / "robot.yaml").read_text(), yaml_text, f"{name}/robot.yaml")
        assert "-0.0" not in yaml_text


# -- delta -----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def delta():
    return load_robot("delta")


def test_delta_structure(delta):
    assert delta.dof == 3 and delta.model.nv == 21 and delta.loops.rows == 18
    assert all(c.kind == "point" for c in delta.loops.closures)


def test_delta_inverse_kinematics_matches_closed_form(delta):
    rng = np.random.default_rng(1)
    q = delta.working_mode().q_guess
    home = np.array(P.home)
    for _ in range(12):
        x = home + rng.uniform(-0.08, 0.08, 3)
        q = solve_task(delta, x, q)
        theta = np.array([_q(delta, q, f"A{i}") for i in (1, 2, 3)])
        np.testing.assert_allclose(theta, delta_ik_reference(P, x), atol=1e-10)
        assert np.abs(loop_residual(delta, q)).max() < 1e-10
        # the parallelograms keep the platform's orientation: quaternion (0, 0, 0, 1)
        quat = _q(delta, q, "platform_joint")[3:]
        np.testing.assert_allclose(np.abs(quat), [0, 0, 0, 1], atol=1e-10)


def test_delta_forward_kinematics_matches_sphere_intersection(delta):
    rng = np.random.default_rng(2)
    q = delta.working_mode().q_guess
    theta0 = delta_ik_reference(P, P.home)
    for _ in range(8):
        theta = theta0 + rng.uniform(-0.15, 0.15, 3)
        q = solve_actuated(delta, theta, ("A1", "A2", "A3"), q)
        np.testing.assert_allclose(_q(delta, q, "platform_joint")[:3],
                                   delta_fk_reference(P, theta), atol=1e-10)


def test_delta_energy_balance(delta):
    """Actuator power = d/dt (kinetic + potential energy), finite differences of E."""
    motion = actuated_motion(delta, amplitude=0.1, duration=0.5, samples=201)
    res = inverse_dynamics(delta, motion, "non-redundant")
    rates = res.dynamics.actuated_rates
    power = np.sum(res.tau * rates, axis=1)
    model, data = delta.model, delta.data
    E = np.array([pin.computeMechanicalEnergy(model, data, q, v)
                  for q, v in zip(motion.q, motion.v)])
    dt = motion.t[1] - motion.t[0]
    dE = (E[2:] - E[:-2]) / (2 * dt)
    scale = np.abs(power).max()
    assert scale > 1e-3  # the motion does work against gravity and inertia
    np.testing.assert_allclose(power[1:-1], dE, atol=2e-4 * scale)


def test_delta_static_torques_symmetric(delta):
    """At the centred home pose the three arms hold the weight equally (symmetry)."""
    motion = actuated_motion(delta, amplitude=0.0, samples=2)
    res = inverse_dynamics(delta, motion, "non-redundant")
    tau = res.tau[0]
    np.testing.assert_allclose(tau, tau[0], rtol=1e-9)
    # gravity turns the arms down (positive angle): the motors hold them with negative torque
    assert tau[0] < 0


# -- planar RRR with a platform --------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(BUILTIN_PLATFORMS))
def test_platform_inverse_kinematics_matches_law_of_cosines(name):
    robot = load_robot(name)
    p: PlatformRRRParameters = BUILTIN_PLATFORMS[name]
    rng = np.random.default_rng(3)
    q = robot.working_mode().q_guess
    assert robot.dof == 3 and robot.task.coordinates == ["x", "y", "rz"]
    for _ in range(10):
        pose = np.array([*rng.uniform(-0.04, 0.04, 2), rng.uniform(-0.3, 0.3)])
        q = solve_task(robot, pose, q)
        assert np.abs(loop_residual(robot, q)).max() < 1e-10
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for i, pivot in enumerate(p.pivots):
            cx, cy = p.attachment(i)
            point = (pose[0] + c * cx - s * cy, pose[1] + s * cx + c * cy)
            alpha, rel = rr_chain_reference(pivot, p.l1, p.l2, point, p.signs[i])
            assert abs(_wrap(_q(robot, q, f"A{i + 1}") - alpha)) < 1e-10
            assert abs(_wrap(_q(robot, q, f"B{i + 1}") - rel)) < 1e-10


def test_platform_forward_kinematics_inverts_reference():
    robot = load_robot("3rrr_platform")
    p = BUILTIN_PLATFORMS["3rrr_platform"]
    pose = np.array([0.02, -0.015, 0.2])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    alphas = []
    for i, pivot in enumerate(p.pivots):
        cx, cy = p.attachment(i)
        point = (pose[0] + c * cx - s * cy, pose[1] + s * cx + c * cy)
        alphas.append(rr_chain_reference(pivot, p.l1, p.l2, point, p.signs[i])[0])
    q = solve_actuated(robot, np.array(alphas), ("A1", "A2", "A3"), robot.working_mode().q_guess)
    np.testing.assert_allclose([_q(robot, q, j) for j in ("Px", "Py", "Pr")], pose, atol=1e-10)


def test_four_chain_platform_redundant_distribution():
    """Redundant set: every objective meets N tau = r; min-norm beats the square set."""
    robot = load_robot("4rrr_platform")
    # small amplitude: with the fourth chain passive, the platform turns ~5x the arm angles
    motion = actuated_motion(robot, amplitude=0.03, samples=11)
    square = inverse_dynamics(robot, motion, "non-redundant")
    red = inverse_dynamics(robot, motion, "min-norm", actuation="redundant")
    assert red.tau.shape[1] == 4
    assert np.all(np.linalg.norm(red.tau, axis=1) <= np.linalg.norm(square.tau, axis=1) + 1e-15)
    for res in (square, red):
        rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
        assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8


# -- Cassie (example-robot-data's cassie_v2.sdf, our SDF reader) -------------------------------

def _cassie():
    import warnings

    from parallel_dyn.importers.sdf import cassie_sdf_path
    if cassie_sdf_path() is None:
        pytest.skip("example-robot-data is not installed (pip install example-robot-data)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_robot("cassie")


def test_cassie_both_legs_assemble():
    from parallel_dyn.importers.cuts import cut_residual
    robot = _cassie()
    q = robot.working_mode().q_guess
    assert np.abs(loop_residual(robot, q)).max() < 1e-10 and cut_residual(robot, q) < 1e-10
    rows = robot.meta["reduction"]["rows_kept"]
    for side in ("left", "right"):
        # achilles rod at the hip: a spatial ball (3 rows); plantar rod at the foot: a ball
        # in a planar four-bar (2 rows)
        assert rows[f"{side}-pitch-rod-joint"] == 3 and rows[f"{side}-plantar-foot-joint"] == 2
        assert f"{side}-knee-shin-joint" in robot.meta["locked_springs"]
    assert robot.dof == len(robot.actuation()) == 10
    assert {c.split(".")[0] for c in robot.task.coordinates} == {"left-foot", "right-foot"}
    # meshes from example-robot-data, placed where the SDF puts the links at q = 0
    geom = robot.visual_model
    assert geom is not None and geom.ngeoms == 23
    gdata = geom.createData()
    pin.updateGeometryPlacements(robot.model, robot.model.createData(), geom, gdata, q)
    foot = gdata.oMg[geom.getGeometryId("left-foot_visual")].translation
    np.testing.assert_allclose(foot, [-0.29886, 0.1305, -0.0045361], atol=1e-6)


def test_cassie_inverse_dynamics_energy_balance():
    """Motor power = d/dt (kinetic + potential energy) along a small motor motion."""
    robot = _cassie()
    motion = actuated_motion(robot, amplitude=0.05, duration=0.5, samples=201)
    res = inverse_dynamics(robot, motion, "non-redundant")
    power = np.sum(res.tau * res.dynamics.actuated_rates, axis=1)
    E = np.array([pin.computeMechanicalEnergy(robot.model, robot.data, q, v)
                  for q, v in zip(motion.q, motion.v)])
    dt = motion.t[1] - motion.t[0]
    dE = (E[2:] - E[:-2]) / (2 * dt)
    scale = np.abs(power).max()
    assert scale > 1e-2
    np.testing.assert_allclose(power[1:-1], dE, atol=2e-4 * scale)
    rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
    assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8


def test_sdf_reader_reports_every_problem(tmp_path):
    from parallel_dyn.importers.sdf import load_sdf
    from parallel_dyn.errors import RobotDescriptionError
    sdf = tmp_path / "bad.sdf"
    sdf.write_text("""<sdf version="1.6"><model name="m">
      <link name="a"><pose>0 0 0 0 0</pose></link><link name="b"/>
      <joint name="j1" type="screw"><parent>a</parent><child>b</child></joint>
      <joint name="j2" type="revolute"><parent>a</parent><child>c</child></joint>
    </model></sdf>""")
    with pytest.raises(RobotDescriptionError) as exc:
        load_sdf(sdf, {"actuation": {"motors": ["j2"]}})
    text = str(exc.value)
    assert "<pose> must be 6 numbers" in text
    assert "type 'screw' is not supported; valid: revolute, prismatic, fixed, ball" in text
    assert "child link 'c' is not defined" in text
    # the robot.yaml's problems come with the file's
    with pytest.raises(RobotDescriptionError) as exc:
        load_sdf(sdf, {"actuation": {"motors": []}, "ball_joints": "j1", "colour": "red",
                       "lock_springs": "yes"})
    text = str(exc.value)
    assert "unknown keys ['colour']; valid keys of an SDF robot.yaml: sdf, name" in text
    assert "'actuation' must map set names to non-empty lists" in text
    assert "'ball_joints' must be a list of joint names" in text
    assert "'lock_springs' must be true or false, got 'yes'" in text
    assert "type 'screw' is not supported" in text


@pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning")
def test_cassie_is_data(tmp_path):
    """robots/cassie/robot.yaml names the SDF file, the motors and the ball joints: the same
    robot loads from the catalog name, from the SDF file itself, and from a copy of the
    yaml naming the file by path; the yaml's motors are what the loader uses."""
    import shutil

    import yaml

    from parallel_dyn.errors import RobotDescriptionError
    from parallel_dyn.importers.sdf import cassie_sdf_path
    robot = _cassie()
    spec = yaml.safe_load((ROBOTS / "cassie" / "robot.yaml").read_text())
    assert robot.actuation("motors") == tuple(spec["actuation"]["motors"])
    assert robot.meta["ball_joints"] == spec["ball_joints"] and robot.meta["format"] == "sdf"
    assert robot.meta["license"] == spec["license"] and robot.name == "cassie"
    by_file = load_robot(cassie_sdf_path())  # an SDF file named by a catalog folder
    assert by_file.summary() == robot.summary()
    np.testing.assert_array_equal(by_file.working_mode().q_guess, robot.working_mode().q_guess)
    mine = tmp_path / "my_cassie"
    mine.mkdir()
    (mine / "robot.yaml").write_text(yaml.safe_dump({**spec, "sdf": str(cassie_sdf_path()),
                                                     "name": "my_cassie"}))
    copy = load_robot(mine)
    assert copy.name == "my_cassie" and copy.model.nv == robot.model.nv
    np.testing.assert_array_equal(copy.working_mode().q_guess, robot.working_mode().q_guess)
    (mine / "robot.yaml").write_text(yaml.safe_dump(
        {**spec, "sdf": str(cassie_sdf_path()),
         "actuation": {"motors": spec["actuation"]["motors"][1:]}}))  # no left hip roll
    with pytest.raises(RobotDescriptionError, match="leave 1 motion.*name more actuated joints"):
        load_robot(mine)
    # an SDF file that no robot.yaml names: SDF has no actuators, say what to write
    shutil.copy(cassie_sdf_path(), tmp_path / "cassie_v2.sdf")
    with pytest.raises(RobotDescriptionError, match="names no actuated joints.*robots/cassie"):
        load_robot(tmp_path / "cassie_v2.sdf")


def test_sdf_robot_whose_package_is_missing(tmp_path):
    import yaml

    from parallel_dyn.errors import RobotDescriptionError
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({
        "sdf": {"package": "no-such-package", "path": "robots/x.sdf",
                "install": "pip install no-such-package"},
        "actuation": {"motors": ["j"]}}))
    with pytest.raises(RobotDescriptionError,
                       match="no-such-package's x.sdf was not found: pip install no-such-package"):
        load_robot(tmp_path)
