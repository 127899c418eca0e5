"""Inverse dynamics checked against Pinocchio's own constrained forward dynamics and energy."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.dynamics.distribution import OBJECTIVES
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import reference_spiral


def pinocchio_constraints(robot):
    """Pinocchio's own RigidConstraintModels for the robot's loops (3D for point-like)."""
    model = robot.model
    cms = pin.StdVec_RigidConstraintModel()
    for c in robot.loops.closures:
        ctype = pin.ContactType.CONTACT_6D if c.kind == "frame" else pin.ContactType.CONTACT_3D
        fa, fb = model.frames[c.frame_a_id], model.frames[c.frame_b_id]
        cms.append(pin.RigidConstraintModel(ctype, model, fa.parentJoint, fa.placement,
                                            fb.parentJoint, fb.placement,
                                            pin.ReferenceFrame.LOCAL))
    cds = pin.StdVec_RigidConstraintData()
    for cm in cms:
        cds.append(cm.createData())
    return cms, cds


@pytest.fixture(scope="module")
def motions(rrr, fivebar, spiral, fivebar_circle):
    return {"3rrr": (rrr, kin.track(rrr, spiral)),
            "5bar": (fivebar, kin.track(fivebar, fivebar_circle))}


@pytest.mark.parametrize("robot_name", ["3rrr", "5bar"])
@pytest.mark.parametrize("objective", OBJECTIVES)
def test_round_trip_through_pinocchio_constraint_dynamics(motions, robot_name, objective):
    """Torques of every mode, fed to Pinocchio's constraintDynamics (its own loop
    Jacobians and drifts), reproduce the planned accelerations."""
    robot, motion = motions[robot_name]
    res = inverse_dynamics(robot, motion, objective)
    model = robot.model
    data = model.createData()
    cms, cds = pinocchio_constraints(robot)
    pin.initConstraintDynamics(model, data, cms, cds)
    settings = pin.ProximalSettings(1e-14, 1e-12, 50)
    S = robot.selection(res.actuated)
    worst = 0.0
    for k in range(0, len(motion.t), 7):
        q, v, a = motion.q[k], motion.v[k], motion.a[k]
        tau_tree = S.T @ res.tau[k]
        a_fd = pin.constraintDynamics(model, data, q, v, tau_tree, cms, cds, settings)
        worst = max(worst, np.linalg.norm(a_fd - a) / max(np.linalg.norm(a), 1e-12))
    # 1e-8: the bound; the proximal solver's mu = 1e-12 and the QP's 1e-12
    # equality tolerance are far below it
    assert worst < 1e-8, worst


@pytest.mark.parametrize("objective", ["non-redundant", "min-force"])
def test_round_trip_with_our_constraint_jacobian(motions, objective):
    """The same with pin.forwardDynamics on our full-row-rank planar closures."""
    robot, motion = motions["3rrr"]
    res = inverse_dynamics(robot, motion, objective)
    model, data = robot.model, robot.model.createData()
    S = robot.selection(res.actuated)
    for k in range(3, len(motion.t), 11):
        q, v = motion.q[k], motion.v[k]
        kin.update_kinematics(robot, q)
        K = robot.loops.jacobian(model, robot.data)
        gamma, _ = kin.acceleration_drift(robot, q, v)
        a = pin.forwardDynamics(model, data, q, v, S.T @ res.tau[k], K, gamma, 0.0)
        assert np.linalg.norm(a - motion.a[k]) < 1e-9 * np.linalg.norm(motion.a[k])


def test_virtual_power_equals_rate_of_kinetic_energy(rrr):
    """sum tau_i alphadot_i = dT/dt (gravity does no work in the horizontal plane).

    dT/dt by central differences of T at t +- h on the analytic spiral: an
    independent route through the mass matrix instead of RNEA and the loops."""
    t = np.linspace(0.02, 0.48, 24)
    h = 1e-5
    res = inverse_dynamics(rrr, reference_spiral(t=t), "min-force")
    power = np.sum(res.tau * res.dynamics.actuated_rates, axis=1)

    def kinetic(tt):
        m = kin.track(rrr, reference_spiral(t=tt))
        return np.array([pin.computeKineticEnergy(rrr.model, rrr.data, q, v)
                         for q, v in zip(m.q, m.v)])

    dT = (kinetic(t + h) - kinetic(t - h)) / (2 * h)
    assert np.abs(power - dT).max() < 1e-6 * np.abs(power).max()


def test_joint_wrenches_carry_the_actuator_torques_and_nothing_on_passive_axes(motions):
    robot, motion = motions["3rrr"]
    res = inverse_dynamics(robot, motion, "min-force", wrench_joints="all")
    w = res.joint_wrenches
    for name in robot.joint_names:
        j = res.dynamics.joint_index(name)
        if name in ("Px", "Py"):
            axis_force = w[:, j, 0 if name == "Px" else 1]
            expected = np.zeros(len(motion.t))
        else:  # revolute about world z: moment z about the joint origin
            axis_force = w[:, j, 5]
            expected = res.tau_for([name])[:, 0]
        assert np.abs(axis_force - expected).max() < 1e-10


def test_passive_joint_force_balances_the_distal_link(motions):
    """Newton's law on each distal link: F_B + (loop force on the link) = m * a_com (paper eq 26)."""
    robot, motion = motions["3rrr"]
    res = inverse_dynamics(robot, motion, "min-power")
    model, data = robot.model, robot.model.createData()
    for k in range(0, len(motion.t), 15):
        pin.forwardKinematics(model, data, motion.q[k], motion.v[k], motion.a[k])
        lam = res.loop_forces[k]
        for i, c in enumerate(robot.loops.closures, start=1):
            j = robot.joint_id(f"B{i}")
            inertia = model.inertias[j]
            R = data.oMi[j].rotation
            # classical acceleration of the centre of mass, world axes
            a_com = R @ (data.a[j].linear + np.cross(data.a[j].angular, inertia.lever)
                         + np.cross(data.v[j].angular, data.v[j].linear
                                    + np.cross(data.v[j].angular, inertia.lever)))
            F_B = res.joint_force(f"B{i}")[k]
            F_loop = c.wrench_map(robot.data)[:3] @ lam[robot.loops.slices[i - 1]]
            assert np.allclose(F_B + F_loop, inertia.mass * a_com, atol=1e-10)
