"""Each closure type checks its geometric precondition at load (issue 18, part 6).

Before, a universal closure whose two axes were not orthogonal, or a slider whose rail
and block frames were not parallel, passed ``check`` and inverse dynamics: the loader's
Newton re-posed the mechanism until the rows held, and the peak torques moved by 2-7%
with no word. Each case below is the mechanism of tests/test_cut_joints.py drawn
assembled at q = 0, with one error of 5 degrees; the error must name the loop, the
angle (or distance) found and the tolerance. The unchanged mechanisms still load (the
test_cut_joints suite), and so does every catalog robot (test_catalog).
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from test_cut_joints import write_mechanism
from parallel_dyn.errors import RobotDescriptionError
from parallel_dyn.importers import load_robot
from parallel_dyn.tolerances import CLOSURE_ANGLE_TOL, PLANARITY_TOL

TILT = float(np.radians(5.0))


def _edit_yaml(folder, edit):
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    edit(spec)
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))


def _edit_urdf(folder, old, new):
    text = (folder / "robot.urdf").read_text()
    assert text.count(old) == 1, old
    (folder / "robot.urdf").write_text(text.replace(old, new))


def _problems(folder):
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(folder)
    return err.value.problems


def test_universal_axes_not_orthogonal(tmp_path):
    folder = write_mechanism(tmp_path / "u", "universal")

    def tilt(spec):
        u = np.array(spec["loops"][0]["axis_a"])
        w = np.array(spec["loops"][0]["axis_b"])
        spec["loops"][0]["axis_b"] = (np.cos(TILT) * w + np.sin(TILT) * u).tolist()

    _edit_yaml(folder, tilt)
    found = [p for p in _problems(folder) if "loop 'U' (universal)" in p]
    assert found, _problems(folder)
    assert "at 85 deg" in found[0] and "must be 90 deg" in found[0]
    assert f"CLOSURE_ANGLE_TOL = {CLOSURE_ANGLE_TOL:g} rad" in found[0]


def test_slider_rail_not_parallel_to_block(tmp_path):
    folder = write_mechanism(tmp_path / "p", "prismatic")
    _edit_urdf(folder, '<child link="rail"/><origin xyz="0.13 0.25 0.080000000000000002" '
               'rpy="0 0 0"/>', '<child link="rail"/><origin xyz="0.13 0.25 '
               f'0.080000000000000002" rpy="0 {TILT!r} 0"/>')
    found = [p for p in _problems(folder) if "loop 'slider' (prismatic)" in p]
    assert found and "at 5 deg" in found[0] and "must be 0 deg" in found[0], _problems(folder)


def test_revolute_axes_not_along_one_line(tmp_path):
    folder = write_mechanism(tmp_path / "r", "universal_as_revolute")
    text = (folder / "robot.urdf").read_text()
    start = text.index('<joint name="bearing_on_base"')
    rpy = text.index('rpy="', start)
    end = text.index('"', rpy + 5)
    r = [float(x) for x in text[rpy + 5:end].split()]
    (folder / "robot.urdf").write_text(text[:rpy + 5] + f"{TILT!r} {r[1]!r} {r[2]!r}" + text[end:])
    found = [p for p in _problems(folder) if "loop 'R' (revolute)" in p]
    assert found and "at 5 deg" in found[0], _problems(folder)


def test_weld_frames_not_parallel(tmp_path):
    folder = write_mechanism(tmp_path / "w", "universal_as_frame")
    text = (folder / "robot.urdf").read_text()
    start = text.index('<joint name="rocker_end"')
    rpy = text.index('rpy="', start)
    end = text.index('"', rpy + 5)
    (folder / "robot.urdf").write_text(text[:rpy + 5] + f"0 0 {TILT!r}" + text[end:])
    found = [p for p in _problems(folder) if "loop 'W' (frame)" in p]
    assert found and "at 5 deg" in found[0], _problems(folder)


def test_planar_point_in_another_plane(tmp_path):
    """A five-bar (moving in z = const) declared with the plane's normal 5 degrees off."""
    import shutil
    from parallel_dyn.importers.native import robots_dir
    folder = tmp_path / "5bar"
    shutil.copytree(robots_dir() / "5bar", folder)
    _edit_yaml(folder, lambda s: s["loops"][0].update(normal=[0.0, float(np.sin(TILT)),
                                                                float(np.cos(TILT))]))
    found = [p for p in _problems(folder) if "(planar_point)" in p]
    assert found and f"PLANARITY_TOL = {PLANARITY_TOL:g}" in found[0], _problems(folder)


@pytest.mark.parametrize("name", ["universal", "prismatic", "universal_as_revolute",
                                  "universal_as_frame"])
def test_a_rough_guess_is_not_judged(tmp_path, name):
    """A working mode's configuration that is only a guess (the frames apart) is not a
    precondition failure: the assembly closes it as before."""
    folder = write_mechanism(tmp_path / name, name)
    _edit_yaml(folder, lambda s: s["working_modes"]["start"].update(configuration={"A": 0.05}))
    robot = load_robot(folder)
    assert robot.working_mode().q_guess.shape == (robot.model.nq,)


def test_subspace_basis_leaving_out_a_moving_row(tmp_path):
    """A 5-bar's loop declared as the x row only of a point: the tree moves y too."""
    import shutil
    from parallel_dyn.importers.native import robots_dir
    folder = tmp_path / "5bar"
    shutil.copytree(robots_dir() / "5bar", folder)

    def one_row(spec):
        lp = spec["loops"][0]
        for key in ("normal",):
            lp.pop(key, None)
        lp.update(type="subspace", of="point", basis=[[1.0, 0.0, 0.0]])
    _edit_yaml(folder, one_row)
    found = [p for p in _problems(folder) if "(subspace)" in p]
    assert found and "STRUCTURAL_TOL" in found[0], _problems(folder)
