"""Bad input gives a clear error naming what is wrong, a non-zero exit, no partial output."""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from parallel_dyn.importers import load_robot
from parallel_dyn.importers.native import robots_dir
from parallel_dyn.errors import (RobotDescriptionError, SingularityError, TrajectoryError,
                                 UnknownNameError, UnreachableError, URDFParseError)
from parallel_dyn.model.generators.planar import PAPER_PIVOTS
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import TaskTrajectory, load_trajectory_csv, reference_spiral


@pytest.fixture
def robot_copy(tmp_path):
    dst = tmp_path / "robot"
    shutil.copytree(robots_dir() / "3rrr", dst)
    return dst


def edit_yaml(folder: Path, fn):
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    fn(spec)
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


def test_malformed_urdf_shows_the_parser_message(robot_copy):
    urdf = robot_copy / "robot.urdf"
    urdf.write_text(urdf.read_text().replace("</joint>", "", 1))
    with pytest.raises(URDFParseError) as err:
        load_robot(robot_copy)
    msg = str(err.value)
    assert "XML syntax error" in msg and "line" in msg and "mismatch" in msg.lower()


def test_bad_number_in_urdf_is_located(robot_copy):
    urdf = robot_copy / "robot.urdf"
    text = urdf.read_text()
    urdf.write_text(text.replace('<mass value="0.026352', '<mass value="1.0.0', 1))
    with pytest.raises(URDFParseError, match=r'robot.urdf:\d+: <mass value="1.0.0'):
        load_robot(robot_copy)


def test_loop_with_unknown_frame_lists_the_frames(robot_copy):
    edit_yaml(robot_copy, lambda s: s["loops"][0].update(frame_a="tip9"))
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(robot_copy)
    msg = str(err.value)
    assert "unknown frame 'tip9'" in msg and "tip1" in msg and "distal2" in msg


def test_every_problem_is_reported_at_once(robot_copy):
    def breaks(s):
        s["loops"][0]["type"] = "hinge"
        s["actuation"]["redundant"] = ["A1", "A2", "A7"]
        s["end_effector"]["coordinates"] = ["x", "w"]
    edit_yaml(robot_copy, breaks)
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(robot_copy)
    probs = err.value.problems
    assert any("unknown closure type 'hinge'" in p and "planar_point" in p for p in probs)
    assert any("unknown joint 'A7'" in p and "B3" in p for p in probs)
    assert any("unknown coordinate" in p and "rz" in p for p in probs)
    r = cli("check", robot_copy)
    assert r.returncode != 0 and "hinge" in r.stderr and "A7" in r.stderr


def test_loop_between_frames_of_one_body(robot_copy):
    edit_yaml(robot_copy, lambda s: s["loops"][0].update(frame_b="distal1"))
    with pytest.raises(RobotDescriptionError, match="same body"):
        load_robot(robot_copy)


def test_too_few_actuators_for_the_mobility(robot_copy):
    edit_yaml(robot_copy, lambda s: s["actuation"].update(non_redundant=["A1"]))
    with pytest.raises(RobotDescriptionError, match="fewer than the mobility 2"):
        load_robot(robot_copy)


def test_unknown_actuation_set_and_robot(rrr):
    with pytest.raises(UnknownNameError, match="non_redundant"):
        rrr.actuation("all")
    with pytest.raises(UnknownNameError, match="3rrr"):
        load_robot("delta9")


def test_unreachable_sample_names_the_sample_and_the_distance(rrr):
    traj = reference_spiral(11)
    far = np.array([0.0, 0.6])  # beyond chain 1's reach of l1 + l2 = 0.488 m
    traj.x[7] = far
    with pytest.raises(UnreachableError) as err:
        inverse_dynamics(rrr, traj, "min-force")
    e = err.value
    assert e.sample == 7 and math.isclose(e.t, traj.t[7])
    # independent distance: the workspace is the intersection of the chains' disks
    # |A_i P| <= l1 + l2 = 0.488 m; by symmetry its point closest to (0, 0.6) is its top
    # on x = 0, where the disks of A2 and A3 meet
    (x2, y2) = PAPER_PIVOTS[1]
    top = y2 + math.sqrt(0.488**2 - x2**2)
    assert math.hypot(top - PAPER_PIVOTS[0][1], 0.0) < 0.488  # inside chain 1's disk too
    expected = far[1] - top
    assert e.distance == pytest.approx(expected, rel=1e-3)
    assert "sample 7" in str(e)


def type_ii_point(robot):
    """A point on the A1/A2 type II curve (det [K; S] = 0), found by bisection on y = 0."""
    from parallel_dyn.kinematics.solvers import solve_task
    from parallel_dyn.kinematics.singularity import measures
    q = robot.working_mode().q_guess

    def det(x):
        nonlocal q
        q = solve_task(robot, [x, 0.0], q)
        return measures(robot, q, ["non_redundant"]).det_II["non_redundant"]
    lo, hi = 0.05, 0.2
    dlo = det(lo)
    assert dlo * det(hi) < 0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if det(mid) * dlo > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def test_type_ii_singularity_has_no_non_redundant_solution_but_a_redundant_one(rrr):
    xs = type_ii_point(rrr)
    t = np.array([0.0, 0.01, 0.02])
    x = np.column_stack([xs + np.array([-1e-3, 0.0, 1e-3]), np.zeros(3)])
    xd = np.tile([0.1, 0.05], (3, 1))
    xdd = np.tile([1.0, 2.0], (3, 1))
    traj = TaskTrajectory(t, x, xd, xdd)
    with pytest.raises(SingularityError) as err:
        inverse_dynamics(rrr, traj, "non-redundant")
    assert err.value.sample == 1 and err.value.kind == "type II"
    res = inverse_dynamics(rrr, traj, "min-force")  # the third actuator removes it
    assert np.all(np.isfinite(res.tau))


