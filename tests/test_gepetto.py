"""The Gepetto Extended-URDF loader on the seven example-parallel-robots models.

The models are used in place (``$PARALLEL_DYN_THIRDPARTY``, a checkout's ``robots``
folder; :func:`parallel_dyn.importers.catalog.thirdparty_dir`); the tests
skip with that reason when the folder is absent, and fail instead under
``$PARALLEL_DYN_REQUIRE_THIRDPARTY=1`` (CI: .ci/run). Physics checked for each robot that
assembles: loop residual after assembly (reduced rows and every declared row),
closure/task Jacobians and drift against finite differences, inverse dynamics on a
small actuated motion, and the inverse-then-forward round trip through
``pin.forwardDynamics``. Tolerances: Newton stops at 1e-12; finite differences
with h = 1e-6 are good to ~1e-8 relative; the round trip is limited by the
conditioning of the KKT system (measured 1e-11 at worst), so 1e-8 is the bound.
"""
from __future__ import annotations

import shutil
import warnings

import numpy as np
import pinocchio as pin
import pytest
import yaml

from parallel_dyn.errors import AssemblyError, RobotDescriptionError
from parallel_dyn.importers import load_entry
from parallel_dyn.importers.catalog import thirdparty_dir, thirdparty_hint
from parallel_dyn.importers.cuts import cut_residual
from parallel_dyn.importers.gepetto import load_gepetto, substitute_joints
from parallel_dyn.model.closures import SubspaceClosure
from parallel_dyn.importers.reduction import ModelWarning
from parallel_dyn.studies.checks import actuated_motion, jacobian_errors, round_trip
from parallel_dyn.kinematics.solvers import loop_residual
from parallel_dyn.dynamics.pipeline import inverse_dynamics

TP = thirdparty_dir()
pytestmark = [
    pytest.mark.thirdparty,
    pytest.mark.skipif(TP is None, reason=thirdparty_hint()),
    pytest.mark.filterwarnings("ignore::parallel_dyn.importers.reduction.ModelWarning"),
]
ASSEMBLE = ["5bar_linkage_iso6d", "cassie_like", "digit_like", "disney_like", "robot_delta",
            "talos_like"]


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return load_entry(f"gepetto/{name}")


@pytest.fixture(scope="module", params=ASSEMBLE)
def robot(request):
    return _load(request.param)


def test_assembly_residual(robot):
    q = robot.working_mode().q_guess
    assert np.abs(loop_residual(robot, q)).max() < 1e-10
    assert cut_residual(robot, q) < 1e-10  # the dropped rows hold too
    assert all(isinstance(c, SubspaceClosure) for c in robot.loops.closures)


def test_jacobians_against_finite_differences(robot):
    motion = actuated_motion(robot, samples=3)
    err = jacobian_errors(robot, motion.q[1], motion.v[1])
    assert err["K"] < 1e-6 and err["drift"] < 1e-6 and err["task_drift"] < 1e-6, err
    assert err["task"] < 1e-6 and err["task_zero"] < 1e-10, err


def test_inverse_dynamics_round_trip(robot):
    motion = actuated_motion(robot, amplitude=0.05, samples=11)
    # the loops hold along the motion, including every declared (dropped) row
    assert max(cut_residual(robot, q) for q in motion.q) < 1e-10
    res = inverse_dynamics(robot, motion, "non-redundant")
    assert np.all(np.isfinite(res.tau)) and np.abs(res.tau).max() > 0
    rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
    assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8, rt


def test_kangaroo_cannot_be_assembled():
    """Its eleven 6D welds have no common solution: least squares stops at ~0.1."""
    with pytest.raises(AssemblyError) as exc:
        _load("kangaroo_like")
    assert exc.value.residual > 1e-2
    assert "loop1" in str(exc.value) and "neutral pose" in str(exc.value)


def test_reduction_report():
    delta = _load("robot_delta")
    red = delta.meta["reduction"]
    # each weld sits between two coaxial revolutes: three revolute cuts, planar (2 rows)
    assert len(red["revolute_cuts"]) == 3
    assert sorted(red["rows_kept"].values()) == [2, 2, 2]
    talos = _load("talos_like")
    red = talos.meta["reduction"]
    assert len(red["spherical_joints"]) == 2 and len(red["universal_joints"]) == 1
    assert red["rows_kept"] == {"loop1": 6}
    assert talos.dof == len(talos.actuation()) == 6


def test_missing_meshes_warn_and_keep_dynamics(tmp_path):
    for f in ("robot.urdf", "robot.yaml"):
        shutil.copy(TP / "talos_like" / f, tmp_path / f)
    with pytest.warns(ModelWarning, match="visuals not loaded"):
        robot = load_gepetto(tmp_path)
    assert robot.visual_model is None
    motion = actuated_motion(robot, samples=5)
    res = inverse_dynamics(robot, motion, "non-redundant")
    rt = round_trip(robot, motion, res.actuated, res.tau)
    assert rt.acceleration < 1e-8


