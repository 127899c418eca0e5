"""MJCF both ways: ``parallel-dyn export-mjcf``, and export -> import -> the same dynamics.

For every catalog robot, the exported MJCF loads back through the MJCF importer (its own
reduction: connects and welds become cuts again) and the inverse dynamics of the same
joint motion give the same torques (1e-9 relative; measured below 1e-12). Joints of a
MuJoCo body with several joints (the export merges massless bodies into their child)
come back as one Pinocchio composite joint whose coordinates are theirs, in order
(``robot.meta['mjcf']['composite_joints']``). Spherical joints go out as ball joints and
Gepetto subspace closures as the full connect or weld (a revolute cut: two connects on
its axis), whose rows span the same space as the closure's at the start configuration.
"""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest

from conftest import require_thirdparty, thirdparty_param, thirdparty_robot
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.errors import RobotDescriptionError
from parallel_dyn.importers import entries, load_entry
from parallel_dyn.importers.mjcf import load_mjcf
from parallel_dyn.kinematics.solvers import KinematicTrajectory, update_kinematics
from parallel_dyn.simulation.mjcf_export import export_mjcf
from parallel_dyn.studies.checks import actuated_motion, start_configuration

mujoco = pytest.importorskip("mujoco")

NAMES = [e.name for e in entries() if e.name != "gepetto/kangaroo_like"]  # it does not load
PARAMS = [thirdparty_param(n, True, "") if n.startswith(("cassie", "gepetto/")) else n
          for n in NAMES]


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


