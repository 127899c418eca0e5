"""docs/robot-format.md holds: its URDF joint-type table is Pinocchio's, continuous
joints are accepted, URDF effort limits are the default actuator limits, and the
hand-written 3-RRR example loads and runs.

The example is extracted from the page itself (the fenced blocks after
``<!-- file: NAME -->``), so the documentation cannot drift from what loads.
References: the law of cosines per chain (inverse kinematics, 1e-10); the round trip
through ``pin.forwardDynamics`` (1e-8 relative, as for every catalog robot).
"""
from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import InfeasibleLimitsError, RobotDescriptionError
from parallel_dyn.studies.checks import actuated_motion, round_trip, start_configuration
from parallel_dyn.importers.native import check_robot, load_robot, robots_dir
from parallel_dyn.kinematics.solvers import solve_actuated, solve_task
from parallel_dyn.trajectories.base import TaskTrajectory

DOC = Path(__file__).resolve().parents[1] / "docs" / "robot-format.md"


def doc_files() -> dict[str, str]:
    """{file name: text} of the blocks marked ``<!-- file: NAME -->`` in the page."""
    text = DOC.read_text()
    return {m.group(1): m.group(2) for m in
            re.finditer(r"<!-- file: (\S+) -->\s*```\w*\n(.*?)```", text, re.S)}


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    folder = tmp_path_factory.mktemp("my3rrr")
    files = doc_files()
    assert set(files) == {"robot.urdf", "robot.yaml"}
    for name, text in files.items():
        (folder / name).write_text(text)
    return folder


# -- the hand-written example ---------------------------------------------------------------

def test_example_loads_with_the_documented_structure(example):
    assert check_robot(example) == []
    robot = load_robot(example)
    assert robot.name == "3rrr_triangle"
    assert (robot.dof, robot.model.nv, robot.loops.rows) == (3, 9, 6)
    assert robot.task.coordinates == ["x", "y", "rz"]
    # effort limits: the URDF's 2 N*m, A3 replaced by robot.yaml; passive effort="0": none
    assert robot.limits == {"A1": (-2.0, 2.0), "A2": (-2.0, 2.0), "A3": (-1.5, 1.5)}
    assert robot.meta["limit_sources"] == {"A1": "urdf", "A2": "urdf", "A3": "robot.yaml"}
    assert robot.model.joints[robot.joint_id("Pr")].nq == 2  # continuous


PIVOTS = ((0.0, 0.3), (0.26, -0.15), (-0.26, -0.15))
CORNERS = ((0.0, 0.05), (0.04, -0.025), (-0.04, -0.025))


def law_of_cosines(pose):
    """(alpha_i, beta_i - alpha_i) of each chain for a platform pose (x, y, rz)."""
    x, y, phi = pose
    c, s = math.cos(phi), math.sin(phi)
    out = []
    for (px, py), (cx, cy) in zip(PIVOTS, CORNERS):
        C = np.array([x + c * cx - s * cy, y + s * cx + c * cy])
        d = C - (px, py)
        r = float(np.hypot(*d))
        alpha = math.atan2(d[1], d[0]) + math.acos((0.04 + r * r - 0.04) / (2 * 0.2 * r))
        elbow = math.acos((0.04 + 0.04 - r * r) / (2 * 0.2 * 0.2))  # interior angle at B
        out.append((alpha, -(math.pi - elbow)))
    return out


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_example_kinematics_against_the_law_of_cosines(example):
    robot = load_robot(example)
    rng = np.random.default_rng(7)
    q = robot.working_mode().q_guess
    for _ in range(8):
        pose = np.array([*rng.uniform(-0.03, 0.03, 2), rng.uniform(-0.3, 0.3)])
        q = solve_task(robot, pose, q)
        for i, (alpha, rel) in enumerate(law_of_cosines(pose), start=1):
            assert abs(_wrap(q[robot.model.joints[robot.joint_id(f"A{i}")].idx_q] - alpha)) < 1e-10
            assert abs(_wrap(q[robot.model.joints[robot.joint_id(f"B{i}")].idx_q] - rel)) < 1e-10
        jm = robot.model.joints[robot.joint_id("Pr")]
        assert abs(math.atan2(q[jm.idx_q + 1], q[jm.idx_q]) - pose[2]) < 1e-10