@pytest.mark.parametrize("content, match", [
    ("t,x,y,vx,vy,ax\n0,0,0,0,0,0\n", r"lacks column\(s\) \['ay'\]"),
    ("t,x,y,vx,vy,ax,ay\n0,0,0,0,0,0,0\n0.1,nan,0,0,0,0,0\n", "line 3: column 'x' is nan"),
    ("t,x,y,vx,vy,ax,ay\n0,0,0,0,0,0,0\n0,0,0,0,0,0,0\n", "not strictly increasing"),
    ("t,x,y,vx,vy,ax,ay\n0,0,0,0,0,0,zero\n0.1,0,0,0,0,0,0\n", "not a number"),
])
def test_bad_trajectory_csv(tmp_path, content, match):
    f = tmp_path / "traj.csv"
    f.write_text(content)
    with pytest.raises(TrajectoryError, match=match):
        load_trajectory_csv(f)


def test_cli_errors_exit_non_zero_without_partial_output(tmp_path):
    bad = tmp_path / "traj.csv"
    bad.write_text("t,x\n0,0\n")  # (t, x, y alone is valid: positions differentiated by a spline)
    out = tmp_path / "out"
    r = cli("inverse-dynamics", "3rrr", "--trajectory", bad, "--distribution", "min-force", "-o", out)
    assert r.returncode == 2
    assert "lacks column" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]
    # an unreachable sample: the error comes after work started; still no output
    header = "t,x,y,vx,vy,ax,ay\n"
    bad.write_text(header + "0,0,0,0,0,0,0\n0.1,0,0.7,0,0,0,0\n")
    r = cli("inverse-dynamics", "3rrr", "--trajectory", bad, "--distribution", "min-power", "-o", out,
            "--trust-derivatives")  # (unchecked: two samples cannot be checked)
    assert r.returncode == 2 and "sample 1" in r.stderr and "not reachable" in r.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]
    r = cli("inverse-dynamics", "nosuchrobot", "--trajectory", "spiral", "--distribution",
            "min-force", "-o", out)
    assert r.returncode == 2 and "valid robots: 3prr, 3rrr" in r.stderr


def test_trajectory_with_other_coordinates_than_the_robot(tmp_path):
    from parallel_dyn.kinematics.solvers import track
    robot = load_robot("3rrr_platform")  # task x, y, rz
    with pytest.raises(TrajectoryError, match=r"task coordinates \['x', 'y', 'rz'\]"):
        track(robot, reference_spiral(5))
    r = cli("inverse-dynamics", "3rrr_platform", "--trajectory", "spiral", "--distribution",
            "min-norm", "-o", tmp_path / "out")
    assert r.returncode == 2 and "Traceback" not in r.stderr and "rz" in r.stderr
    assert not (tmp_path / "out").exists()


def test_urdf_missing_mass_value_and_impossible_inertia(robot_copy):
    urdf = robot_copy / "robot.urdf"
    text = urdf.read_text()
    text = text.replace('<mass value="0.026352000000000004"/>', "<mass/>", 1)
    head, tail = text.rsplit('izz="0.00013074105600000002"', 1)  # another link's inertia
    text = head + 'izz="-1.0"' + tail
    urdf.write_text(text)
    with pytest.raises(URDFParseError) as err:
        load_robot(robot_copy)
    msg = str(err.value)
    assert "<mass> lacks the attribute 'value'" in msg
    assert "inertia tensor that no body has" in msg


def test_zero_plane_normal_and_incomplete_analytic_chain(robot_copy):
    def breaks(s):
        s["loops"][1]["normal"] = [0, 0, 0]
        del s["analytic_ik"]["chains"][0]["l1"]
    edit_yaml(robot_copy, breaks)
    with pytest.raises(RobotDescriptionError) as err:
        load_robot(robot_copy)
    probs = err.value.problems
    assert any("'normal' must be a non-zero 3-vector" in p for p in probs)
    assert any("analytic_ik.chains[0]: 'l1' must be a positive length" in p for p in probs)


def test_output_folder_rules(tmp_path):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    r = cli("generate", "3rrr", "-o", foreign)
    assert r.returncode == 2 and "not written by parallel_dyn" in r.stderr
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]
    r = cli("generate", "3rrr", "-o", foreign / "notes.txt")
    assert r.returncode == 2 and "is a file" in r.stderr
    out = tmp_path / "gen"
    assert cli("generate", "3rrr", "-o", out).returncode == 0
    assert cli("generate", "5bar", "-o", out).returncode == 0  # replaces the folder as a whole
    assert "A3" not in (out / "robot.yaml").read_text()
    (out / "stale.csv").write_text("added by the user")  # a foreign file: refused, kept
    r = cli("generate", "3rrr", "-o", out)
    assert r.returncode == 2 and "stale.csv" in r.stderr and (out / "stale.csv").is_file()
    r = cli("generate", "3rrr", "-o", tmp_path / "bad", "--l1", "inf")
    assert r.returncode == 2 and "positive finite" in r.stderr and not (tmp_path / "bad").exists()
