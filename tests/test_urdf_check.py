"""The model Pinocchio builds is checked against the URDF as written (issue 9, part 1).

urdfdom drops a link's <inertial> when a number is nan, inf, 1e400 or malformed, and
says so only on C-level stderr: the torques then come out wrong with exit 0. Each
case here must now be an error naming the link and the line, and the comparison of
the built model against the written file must hold on every robot of the library.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.errors import URDFParseError
from parallel_dyn.importers.native import load_robot, robots_dir
from parallel_dyn.importers.urdf_check import (build_checked_model, check_urdf, model_problems,
                                               read_written)

MASS = '<mass value="0.026352000000000004"/>'  # proximal1's, the first in the file
ORIGIN = '<origin xyz="0.122 0 0" rpy="0 0 0"/>'  # proximal1's inertial origin


@pytest.fixture
def robot_copy(tmp_path):
    dst = tmp_path / "robot"
    shutil.copytree(robots_dir() / "3rrr", dst)
    return dst


def edit_urdf(folder: Path, old: str, new: str) -> int:
    """Replace the first ``old`` by ``new``; returns the 1-based line of the change."""
    urdf = folder / "robot.urdf"
    text = urdf.read_text()
    assert old in text
    urdf.write_text(text.replace(old, new, 1))
    return text[:text.index(old)].count("\n") + 1


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e400", "1.0.0", " 2 ", "1_0",
                                   "infinity", "0x10", "2,5", "1e300"])
def test_a_mass_urdfdom_would_drop_is_an_error_naming_link_and_line(robot_copy, value):
    line = edit_urdf(robot_copy, MASS, f'<mass value="{value}"/>')
    with pytest.raises(URDFParseError) as err:
        load_robot(robot_copy)
    msg = str(err.value)
    assert f"robot.urdf:{line}:" in msg
    assert "link 'proximal1'" in msg or "decimal number" in msg


def test_a_nan_inertial_origin_is_an_error(robot_copy):
    line = edit_urdf(robot_copy, ORIGIN, '<origin xyz="nan 0 0" rpy="0 0 0"/>')
    with pytest.raises(URDFParseError, match=rf"robot.urdf:{line}: .*link 'proximal1'.*finite"):
        load_robot(robot_copy)


def test_nan_mass_robot_is_refused_by_check_and_inverse_dynamics(robot_copy, tmp_path):
    """The issue's case: torques 13% low and `check` said valid. Now: no result."""
    edit_urdf(robot_copy, MASS, '<mass value="nan"/>')
    r = cli("check", robot_copy, "--no-physics")
    assert r.returncode == 3 and "proximal1" in r.stderr and "finite" in r.stderr
    r = cli("inverse-dynamics", robot_copy, "--trajectory", "spiral", "--distribution",
            "min-norm", "-o", tmp_path / "out", "--no-plots")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "proximal1" in r.stderr
    assert not (tmp_path / "out").exists()


def test_zero_axis_mimic_and_a_cycle_cut_off_from_the_root(robot_copy):
    line = edit_urdf(robot_copy, '<axis xyz="0 0 1.0"/>', '<axis xyz="0 0 0"/>')
    edit_urdf(robot_copy, '<joint name="B2" type="revolute">',
              '<joint name="B2" type="revolute"><mimic joint="A1"/>')
    edit_urdf(robot_copy, "</robot>", '<link name="c1"/><link name="c2"/>'
              '<joint name="k1" type="fixed"><parent link="c1"/><child link="c2"/></joint>'
              '<joint name="k2" type="fixed"><parent link="c2"/><child link="c1"/></joint></robot>')
    problems, _ = check_urdf(robot_copy / "robot.urdf")
    text = "\n".join(problems)
    assert f"robot.urdf:{line}: joint 'A1' (revolute) has the zero axis" in text
    assert "joint 'B2' has a <mimic>" in text
    assert "c1, c2 cannot be reached from the root link 'base'" in text


