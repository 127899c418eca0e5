"""Joint friction (parallel_dyn/model/friction.py, robot.yaml ``friction``): read and
validated from robot.yaml, added to inverse dynamics (checked against the regressor's
friction columns and a virtual-power balance), taken by the controller, applied by our
simulator and MuJoCo (energy balance, the two engines against each other, inverse
dynamics replayed)."""
from __future__ import annotations

import dataclasses
import shutil
import warnings

import numpy as np
import pinocchio as pin
import pytest
import yaml

import parallel_dyn as pd
from parallel_dyn.errors import ParallelDynWarning, RobotDescriptionError
from parallel_dyn.identification.regressor import regressor
from parallel_dyn.importers.search_path import find_robot_folder
from parallel_dyn.model.friction import friction_from_values
from parallel_dyn.simulation.engine import ClosedLoopSimulator
from parallel_dyn.simulation.torques import TorqueFunction, TorqueTable

from test_identification import fourier_motion


def friction_values(robot, coulomb=True):
    """Viscous (and Coulomb) on every joint, an offset on the first actuator."""
    vals = {j: {"viscous": 0.01 * (k + 1)} for k, j in enumerate(robot.joint_names)}
    if coulomb:
        for k, j in enumerate(robot.joint_names):
            vals[j]["coulomb"] = 0.003 * (k + 1)
    vals[robot.actuation()[0]]["offset"] = 0.002
    return vals


@pytest.fixture(scope="module")
def fivebar():
    robot = pd.load_robot("5bar")
    fr = friction_from_values(robot.model, friction_values(robot))
    return robot, dataclasses.replace(robot, friction=fr)