def test_visuals_loaded_when_meshes_present():
    robot = _load("talos_like")
    assert robot.visual_model is not None and robot.visual_model.ngeoms > 0
    assert all(g.parentJoint < robot.model.njoints for g in robot.visual_model.geometryObjects)


def _variant(tmp_path, **changes):
    for f in ("robot.urdf",):
        shutil.copy(TP / "talos_like" / f, tmp_path / f)
    spec = yaml.safe_load((TP / "talos_like" / "robot.yaml").read_text())
    spec.update(changes)
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump(spec))
    return tmp_path


def test_bad_input_lists_every_problem(tmp_path):
    folder = _variant(tmp_path, type=["4d"], closed_loop=[["closedloop1_B", "nowhere"]],
                      name_mot=["motor_knee", "no_such_joint"], colour="red")
    with pytest.raises(RobotDescriptionError) as exc:
        load_gepetto(folder)
    text = str(exc.value)
    assert "unknown closure type '4d'; valid types: 3d, 3D, 6d, 6D" in text
    assert "unknown frame 'nowhere'" in text and "frames:" in text
    assert "unknown joint 'no_such_joint'" in text
    assert "unknown keys ['colour']" in text


def test_loop_on_one_body_is_rejected(tmp_path):
    folder = _variant(tmp_path, closed_loop=[["closedloop1_A", "foot_part"]])
    model = pin.buildModelFromUrdf(str(folder / "robot.urdf"))
    fa, fb = model.getFrameId("closedloop1_A"), model.getFrameId("foot_part")
    if model.frames[fa].parentJoint != model.frames[fb].parentJoint:
        # pick a frame of the same body as closedloop1_A
        same = [f.name for f in model.frames if f.parentJoint == model.frames[fa].parentJoint
                and f.name != "closedloop1_A"]
        folder = _variant(tmp_path, closed_loop=[["closedloop1_A", same[0]]])
    with pytest.raises(RobotDescriptionError, match="same body"):
        load_gepetto(folder)


def test_too_few_actuators(tmp_path):
    spec = yaml.safe_load((TP / "talos_like" / "robot.yaml").read_text())
    folder = _variant(tmp_path, name_mot=spec["name_mot"][:-1])
    with pytest.raises(RobotDescriptionError, match="uncontrolled .*name more actuated joints"):
        load_gepetto(folder)


def test_end_effector_override_and_unknown_coordinate(tmp_path):
    folder = _variant(tmp_path, end_effector={"frame": "foot_part",
                                              "coordinates": ["x", "y", "z", "rx", "ry", "rz"]})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        assert load_gepetto(folder).task.frame == "foot_part"
    folder = _variant(tmp_path, end_effector={"frame": "foot_part", "coordinates": ["x", "w"]})
    with pytest.raises(RobotDescriptionError, match=r"unknown coordinate\(s\) \['w'\]; the frame "
                                                    r"has: x, y, z, rx, ry, rz"):
        load_gepetto(folder)


def test_joint_substitutions():
    model = pin.buildModelFromUrdf(str(TP / "talos_like" / "robot.urdf"))
    new = substitute_joints(model, {"free_ankle": "CARDAN", "motor_knee": "FIXED",
                                    "motor_hip_z": "SPHERICAL"})
    names = list(new.names)
    assert "free_ankle_X" in names and "free_ankle_Y" in names and "motor_knee" not in names
    assert new.joints[new.getJointId("motor_hip_z")].nv == 3
    assert new.nv == model.nv + 1 - 1 + 2
    # frames and total mass are kept
    assert {f.name for f in model.frames} <= {f.name for f in new.frames}
    mass = sum(I.mass for I in model.inertias)
    assert abs(sum(I.mass for I in new.inertias) - mass) < 1e-9 * mass


def test_one_loader_reads_a_gepetto_folder_and_native_refuses_it():
    """A Gepetto folder given by path goes to this reader (named after its folder); the
    catalog name gives the same robot under its catalog name and the collection's source."""
    from parallel_dyn.importers import load_robot, native
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        by_path = load_robot(TP / "robot_delta")
        by_yaml = load_robot(TP / "robot_delta" / "robot.yaml")
    by_name = _load("robot_delta")
    assert by_path.name == by_yaml.name == "robot_delta" and by_name.name == "gepetto/robot_delta"
    assert by_name.meta["source"] == "Gepetto example-parallel-robots"
    assert by_name.meta["license"].startswith("BSD-2-Clause")  # given by the catalog
    assert {k: v for k, v in by_path.summary().items() if k not in ("name", "license")} == \
        {k: v for k, v in by_name.summary().items() if k not in ("name", "license")}
    np.testing.assert_array_equal(by_path.working_mode().q_guess, by_name.working_mode().q_guess)
    with pytest.raises(RobotDescriptionError, match="describes a gepetto robot.*importers.load_robot"):
        native.load_robot(TP / "robot_delta")
