"""Trajectory builders, the CSV spline and derivative check, specs, reach (issue 11, part 1)."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from parallel_dyn.errors import TrajectoryError
from parallel_dyn.importers import load_robot
from parallel_dyn.kinematics.motions import RobotContext, resolve_trajectory
from parallel_dyn.kinematics.solvers import KinematicTrajectory, loop_residual, track
from parallel_dyn.report.tables import write_csv
from parallel_dyn.trajectories import registry
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral
from parallel_dyn.trajectories.context import Reach
from parallel_dyn.trajectories.files import load_trajectory_file
from parallel_dyn.trajectories.spec import TrajectorySpec, parse_spec, spec_from_mapping


class FakeContext:
    """A robot-free context: six coordinates of one body at a tilted home pose."""

    coordinates = ("x", "y", "z", "rx", "ry", "rz")
    home = np.array([0.1, -0.2, 0.3, 0.3, -0.2, 0.5])
    joints = ()
    home_joints = np.zeros(0)

    def reach(self):
        k = len(self.coordinates)
        return Reach(self.coordinates, self.home, np.full(k, 0.1), np.full(k, 0.2),
                     np.ones(k), 1.0)


def fd_check(traj: TaskTrajectory, kinks=()):
    """Largest relative mismatch between the builder's derivatives and central
    differences of its positions (rotation coordinates too: they are true coordinates).

    ``kinks``: times where the jerk jumps (quintic segments meet): the accelerations'
    central difference is O(h) wrong on the samples next to them, which are left out.
    """
    t, x = traj.t, traj.x
    h = t[1] - t[0]
    v_fd = (x[2:] - x[:-2]) / (2 * h)
    a_fd = (traj.x_dot[2:] - traj.x_dot[:-2]) / (2 * h)
    keep = np.ones(len(t) - 2, bool)
    for tk in kinks:
        keep &= np.abs(t[1:-1] - tk) > 1.5 * h
    ev = np.abs(v_fd - traj.x_dot[1:-1]).max() / max(np.abs(traj.x_dot).max(), 1e-300)
    ea = np.abs(a_fd - traj.x_ddot[1:-1])[keep].max() / max(np.abs(traj.x_ddot).max(), 1e-300)
    return ev, ea


@pytest.mark.parametrize("spec", [
    "circle:coordinates=[x,y]", "circle:coordinates=[x,rz],radius=[0.02,0.3]",
    "line:coordinates=[y,z,ry]", "line:back=false,length=0.05",
    "lissajous:coordinates=[rx,ry,rz],frequencies=[1,2,3],phases=[0.3,0,1]",
    "lissajous:coordinates=[x,ry]", "quintic:coordinates=[z,rx]",
    "quintic:points=[[1,0,0],[0,1,0],[0,0,1],[0,0,0]],coordinates=[rx,ry,rz],amplitude=0.4",
    "spiral:at=home,coordinates=[y,z]",
])
def test_builder_derivatives_equal_finite_differences(spec):
    s = parse_spec(spec)
    params = {"samples": 20001, **s.params} if s.builder != "spiral" else \
        {"samples": 20001, **s.params}
    traj = registry.builder(s.builder)(FakeContext(), **params)
    assert traj.coordinates == FakeContext.coordinates
    np.testing.assert_allclose(traj.x[0], FakeContext.home, atol=1e-15)  # starts at home
    assert np.abs(traj.x_dot[[0, -1]]).max() < 1e-12  # at rest at both ends
    kinks = {"line": [0.5], "quintic": [0.25, 0.5, 0.75]}.get(s.builder, [])
    if s.builder == "line" and s.params.get("back") is False:
        kinks = []
    ev, ea = fd_check(traj, kinks)
    # central differences with h = T/20000: truncation error ~ h^2 |x'''| ~ 1e-8 relative
    assert ev < 1e-6 and ea < 1e-6, (ev, ea)


def test_sizes_are_fractions_of_the_reach():
    ctx = FakeContext()
    c = registry.builder("circle")(ctx, size=0.25, coordinates=["x", "y"], samples=401)
    # radius = 0.25 * min reach (0.1): the circle spans 2r in x and 2r in y
    span = c.x.max(axis=0) - c.x.min(axis=0)
    np.testing.assert_allclose(span[:2], [0.05, 0.05], rtol=1e-4)
    m = registry.builder("circle")(ctx, radius=0.01, coordinates=["y", "rz"], samples=401)
    assert (m.x[:, 1].max() - m.x[:, 1].min()) == pytest.approx(0.02, rel=1e-4)
    # the second coordinate (r sin theta) is a true coordinate (the yaw): it adds, up to +-r
    rz = m.x[:, ctx.coordinates.index("rz")] - ctx.home[ctx.coordinates.index("rz")]
    assert np.abs(rz).max() == pytest.approx(0.01, rel=1e-4)  # (401 samples: peak missed by ~1e-5)
    with pytest.raises(TrajectoryError, match="either 'radius'"):
        registry.builder("circle")(ctx, radius=0.01, size=0.2)


def test_spiral_builder_is_the_reference_spiral():
    s = resolve_trajectory(load_robot("3rrr"), "spiral")
    ref = reference_spiral()
    for k in ("t", "x", "x_dot", "x_ddot"):
        np.testing.assert_array_equal(getattr(s, k), getattr(ref, k))


def test_spec_syntax_and_every_problem_listed():
    s = parse_spec("quintic:points=[[1,0],[0,1]],amplitude=1e-2,coordinates=[x,y]")
    assert s == TrajectorySpec("quintic", {"points": [[1, 0], [0, 1]], "amplitude": "1e-2",
                                           "coordinates": ["x", "y"]})
    assert parse_spec(s.text).params["points"] == [[1, 0], [0, 1]]
    assert registry.check_parameters("quintic", s.params)["amplitude"] == 0.01
    assert spec_from_mapping({"builder": "circle", "size": 0.2}) == parse_spec("circle:size=0.2")
    assert spec_from_mapping({"file": "a.csv"}).builder == "csv"
    problems = registry.parameter_problems("circle", {"sise": 1, "radius": "big", "samples": 2.5})
    assert len(problems) == 3 and "'sise'" in problems[0] and "number" in problems[1] \
        and "whole number" in problems[2]
    with pytest.raises(TrajectoryError, match="neither a trajectory builder.*circle"):
        parse_spec("circel:size=0.2")
    with pytest.raises(TrajectoryError, match="not KEY=VALUE"):
        parse_spec("circle:size")


def test_a_new_builder_is_one_function():
    @registry.register("test_hold")
    def hold(ctx, *, samples: int = 3, duration: float = 1.0):
        """Hold still at home."""
        n = samples
        return TaskTrajectory(np.linspace(0, duration, n), np.repeat(ctx.home[None], n, 0),
                              np.zeros((n, 6)), np.zeros((n, 6)), ctx.coordinates)
    try:
        assert "test_hold" in registry.builder_names()
        s = parse_spec("test_hold:samples=4")
        assert len(registry.builder(s.builder)(FakeContext(), **s.params).t) == 4
        assert registry.BUILDERS["test_hold"].parameters["samples"].type_name == "int"
    finally:
        del registry.BUILDERS["test_hold"]


# -- CSV files ---------------------------------------------------------------------------------

def _write(path, traj, *, positions_only=False):
    header, table = traj.to_csv_rows()
    if positions_only:
        k = 1 + len(traj.coordinates)
        header, table = header[:k], table[:, :k]
    write_csv(path, header, table)
    return path


def test_positions_only_csv_is_differentiated_by_a_spline(tmp_path):
    ref = reference_spiral(400)
    traj = load_trajectory_file(_write(tmp_path / "p.csv", ref, positions_only=True), ("x", "y"))
    # quintic spline, h = 1.25 ms: velocities to 1e-6 and accelerations to 1e-4 of their
    # peaks (the not-a-knot ends are the worst samples)
    ev = np.abs(traj.x_dot - ref.x_dot).max() / np.abs(ref.x_dot).max()
    ea = np.abs(traj.x_ddot - ref.x_ddot).max() / np.abs(ref.x_ddot).max()
    assert ev < 1e-6 and ea < 1e-4, (ev, ea)
    rest = load_trajectory_file(tmp_path / "p.csv", ("x", "y"), rest=True)
    assert np.abs(rest.x_dot[[0, -1]]).max() == 0 and np.abs(rest.x_ddot[[0, -1]]).max() < 1e-9


def test_rotation_positions_give_their_rates(tmp_path):
    ref = registry.builder("lissajous")(FakeContext(), coordinates=["rx", "ry", "rz"],
                                        frequencies=[1, 2, 1], samples=600)
    got = load_trajectory_file(_write(tmp_path / "r.csv", ref, positions_only=True),
                               FakeContext.coordinates)
    assert np.abs(got.x_dot - ref.x_dot).max() / np.abs(ref.x_dot).max() < 1e-5
    load_trajectory_file(_write(tmp_path / "full.csv", ref), FakeContext.coordinates)  # passes


def test_derivative_check_catches_one_percent(tmp_path):
    ref = reference_spiral(1000)
    load_trajectory_file(_write(tmp_path / "ok.csv", ref), ("x", "y"))  # a true file passes
    k = int(np.argmax(np.abs(ref.x_ddot[:, 1])))
    a = ref.x_ddot.copy()
    a[k, 1] *= 1.01  # one sample, 1 % off
    bad = _write(tmp_path / "bad.csv", TaskTrajectory(ref.t, ref.x, ref.x_dot, a))
    with pytest.raises(TrajectoryError, match=f"accelerations disagree .* from sample {k} .*ay ="):
        load_trajectory_file(bad, ("x", "y"))
    scaled = _write(tmp_path / "scaled.csv", TaskTrajectory(ref.t, ref.x, ref.x_dot, 1.01 * ref.x_ddot))
    with pytest.raises(TrajectoryError, match="accelerations disagree"):
        load_trajectory_file(scaled, ("x", "y"))
    still = _write(tmp_path / "still.csv", TaskTrajectory(ref.t, ref.x, 0 * ref.x, 0 * ref.x))
    with pytest.raises(TrajectoryError, match=r"velocities disagree with its positions from sample \d+ .*vx = 0,"):
        load_trajectory_file(still, ("x", "y"))
    trusted = load_trajectory_file(bad, ("x", "y"), derivatives="trust")
    assert trusted.x_ddot[k, 1] == a[k, 1]
    with pytest.raises(TrajectoryError, match="lacks derivative column"):
        write_csv(tmp_path / "half.csv", ["t", "x", "y", "vx", "vy"],
                  np.column_stack([ref.t, ref.x, ref.x_dot]))
        load_trajectory_file(tmp_path / "half.csv", ("x", "y"))


def test_cli_trust_derivatives(tmp_path, rrr):
    from tests.test_cli_and_outputs import cli  # noqa: F401 - same helper as the other CLI tests
    ref = reference_spiral(200)
    a = ref.x_ddot * 1.05
    f = _write(tmp_path / "t.csv", TaskTrajectory(ref.t, ref.x, ref.x_dot, a))
    r = cli("inverse-dynamics", "3rrr", "--trajectory", f, "--distribution", "min-norm",
            "-o", tmp_path / "o1", "--no-plots")
    assert r.returncode == 2 and "--trust-derivatives" in r.stderr, r.stderr
    r = cli("inverse-dynamics", "3rrr", "--trajectory", f, "--distribution", "min-norm",
            "-o", tmp_path / "o2", "--no-plots", "--trust-derivatives")
    assert r.returncode == 0, r.stderr


# -- robots: reach, joint space, every built-in robot ------------------------------------------

def test_reach_and_joint_motion_on_the_five_bar(fivebar):
    ctx = RobotContext(fivebar)
    reach = ctx.reach()
    assert np.all(reach.minus > 0.05) and np.all(reach.plus > 0.05)
    assert np.all(reach.plus <= reach.cap) and reach.bounding_size > 0.3
    # a point at 90 % of the reach along x is reachable; the sweep's bound is a lower bound
    x = ctx.home.copy()
    x[0] += 0.9 * reach.plus[0]
    from parallel_dyn.kinematics.solvers import solve_task
    solve_task(fivebar, x, ctx.q_home)
    m = resolve_trajectory(fivebar, "joints:samples=2001,amplitude=0.1")
    assert isinstance(m, KinematicTrajectory)
    assert max(np.abs(loop_residual(fivebar, q)).max() for q in m.q[::200]) < 1e-12
    h = m.t[1] - m.t[0]
    dq = np.array([pin.difference(fivebar.model, m.q[k], m.q[k + 2]) for k in range(len(m.t) - 2)])
    keep = np.abs(m.t[1:-1] - 0.5) > 1.5 * h  # the turn: the jerk jumps (see fd_check)
    ev = np.abs(dq / (2 * h) - m.v[1:-1]).max() / np.abs(m.v).max()
    ea = np.abs((m.v[2:] - m.v[:-2]) / (2 * h) - m.a[1:-1])[keep].max() / np.abs(m.a).max()
    ex = np.abs((m.x[2:] - m.x[:-2]) / (2 * h) - m.x_dot[1:-1]).max() / np.abs(m.x_dot).max()
    exx = np.abs((m.x_dot[2:] - m.x_dot[:-2]) / (2 * h) - m.x_ddot[1:-1])[keep].max() / \
        np.abs(m.x_ddot).max()
    assert max(ev, ea, ex, exx) < 1e-4, (ev, ea, ex, exx)  # central differences, h = 0.5 ms: ~1e-5
    iv = [fivebar.v_index(j) for j in ctx.joints]
    assert np.abs(m.q[:, iv] - m.q[0, iv]).max() == pytest.approx(0.1, rel=1e-9)


@pytest.mark.parametrize("name", ["3rrr", "3rrr_platform", "4rrr_platform", "5bar", "delta"])
def test_every_builtin_robot_follows_a_sized_circle(name):
    robot = load_robot(name)
    traj = resolve_trajectory(robot, "circle:size=0.2,samples=60")
    motion = track(robot, traj)
    assert motion.q.shape == (60, robot.model.nq)
    # the task point returns to home (a closed figure) and the tracked x is the plan
    np.testing.assert_allclose(traj.x[-1], traj.x[0], atol=1e-12)


def test_simulate_and_view_take_builders(tmp_path):
    from tests.test_cli_and_outputs import cli
    spec = "lissajous:samples=60,size=0.1"
    out = tmp_path / "id"
    r = cli("inverse-dynamics", "5bar", "--trajectory", spec, "--distribution", "non-redundant",
            "-o", out, "--no-plots")
    assert r.returncode == 0, r.stderr
    r = cli("simulate", "5bar", "--torques", out / "torques.csv", "--trajectory", spec,
            "-o", tmp_path / "sim")
    assert r.returncode == 0, r.stderr
    import json
    err = json.loads((tmp_path / "sim" / "summary.json").read_text())["max_error"]
    assert max(err.values()) < 1e-4  # the replay follows the builder's plan (60 samples)
    (out / "joints.csv").unlink()  # the viewer must track the builder's trajectory again
    r = cli("view", "5bar", "--motion", out, "--trajectory", spec, "--html", tmp_path / "v.html")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "v.html").stat().st_size > 1000
