"""Property-based tests (hypothesis) over random reachable configurations, random
trajectories and randomly generated robots of every generator family (issue 9, part 8).

Each property is checked against something the code under test does not compute
itself:

- loop residual: phi(q) = 0 after assembly, K v = 0 and K a + gamma = 0 for the
  joint motion (the loop equations themselves);
- virtual power: tau . alpha_dot = b . v, the power of the actuators equals the power
  of the tree's Newton-Euler terms b = rnea(q, v, a), since K v = 0 (a balance the
  inverse dynamics never forms);
- round trip: Pinocchio's constrained forward dynamics under the torques gives back
  the accelerations and the loop forces;
- KKT optimality: the minimum-norm torques are pinv(N) r (the closed-form minimiser);
- fast vs reference path: the closed-form IK predictor and the generic Newton give
  the same joint motion.

Hypothesis runs derandomized (the same examples in every run) so CI is reproducible.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from parallel_dyn.dynamics.pipeline import inverse_dynamics  # noqa: E402
from parallel_dyn.errors import AssemblyError, ParallelDynError, SingularityError  # noqa: E402
from parallel_dyn.studies.checks import actuated_motion, round_trip  # noqa: E402
from parallel_dyn.importers.native import load_robot  # noqa: E402
from parallel_dyn.kinematics.solvers import (KinematicTrajectory, acceleration_drift,  # noqa: E402
                                             acceleration_from_actuated, constraint_jacobian,
                                             loop_residual, solve_actuated, track,
                                             velocity_from_actuated)
from parallel_dyn.trajectories.base import TaskTrajectory  # noqa: E402

PROFILE = settings(max_examples=12, deadline=None, derandomize=True,
                   suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                          HealthCheck.function_scoped_fixture])

ROBOTS = {name: load_robot(name) for name in ("3rrr", "5bar", "3rrr_platform", "delta")}


def virtual_power_gap(robot, motion, res) -> float:
    """max_k |tau . alpha_dot - b . v| / (|tau| |alpha_dot| + |b| |v|), b = rnea(q, v, a)."""
    model, data = robot.model, robot.model.createData()
    iv = [robot.v_index(j) for j in res.actuated]
    worst = 0.0
    for k in range(len(motion.t)):
        q, v, a = motion.q[k], motion.v[k], motion.a[k]
        b = pin.rnea(model, data, q, v, a)
        p_act = float(res.tau[k] @ v[iv])
        p_tree = float(b @ v)
        scale = np.linalg.norm(res.tau[k]) * np.linalg.norm(v[iv]) + np.linalg.norm(b) * \
            np.linalg.norm(v) + 1e-300
        worst = max(worst, abs(p_act - p_tree) / scale)
    return worst


def one_sample_motion(robot, q, v, a) -> KinematicTrajectory:
    """A one-sample joint motion with its task coordinates (for inverse_dynamics)."""
    from parallel_dyn.kinematics.solvers import update_kinematics, update_motion
    model = robot.model
    update_motion(robot, q, v)
    drift = robot.task.drift(model, robot.data)
    update_kinematics(robot, q)
    J = robot.task.jacobian(model, robot.data)
    x = robot.task.value(robot.data)
    return KinematicTrajectory(np.array([0.0]), x[None], (J @ v)[None], (J @ a + drift)[None],
                               q[None], v[None], a[None], np.array([np.nan]))


@pytest.mark.parametrize("name", list(ROBOTS))
@PROFILE
@given(data=st.data())
def test_random_reachable_configurations(name, data):
    """Random actuated positions (within 0.15 rad or m of the working mode), rates and
    accelerations: the closed configuration, its loop equations, the virtual power and
    the round trip through forward dynamics."""
    robot = ROBOTS[name]
    joints = robot.actuation(robot.actuation_name("non_redundant"))
    n = len(joints)
    d = np.array(data.draw(st.lists(st.floats(-0.15, 0.15), min_size=n, max_size=n)))
    va = np.array(data.draw(st.lists(st.floats(-2.0, 2.0), min_size=n, max_size=n)))
    aa = np.array(data.draw(st.lists(st.floats(-5.0, 5.0), min_size=n, max_size=n)))
    q0 = robot.working_mode().q_guess
    iq = [robot.model.joints[robot.joint_id(j)].idx_q for j in joints]
    try:
        q = solve_actuated(robot, q0[iq] + d, joints, q0)
    except AssemblyError:
        assume(False)  # outside the reachable set of this branch
    v = velocity_from_actuated(robot, q, joints, va)
    a = acceleration_from_actuated(robot, q, v, joints, aa)
    K = constraint_jacobian(robot, q)
    gamma, _ = acceleration_drift(robot, q, v)
    assert np.abs(loop_residual(robot, q)).max() < 1e-10
    assert np.abs(K @ v).max() < 1e-9 * (1 + np.abs(v).max())
    assert np.abs(K @ a + gamma).max() < 1e-8 * (1 + np.abs(a).max() + np.abs(v).max() ** 2)
    motion = one_sample_motion(robot, q, v, a)
    try:
        res = inverse_dynamics(robot, motion, "non-redundant")
    except SingularityError:
        assume(False)  # a random configuration may be singular for the set
    assert virtual_power_gap(robot, motion, res) < 1e-9
    # round trip: M a + h = S^T tau + K^T lam, K a + gamma = 0 solved by Pinocchio
    S = robot.selection(res.actuated)
    data_fd = robot.model.createData()
    a_fd = pin.forwardDynamics(robot.model, data_fd, q, v, S.T @ res.tau[0], K, gamma, 0.0)
    np.testing.assert_allclose(a_fd, a, atol=1e-8 * (1 + np.abs(a).max()))
    lam = res.loop_forces[0]
    np.testing.assert_allclose(data_fd.lambda_c, lam, atol=1e-7 * (1 + np.abs(lam).max()))


def circle(center, radius, n, duration, phase) -> TaskTrajectory:
    t = np.linspace(0.0, duration, n)
    u = t / duration
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    th = phase + 2 * np.pi * s
    c, sn = np.cos(th), np.sin(th)
    x = np.column_stack([center[0] + radius * (c - np.cos(phase)), center[1] + radius * (sn - np.sin(phase))])
    d1 = radius * 2 * np.pi * np.column_stack([-sn, c])
    d2 = radius * (2 * np.pi) ** 2 * np.column_stack([-c, -sn])
    return TaskTrajectory(t, x, d1 * ds[:, None], d2 * (ds**2)[:, None] + d1 * dds[:, None])


@PROFILE
@given(cx=st.floats(-0.03, 0.03), cy=st.floats(-0.03, 0.03), radius=st.floats(0.002, 0.03),
       n=st.integers(8, 40), duration=st.floats(0.2, 1.0), phase=st.floats(0.0, 6.28))
def test_random_trajectories_on_the_3rrr(cx, cy, radius, n, duration, phase):
    """Random circles near the paper's start: loop residual and rates along the path,
    the fast (closed-form) and reference (Newton) kinematics agree, virtual power,
    and the minimum-norm torques are the KKT minimiser pinv(N) r."""
    robot = ROBOTS["3rrr"]
    traj = circle(np.array([cx, cy]), radius, n, duration, phase)
    try:
        fast = track(robot, traj)
        ref = track(robot, traj, analytic=False)
        res = inverse_dynamics(robot, fast, "min-norm")
    except ParallelDynError:
        assume(False)  # unreachable or singular: the error is the expected outcome
    np.testing.assert_allclose(fast.q, ref.q, atol=1e-9)
    np.testing.assert_allclose(fast.a, ref.a, atol=1e-7 * (1 + np.abs(ref.a).max()))
    K = fast.A[:, :robot.loops.rows]
    assert np.abs(robot.loops.residual_batch(fast.frames)).max() < 1e-10
    assert np.abs(np.einsum("kmv,kv->km", K, fast.v)).max() < 1e-9
    J = fast.A[:, robot.loops.rows:]
    np.testing.assert_allclose(np.einsum("kmv,kv->km", J, fast.v), traj.x_dot, atol=1e-9)
    assert virtual_power_gap(robot, fast, res) < 1e-9
    N, r = res.dynamics.N, res.dynamics.r
    kkt = np.einsum("kan,kn->ka", np.linalg.pinv(N), r)
    np.testing.assert_allclose(res.tau, kkt, atol=1e-9 * (1 + np.abs(kkt).max()))


FAMILIES = ("planar", "five_bar", "platform", "delta")


def generate(family, data, folder):
    from parallel_dyn.model.generators import planar, platform, spatial
    scale = data.draw(st.floats(0.85, 1.15), label="scale")
    if family == "planar":
        p = planar.PlanarRRRParameters(
            l1=0.244 * data.draw(st.floats(0.9, 1.1)), l2=0.244 * data.draw(st.floats(0.9, 1.1)),
            pivots=tuple((x * scale, y * scale) for x, y in planar.PAPER_PIVOTS),
            density=data.draw(st.floats(1000.0, 8000.0)))
        return planar.write_planar_rrr(folder, p)
    if family == "five_bar":
        p = planar.FiveBarParameters(l1=0.2 * scale, l2=0.25 * data.draw(st.floats(0.95, 1.1)),
                                     m_ee=data.draw(st.floats(0.005, 0.1)))
        return planar.write_five_bar(folder, p)
    if family == "platform":
        p = platform.PlatformRRRParameters(
            platform_radius=0.05 * scale, platform_mass=data.draw(st.floats(0.01, 0.2)),
            l1=0.2 * data.draw(st.floats(0.95, 1.1)))
        return platform.write_platform_rrr(folder, p)
    p = spatial.DeltaParameters(arm_length=0.2 * scale, rod_length=0.45 * data.draw(st.floats(0.95, 1.05)),
                                platform_mass=data.draw(st.floats(0.05, 0.5)))
    return spatial.write_delta(folder, p)


@pytest.mark.parametrize("family", FAMILIES)
@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_randomly_generated_robots(family, data, tmp_path_factory):
    """A generated robot of random parameters loads, and a small actuated motion
    satisfies the loops and the virtual power balance and survives the round trip."""
    folder = generate(family, data, tmp_path_factory.mktemp(family))
    try:
        robot = load_robot(folder)
    except ParallelDynError as exc:  # valid parameters must give a robot that loads
        raise AssertionError(f"{family} with drawn parameters does not load: {exc}") from None
    motion = actuated_motion(robot, amplitude=0.05, samples=5)
    for q in motion.q:
        assert np.abs(loop_residual(robot, q)).max() < 1e-10
    res = inverse_dynamics(robot, motion, "non-redundant")
    assert virtual_power_gap(robot, motion, res) < 1e-9
    rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
    assert rt.acceleration < 1e-7 and rt.loop_velocity < 1e-9