def test_example_inverse_dynamics_and_round_trip(example):
    robot = load_robot(example)
    t = np.linspace(0.0, 0.5, 101)
    w = 2 * np.pi / 0.5
    amp = np.array([0.02, 0.015, 0.2])
    x = amp * np.sin(w * t)[:, None]
    xd = amp * w * np.cos(w * t)[:, None]
    xdd = -amp * w * w * np.sin(w * t)[:, None]
    res = inverse_dynamics(robot, TaskTrajectory(t, x, xd, xdd, ("x", "y", "rz")), "non-redundant")
    assert res.tau.shape == (101, 3) and np.abs(res.tau).max() > 1e-3
    rt = round_trip(robot, res.motion, res.actuated, res.tau, res.loop_forces)
    assert rt.acceleration < 1e-8 and rt.loop_forces < 1e-8, rt
    # a limit the motion needs is broken: the error names the joint
    need = float(np.abs(res.tau[:, 2]).max())
    with pytest.raises(InfeasibleLimitsError, match="A3"):
        inverse_dynamics(robot, res.motion, "non-redundant",
                         limits={"A3": (-0.5 * need, 0.5 * need)})


# -- the URDF joint-type table -------------------------------------------------------------

def doc_joint_table() -> dict[str, tuple[str, int, int]]:
    """{URDF type: (Pinocchio joint text, nq, nv)} from the page's table."""
    text = DOC.read_text()
    table = text.split("### Supported URDF joint types", 1)[1].split("\n\n", 2)[1]
    out = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        out[cells[0].strip("`")] = (cells[1], int(cells[2]), int(cells[3]))
    return out


URDF_ONE = """<robot name="t"><link name="base"/>
  <link name="a"><inertial><mass value="1"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="j" type="{kind}"><parent link="base"/><child link="a"/>
    <axis xyz="{axis}"/><limit lower="-1" upper="1" effort="3" velocity="1"/></joint>
</robot>"""


def _names(cell: str) -> set[str]:
    """Joint model names of a table cell: ``JointModelRX/RY/RZ`` -> RX, RY, RZ."""
    out = set()
    for token in re.findall(r"JointModel[\w/]+", cell):
        first, *others = token.split("/")
        out |= {first} | {"JointModel" + o for o in others}
    return out


def test_joint_type_table_is_pinocchios():
    table = doc_joint_table()
    assert set(table) == {"revolute", "continuous", "prismatic", "floating", "planar", "fixed"}
    for kind, (text, nq, nv) in table.items():
        for axis in ("0 0 1", "0 1 0", "1 1 0"):
            model = pin.buildModelFromXML(URDF_ONE.format(kind=kind, axis=axis))
            if kind == "fixed":
                assert model.njoints == 1 and (nq, nv) == (0, 0)
                continue
            jm = model.joints[1]
            assert (jm.nq, jm.nv) == (nq, nv), kind
            assert jm.shortname() in _names(text), (kind, jm.shortname(), text)


# -- continuous joints and effort limits on a variant of the 5-bar --------------------------

def _five_bar_variant(tmp_path: Path, urdf_edit, yaml_edit=None) -> Path:
    folder = tmp_path / "variant"
    shutil.copytree(robots_dir() / "5bar", folder)
    urdf = folder / "robot.urdf"
    urdf.write_text(urdf_edit(urdf.read_text()))
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    spec.pop("analytic_ik")
    if yaml_edit:
        yaml_edit(spec)
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    return folder


def _continuous(text: str) -> str:
    for j in ("A1", "B2"):
        text = text.replace(f'name="{j}" type="revolute"', f'name="{j}" type="continuous"')
    return text


def test_continuous_joints_give_the_revolute_dynamics(tmp_path):
    """A1 (actuated) and B2 (passive) continuous: the same torques as the revolute 5-bar,
    with the working mode written as angles."""
    ref = load_robot("5bar")
    robot = load_robot(_five_bar_variant(tmp_path, _continuous))
    assert robot.model.joints[robot.joint_id("A1")].nq == 2
    motion = actuated_motion(ref, amplitude=0.05, samples=11)
    res_ref = inverse_dynamics(ref, motion, "non-redundant")
    # the same motion on the continuous model: map the coordinates
    joints = tuple(ref.joint_names)
    q = np.array([robot.with_joint_positions(pin.neutral(robot.model), joints,
                                             ref.joint_positions(qk, joints)) for qk in motion.q])
    moved = type(motion)(motion.t, motion.x, motion.x_dot, motion.x_ddot, q, motion.v, motion.a,
                         motion.det_A)
    res = inverse_dynamics(robot, moved, "non-redundant")
    np.testing.assert_allclose(res.tau, res_ref.tau, atol=1e-12 * np.abs(res_ref.tau).max())
    # forward kinematics from an actuated continuous angle, across the +-pi seam too
    qa = ref.joint_positions(start_configuration(ref), ("A1", "A2"))
    q_fk = solve_actuated(robot, qa, ("A1", "A2"), robot.working_mode().q_guess)
    np.testing.assert_allclose(robot.joint_positions(q_fk, ("A1", "A2")), qa, atol=1e-12)


