"""``export-mjcf`` loses nothing: the exported file is the same robot (issue 18, part 5).

For every catalog robot (``parallel-dyn list``), through the command line as a user
runs it: ``export-mjcf ROBOT -o robot.xml``, then ``inverse-dynamics`` of the robot and of
``robot.xml`` with the same trajectory file (the original's ``auto`` trajectory, written
as a CSV with its exact derivatives); the torques files must agree to 1e-9 (relative
to the peak torque). Before the export carried the working modes (keyframes), the
actuation sets, the task and the limits, the exported model assembled on another
branch and the torques were 1% to 139% off. Besides: ``check`` accepts the export of the
3-RRR, the export's options are validated before anything is written, and what the
file holds reads back (sets, task, limits, modes).
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from test_catalog import KNOWN_FAILURES
from parallel_dyn.cli import main
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.catalog import entries

#: Agreement of the two torque files, relative to the peak torque [-].
TORQUE_TOL = 1e-9
#: Trajectory samples: short, the check is the model, not the motion.
SAMPLES = 24


#: Every catalog entry but the known failures (tests/test_catalog.py checks their reason);
#: another that does not load skips, saying why.
CATALOG = [e.name for e in entries() if e.name not in KNOWN_FAILURES]


def _table(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def _trajectory_file(robot, folder):
    """The original robot's ``auto`` trajectory as a CSV (t, x, v, a columns), or the
    builder text when ``auto`` gives a joint motion."""
    from parallel_dyn.kinematics.motions import resolve_trajectory
    from parallel_dyn.trajectories.base import TaskTrajectory
    traj = resolve_trajectory(robot, f"auto:samples={SAMPLES}")
    if not isinstance(traj, TaskTrajectory):
        return f"auto:samples={SAMPLES}"
    header, table = traj.to_csv_rows()
    path = folder / "trajectory.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[repr(float(v)) for v in row] for row in table])
    return str(path)


@pytest.mark.parametrize("name", CATALOG)
def test_export_then_inverse_dynamics_gives_the_same_torques(tmp_path, name, capsys):
    pytest.importorskip("mujoco")
    from parallel_dyn.errors import ParallelDynError
    try:
        original = load_robot(name)
    except ParallelDynError as exc:  # listed by the catalog as failing to load
        pytest.skip(f"{name} does not load: {exc}")
    xml = tmp_path / "robot.xml"
    assert main(["export-mjcf", name, "-o", str(xml)]) == 0
    traj = _trajectory_file(original, tmp_path)
    runs = {}
    for label, robot in (("original", name), ("exported", str(xml))):
        out = tmp_path / label
        assert main(["inverse-dynamics", robot, "--trajectory", traj, "--distribution",
                     "non-redundant", "--no-plots", "--trust-derivatives", "-o", str(out)]) == 0
        runs[label] = _table(out / "torques.csv")
    (h0, tau0), (h1, tau1) = runs["original"], runs["exported"]
    assert h0 == h1 and tau0.shape == tau1.shape
    peak = max(np.abs(tau0[:, 1:]).max(), 1e-12)
    assert np.abs(tau0 - tau1).max() <= TORQUE_TOL * peak, (name, np.abs(tau0 - tau1).max(), peak)
    # what the file holds reads back: sets, passive joints, task, limits, working modes
    exported = load_robot(str(xml))
    assert dict(exported.actuation_sets) == dict(original.actuation_sets)
    assert exported.passive_joints == original.passive_joints
    assert exported.task.coordinates == original.task.coordinates
    assert {k: tuple(v) for k, v in exported.limits.items()} == \
        {k: tuple(v) for k, v in original.limits.items()}
    assert list(exported.working_modes) == list(original.working_modes)
    joints = original.joint_names
    for mode in original.working_modes:
        q0, q1 = original.working_mode(mode).q_guess, exported.working_mode(mode).q_guess
        assert np.abs(original.joint_positions(q0, tuple(j for j in joints if
                                                         original.model.joints[
                                                             original.joint_id(j)].nv == 1))
                      - exported.joint_positions(q1, tuple(j for j in joints if
                                                           original.model.joints[
                                                               original.joint_id(j)].nv == 1))
                      ).max(initial=0.0) < 1e-12


def test_check_accepts_the_export_of_the_3rrr(tmp_path, capsys):
    """``check`` refused the project's own export of the 3-RRR (it assembled on another
    branch from the reference pose: residual 3.5e-4)."""
    xml = tmp_path / "3rrr.xml"
    assert main(["export-mjcf", "3rrr", "-o", str(xml)]) == 0
    assert main(["check", str(xml)]) == 0
    assert "valid" in capsys.readouterr().out


@pytest.mark.parametrize("value", ["1e300", "0", "-1e-3", "nan", "inf", "1e-9"])
def test_absurd_timestep_is_refused_before_writing(tmp_path, capsys, value):
    xml = tmp_path / "out.xml"
    assert main(["export-mjcf", "3rrr", "-o", str(xml), "--timestep", value]) == 2
    err = capsys.readouterr().err
    assert "timestep" in err and "valid range [1e-06, 0.01] s" in err and "Traceback" not in err
    assert not xml.exists()


def test_export_refuses_limits_mujoco_cannot_hold():
    import dataclasses
    from parallel_dyn.errors import ExportError
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    robot = dataclasses.replace(load_robot("5bar"), limits={"A1": (-np.inf, 2.0)})
    with pytest.raises(ExportError) as err:
        export_mjcf(robot)
    assert "joint 'A1'" in str(err.value) and "not finite" in str(err.value)


def test_a_keyframe_that_does_not_fit_is_an_error(tmp_path):
    """A file without the description (another tool's MJCF) whose first key does not fit
    the model: before, the key was silently ignored and the assembly began at qpos0."""
    from lxml import etree
    from parallel_dyn.errors import RobotDescriptionError
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    root = etree.fromstring(export_mjcf(load_robot("5bar")).xml.encode())
    root.remove(root.find("custom"))
    key = root.find("keyframe/key")
    key.set("qpos", key.get("qpos") + " 0")
    xml = tmp_path / "five.xml"
    xml.write_bytes(etree.tostring(root))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(str(xml))
    assert "keyframe" in str(err.value)


def test_a_description_naming_what_the_file_lacks_is_an_error(tmp_path):
    """A hand-edited export whose description names a site the file no longer has."""
    from parallel_dyn.errors import RobotDescriptionError
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    text = export_mjcf(load_robot("5bar")).xml.replace('name="site_tip1"', 'name="renamed"')
    xml = tmp_path / "five.xml"
    xml.write_text(text.replace('site1="site_tip1"', 'site1="renamed"'))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(str(xml))
    assert "site 'site_tip1' is not in the file" in str(err.value)


def test_robot_yaml_beside_an_export_may_not_contradict_it(tmp_path):
    """A robot.yaml naming an exported file may rename it, not redefine what it holds."""
    import yaml
    from parallel_dyn.errors import RobotDescriptionError
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    export_mjcf(load_robot("5bar")).write(tmp_path / "five.xml")
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"mjcf": "five.xml", "name": "mine"}))
    assert load_robot(str(tmp_path)).name == "mine"
    (tmp_path / "robot.yaml").write_text(yaml.safe_dump({"mjcf": "five.xml",
                                                         "actuation": {"a": ["A1", "A2"]}}))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(str(tmp_path))
    assert "written by export-mjcf" in str(err.value)


@pytest.mark.parametrize("kind", ["universal", "prismatic", "universal_as_revolute",
                                  "universal_as_frame"])
def test_every_closure_type_reads_back(tmp_path, kind):
    """The cut-joint mechanisms of tests/test_cut_joints.py (universal and revolute closures
    go out as tendons, the slider as an auxiliary body, a weld as a weld): the exported
    file reads back with the same closure types and rows, and the same torques."""
    from test_cut_joints import quintic_motion, write_mechanism
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    original = load_robot(write_mechanism(tmp_path / kind, kind))
    xml = export_mjcf(original).write(tmp_path / f"{kind}.xml")
    exported = load_robot(str(xml))
    assert [(c.kind, c.rows) for c in exported.loops.closures] == \
        [(c.kind, c.rows) for c in original.loops.closures]
    assert exported.model.nv == original.model.nv  # the slider's auxiliary body removed
    motion = quintic_motion(original, 0.02 if kind == "prismatic" else 0.01, n=21)
    tau0 = inverse_dynamics(original, motion, "non-redundant").tau
    tau1 = inverse_dynamics(exported, motion, "non-redundant").tau
    assert np.abs(tau0).max() > 1e-2
    assert np.abs(tau0 - tau1).max() <= TORQUE_TOL * np.abs(tau0).max()


def test_an_equality_on_a_world_site_is_an_error_not_a_crash(tmp_path):
    """Pinocchio's MJCF parser reads no site of the world; an equality naming one made it
    read past its tables (a segmentation fault, now and then). A file without the
    export's description that does so is refused with the site named."""
    from lxml import etree
    from test_cut_joints import write_mechanism
    from parallel_dyn.errors import RobotDescriptionError
    from parallel_dyn.simulation.mjcf_export import export_mjcf
    robot = load_robot(write_mechanism(tmp_path / "r", "universal_as_frame"))
    root = etree.fromstring(export_mjcf(robot).xml.encode())
    root.remove(root.find("custom"))
    site = etree.SubElement(root.find("worldbody"), "site", name="on_world", pos="0 0 0")
    assert site is not None
    root.find("equality")[0].set("site1", "on_world")
    xml = tmp_path / "w.xml"
    xml.write_bytes(etree.tostring(root))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(str(xml))
    assert "site 'on_world' is on the world" in str(err.value)