def _load(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_entry(name)


def _slices(robot, name):
    jm = robot.model.joints[robot.joint_id(name)]
    return slice(jm.idx_q, jm.idx_q + jm.nq), slice(jm.idx_v, jm.idx_v + jm.nv)


def _same_motion(A, B, motion) -> KinematicTrajectory:
    """A's joint motion in B's coordinates (composite joints: their parts concatenated)."""
    comp = B.meta["mjcf"]["composite_joints"]
    n = len(motion.t)
    q, v, a = np.zeros((n, B.model.nq)), np.zeros((n, B.model.nv)), np.zeros((n, B.model.nv))
    for name in B.joint_names:
        sq, sv = _slices(B, name)
        parts = comp.get(name, [name])
        q[:, sq] = np.hstack([motion.q[:, _slices(A, p)[0]] for p in parts])
        v[:, sv] = np.hstack([motion.v[:, _slices(A, p)[1]] for p in parts])
        a[:, sv] = np.hstack([motion.a[:, _slices(A, p)[1]] for p in parts])
    return KinematicTrajectory(motion.t, motion.x, motion.x_dot, motion.x_ddot, q, v, a,
                               motion.det_A)


@pytest.mark.parametrize("name", PARAMS)
def test_export_then_import_gives_the_same_torques(name, tmp_path):
    A = _load(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        B = load_mjcf(export_mjcf(A).write(tmp_path / "robot.xml"))
    comp = B.meta["mjcf"]["composite_joints"]
    assert [p for j in B.joint_names for p in comp.get(j, [j])] == A.joint_names
    motion = actuated_motion(A, amplitude=0.03, samples=9)
    set_name = A.actuation_name("non_redundant")
    tau = inverse_dynamics(A, motion, "non-redundant", actuation=set_name).tau
    B = dataclasses.replace(B, actuation_sets={"same": A.actuation(set_name)})
    tau_b = inverse_dynamics(B, _same_motion(A, B, motion), "non-redundant", actuation="same").tau
    assert np.abs(tau_b - tau).max() <= 1e-9 * np.abs(tau).max()


@pytest.mark.parametrize("name", [thirdparty_robot(n)
                                  for n in ("gepetto/robot_delta", "gepetto/talos_like", "cassie")])
def test_subspace_closures_and_ball_joints_in_mujoco(name):
    """The equalities span the closures' rows at the start configuration (MuJoCo's
    equality Jacobian, mapped to Pinocchio's velocities, has K's null space), ball joints
    carry the spherical joints, and MuJoCo's dynamics balance our torques."""
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    from parallel_dyn.studies.verify import mujoco_id_agreement
    robot = _load(name)
    sim = MujocoSimulator(robot)
    m, d = sim.model, sim.data
    spherical = [j for j in robot.joint_names
                 if robot.model.joints[robot.joint_id(j)].shortname() == "JointModelSpherical"]
    for j in spherical:
        assert m.jnt_type[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] == mujoco.mjtJoint.mjJNT_BALL
    q = start_configuration(robot)
    sim.set_state(q, np.zeros(robot.model.nv))
    mujoco.mj_forward(m, d)
    rows = np.asarray(d.efc_type) == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    J = np.asarray(d.efc_J).reshape(d.nefc, m.nv)[rows] @ sim.velocity_map(q, np.zeros(robot.model.nv))[0]
    update_kinematics(robot, q)
    K = robot.loops.jacobian(robot.model, robot.data)

    def rank(M):
        s = np.linalg.svd(M, compute_uv=False)
        return int(np.sum(s > 1e-8 * s[0]))
    assert rank(J) == rank(K) == rank(np.vstack([K, J])) == K.shape[0]
    res = inverse_dynamics(robot, actuated_motion(robot, amplitude=0.03, samples=9), "non-redundant")
    check = mujoco_id_agreement(robot, res, samples=3)
    assert check["relative_residual_max"] <= 1e-6 and check["tree_terms_relative_max"] <= 1e-10


def test_cli_export_mjcf(tmp_path):
    out = tmp_path / "delta.xml"
    r = cli("export-mjcf", "delta", "-o", out, "--json")
    assert r.returncode == 0, r.stderr
    assert '"equality"' in r.stdout and out.read_text().startswith("<mujoco")
    r = cli("check", out, "--no-physics")
    assert r.returncode == 0, r.stderr
    for args, text in [(("-o", tmp_path / "x.txt"), "must end in .xml"),
                       (("-o", tmp_path / "no" / "x.xml"), "does not exist"),
                       (("-o", out, "--force", "--actuation", "nope"),
                        "unknown actuation set 'nope'")]:
        r = cli("export-mjcf", "delta", *args)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, r.stderr


BAD_TWO_BODIES = """<mujoco><compiler inertiafromgeom="false"/><worldbody>
  <body name="a"><joint name="j1" type="hinge"/></body>
  <body name="b"><joint name="j2" type="hinge"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/></body>
</worldbody></mujoco>"""


def test_import_errors_name_the_file_not_a_temporary_copy(tmp_path):
    """Two top-level bodies are wrapped in a temporary copy for Pinocchio's parser; its
    error (body 'a' has no inertia) must name the user's file."""
    path = tmp_path / "two.xml"
    path.write_text(BAD_TWO_BODIES)
    with pytest.raises(RobotDescriptionError) as exc:
        load_mjcf(path)
    text = str(exc.value)
    assert str(path) in text and ".two." not in text, text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.xml"]  # the copy is gone
    r = cli("check", path)
    assert r.returncode == 3 and ".two." not in r.stderr and "Traceback" not in r.stderr


def test_exported_state_maps_round_trip_with_ball_joints():
    """A Pinocchio state through MuJoCo's qpos/qvel and back (quaternion orders differ)."""
    require_thirdparty("gepetto/talos_like")
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator
    robot = _load("gepetto/talos_like")
    sim = MujocoSimulator(robot)
    rng = np.random.default_rng(0)
    q = pin.randomConfiguration(robot.model, -np.ones(robot.model.nq), np.ones(robot.model.nq))
    v = rng.standard_normal(robot.model.nv)
    sim.set_state(q, v)
    q2, v2 = sim.get_state()
    assert np.abs(pin.difference(robot.model, q, q2)).max() < 1e-12
    assert np.abs(v2 - v).max() < 1e-12
