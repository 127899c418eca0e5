"""What the assembly reports about a working mode (issue 18, part 9), and the units of
verify's messages.

- alike legs assembled on different branches: two copies of the 5-bar side by side in
  one MJCF file (as tests/test_robot_format_legs.py builds them), one leg's elbows
  flipped in the keyframe: before, this loaded without a word; now ``check`` warns
  and ``robot.meta['working_mode_notes']`` says it (both on one branch: nothing);
- a mode near a type I singularity is reported with its measure;
- verify's messages give rotation errors of a several-frame task in rad.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from lxml import etree

from test_robot_format_legs import two_legs
from parallel_dyn.cli import main
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.mjcf import load_mjcf
from parallel_dyn.kinematics.solvers import solve_task
from parallel_dyn.model.robot import WorkingMode
from parallel_dyn.simulation.mjcf_export import export_mjcf
from parallel_dyn.tolerances import TYPE_I_WARNING


def _key_qpos(robot, q):
    """MuJoCo's qpos of configuration q, as the export writes its keyframe."""
    one = dataclasses.replace(robot, working_modes={"m": WorkingMode("m", q)})
    root = etree.fromstring(export_mjcf(one, actuation="non_redundant").xml.encode())
    return root.find("keyframe/key").get("qpos")


def _legs_file(tmp_path, flip: bool):
    robot = load_robot("5bar")
    q1 = robot.working_mode().q_guess
    guess = robot.with_joint_positions(q1, ("B1", "B2"),
                                       -robot.joint_positions(q1, ("B1", "B2")))
    q2 = solve_task(robot, robot.working_mode().task, guess) if flip else q1
    if flip:
        assert np.sign(robot.joint_positions(q2, ("B1",))[0]) != \
            np.sign(robot.joint_positions(q1, ("B1",))[0])
    path = two_legs(robot, tmp_path / "two.xml")
    root = etree.parse(str(path)).getroot()
    keyframe = etree.SubElement(root, "keyframe")
    etree.SubElement(keyframe, "key", name="start",
                     qpos=_key_qpos(robot, q1) + " " + _key_qpos(robot, q2))
    path.write_bytes(etree.tostring(root))
    return path


@pytest.mark.parametrize("flip", [False, True])
def test_legs_on_different_branches_are_reported(tmp_path, capsys, flip):
    path = _legs_file(tmp_path, flip)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_mjcf(path)
    notes = robot.meta["working_mode_notes"]
    if not flip:
        assert notes == {}
        return
    (line,) = [n for n in notes["reference"] if "breaks the model's symmetry" in n]
    assert "leg of L_A1" in line and "leg of R_A1" in line and "SYMMETRY_TOL" in line
    assert main(["check", str(path), "--no-physics"]) == 0
    assert "breaks the model's symmetry" in capsys.readouterr().err
    assert main(["info", str(path), "--no-reach"]) == 0
    assert "warning: working mode 'reference' breaks the model's symmetry" in \
        capsys.readouterr().out
    # and in the result of a command run on it
    out = tmp_path / "id"
    assert main(["inverse-dynamics", str(path), "--trajectory", "joints:samples=12",
                 "--distribution", "non-redundant", "--no-plots", "-o", str(out)]) == 0
    import json
    summary = json.loads((out / "summary.json").read_text())
    assert summary["working_mode_notes"] == {k: list(v) for k, v in notes.items()}


def test_a_mode_near_a_type_one_singularity_is_reported(tmp_path, capsys):
    """The 5-bar with its end effector where the two distal links nearly line up (the
    chains' type I singularity): the assembly says so, with the measure."""
    import shutil
    import yaml
    from parallel_dyn.importers.native import robots_dir
    folder = tmp_path / "5bar"
    shutil.copytree(robots_dir() / "5bar", folder)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    spec.pop("analytic_ik")
    # on the bisector x = 0 at 1e-6 m short of both chains' reach (l1 + l2 = 0.45 m from
    # the pivots at x = -+0.1 m): both chains nearly stretched
    y = float(np.sqrt((0.45 - 1e-6) ** 2 - 0.1 ** 2))
    spec["working_modes"] = {"stretched": {
        "configuration": {"A1": float(np.arctan2(y, 0.1)), "B1": -1e-3,
                          "A2": float(np.arctan2(y, -0.1)), "B2": 1e-3},
        "task": [0.0, y]}}
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    robot = load_robot(folder)
    notes = robot.meta["working_mode_notes"].get("stretched", [])
    assert any("near a type I singularity" in n and f"TYPE_I_WARNING = {TYPE_I_WARNING:g}" in n
               for n in notes), robot.meta["working_mode_notes"]
    assert load_robot("5bar").meta["working_mode_notes"] == {}


def test_rotation_units_follow_the_coordinate():
    """A several-frame task names its coordinates '<frame>.rx': they are rotations [rad]."""
    from parallel_dyn.units import is_rotation, milli_unit, si_unit, to_milli
    assert si_unit("left-foot.rz") == "rad" and milli_unit("left-foot.rx") == "mrad"
    assert si_unit("left-foot.x") == "m" and si_unit("rz") == "rad"
    assert to_milli(["a.x", "a.ry"], [1e-3, 2e-3]) == {"mm": {"a.x": 1.0}, "mrad": {"a.ry": 2.0}}
    assert not is_rotation("x")
