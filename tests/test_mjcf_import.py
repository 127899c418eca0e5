"""MJCF in: loops written as MuJoCo equality constraints load into the same ParallelRobot.

The reference is a second, independent description of a robot we already have:
the 5-bar written here by hand in MJCF (inertias from the bar formula m l^2 / 12)
against robots/5bar's URDF. The same actuated motion must give the same torques
(to 1e-9 relative: both solve the same equations, only the rows differ).
MuJoCo's compiled model is the reference for inertia derived from geometry.
"""
from __future__ import annotations

import struct

import numpy as np
import pytest

from parallel_dyn.errors import RobotDescriptionError
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.mjcf import load_mjcf
from parallel_dyn.kinematics.solvers import loop_residual
from parallel_dyn.studies.checks import actuated_motion, jacobian_errors, round_trip
from parallel_dyn.dynamics.pipeline import inverse_dynamics

mujoco = pytest.importorskip("mujoco", reason="mujoco is the reference for MJCF semantics")

SEC, RHO = 40e-6, 2700.0


def _bar(length):
    m = RHO * SEC * length
    izz = m * length**2 / 12
    ixx = m * SEC / 6
    return f'<inertial pos="{length / 2} 0 0" mass="{m!r}" diaginertia="{ixx!r} {izz + ixx / 2!r} {izz!r}"/>'


def five_bar_xml(gravity="0 0 0", key=True) -> str:
    """The 5-bar of robots/5bar, two top-level chains closed by a site connect.

    The keyframe is robots/5bar's working mode (joints A1, B1, A2, B2 in both models).
    """
    i_ee = 0.4 * 0.02 * 0.008**2
    mode = " ".join(repr(float(x)) for x in load_robot("5bar").working_mode().q_guess)
    return f"""
<mujoco model="fivebar_mjcf">
  <option gravity="{gravity}"/>
  <worldbody>
    <body name="proximal1" pos="-0.1 0 0">
      <joint name="A1" type="hinge" axis="0 0 1"/>
      {_bar(0.2)}
      <body name="distal1" pos="0.2 0 0">
        <joint name="B1" type="hinge" axis="0 0 1"/>
        {_bar(0.25)}
        <body name="ee" pos="0.25 0 0">
          <inertial pos="0 0 0" mass="0.02" diaginertia="{i_ee!r} {i_ee!r} {i_ee!r}"/>
          <site name="tip1"/>
        </body>
      </body>
    </body>
    <body name="proximal2" pos="0.1 0 0">
      <joint name="A2" type="hinge" axis="0 0 1"/>
      {_bar(0.2)}
      <body name="distal2" pos="0.2 0 0">
        <joint name="B2" type="hinge" axis="0 0 1"/>
        {_bar(0.25)}
        <site name="tip2" pos="0.25 0 0"/>
      </body>
    </body>
  </worldbody>
  <equality><connect name="C" site1="tip1" site2="tip2"/></equality>
  <actuator><motor joint="A1"/><motor joint="A2"/></actuator>
  {f'<keyframe><key qpos="{mode}"/></keyframe>' if key else ''}
</mujoco>
"""