def folder_with(tmp_path, friction):
    src = find_robot_folder("5bar")
    dest = tmp_path / "fb"
    shutil.copytree(src, dest)
    spec = yaml.safe_load((dest / "robot.yaml").read_text())
    spec["friction"] = friction
    (dest / "robot.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    return dest


def test_robot_yaml_friction_is_read(tmp_path):
    robot = pd.load_robot("5bar")
    vals = friction_values(robot)
    r = pd.load_robot(str(folder_with(tmp_path, vals)))
    fr = r.friction
    assert fr.joints == tuple(robot.joint_names)
    assert list(fr.viscous) == [vals[j]["viscous"] for j in fr.joints]
    assert list(fr.coulomb) == [vals[j]["coulomb"] for j in fr.joints]
    assert fr.offset[0] == 0.002 and not fr.offset[1:].any()
    assert fr.to_spec() == vals
    assert robot.friction is None  # the catalog's has none


@pytest.mark.parametrize("friction, words", [
    ({"nope": {"viscous": 0.1}}, "unknown joint 'nope'"),
    ({"A1": {"viscous": -0.1}}, "friction dissipates"),
    ({"A1": {"coulomb": "high"}}, "coulomb must be a finite number"),
    ({"A1": {"viscous": float("nan")}}, "viscous must be a finite number"),
    ({"A1": {"damping": 0.1}}, "unknown key(s) ['damping']"),
    ({"B1": {"offset": 0.1}}, "an offset is for an actuated joint"),
    ([0.1, 0.2], "'friction' must map joint names"),
    ({"A1": 0.1}, "expected a mapping of viscous, coulomb, offset"),
])
def test_bad_friction_is_refused_with_what_is_wrong(tmp_path, friction, words):
    folder = folder_with(tmp_path, friction)
    with pytest.raises(RobotDescriptionError) as exc:
        pd.load_robot(str(folder))
    assert words in str(exc.value)
    from parallel_dyn.cli import main
    assert main(["check", str(folder)]) != 0


def test_inverse_dynamics_friction_is_the_regressors_and_balances_power(fivebar):
    robot, rf = fivebar
    motion = fourier_motion(robot, 3, 60)
    r0 = pd.inverse_dynamics(robot, motion, "non-redundant")
    r1 = pd.inverse_dynamics(rf, motion, "non-redundant")
    # the regressor's friction columns times the same values, through N
    reg = regressor(robot, motion, r1.actuated)
    theta = np.zeros(reg.p)
    index = {n: k for k, n in enumerate(reg.names)}
    for j, e in friction_values(robot).items():
        for key, prefix in (("viscous", "fv_"), ("coulomb", "fc_"), ("offset", "off_")):
            if key in e:
                theta[index[prefix + j]] = e[key]
    dtau = np.linalg.solve(reg.N, (reg.W @ theta)[..., None])[..., 0]
    assert np.abs(dtau).max() > 1e-2
    assert np.abs(r1.tau - r0.tau - dtau).max() <= 1e-12 * np.abs(r1.tau).max()
    # virtual power: the actuators' extra power is the friction power of every joint
    extra = np.sum((r1.tau - r0.tau) * r1.dynamics.actuated_rates, axis=1)
    assert np.abs(extra - rf.friction.power(motion.v)).max() <= 1e-12 * np.abs(extra).max()
    # the loop forces balance the tree with friction: S^T tau + K^T lam = rnea + f
    k = 7
    q, v, a = motion.q[k], motion.v[k], motion.a[k]
    from parallel_dyn.kinematics.solvers import constraint_jacobian
    lhs = rf.selection(r1.actuated).T @ r1.tau[k] + constraint_jacobian(rf, q).T @ r1.loop_forces[k]
    rhs = pin.rnea(rf.model, rf.data, q, v, a) + rf.friction.generalized_forces(v)
    assert np.abs(lhs - rhs).max() <= 1e-10 * np.abs(rhs).max()


def test_controller_takes_friction_on_the_python_path(fivebar):
    robot, rf = fivebar
    motion = fourier_motion(robot, 4, 12)
    batch = pd.inverse_dynamics(rf, motion, "non-redundant")
    from parallel_dyn.dynamics import controller as ctl_mod
    ctl_mod._FRICTION_NOTED.discard(rf.name)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        ctl = pd.InverseDynamicsController(rf, "non-redundant")
        ctl2 = pd.InverseDynamicsController(rf, "non-redundant")
    said = [w for w in seen if issubclass(w.category, ParallelDynWarning)]
    assert ctl.backend == ctl2.backend == "python"
    from parallel_dyn import kernels
    if kernels.BACKEND == "compiled":
        assert len(said) == 1 and "friction" in str(said[0].message)  # said once
    for k in range(len(motion.t)):
        tau, _ = ctl.from_joints(motion.q[k], motion.v[k], motion.a[k])
        assert np.abs(tau - batch.tau[k]).max() <= 1e-10 * np.abs(batch.tau).max()


def energy(robot, q, v):
    d = robot.model.createData()
    return np.array([pin.computeKineticEnergy(robot.model, d, qk, vk)
                     + pin.computePotentialEnergy(robot.model, d, qk) for qk, vk in zip(q, v)])


def trapezoid(t, y):
    return np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])


def test_simulation_with_friction_balances_energy(fivebar):
    """Viscous and Coulomb friction and a constant torque (above the Coulomb levels: the
    joints do not stick, where the sign's chattering would break a discrete balance):
    the change of mechanical energy is the actuators' work minus the friction's
    dissipated work."""
    robot, rf = fivebar
    motion = fourier_motion(robot, 5, 40)
    q0, v0 = motion.q[0], motion.v[0]
    joints = rf.actuation()
    tau_c = np.array([0.05, -0.03])
    torques = TorqueFunction(lambda t: tau_c, joints)
    t_out = np.linspace(0, 0.5, 2001)
    sim = ClosedLoopSimulator(rf, joints)
    res = sim.run(torques, q0, v0, t_end=0.5, dt=t_out[1], t_out=t_out)
    assert sim.last_loop == "python"
    E = energy(rf, res.q, res.v)
    iv = [rf.v_index(j) for j in joints]
    work = trapezoid(res.t, res.v[:, iv] @ tau_c)
    lost = trapezoid(res.t, rf.friction.power(res.v))
    assert lost[-1] > 0.2 * (E[0] + abs(work[-1]))  # friction matters here
    gap = E - E[0] - (work - lost)
    assert np.abs(gap).max() <= 1e-5 * lost[-1]
    # without friction the same run conserves energy: the balance can tell them apart
    bare = ClosedLoopSimulator(robot, joints).run(torques, q0, v0, t_end=0.5, dt=t_out[1],
                                                  t_out=t_out)
    gap0 = energy(robot, bare.q, bare.v) - E[0] - trapezoid(bare.t, bare.v[:, iv] @ tau_c)
    assert np.abs(gap0).max() <= 1e-5 * lost[-1]
    assert np.abs(E[-1] - energy(robot, bare.q[-1:], bare.v[-1:])[0]) > 0.1 * lost[-1]


