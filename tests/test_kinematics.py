"""Kinematics: generic solver vs the paper's closed form; every derivative vs finite differences."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.model.generators.planar import PAPER_PIVOTS
from parallel_dyn.trajectories.base import reference_spiral


def paper_ik(P, sign=(1, 1, 1), l=0.244):
    """Eqs (5)-(6) of the paper, written out here independently of the library."""
    alpha, beta = [], []
    for (xa, ya), s in zip(PAPER_PIVOTS, sign):
        d = math.hypot(P[0] - xa, P[1] - ya)
        a = math.atan2(P[1] - ya, P[0] - xa) + s * math.acos(d / (2 * l))
        b = math.atan2(P[1] - ya - l * math.sin(a), P[0] - xa - l * math.cos(a))
        alpha.append(a)
        beta.append(b)
    return np.array(alpha), np.array(beta)


def chain_angles(robot, q):
    """(alpha, beta) of the 3-RRR from a configuration: beta = alpha + q_B."""
    a = np.array([q[robot.model.joints[robot.joint_id(f"A{i}")].idx_q] for i in (1, 2, 3)])
    b = np.array([q[robot.model.joints[robot.joint_id(f"B{i}")].idx_q] for i in (1, 2, 3)])
    return a, a + b


def wrap(x):
    return np.arctan2(np.sin(x), np.cos(x))


def test_working_mode_is_the_papers(rrr):
    # docs/paper-study.md: alpha = (-36.31, 203.82, 83.70) deg, beta = (-143.69, 96.30, -23.82) deg
    q = rrr.working_mode().q_guess
    a, b = chain_angles(rrr, q)
    assert np.allclose(np.degrees(wrap(a)), wrap(np.radians([-36.31, 203.82, 83.70])) * 180 / np.pi, atol=0.01)
    assert np.allclose(np.degrees(wrap(b)), [-143.69, 96.30, -23.82], atol=0.01)
    assert np.linalg.norm(kin.loop_residual(rrr, q)) < 1e-10


def test_generic_solver_matches_closed_form_along_spiral(rrr, spiral):
    motion = kin.track(rrr, spiral, analytic=False)  # generic Newton only
    for k in range(0, len(spiral.t), 10):
        a, b = chain_angles(rrr, motion.q[k])
        ea, eb = paper_ik(spiral.x[k])
        assert np.abs(wrap(a - ea)).max() < 1e-10
        assert np.abs(wrap(b - eb)).max() < 1e-10
        # eq (1) closes every chain at P: A_i + l1 (cos a, sin a) + l2 (cos b, sin b) = P
        for (xa, ya), ai, bi in zip(PAPER_PIVOTS, a, b):
            tip = np.array([xa + 0.244 * (np.cos(ai) + np.cos(bi)),
                            ya + 0.244 * (np.sin(ai) + np.sin(bi))])
            assert np.abs(tip - spiral.x[k]).max() < 1e-12


def test_forward_kinematics_from_actuators_recovers_the_task_point(rrr, spiral):
    motion = kin.track(rrr, spiral)
    k = 60
    joints = rrr.actuation("non_redundant")
    iq = [rrr.model.joints[rrr.joint_id(j)].idx_q for j in joints]
    q = kin.solve_actuated(rrr, motion.q[k][iq], joints, rrr.working_mode().q_guess)
    kin.update_kinematics(rrr, q)
    assert np.abs(rrr.task.value(rrr.data) - spiral.x[k]).max() < 1e-10
    # velocities and accelerations from the actuated joints reproduce the task ones
    iv = [rrr.v_index(j) for j in joints]
    v = kin.velocity_from_actuated(rrr, q, joints, motion.v[k][iv])
    a = kin.acceleration_from_actuated(rrr, q, v, joints, motion.a[k][iv])
    assert np.allclose(v, motion.v[k], rtol=0, atol=1e-9 * np.abs(motion.v[k]).max())
    assert np.allclose(a, motion.a[k], rtol=0, atol=1e-8 * np.abs(motion.a[k]).max())


@pytest.mark.parametrize("robot_name", ["3rrr", "5bar"])
def test_joint_rates_and_accelerations_match_finite_differences(robot_name, rrr, fivebar):
    from conftest import circle
    if robot_name == "3rrr":
        robot, traj_fn = rrr, lambda t: reference_spiral(t=t)
    else:
        robot = fivebar
        traj_fn = lambda t: circle(fivebar.working_mode().task, 0.03, t=t)  # noqa: E731
    h = 1e-6
    for tk in (0.13, 0.31):
        m0 = kin.track(robot, traj_fn(np.array([tk])))
        mp = kin.track(robot, traj_fn(np.array([tk + h])))
        mm = kin.track(robot, traj_fn(np.array([tk - h])))
        v_fd = pin.difference(robot.model, mm.q[0], mp.q[0]) / (2 * h)
        a_fd = (mp.v[0] - mm.v[0]) / (2 * h)
        # central differences: error O(h^2 * third derivative) ~ 1e-12 * 1e3 relative
        assert np.abs(v_fd - m0.v[0]).max() < 1e-6 * np.abs(m0.v[0]).max()
        assert np.abs(a_fd - m0.a[0]).max() < 1e-5 * np.abs(m0.a[0]).max()


def test_working_mode_is_kept_by_continuation(rrr):
    # a path that stays in the workspace keeps the chains' branch: sin(beta - alpha) keeps its sign
    traj = reference_spiral(61)
    motion = kin.track(rrr, traj, analytic=False)
    a, b = zip(*(chain_angles(rrr, q) for q in motion.q))
    s = np.sign(np.sin(np.array(b) - np.array(a)))
    assert np.all(s == s[0])
    assert np.all(np.sign(motion.det_A) == np.sign(motion.det_A[0]))