@pytest.mark.parametrize("value,ok", [(2.16, True), ([math.cos(2.16), math.sin(2.16)], True),
                                      ([0.5, 0.5], False), ([1.0, 0.0, 0.0], False), ("x", False)])
def test_continuous_working_mode_values(tmp_path, value, ok):
    def edit(spec):
        spec["working_modes"]["default"]["configuration"]["A1"] = value
    folder = _five_bar_variant(tmp_path, _continuous, edit)
    if ok:
        robot = load_robot(folder)
        q = robot.working_mode().q_guess  # assembled from the guess by the loader
        assert abs(robot.joint_positions(q, ("A1",))[0] - 2.16) < 0.1
    else:
        with pytest.raises(RobotDescriptionError, match="joint 'A1' is continuous"):
            load_robot(folder)


def test_continuous_joints_in_analytic_ik_are_refused(tmp_path):
    folder = tmp_path / "v"
    shutil.copytree(robots_dir() / "5bar", folder)
    (folder / "robot.urdf").write_text(_continuous((folder / "robot.urdf").read_text()))
    spec = yaml.safe_load((folder / "robot.yaml").read_text())
    spec["working_modes"]["default"]["configuration"]["A1"] = 2.16
    spec["working_modes"]["default"]["configuration"]["B2"] = 1.6
    (folder / "robot.yaml").write_text(yaml.safe_dump(spec))
    with pytest.raises(RobotDescriptionError, match=r"analytic_ik: joint\(s\) \['A1', 'B2'\] are "
                                                    "continuous"):
        load_robot(folder)


def test_urdf_effort_limits_are_the_default(tmp_path):
    def efforts(text):  # A1: 0.3 N*m; A2: effort 0, URDF's "unspecified"
        text = re.sub(r'(<joint name="A1".*?effort=")[^"]*', r"\g<1>0.3", text, count=1, flags=re.S)
        return re.sub(r'(<joint name="A2".*?effort=")[^"]*', r"\g<1>0", text, count=1, flags=re.S)
    robot = load_robot(_five_bar_variant(tmp_path / "a", efforts))
    assert robot.limits == {"A1": (-0.3, 0.3)}  # effort 0: no limit
    robot = load_robot(_five_bar_variant(tmp_path / "b", efforts,
                                         lambda s: s.update(limits={"A1": {"lower": -0.1, "upper": 0.2}})))
    assert robot.limits == {"A1": (-0.1, 0.2)} and robot.meta["limit_sources"] == {"A1": "robot.yaml"}
    # the limit applies in inverse dynamics: a motion that needs more than 0.3 N*m fails
    motion = actuated_motion(robot, amplitude=0.05, samples=5)
    tau = inverse_dynamics(robot, motion, "non-redundant", limits={}).tau
    scale = float(np.abs(tau[:, 0]).max())
    with pytest.raises(InfeasibleLimitsError, match="A1"):
        inverse_dynamics(robot, motion, "non-redundant", limits={"A1": (-scale / 2, scale / 2)})


def test_built_in_robots_keep_their_torques_with_urdf_limits():
    """The paper's robots declare effort 1000 N*m in their URDF: the limits are now
    there, and (never reached) leave the distribution's torques exactly as without."""
    robot = load_robot("3rrr")
    assert robot.limits == {f"A{i}": (-1000.0, 1000.0) for i in (1, 2, 3)}
    motion = actuated_motion(robot, amplitude=0.05, samples=21)
    for objective in ("min-force", "min-norm", "min-power"):
        a = inverse_dynamics(robot, motion, objective).tau
        b = inverse_dynamics(robot, motion, objective, limits={}).tau
        assert np.array_equal(a, b), objective