def test_simulated_inverse_dynamics_with_friction_tracks_the_motion(fivebar):
    """The torques of inverse dynamics with (viscous) friction and offsets, replayed in
    our simulator and in MuJoCo, follow the planned motion: both engines apply the
    friction inverse dynamics compensates, with the opposite sign."""
    robot, _ = fivebar
    rf = dataclasses.replace(robot, friction=friction_from_values(
        robot.model, friction_values(robot, coulomb=False)))
    motion = fourier_motion(robot, 6, 401)
    sl = slice(0, 201)  # half a period
    ident = pd.inverse_dynamics(rf, motion, "non-redundant")
    table = TorqueTable(motion.t[sl], ident.tau[sl], ident.actuated)
    ours = pd.simulate(rf, table, q0=motion.q[0], v0=motion.v[0], dt=motion.t[1] / 4,
                       t_out=motion.t[sl])
    scale = np.abs(motion.q[sl] - motion.q[0]).max()
    err = np.abs(ours.q - motion.q[sl]).max()
    bare = pd.simulate(robot, table, q0=motion.q[0], v0=motion.v[0], dt=motion.t[1] / 4,
                       t_out=motion.t[sl])
    err_bare = np.abs(bare.q - motion.q[sl]).max()
    assert err <= 1e-6 * scale and err_bare > 100 * err
    pytest.importorskip("mujoco")
    mj = pd.simulate(rf, table, q0=motion.q[0], v0=motion.v[0], engine="mujoco",
                     dt=motion.t[1] / 4, t_out=motion.t[sl])
    assert np.abs(mj.q - ours.q).max() <= 1e-4 * scale
    assert np.abs(mj.q - ours.q).max() < 0.1 * err_bare


def test_identified_folder_of_a_robot_without_urdf_says_what_is_written(tmp_path):
    """An MJCF robot folder (its robot.yaml names no URDF: ``mjcf: robot.xml``, the 5-bar
    exported by the CLI): robot/ is not written, and the message names the format and
    says where the result is instead."""
    pytest.importorskip("mujoco")
    from parallel_dyn import cli
    from parallel_dyn.errors import IdentificationError
    from parallel_dyn.identification.regressor import standard_parameters
    from parallel_dyn.identification.robot_folder import write_robot_folder
    folder = tmp_path / "five_bar_mjcf"
    folder.mkdir()
    assert cli.main(["export-mjcf", "5bar", "-o", str(folder / "robot.xml")]) == 0
    (folder / "robot.yaml").write_text("mjcf: robot.xml\n")
    robot = pd.load_robot(folder)
    target = tmp_path / "robot_out"
    with pytest.raises(IdentificationError) as exc:
        write_robot_folder(robot, standard_parameters(robot), target)
    text = str(exc.value)
    assert "mjcf robot" in text and "parameters.csv" in text and "friction.csv" in text
    assert not target.exists()


def test_mujoco_terms_include_the_friction(fivebar):
    """MuJoCo's closed-loop terms (verify's check) of a robot with friction equal our
    RNEA plus friction."""
    pytest.importorskip("mujoco")
    from parallel_dyn.simulation.mujoco_engine import MujocoSimulator, mujoco_closed_loop_terms
    robot, rf = fivebar
    motion = fourier_motion(robot, 7, 10)
    sim = MujocoSimulator(rf)
    k = 4
    q, v, a = motion.q[k], motion.v[k], motion.a[k]
    b, _, _ = mujoco_closed_loop_terms(sim, q, v, a)
    ours = pin.rnea(rf.model, rf.data, q, v, a) + rf.friction.generalized_forces(v)
    assert np.abs(b - ours).max() <= 1e-8 * np.abs(ours).max()
    assert np.abs(rf.friction.generalized_forces(v)).max() > 1e-3 * np.abs(ours).max()
