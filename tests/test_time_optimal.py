"""Time-optimal path parameterisation (issue 20).

Every result is checked against something independent: the path dynamics against
inverse_dynamics on a timed trajectory (every catalog robot), the law against a closed
form (1 DOF, with and without redundancy and a rate limit) and against toppra (5-bar,
its a, b, c from the actuated-joint kinematics, not ours), the controllable sets
against HiGHS's LPs over (sdd, sd^2, tau), and the timed motion by replay.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from parallel_dyn.cli import main
from parallel_dyn.dynamics import path_constraints, reachability
from parallel_dyn.dynamics.path_dynamics import PathDynamics, path_dynamics, path_motion, timed
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.dynamics.time_optimal import time_optimal
from parallel_dyn.errors import InfeasiblePathError, InvalidArgumentError, TrajectoryError
from parallel_dyn.trajectories.base import TaskTrajectory

LIMIT = 0.3  # [N*m] per 3-RRR motor on the spiral
RRR_LIMITS = {j: (-LIMIT, LIMIT) for j in ("A1", "A2", "A3")}


def random_law(s, seed):
    """A positive time law sd(s) [1/s] with sdd = sd dsd/ds, and the grid times [s]."""
    rng = np.random.default_rng(seed)
    amp, w, ph = rng.uniform(0.1, 0.5), rng.uniform(1, 4), rng.uniform(0, 2 * np.pi)
    sd = 1.0 + amp * np.sin(w * s + ph)
    sdd = sd * amp * w * np.cos(w * s + ph)
    t = np.concatenate([[0.0], np.cumsum(np.diff(s) * 0.5 * (1 / sd[1:] + 1 / sd[:-1]))])
    return t, sd, sdd


def _catalog_names():
    from parallel_dyn.importers.catalog import entries
    return [e.name for e in entries()]


@pytest.mark.parametrize("name", _catalog_names())
def test_path_dynamics_give_the_torques_of_inverse_dynamics(name):
    """N tau = a sdd + b sd^2 + c with a, b, c from three pipeline calls equals the
    projected equation of inverse_dynamics on the path timed by a random law (1e-10),
    and so do the joint wrenches at its torques (every joint)."""
    from parallel_dyn import ParallelDynError, load_robot
    try:
        robot = load_robot(name)
    except ParallelDynError as exc:
        pytest.skip(f"{name} does not load: {str(exc)[:80]}")
    set_name = next(iter(robot.actuation_sets))
    joints = robot.actuation(set_name)
    from parallel_dyn.kinematics.motions import resolve_trajectory
    try:
        traj = resolve_trajectory(robot, "auto:size=0.05,samples=30")
    except ParallelDynError as exc:
        pytest.skip(f"no path for {name}: {str(exc)[:80]}")
    path = path_motion(robot, traj)
    pd_ = path_dynamics(robot, path, joints, wrench_joints="all")
    t, sd, sdd = random_law(path.t, seed=len(name))
    # the joint motion itself (q of the path; v = q' sd, a = q' sdd + q'' sd^2): a task
    # trajectory would be tracked again, and q then differs by the solver's tolerance
    motion = timed(robot, path, t, sd, sdd, joint_space=True)
    ref = inverse_dynamics(robot, motion, "min-norm", actuation=set_name, wrench_joints="all",
                           singular="warn")
    r = pd_.rhs(sdd, sd**2)
    scale = np.abs(ref.dynamics.r).max()
    assert np.abs(r - ref.dynamics.r).max() <= 1e-10 * scale
    assert np.abs(pd_.N - ref.dynamics.N).max() <= 1e-10 * np.abs(ref.dynamics.N).max()
    w = pd_.joint_wrenches(sdd, sd**2, ref.tau)
    assert np.abs(w - ref.joint_wrenches).max() <= 1e-10 * np.abs(ref.joint_wrenches).max()


def one_dof(n, inertia, rows, rate=1.0):
    """A synthetic 1-DOF path: N = rows (1, n_act), a = inertia, b = c = 0."""
    s = np.linspace(0.0, 1.0, n)
    na = rows.shape[1]
    z = np.zeros((n, 1))
    return PathDynamics(tuple(f"M{k}" for k in range(na)), None, s,
                        np.broadcast_to(rows, (n, 1, na)).copy(), z + inertia, z.copy(), z.copy(),
                        (), np.zeros((n, 0, 6, na)), np.zeros((n, 0, 6)), np.zeros((n, 0, 6)),
                        np.zeros((n, 0, 6)), np.full((n, na), rate), np.ones(n), None)


def law(pd_, lo, hi, vmax=None):
    C = path_constraints.build(pd_, lo, hi, vmax=vmax)
    K, empty = reachability.backward(C, pd_.s, 0.0)
    assert empty == -1
    p = reachability.forward(C, pd_.s, K, 0.0)
    sd = np.sqrt(p.x * C.scale)
    return float(np.sum(2 * np.diff(pd_.s) / (sd[1:] + sd[:-1]))), sd


@pytest.mark.parametrize("rows, tau_total", [(np.array([[1.0]]), 2.0),
                                             (np.array([[1.0, 1.0]]), 4.0),
                                             (np.array([[1.0, 0.5, 2.0]]), 7.0)])
def test_one_dof_bang_bang_equals_the_closed_form(rows, tau_total):
    """I sdd = sum_k n_k tau_k with |tau_k| <= 2: the free torques all push together, the
    largest path acceleration is A = sum |n_k| 2 / I and the rest-to-rest time over
    s in [0, 1] is 2 / sqrt(A) (switch at s = 1/2, a grid point)."""
    inertia = 0.7
    T, sd = law(one_dof(1001, inertia, rows), np.full(rows.shape[1], -2.0),
                np.full(rows.shape[1], 2.0))
    A = tau_total / inertia
    assert T == pytest.approx(2.0 / math.sqrt(A), rel=1e-9)
    s = np.linspace(0, 1, 1001)
    assert np.allclose(sd, np.sqrt(2 * A * np.minimum(s, 1 - s)), rtol=0, atol=1e-9)


def test_one_dof_with_a_rate_limit_is_the_trapezoid():
    """|dq/ds| sd <= vmax caps sd at V = vmax / rate: T = 1/V + V/A (accelerate, cruise,
    brake), to the grid's resolution."""
    inertia, rate, vmax = 0.7, 2.0, 1.5
    T, _ = law(one_dof(2001, inertia, np.array([[1.0]]), rate=rate), np.array([-2.0]),
               np.array([2.0]), vmax=np.array([vmax]))
    A, V = 2.0 / inertia, vmax / rate
    assert V < math.sqrt(A)
    assert T == pytest.approx(1.0 / V + V / A, rel=1e-4)