def test_planar_joint_axis_that_pinocchio_ignores(tmp_path):
    urdf = tmp_path / "p.urdf"
    urdf.write_text("""<robot name="p"><link name="base"/>
<link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<joint name="pl" type="planar"><parent link="base"/><child link="b"/><axis xyz="1 0 0"/></joint></robot>""")
    with pytest.raises(URDFParseError, match=r"joint 'pl' \(planar\) has the normal \[0.0, 0.0, 1.0\]"):
        build_checked_model(urdf)
    urdf.write_text(urdf.read_text().replace('xyz="1 0 0"', 'xyz="0 0 1"'))
    assert build_checked_model(urdf).nq == 4


WELDED = """<robot name="w">
<link name="base"><inertial><origin xyz="0.1 0 0"/><mass value="2"/>
  <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<link name="a"><inertial><origin xyz="0.1 0.2 0" rpy="0.3 0 0"/><mass value="1"/>
  <inertia ixx="0.1" ixy="0.01" ixz="0" iyy="0.2" iyz="0" izz="0.25"/></inertial></link>
<link name="b"><inertial><origin xyz="0 0 0.3" rpy="0 0.2 0.1"/><mass value="0.5"/>
  <inertia ixx="0.1" ixy="0" ixz="0.02" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
<link name="c"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
  <origin xyz="0 0 1" rpy="0 0.5 0"/><axis xyz="0 1 1"/>
  <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="f1" type="fixed"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0" rpy="0 0 1"/></joint>
<joint name="p1" type="prismatic"><parent link="b"/><child link="c"/><origin xyz="0 0.1 0"/>
  <axis xyz="0 0 -3"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""


def test_comparison_holds_for_welded_links_and_detects_a_changed_model(tmp_path):
    """An independent sum of the welded links' inertias (b on a by a fixed joint, the
    root's inertia on the universe) equals Pinocchio's: no problem. A model whose
    body inertia, joint axis or placement differs from the file is named."""
    urdf = tmp_path / "w.urdf"
    urdf.write_text(WELDED)
    model = build_checked_model(urdf)
    _, tree = check_urdf(urdf)
    written = read_written(urdf, tree)
    # independent: the body of j1 holds a (at its com) and b (through f1), in j1's frame
    Ia = pin.Inertia(1.0, np.zeros(3), np.array([[0.1, 0.01, 0], [0.01, 0.2, 0], [0, 0, 0.25]]))
    Ib = pin.Inertia(0.5, np.zeros(3), np.array([[0.1, 0, 0.02], [0, 0.1, 0], [0.02, 0, 0.1]]))
    Ma = pin.SE3(pin.rpy.rpyToMatrix(0.3, 0, 0), np.array([0.1, 0.2, 0]))
    Mb = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 1), np.array([0.5, 0, 0])) * \
        pin.SE3(pin.rpy.rpyToMatrix(0, 0.2, 0.1), np.array([0, 0, 0.3]))
    expected = Ma.act(Ia) + Mb.act(Ib)
    assert np.allclose(model.inertias[1].matrix(), expected.matrix(), atol=1e-14)
    assert model_problems(written, model) == []

    bad = model.copy()
    bad.inertias[1] = pin.Inertia(1.0, bad.inertias[1].lever, bad.inertias[1].inertia)
    (p,) = model_problems(written, bad)
    assert "'a' (<inertial> at line 4), 'b' (<inertial> at line 6)" in p and "joint 'j1'" in p
    bad = model.copy()
    bad.jointPlacements[2] = pin.SE3(np.eye(3), np.array([0.0, 0.2, 0.0]))
    (p,) = model_problems(written, bad)
    assert "joint 'p1' is placed at [0.0, 0.2, 0.0]" in p
    bad = model.copy()
    bad.inertias[0] = pin.Inertia.Zero()
    (p,) = model_problems(written, bad)
    assert "the root body has mass 0 kg" in p and "'base'" in p


def test_every_library_urdf_matches_its_model():
    for folder in sorted(robots_dir().iterdir()):
        urdf = folder / "robot.urdf"
        if urdf.is_file():
            problems, tree = check_urdf(urdf)
            assert problems == []
            assert model_problems(read_written(urdf, tree), pin.buildModelFromUrdf(str(urdf))) == []
