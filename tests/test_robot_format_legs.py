"""Default tasks of several legs (importers/leg_tasks.py), and what ``check`` reports about
a robot's task and working modes, branch jumps included (kinematics/branches.py).

Two-legged test mechanisms are built here from the library's own robots: the MJCF export
of one robot, written twice side by side with prefixed names, loaded by the MJCF importer
(which knows nothing of the legs). Before, the importer's greedy choice gave the second
delta's arm and rod coordinates (A3.ry, U31b.rx, U31b.ry) and each talos leg 5 foot rows
plus 1 of the motor body; each leg's foot now gets the coordinates its actuators control.
"""
from __future__ import annotations

import copy
import shutil
import subprocess
import sys
import warnings

import pytest
import yaml
from lxml import etree

from conftest import thirdparty_param
from parallel_dyn.importers import entries, load_entry
from parallel_dyn.importers.mjcf import load_mjcf
from parallel_dyn.importers.native import robots_dir
from parallel_dyn.simulation.mjcf_export import export_mjcf
from parallel_dyn.studies.checks import physics_problems

NAMES = {e.name for e in entries()}
#: Attributes of the exported MJCF that name (or refer to) an element.
NAMING = ("name", "joint", "site1", "site2", "body1", "body2", "site", "tendon")


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def two_legs(robot, path, gap: float = 0.6):
    """Write robot's MJCF twice, as legs 'L_' and 'R_' 'gap' apart along y."""
    exported = export_mjcf(robot, actuation=robot.actuation_name("non_redundant"))
    root = etree.fromstring(exported.xml.encode())
    out = copy.deepcopy(root)
    for sec in ("worldbody", "equality", "actuator"):
        for c in list(out.find(sec)):
            out.find(sec).remove(c)
    for sec in ("keyframe", "custom"):  # the one robot's modes and description: not the legs'
        out.remove(out.find(sec))
    for prefix, dy in (("L_", gap / 2), ("R_", -gap / 2)):
        leg = copy.deepcopy(root)
        for el in leg.iter():
            for a in NAMING:
                if el.get(a):
                    el.set(a, prefix + el.get(a))
        for b in leg.find("worldbody"):
            if b.tag == "body":
                p = [float(x) for x in b.get("pos").split()]
                b.set("pos", " ".join(repr(x) for x in (p[0], p[1] + dy, p[2])))
            out.find("worldbody").append(b)
        for sec in ("equality", "actuator"):
            for c in leg.find(sec):
                out.find(sec).append(c)
    path.write_bytes(etree.tostring(out))
    return path


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_entry(name)


def _parts(robot):
    return [(m.frame, m.coordinates) for m in getattr(robot.task, "maps", [robot.task])]


@pytest.mark.parametrize("name,foot,coords", [
    ("delta", "body_platform_joint", ["x", "y", "z"]),
    ("3rrr", "body_Py", ["x", "y"]),
    pytest.param("gepetto/talos_like", "body_motor_ankle", ["x", "y", "z", "rx", "ry", "rz"],
                 marks=thirdparty_param(0, "gepetto/talos_like" in NAMES,
                                        "example-parallel-robots: gepetto/talos_like is not in "
                                        "the catalog").marks),
])
def test_each_leg_gets_its_foot(name, foot, coords, tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_mjcf(two_legs(_load(name), tmp_path / "two.xml"))
    assert robot.meta["task_choice"] == "legs"
    assert _parts(robot) == [("L_" + foot, coords), ("R_" + foot, coords)]
    problems, measured = physics_problems(robot)
    assert not problems, problems


def test_legs_can_be_declared_in_robot_yaml(tmp_path):
    spec = {"end_effector": [{"frame": "L_body_platform_joint", "coordinates": ["x", "y", "z"]},
                             {"frame": "R_body_platform_joint", "coordinates": ["x", "y", "z"],
                              "reference": [0, 0, 0.3]}]}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_mjcf(two_legs(_load("delta"), tmp_path / "two.xml"), spec)
    assert robot.meta["task_choice"] == "declared"
    assert robot.task.coordinates[:3] == ["L_body_platform_joint.x", "L_body_platform_joint.y",
                                          "L_body_platform_joint.z"]


@pytest.mark.parametrize("name", [thirdparty_param("cassie", "cassie" in NAMES,
                                                   "example-robot-data: cassie is not in the "
                                                   "catalog")])
def test_cassie_feet_mirror_each_other(name):
    robot = _load(name)
    assert robot.meta["task_choice"] == "legs"
    (lf, lc), (rf, rc) = sorted(_parts(robot))
    assert (lf, rf) == ("left-foot", "right-foot") and lc == rc and len(lc) == 5


def test_check_reports_the_task_and_the_working_modes():
    r = cli("check", "4rrr_platform", "--no-physics")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "task: platform (x, y, rz)" in out
    assert "working mode 'default': task x = 0, y = 0, rz = 0" in out
    assert "type II redundant" in out and "non_redundant" in out and "type I" in out
    assert "joints: A1 = " in out and "Pr = 0" in out
    assert r.stderr == ""  # the generated guess is the assembly: no branch warning


def _flipped(tmp_path, branch=None) -> str:
    """The paper's 3-RRR with A1 and B1 guessed far from the assembly of its task point."""
    folder = tmp_path / "flip"
    shutil.copytree(robots_dir() / "3rrr", folder)
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    mode = spec["working_modes"]["paper"]
    mode["configuration"].update({"A1": -2.0, "B1": 0.2})
    if branch is not None:
        mode["branch"] = branch
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    return folder


def test_branch_jump_is_reported_and_can_be_required(tmp_path):
    r = cli("check", _flipped(tmp_path), "--no-physics")
    assert r.returncode == 0, r.stderr
    assert "another branch than its guess: joint B1 moved by 1.67 rad (guess 0.2, assembled " \
           "1.87399)" in r.stderr
    r = cli("check", _flipped(tmp_path / "a", {"max_jump": 0.3}), "--no-physics")
    assert r.returncode == 3 and "assembled on another branch: joint B1 moved by 1.67 rad" in \
        r.stderr and "more than branch.max_jump = 0.3" in r.stderr, r.stderr
    r = cli("check", _flipped(tmp_path / "b", {"signs": {"B1": -1}}), "--no-physics")
    assert r.returncode == 3 and "joint B1 is 1.87399 after assembly, branch.signs requires it " \
        "negative" in r.stderr, r.stderr
    r = cli("check", _flipped(tmp_path / "c", {"signs": {"B1": 1}, "max_jump": 2.0}), "--no-physics")
    assert r.returncode == 0, r.stderr  # the assembly keeps the required elbow
    r = cli("check", _flipped(tmp_path / "d", {"signs": {"B9": 2}}), "--no-physics")
    assert r.returncode == 3 and "branch.signs: unknown joint 'B9'" in r.stderr, r.stderr