def _rrr_pieces(rrr, set_name, n=200):
    motion, _ = __import__("parallel_dyn.dynamics.time_optimal",
                           fromlist=["resolve_path"]).resolve_path(rrr, "spiral", n)
    pd_ = path_dynamics(rrr, motion, rrr.actuation(set_name))
    na = pd_.N.shape[2]
    return pd_, path_constraints.build(pd_, np.full(na, -LIMIT), np.full(na, LIMIT))


def test_controllable_sets_equal_highs_lps_over_the_torques(rrr):
    """Each K_i of the backward pass (free torques eliminated, exact 2-variable LPs, the
    interpolation scheme) equals SciPy HiGHS's min and max of x over (u, x, tau_i,
    tau_i+1): N_i tau_i = a_i u + b_i x + c_i at point i, N_i+1 tau_i+1 = a_i+1 u +
    b_i+1 (x + 2 delta u) + c_i+1 at point i+1 (the torques on both sides of the
    interval), both within the torque box, and x + 2 delta u in K_{i+1}."""
    from scipy.optimize import linprog
    pd_, C = _rrr_pieces(rrr, "redundant")
    K, empty = reachability.backward(C, pd_.s, 0.0)
    assert empty == -1
    X = C.scale
    for i in (3, 40, 90, 150, 197):
        na = pd_.N.shape[2]
        d2 = 2 * (pd_.s[i + 1] - pd_.s[i])
        j = i + 1
        zero = np.zeros_like(pd_.N[i])
        A_eq = np.block([[-pd_.a[i][:, None], -pd_.b[i][:, None], pd_.N[i], zero],
                         [-(pd_.a[j] + d2 * pd_.b[j])[:, None], -pd_.b[j][:, None], zero,
                          pd_.N[j]]])
        b_eq = np.r_[pd_.c[i], pd_.c[j]]
        A_ub = np.array([[d2, 1.0] + [0.0] * 2 * na, [-d2, -1.0] + [0.0] * 2 * na])
        b_ub = np.array([K[i + 1, 1] * X, -K[i + 1, 0] * X])
        bounds = [(None, None), (0, None)] + [(-LIMIT, LIMIT)] * 2 * na
        got = []
        for sign in (1.0, -1.0):
            res = linprog(np.r_[0.0, sign, np.zeros(2 * na)], A_ub=A_ub, b_ub=b_ub,
                          A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
            assert res.status == 0
            got.append(res.x[1])
        assert K[i, 0] * X == pytest.approx(got[0], rel=1e-6, abs=1e-9 * X)
        assert K[i, 1] * X == pytest.approx(got[1], rel=1e-6)


@pytest.fixture(scope="module")
def spiral_laws(rrr):
    return {s: time_optimal(rrr, "spiral", grid=300, actuation=s, torque_limits=RRR_LIMITS,
                            samples_per_interval=3)
            for s in ("redundant", "non_redundant")}


@pytest.mark.parametrize("set_name", ["redundant", "non_redundant"])
def test_replay_keeps_within_the_limits_and_is_bang_bang(rrr, spiral_laws, set_name):
    """inverse_dynamics of the timed motion, written with 3 samples per interval (with the
    limits as the distribution's bounds), gives torques within the limits (1 + 1e-6) at
    every sample, the torques just before every grid point are within them too, and near
    every grid point (within 2 points) some torque just before or after it is at the
    limit the law was planned within (1e-6): a bang-bang law."""
    r = spiral_laws[set_name]
    replay = inverse_dynamics(rrr, r.trajectory, "min-force", actuation=set_name,
                              limits=r.limits)
    assert len(replay.t) == 3 * (len(r.s) - 1) + 1
    assert np.abs(replay.tau).max() / LIMIT <= 1 + 1e-6
    assert np.abs(r.tau_before).max() / LIMIT <= 1 + 1e-6
    ratio = np.maximum(np.abs(r.tau_grid), np.abs(r.tau_before)).max(axis=1) / \
        (LIMIT * r.limit_scale)
    at_limit = ratio >= 1 - 1e-6
    near = np.array([at_limit[max(k - 2, 0):k + 3].any() for k in range(len(ratio))])
    assert near.all(), np.nonzero(~near)[0]
    assert np.allclose(replay.tau, r.tau, rtol=0, atol=1e-9 * LIMIT)
    assert r.duration == pytest.approx(r.t[-1]) and np.all(np.diff(r.t) > 0)
    assert np.all(r.sd <= r.mvc * (1 + 1e-9))


def test_redundancy_runs_the_spiral_faster(spiral_laws):
    """Same path, same per-motor limit: the redundant set (the free torque a decision
    variable) is faster than the non-redundant one."""
    assert spiral_laws["redundant"].duration < 0.8 * spiral_laws["non_redundant"].duration


def test_five_bar_equals_toppra():
    """The 5-bar (square set) with torque and rate limits: the same law as toppra's
    TOPPRA (collocation) on the same grid, toppra's a, b, c computed by its own calls to
    an inverse dynamics in the actuated joints (forward kinematics of the project,
    not the task-space path dynamics)."""
    ta = pytest.importorskip("toppra")
    from parallel_dyn import load_robot
    from parallel_dyn.dynamics.inverse import closed_loop_dynamics
    from parallel_dyn.kinematics.solvers import (KinematicTrajectory, acceleration_from_actuated,
                                                 velocity_from_actuated)
    ta.setup_logging("ERROR")
    robot = load_robot("5bar")
    joints = robot.actuation("non_redundant")
    n, R, w = 150, 0.05, 1.5 * np.pi
    th = np.linspace(0.0, w, n)  # a circle arc at constant speed (no rest at the ends)
    home = robot.working_mode().task
    circ = TaskTrajectory(th / w, np.column_stack([home[0] + R * np.sin(th),
                                                   home[1] - R + R * np.cos(th)]),
                          np.column_stack([R * w * np.cos(th), -R * w * np.sin(th)]),
                          np.column_stack([-R * w * w * np.sin(th), -R * w * w * np.cos(th)]))
    ours = time_optimal(robot, circ, torque_limits={j: (-0.5, 0.5) for j in joints},
                        velocity_limits={"A1": 3.0})
    path = ours.dynamics.path
    iq = [robot.model.joints[robot.joint_id(j)].idx_q for j in joints]
    iv = [robot.v_index(j) for j in joints]
    arrays = [path.q[:, iq], path.v[:, iv], path.a[:, iv]]
    index = {tuple(row): k for k, row in enumerate(arrays[0])}

    class GridPath(ta.interpolator.AbstractGeometricPath):
        def __call__(self, ss, order=0):
            return arrays[order][np.searchsorted(ours.s, ss)]

        @property
        def dof(self):
            return 2

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    def inv_dyn(p, v, a):
        q = path.q[index[tuple(p)]]
        vf = velocity_from_actuated(robot, q, joints, v)
        af = acceleration_from_actuated(robot, q, vf, joints, a)
        z = np.zeros((1, 2))
        m = KinematicTrajectory(np.zeros(1), z, z, z, q[None], vf[None], af[None], np.ones(1))
        d = closed_loop_dynamics(robot, m, joints)
        return np.linalg.solve(d.N[0], d.r[0])

    F, g = np.vstack([np.eye(2), -np.eye(2)]), np.full(4, 0.5)
    torque = ta.constraint.SecondOrderConstraint(
        inv_dyn, lambda q: F, lambda q: g, dof=2,
        discretization_scheme=ta.constraint.DiscretizationType.Interpolation)
    rate = ta.constraint.JointVelocityConstraint(np.array([[-3.0, 3.0], [-1e6, 1e6]]))
    inst = ta.algorithm.TOPPRA([torque, rate], GridPath(), gridpoints=ours.s,
                               solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    T = float(np.sum(2 * np.diff(ours.s) / (sd[1:] + sd[:-1])))
    assert ours.duration == pytest.approx(T, rel=1e-3)
    assert np.allclose(ours.sd, sd, rtol=0, atol=1e-3 * sd.max())


def test_api_refuses_bad_limits_and_paths(rrr, fivebar):
    import dataclasses
    unlimited = dataclasses.replace(fivebar, limits={})
    with pytest.raises(InvalidArgumentError, match="no finite torque limit"):
        time_optimal(unlimited, "circle", grid=50)
    with pytest.raises(InvalidArgumentError, match="lower < 0 < upper"):
        time_optimal(rrr, "spiral", grid=50, torque_limits={"A1": (0.1, 0.3), "A2": (-1, 1),
                                                            "A3": (-1, 1)})
    with pytest.raises(InvalidArgumentError, match="velocity limit"):
        time_optimal(rrr, "spiral", grid=50, torque_limits=RRR_LIMITS,
                     velocity_limits={"A1": -1.0})
    still = TaskTrajectory(np.linspace(0, 1, 20), np.zeros((20, 2)), np.zeros((20, 2)),
                           np.zeros((20, 2)))
    with pytest.raises(TrajectoryError, match="zero length"):
        time_optimal(rrr, still, torque_limits=RRR_LIMITS)


def test_infeasible_against_gravity_names_the_point_and_the_joint():
    """The delta under gravity with a limit too low to hold it: the first grid point
    and the joint whose limit binds are named."""
    from parallel_dyn import load_robot
    delta = load_robot("delta")
    joints = delta.actuation(next(iter(delta.actuation_sets)))
    with pytest.raises(InfeasiblePathError, match=r"grid point 0 \(s = 0\)") as exc:
        time_optimal(delta, "circle:size=0.1", grid=40,
                     torque_limits={j: (-1e-4, 1e-4) for j in joints})
    assert exc.value.constraint.split()[0] in joints


def _cli(tmp_path, *args):
    out = tmp_path / "out"
    code = main(["time-optimal", *map(str, args), "--no-plots", "-o", str(out)])
    return code, out


def test_cli_writes_a_replayable_law(tmp_path, capsys):
    code, out = _cli(tmp_path, "5bar", "--path", "circle:size=0.2", "--grid", "120",
                     "--torque-limit", "0.5", "--velocity-limit", "A1=4", "--json")
    assert code == 0
    import json
    summary = json.loads((out / "summary.json").read_text())
    printed = json.loads(capsys.readouterr().out)
    assert printed["duration_s"] == summary["duration_s"] > 0 and summary["grid"] == 120
    assert summary["active_stretches"] and max(summary["peak_effort_over_limit"].values()) \
        == pytest.approx(1.0, abs=1e-6)
    from parallel_dyn import load_robot
    from parallel_dyn.trajectories.files import load_trajectory_file
    robot = load_robot("5bar")
    traj = load_trajectory_file(out / "trajectory.csv", robot.task.coordinates,
                                derivatives="trust")
    assert traj.t[-1] == pytest.approx(summary["duration_s"], rel=1e-12)
    replay = inverse_dynamics(robot, traj, "non-redundant")
    tau = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)[:, 1:]
    assert np.abs(replay.tau).max() <= 0.5 * (1 + 1e-6)
    assert np.allclose(replay.tau, tau, rtol=0, atol=1e-9)


def test_cli_replay_command_reproduces_the_torques_within_the_limits(tmp_path, capsys):
    """time-optimal prints (and summary.json records) the inverse-dynamics command that
    replays its trajectory.csv with the same --torque-limit; run as printed, it gives
    torques within the limits (1 + 1e-6) equal to torques.csv (1e-9) at every sample."""
    import json
    import shlex
    code, out = _cli(tmp_path, "3rrr", "--path", "spiral", "--grid", "200",
                     "--torque-limit", "0.3", "--torque-limit", "A2=0.25")
    err = capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["replay_command"] in err
    assert summary["torque_limit_options"] == ["0.3", "A2=0.25"]
    assert summary["effort_limits"] == {"A1": [-0.3, 0.3], "A2": [-0.25, 0.25],
                                            "A3": [-0.3, 0.3]}
    words = shlex.split(summary["replay_command"])
    assert words[:2] == ["parallel-dyn", "inverse-dynamics"] and words[-1] == "REPLAY_DIR"
    replay_dir = tmp_path / "replay"
    assert main(words[1:-1] + [str(replay_dir), "--no-plots"]) == 0
    lim = np.array([0.3, 0.25, 0.3])
    got = np.loadtxt(replay_dir / "torques.csv", delimiter=",", skiprows=1)
    want = np.loadtxt(out / "torques.csv", delimiter=",", skiprows=1)
    assert got.shape == want.shape and np.array_equal(got[:, 0], want[:, 0])
    assert np.abs(got[:, 1:] / lim).max() <= 1 + 1e-6
    assert np.abs(got[:, 1:] - want[:, 1:]).max() <= 1e-9
    # without the limits, min-force is not the limited distribution the law used
    free_dir = tmp_path / "free"
    assert main([w for w in words[1:-1] if w not in ("--torque-limit", "0.3", "A2=0.25")]
                + [str(free_dir), "--no-plots"]) == 0
    free = np.loadtxt(free_dir / "torques.csv", delimiter=",", skiprows=1)
    assert np.abs(free[:, 1:] / lim).max() > 1.05
    # the file passes the derivative check as written (no --trust-derivatives), though
    # its accelerations jump (the spline comparison alone refuses it), and the check
    # still refuses it made wrong
    from parallel_dyn.errors import TrajectoryError
    from parallel_dyn.trajectories.files import (check_derivatives, derivative_mismatch,
                                                 load_trajectory_file)
    traj = load_trajectory_file(out / "trajectory.csv", ("x", "y"))
    assert "--trust-derivatives" not in words and summary["trajectory_passes_derivative_check"]
    assert derivative_mismatch(traj.t, traj.x_dot, traj.x_ddot)[0] is not None
    k = len(traj.t) // 2
    v_one = traj.x_dot.copy()
    v_one[k] *= 1.001
    zeros = np.zeros_like(traj.x)
    for wrong in (TaskTrajectory(traj.t, traj.x, traj.x_dot, 1.01 * traj.x_ddot),
                  TaskTrajectory(traj.t, traj.x, 1.01 * traj.x_dot, traj.x_ddot),
                  TaskTrajectory(traj.t, traj.x, v_one, traj.x_ddot),
                  TaskTrajectory(traj.t, traj.x, zeros, zeros),
                  TaskTrajectory(traj.t[::-1][::-1] * 1.01, traj.x, traj.x_dot, traj.x_ddot)):
        with pytest.raises(TrajectoryError, match="disagree"):
            check_derivatives("wrong.csv", wrong)


@pytest.mark.parametrize("command", ["inverse-dynamics", "verify"])
@pytest.mark.parametrize("limit, message", [("-1", "positive"), ("1,2", "2 values for the 3"),
                                            ("B1=1", "not one of the joints")])
def test_distributing_commands_refuse_bad_torque_limits(tmp_path, capsys, command, limit,
                                                        message):
    out = tmp_path / "out"
    code = main([command, "3rrr", "--trajectory", "circle:samples=20", "--distribution",
                 "min-force", "--torque-limit", limit, "--no-plots", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.parametrize("args, message", [
    (["5bar", "--path", "circle", "--torque-limit", "-1"], "positive"),
    (["3rrr", "--path", "spiral", "--torque-limit", "1,2"], "2 values for the 3 joints"),
    (["3rrr", "--path", "spiral", "--torque-limit", "B1=1"], "not one of the joints"),
    (["3rrr", "--path", "line:length=0", "--torque-limit", "1"], "zero length"),
    (["delta", "--path", "circle:size=0.1", "--torque-limit", "1e-4"], "grid point 0"),
])
def test_cli_bad_input_is_one_message_and_nothing_written(tmp_path, capsys, args, message):
    code, out = _cli(tmp_path, *args, "--grid", "40")
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err, err
    assert not out.exists()


def test_cli_refuses_a_path_through_a_type_ii_singularity(rrr, tmp_path, capsys):
    from test_bad_input import type_ii_point
    from test_singular_paths import across
    traj = across(type_ii_point(rrr), 100)
    csv = tmp_path / "across.csv"
    header, table = traj.to_csv_rows()
    np.savetxt(csv, table, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    code, out = _cli(tmp_path, "3rrr", "--path", csv, "--actuation", "non_redundant",
                     "--torque-limit", "1", "--grid", "100")
    err = capsys.readouterr().err
    assert code == 2 and "type II" in err and not out.exists(), err


def test_design_objective_cycle_time_is_the_time_optimal_duration():
    """A design study's cycle_time is pd.time_optimal's duration on the design's robot and
    path with the given effort, per actuation set; the redundant set is faster."""
    from test_design import small_study
    from parallel_dyn.studies.design import load_study
    from parallel_dyn.studies.design.evaluate import evaluate_design
    study = load_study(small_study(objectives=[
        {"name": "cycle_time", "effort": LIMIT, "actuation": "redundant"},
        {"name": "cycle_time", "effort": LIMIT, "actuation": "non_redundant"}]))
    rec, det = evaluate_design(study, {"pivot_radius": 0.289, "l1": 0.244, "l2": 0.244},
                               keep=True)
    assert rec["status"] == "feasible", rec["reason"]
    o = rec["objectives"]
    lim = {j: (-LIMIT, LIMIT) for j in ("A1", "A2", "A3")}
    for set_name in ("redundant", "non_redundant"):
        direct = time_optimal(det["robot"], det["motion"], actuation=set_name,
                              torque_limits=lim)
        assert o[f"cycle_time_{set_name}"] == pytest.approx(direct.duration, rel=1e-12)
    assert o["cycle_time_redundant"] < o["cycle_time_non_redundant"]
    with pytest.raises(Exception, match="effort"):
        load_study(small_study(objectives=[{"name": "peak_torque", "effort": 1.0}]))


def test_bench_stage_time_optimal_records_the_duration(tmp_path):
    """A suite with time_optimal: true records pd.time_optimal's duration for the run's
    path and limits (a quality figure bench compare tracks); without it the run ids of
    existing suites do not change."""
    import json

    import yaml
    from parallel_dyn import load_robot
    from parallel_dyn.studies.bench.manifest import load_manifest
    from parallel_dyn.studies.bench.plan import plan
    from parallel_dyn.studies.bench.runner import run_suite
    from parallel_dyn.studies.bench.table import QUALITY
    doc = {"schema": 1, "name": "topp", "robots": ["3rrr"],
           "trajectories": ["circle:size=0.2,samples=80"], "distributions": ["min-force"],
           "actuation": "default", "limits": [{"peak_fraction": 0.9}]}
    plain = tmp_path / "plain.yaml"
    plain.write_text(yaml.safe_dump(doc))
    m = tmp_path / "suite.yaml"
    m.write_text(yaml.safe_dump({**doc, "time_optimal": True}))
    ids_plain = {r.run_id for r in plan(load_manifest(plain))[0]}
    ids_topp = {r.run_id for r in plan(load_manifest(m))[0]}
    assert ids_plain.isdisjoint(ids_topp) and "time_optimal_duration_s" in QUALITY
    out = tmp_path / "out"
    run_suite(load_manifest(m), out, report=False)
    row, = json.loads((out / "results.json").read_text())["runs"]
    assert row["status"] == "ok", row.get("error")
    L = row["effort_limit"]
    direct = time_optimal(load_robot("3rrr"), "circle:size=0.2,samples=80", grid=80,
                          actuation="redundant", torque_limits={j: (-L, L) for j in
                                                                ("A1", "A2", "A3")})
    assert row["time_optimal_duration_s"] == pytest.approx(direct.duration, rel=1e-12)
    assert row["time_optimal_us_per_sample"] > 0


def test_task_limits_on_a_straight_line_are_the_closed_forms(fivebar):
    """The 5-bar along a straight line of length L (a 1-DOF path in the task) with only a
    task acceleration limit A (the motors' 1000 N*m never bind): bang-bang, T = 2 sqrt(L/A);
    with a task speed limit V too: the trapezoid T = L/V + V/A, cruising at V (to the
    grid's first-order resolution, from above with the interpolation scheme: 9.4e-4 at
    2000 points, 1.9e-3 at 1000, 4.7e-4 at 4000)."""
    L, A, V = 0.05, 2.0, 0.15
    spec = f"line:length={L},back=false"
    bang = time_optimal(fivebar, spec, grid=2000, task_acceleration_limit=A)
    assert bang.duration == pytest.approx(2 * math.sqrt(L / A), rel=1.2e-3)
    trap = time_optimal(fivebar, spec, grid=2000, task_acceleration_limit=A, task_speed_limit=V)
    assert trap.duration == pytest.approx(L / V + V / A, rel=1.2e-3)
    speed = np.linalg.norm(trap.trajectory.x_dot, axis=1)
    assert speed.max() == pytest.approx(V, rel=1e-6)
    names = {c["constraint"] for c in trap.stretches()}
    assert {"task x acceleration", "task x speed"} <= names
    with pytest.raises(InvalidArgumentError, match="task_speed_limit"):
        time_optimal(fivebar, spec, grid=50, task_speed_limit=[1.0, 2.0, 3.0])


def test_redundant_platform_is_planned_and_distributed_within_the_limits():
    """The 4-RRR platform's redundant set (one free torque): the timed torques sit on a
    slab about 1e-6 wide at the bang-bang points, which the distribution QP must not
    call infeasible; the replay through inverse_dynamics agrees."""
    from parallel_dyn import load_robot
    robot = load_robot("4rrr_platform")
    lim = {j: (-0.5, 0.5) for j in robot.actuation("redundant")}
    r = time_optimal(robot, "auto:size=0.1", grid=300, torque_limits=lim)
    replay = inverse_dynamics(robot, r.trajectory, "min-force", limits=r.limits)
    assert np.abs(replay.tau).max() <= 0.5 * (1 + 1e-6)
    # the two runs' QPs (one stacked, one per sample) pick points of the same thin slab
    assert np.allclose(replay.tau, r.tau, rtol=0, atol=1e-6 * 0.5)
    nonred = time_optimal(robot, "auto:size=0.1", grid=300, actuation="non_redundant",
                          torque_limits=lim)
    assert r.duration < nonred.duration


def test_polygons_by_lps_equal_the_elimination(rrr, monkeypatch):
    """Where the elimination would grow too much (two or more free torques, many force
    rows) the polygons come from HiGHS support LPs; on the 3-RRR (one free torque) both
    give the same law."""
    kw = dict(grid=60, torque_limits=RRR_LIMITS)
    exact = time_optimal(rrr, "spiral", **kw)
    monkeypatch.setattr(path_constraints, "MAX_FM_ROWS", 0)
    by_lp = time_optimal(rrr, "spiral", **kw)
    assert by_lp.duration == pytest.approx(exact.duration, rel=1e-7)
    x, x_lp = exact.sd**2, by_lp.sd**2   # (sd itself: sqrt amplifies a 1e-13 near zero)
    assert np.allclose(x_lp, x, rtol=1e-6, atol=1e-9 * x.max())


def test_given_end_speeds_are_kept_and_too_fast_a_start_is_an_error(rrr):
    r = time_optimal(rrr, "spiral", grid=200, torque_limits=RRR_LIMITS, sd_start=2.0,
                     sd_end=3.0)
    assert r.sd[0] == pytest.approx(2.0, rel=1e-12) and r.sd[-1] == pytest.approx(3.0, rel=1e-9)
    rest = time_optimal(rrr, "spiral", grid=200, torque_limits=RRR_LIMITS)
    assert r.duration < rest.duration
    with pytest.raises(InfeasiblePathError, match="controllable set"):
        time_optimal(rrr, "spiral", grid=200, torque_limits=RRR_LIMITS, sd_start=1e3)


def test_open_loop_torques_track_the_path_in_both_engines(rrr):
    """The written torques (the jumps at the grid points as two rows at the same time),
    replayed open loop from the planned start in our simulator and in MuJoCo, track the
    planned path within verify's targets (1 um end-effector error, 1 um between the
    engines, each engine's loop target); the same torques without the rows just before
    the grid points (interpolated across the jumps) miss them."""
    pytest.importorskip("mujoco")
    from parallel_dyn.simulation.simulate import simulate
    from parallel_dyn.simulation.torques import TorqueTable
    from parallel_dyn.studies.verify import VerificationTargets
    tg = VerificationTargets()
    r = time_optimal(rrr, "spiral", grid=1000, actuation="redundant",
                     torque_limits=RRR_LIMITS, samples_per_interval=4)
    t, tau = r.open_loop_torques()
    assert np.sum(np.diff(t) == 0) == len(r.s) - 2
    table = TorqueTable(t, tau, r.result.actuated)
    plan = r.result.motion
    h = float(np.diff(table.times).max())
    runs = {engine: simulate(rrr, table, q0=plan.q[0], v0=plan.v[0], actuation=r.actuation,
                             engine=engine, t_out=table.times, dt=dt)
            for engine, dt in (("pinocchio", h), ("mujoco", 1e-4))}
    for engine, run in runs.items():
        assert np.abs(run.x - plan.x).max() <= tg.ee_error, engine
        assert run.max_loop_residual <= tg.loop_target(engine)[0], engine
    assert np.abs(runs["mujoco"].x - runs["pinocchio"].x).max() <= tg.engine_agreement
    smooth = TorqueTable(r.result.t, r.tau, r.result.actuated)
    run = simulate(rrr, smooth, q0=plan.q[0], v0=plan.v[0], actuation=r.actuation, dt=h,
                   t_out=smooth.times)
    assert np.abs(run.x - plan.x).max() > 10 * tg.ee_error