def _write(tmp_path, text, name="robot.xml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_five_bar_mjcf_matches_urdf(tmp_path):
    mj = load_mjcf(_write(tmp_path, five_bar_xml()))
    ref = load_robot("5bar")
    assert mj.meta["mjcf"]["wrapped_top_bodies"] is True
    assert mj.dof == 2 and mj.loops.rows == 2  # 3D connect on a planar loop -> 2 rows
    q = mj.working_mode().q_guess
    np.testing.assert_allclose(q, ref.working_mode().q_guess, atol=1e-9)
    assert np.abs(loop_residual(mj, q)).max() < 1e-10
    m_mj = actuated_motion(mj, amplitude=0.1, samples=11)
    m_ref = actuated_motion(ref, amplitude=0.1, samples=11)
    np.testing.assert_allclose(m_mj.q, m_ref.q, atol=1e-9)
    r_mj = inverse_dynamics(mj, m_mj, "non-redundant")
    r_ref = inverse_dynamics(ref, m_ref, "non-redundant")
    np.testing.assert_allclose(r_mj.tau, r_ref.tau, rtol=1e-9, atol=1e-9 * np.abs(r_ref.tau).max())
    rt = round_trip(mj, m_mj, r_mj.actuated, r_mj.tau, r_mj.loop_forces)
    assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8
    err = jacobian_errors(mj, m_mj.q[5], m_mj.v[5])
    assert max(err.values()) < 1e-6, err


def test_gravity_option_is_read(tmp_path):
    robot = load_mjcf(_write(tmp_path, five_bar_xml(gravity="0 -3 -1")))
    np.testing.assert_allclose(robot.model.gravity.linear, [0, -3, -1])


def test_reference_pose_without_keyframe_assembles(tmp_path):
    """qpos0 (all links along x) is a stationary point: the seeded restarts close it."""
    robot = load_mjcf(_write(tmp_path, five_bar_xml(key=False)))
    assert np.abs(loop_residual(robot, robot.working_mode().q_guess)).max() < 1e-10


def _cube_stl(path, side=0.1):
    v = np.array([[x, y, z] for x in (0, side) for y in (0, side) for z in (0, side)])
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7),
             (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    with open(path, "wb") as fh:
        fh.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            n = np.cross(v[b] - v[a], v[c] - v[a])
            fh.write(struct.pack("<12fH", *(n / np.linalg.norm(n)), *v[a], *v[b], *v[c], 0))


def test_mesh_inertia_taken_from_mujoco(tmp_path):
    """Pinocchio gives a mesh body 1 kg at its origin with unit inertia; MuJoCo the cube's."""
    _cube_stl(tmp_path / "cube.stl")
    xml = five_bar_xml()
    i = xml.index('<body name="ee"')
    j = xml.index("</body>", i)
    xml = (xml[:i] + '<body name="ee" pos="0.25 0 0">'
           '<geom type="mesh" mesh="cube" density="1000"/><site name="tip1"/>' + xml[j:])
    xml = xml.replace("<worldbody>", '<asset><mesh name="cube" file="cube.stl"/></asset><worldbody>')
    robot = load_mjcf(_write(tmp_path, xml))
    assert "B1" in robot.meta["mjcf"]["inertia_corrected"]
    mj = mujoco.MjModel.from_xml_path(str(tmp_path / "robot.xml"))
    b = mj.body("ee").id
    assert mj.body_mass[b] == pytest.approx(1.0, rel=1e-6)
    # total mass on B1's joint = distal bar + MuJoCo's cube
    total = RHO * SEC * 0.25 + mj.body_mass[b]
    assert robot.model.inertias[robot.joint_id("B1")].mass == pytest.approx(total, rel=1e-12)


def test_bad_input_lists_every_problem(tmp_path):
    xml = five_bar_xml().replace(
        '<equality><connect name="C" site1="tip1" site2="tip2"/></equality>',
        '<equality><joint joint1="A1" joint2="A2"/></equality>').replace(
        '<motor joint="A2"/>', '<motor tendon="t"/>')
    with pytest.raises(RobotDescriptionError) as exc:
        load_mjcf(_write(tmp_path, xml))
    text = str(exc.value)
    assert "equality <joint name=\"joint1\">: unsupported loop type; valid: connect, weld" in text
    assert "only joint transmissions" in text
    with pytest.raises(RobotDescriptionError, match="unknown joint 'A9'"):
        load_mjcf(_write(tmp_path, five_bar_xml()), {"actuation": {"s": ["A1", "A9"]}})
    with pytest.raises(RobotDescriptionError, match="XML syntax error"):
        load_mjcf(_write(tmp_path, "<mujoco><worldbody>", "broken.xml"))


def test_reduction_recorded_and_mobility_checked(tmp_path):
    """The importers' shared last step (reduction.finish_reduced_robot): what the reduction
    did is in meta['reduction'], and the generic mobility check runs on the result."""
    path = _write(tmp_path, five_bar_xml())
    red = load_mjcf(path).meta["reduction"]
    assert red["rows_kept"] == {"C": 2} and red["locked_joints"] == {}
    assert [c[0] for c in red["cuts"]] == ["C"] and red["assembly_residual"] < 1e-10
    with pytest.raises(RobotDescriptionError, match="fewer than the mobility 2"):
        load_mjcf(path, {"actuation": {"both": ["A1", "A2"], "one": ["A1"]}})


def test_cli_resolves_mjcf_paths(tmp_path):
    path = _write(tmp_path, five_bar_xml())
    assert load_robot(path).loops.rows == 2


def test_folder_whose_robot_yaml_names_an_mjcf_file(tmp_path):
    """``mjcf: FILE`` in robot.yaml: the model plus what MJCF does not say (actuation sets,
    name), the same robot as the file alone with its <actuator> elements."""
    import yaml
    path = _write(tmp_path, five_bar_xml(), "model.xml")
    alone = load_robot(path)
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(
        {"mjcf": "model.xml", "name": "five_bar_mjcf", "actuation": {"pair": ["A1", "A2"]}}))
    robot = load_robot(tmp_path)
    assert robot.name == "five_bar_mjcf" and robot.actuation_sets == {"pair": ("A1", "A2")}
    assert robot.loops.rows == alone.loops.rows == 2
    np.testing.assert_array_equal(robot.working_mode().q_guess, alone.working_mode().q_guess)
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"mjcf": "missing.xml"}))
    with pytest.raises(RobotDescriptionError, match="'mjcf' must name an MJCF file of the folder"):
        load_robot(tmp_path)
