"""Our constrained simulator: physics checks, the inverse -> forward round trip, bad input.

Every check compares with something the simulator does not compute itself: the
planned motion (closed-loop kinematics), Pinocchio's energies, a cubic polynomial or
SciPy's spline, or the convergence rate a fourth-order method must show. (The loops'
phi, K and gamma the simulator evaluates are the closures' own, tested in
test_closures.py.)
"""
from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from conftest import ROBOT_MODES
from parallel_dyn.importers import load_robot
from parallel_dyn.errors import SimulationError, TorqueInputError
from parallel_dyn.simulation.engine import ClosedLoopSimulator
from parallel_dyn.simulation.simulate import rest_state, simulate
from parallel_dyn.simulation.torques import TorqueFunction, TorqueTable, load_torques_csv
from parallel_dyn.kinematics.solvers import assemble, update_kinematics
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.report.tables import torques_table, write_csv
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral

#: Issue 3 targets: end-effector error 1e-3 mm, loop residual 1e-9 m.
EE_TARGET = 1e-6
LOOP_TARGET = 1e-9


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=1800)


def free_state(robot, seed):
    """A random closed state: q near the working mode, v in null(K) [rad, rad/s]."""
    rng = np.random.default_rng(seed)
    q = assemble(robot, robot.working_mode().q_guess + 0.05 * rng.standard_normal(robot.model.nq))
    update_kinematics(robot, q)
    K = robot.loops.jacobian(robot.model, robot.data)
    _, s, vt = np.linalg.svd(K)
    v = vt[len(s):].T @ rng.standard_normal(robot.model.nv - len(s))
    return q, v


# -- physics -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["3rrr", "5bar"])
def test_rest_stays_at_rest(name):
    robot = load_robot(name)  # no gravity (the robots' planes are horizontal)
    q0, v0 = rest_state(robot)
    joints = robot.actuation()
    res = simulate(robot, lambda t: np.zeros(len(joints)), q0=q0, v0=v0, t_end=0.5, dt=5e-3)
    assert np.abs(res.q - q0).max() < 1e-14
    assert np.abs(res.v).max() < 1e-14


def test_static_torques_hold_the_robot_against_gravity():
    """In-plane gravity, torques from inverse dynamics of a motionless 'trajectory':
    the mechanism must not move (and with zero torque it must fall)."""
    robot = load_robot("3rrr")
    robot.model.gravity = pin.Motion(np.array([0.0, -9.81, 0.0]), np.zeros(3))
    t = np.linspace(0.0, 0.2, 5)
    still = TaskTrajectory(t, np.zeros((5, 2)), np.zeros((5, 2)), np.zeros((5, 2)))
    res = inverse_dynamics(robot, still, "min-norm")
    sim = simulate(robot, TorqueTable(res.t, res.tau, res.actuated), q0=res.motion.q[0],
                   v0=res.motion.v[0], dt=1e-3)
    assert np.abs(sim.x).max() < 1e-12
    fall = simulate(robot, lambda t: np.zeros(3), q0=res.motion.q[0], v0=res.motion.v[0],
                    t_end=0.2, dt=1e-3)
    assert fall.x[-1, 1] < -1e-3  # it does fall


def energy(robot, q, v):
    """Kinetic + potential energy [J] from Pinocchio (not from the integrator)."""
    return (pin.computeKineticEnergy(robot.model, robot.data, q, v)
            + pin.computePotentialEnergy(robot.model, robot.data, q))


@pytest.mark.parametrize("name,method,dt", [("3rrr", "rk4", 1.25e-4), ("5bar", "rk4", 1.25e-4),
                                            ("3rrr", "ab4", 3.125e-5)])
def test_energy_is_conserved_without_torque(name, method, dt):
    """Zero torque, gravity in the plane, a random loop-consistent start: relative energy
    drift < 1e-8 over 0.5 s, relative to the largest kinetic energy of the run (the energy
    the motion exchanges). The fall whips the links up to ~50 rad/s; the drift falls as
    dt^4, and AB4's error constant is ~700x RK4's, hence its smaller step."""
    robot = load_robot(name)
    robot.model.gravity = pin.Motion(np.array([0.0, -9.81, 0.0]), np.zeros(3))
    q0, v0 = free_state(robot, 7)
    joints = robot.actuation()
    res = simulate(robot, lambda t: np.zeros(len(joints)), q0=q0, v0=0.5 * v0, t_end=0.5,
                   dt=dt, t_out=np.linspace(0, 0.5, 501), method=method)
    E = np.array([energy(robot, q, v) for q, v in zip(res.q, res.v)])
    T = np.array([pin.computeKineticEnergy(robot.model, robot.data, q, v)
                  for q, v in zip(res.q, res.v)])
    assert T.max() > 10 * T[0]  # gravity did work: the test is not trivial
    assert np.abs(E - E[0]).max() / T.max() < 1e-8
    assert res.max_loop_residual < 1e-13


@pytest.mark.parametrize("method", ["rk4", "ab4"])
def test_integrators_are_fourth_order(method):
    """Halving the step divides the error by ~16 (a smooth torque, no interpolation)."""
    robot = load_robot("5bar")
    q0, v0 = rest_state(robot)

    def tau(t):
        return np.array([0.02 * np.sin(20 * t), -0.015 * np.cos(15 * t)])

    def end(dt):
        r = simulate(robot, tau, q0=q0, v0=v0, t_end=0.2, dt=dt, method=method)
        return r.q[-1]

    ref = end(1.25e-4)
    e = [np.abs(end(dt) - ref).max() for dt in (4e-3, 2e-3, 1e-3)]
    rates = np.log2(np.array(e[:-1]) / np.array(e[1:]))
    assert np.all(rates > 3.6), rates


def test_rigid_dynamics_agree_with_the_kkt_solve():
    """Pinocchio's constraintDynamics on 3D points vs our full-rank planar KKT."""
    robot = load_robot("3rrr")
    kkt = ClosedLoopSimulator(robot, robot.actuation())
    rigid = ClosedLoopSimulator(robot, robot.actuation(), dynamics="rigid")
    rng = np.random.default_rng(3)
    for seed in range(3):
        q, v = free_state(robot, seed)
        tau = 0.01 * rng.standard_normal(3)
        a = kkt.acceleration(q, v, tau)
        assert np.abs(rigid.acceleration(q, v, tau) - a).max() < 1e-10 * np.abs(a).max()


# -- the paper's check: inverse then forward dynamics, every mode, both robots ----------------
@pytest.mark.parametrize("name,objective", [(n, o) for n, modes in ROBOT_MODES.items()
                                            for o in modes])
def test_round_trip_every_mode(spiral_results, name, objective):
    """Every mode on the 3-RRR and the 5-bar, and the other library robots (planar
    platforms with a rotating end effector, the spatial delta with its free-flyer
    platform, which exercises the Lie-group (RKMK) integration)."""
    robot, res = spiral_results[name, objective]
    sim = simulate(robot, TorqueTable(res.t, res.tau, res.actuated), q0=res.motion.q[0],
                   v0=res.motion.v[0])
    err = np.abs(sim.x - res.motion.x).max(axis=0)
    assert np.all(err <= EE_TARGET), err  # m, or rad for rz
    assert sim.max_loop_residual <= LOOP_TARGET
    assert sim.steps == len(res.t) - 1


@pytest.mark.parametrize("method,dynamics", [("ab4", "kkt"), ("rk4", "rigid"), ("ab4", "rigid")])
def test_round_trip_other_schemes(spiral_results, method, dynamics):
    robot, res = spiral_results["3rrr", "min-force"]
    sim = simulate(robot, TorqueTable(res.t, res.tau, res.actuated), q0=res.motion.q[0],
                   v0=res.motion.v[0], method=method, dynamics=dynamics)
    assert np.abs(sim.x - res.motion.x).max() <= EE_TARGET
    assert sim.max_loop_residual <= LOOP_TARGET


def test_round_trip_through_the_cli(spiral_results, tmp_path):
    robot, res = spiral_results["3rrr", "min-force"]
    write_csv(tmp_path / "torques.csv", *torques_table(res))
    spiral = reference_spiral(1000)
    write_csv(tmp_path / "spiral.csv", *spiral.to_csv_rows())
    r = cli("simulate", "3rrr", "--torques", tmp_path / "torques.csv", "--trajectory",
            tmp_path / "spiral.csv", "-o", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    import json
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert max(summary["max_error"].values()) <= EE_TARGET
    assert summary["max_loop_residual"] <= LOOP_TARGET
    with open(tmp_path / "out" / "simulation.csv") as fh:
        header = next(csv.reader(fh))
    assert header[:4] == ["t", "x", "y", "loop_residual"]


# -- torque input --------------------------------------------------------------------------
def test_spline_is_exact_for_cubics_and_matches_scipy():
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 1, 30))
    coeffs = rng.standard_normal((4, 2))
    poly = lambda x: sum(coeffs[k] * np.asarray(x)[..., None] ** k for k in range(4))  # noqa: E731
    table = TorqueTable(t, poly(t), ("a", "b"))
    x = np.linspace(t[0], t[-1], 301)
    assert np.abs(np.array([table(xi) for xi in x]) - poly(x)).max() < 1e-10
    scipy_interp = pytest.importorskip("scipy.interpolate")
    y = np.column_stack([np.sin(7 * t), np.exp(t)])
    table = TorqueTable(t, y, ("a", "b"))
    ref = scipy_interp.CubicSpline(t, y, bc_type="not-a-knot")(x)
    assert np.abs(np.array([table(xi) for xi in x]) - ref).max() < 1e-10


def test_torque_table_rejects_bad_values():
    t = np.linspace(0, 1, 5)
    with pytest.raises(TorqueInputError, match="finite"):
        TorqueTable(t, np.where(t > 0.5, np.nan, 0.0)[:, None], ("A1",))
    with pytest.raises(TorqueInputError, match="not increasing"):
        TorqueTable(t[[0, 2, 1, 3, 4]], np.zeros((5, 1)), ("A1",))
    with pytest.raises(TorqueInputError, match="not thrice"):
        TorqueTable(t[[0, 1, 1, 1, 4]], np.zeros((5, 1)), ("A1",))
    with pytest.raises(TorqueInputError, match="no torques at t"):
        TorqueTable(t, np.zeros((5, 1)), ("A1",))(1.5)


def write_rows(path, rows):
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    return path


@pytest.fixture(scope="module")
def good_rows(spiral_results):
    _, res = spiral_results["3rrr", "min-force"]
    header, table = torques_table(res)
    return [header] + [[repr(float(x)) for x in row] for row in table[:50]]


@pytest.mark.parametrize("case,match", [
    ("unknown", r"\['Q9'\] are not joints"),
    ("passive", r"\['B3'\] is not actuated in any set"),
    ("missing", r"closest set 'non_redundant' also needs \['A2'\]"),
    ("nan", r"line 11: column 'A2' is nan"),
    ("text", r"line 11: column 'A2' is not a number"),
    ("time", r"not strictly increasing at line 21"),
    ("no_t", r"no 't' column"),
    ("short", r"at least 2"),
    ("empty", r"empty"),
])
def test_bad_torque_files(rrr, tmp_path, good_rows, case, match):
    rows = [list(r) for r in good_rows]
    if case == "unknown":
        rows[0][3] = "Q9"
    elif case == "passive":
        rows[0][3] = "B3"
    elif case == "missing":
        rows = [r[:2] for r in rows]
    elif case == "nan":
        rows[10][2] = "nan"
    elif case == "text":
        rows[10][2] = "abc"
    elif case == "time":
        rows[20][0] = rows[18][0]
    elif case == "no_t":
        rows[0][0] = "time"
    elif case == "short":
        rows = rows[:2]
    elif case == "empty":
        rows = []
    path = write_rows(tmp_path / f"{case}.csv", rows)
    with pytest.raises(TorqueInputError, match=match):
        load_torques_csv(path, rrr)
    out = tmp_path / f"out_{case}"
    r = cli("simulate", "3rrr", "--torques", path, "-o", out)
    assert r.returncode == 2
    assert "error" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]


def test_columns_checked_against_the_requested_actuation(rrr, tmp_path, good_rows):
    path = write_rows(tmp_path / "t.csv", good_rows)
    table, name = load_torques_csv(path, rrr)
    assert name == "redundant" and table.joints == ("A1", "A2", "A3")
    with pytest.raises(TorqueInputError, match=r"not actuated \['A3'\]"):
        load_torques_csv(path, rrr, "non_redundant")
    shuffled = [[r[0], r[3], r[1], r[2]] for r in good_rows]  # column order is free
    table2, _ = load_torques_csv(write_rows(tmp_path / "s.csv", shuffled), rrr)
    assert np.array_equal(table2.tau, table.tau)


@pytest.mark.parametrize("engine", ["pinocchio", "mujoco"])
@pytest.mark.parametrize("use_dt", [False, True])
def test_span_beyond_the_torque_table_is_refused(rrr, tmp_path, good_rows, engine, use_dt):
    """An end time after the last torque sample (with or without --dt, in both engines)
    is refused before integrating, naming the table's end; so is a start before it."""
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    path = write_rows(tmp_path / "t.csv", good_rows)
    table, name = load_torques_csv(path, rrr)
    q0, v0 = rest_state(rrr)
    dt = {"dt": float(np.diff(table.t).min())} if use_dt else {}
    later = table.t_end + 10 * float(np.diff(table.t).max())
    with pytest.raises(TorqueInputError, match=rf"end at t = {table.t_end!r} s") as info:
        simulate(rrr, table, q0=q0, v0=v0, actuation=name, engine=engine, t_end=later, **dt)
    assert repr(later) in str(info.value)
    with pytest.raises(TorqueInputError, match=rf"start at t = {table.t_start!r} s"):
        simulate(rrr, table, q0=q0, v0=v0, actuation=name, engine=engine,
                 t0=table.t_start - 1.0, **dt)
    out = tmp_path / "out"
    r = cli("simulate", "3rrr", "--torques", path, "--engine", engine, "--t-end", later,
            *(["--dt", dt["dt"]] if use_dt else []), "-o", out)
    assert r.returncode == 2, r.stderr
    assert f"end at t = {table.t_end!r} s" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    # the table's own end (within its margin) is accepted
    res = simulate(rrr, table, q0=q0, v0=v0, actuation=name, engine=engine,
                   t_end=table.t_end * (1 + 1e-12), **dt)
    assert res.t[-1] == pytest.approx(table.t_end, rel=1e-9)


def test_foreign_output_folder_refused_before_simulating(tmp_path, good_rows, capsys,
                                                         monkeypatch):
    import parallel_dyn.simulation.simulate as forward
    from parallel_dyn.cli import main
    monkeypatch.setattr(forward, "simulate", lambda *a, **k: pytest.fail("simulated"))
    path = write_rows(tmp_path / "t.csv", good_rows)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["simulate", "3rrr", "--torques", str(path), "-o", str(foreign)]) == 2
    assert "not written by parallel_dyn" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_torque_function_is_checked(rrr):
    q0, v0 = rest_state(rrr)
    with pytest.raises(TorqueInputError, match="returned 2 torques"):
        simulate(rrr, lambda t: np.zeros(2), q0=q0, v0=v0, t_end=0.01, dt=1e-3)
    with pytest.raises(TorqueInputError, match=r"non-finite"):
        simulate(rrr, TorqueFunction(lambda t: [0.0, np.nan if t > 0.004 else 0.0, 0.0],
                                     rrr.actuation()), q0=q0, v0=v0, t_end=0.01, dt=1e-3)


# -- bad start states and divergence ---------------------------------------------------------
def test_start_state_violating_the_loops(rrr):
    q0, v0 = rest_state(rrr)
    joints = rrr.actuation()
    bad_q = q0.copy()
    bad_q[0] += 1e-3
    with pytest.raises(SimulationError, match="violates the loop closures") as info:
        simulate(rrr, lambda t: np.zeros(len(joints)), q0=bad_q, v0=v0, t_end=0.1, dt=1e-3)
    assert info.value.t == 0.0
    bad_v = np.zeros_like(v0)
    bad_v[0] = 1.0  # A1 turns alone: the loops open
    with pytest.raises(SimulationError, match="start velocity opens the loops"):
        simulate(rrr, lambda t: np.zeros(len(joints)), q0=q0, v0=bad_v, t_end=0.1, dt=1e-3)
    with pytest.raises(SimulationError, match="shapes"):
        simulate(rrr, lambda t: np.zeros(len(joints)), q0=q0[:3], v0=v0, t_end=0.1, dt=1e-3)


def test_divergent_step_names_the_time(spiral_results, tmp_path):
    robot, res = spiral_results["3rrr", "min-force"]
    table = TorqueTable(res.t, res.tau, res.actuated)
    with pytest.raises(SimulationError, match=r"at t = [0-9.]+ s: the loops opened") as info:
        simulate(robot, table, q0=res.motion.q[0], v0=res.motion.v[0], dt=0.05)
    assert 0.0 < info.value.t <= 0.5
    write_csv(tmp_path / "torques.csv", *torques_table(res))
    r = cli("simulate", "3rrr", "--torques", tmp_path / "torques.csv", "--dt", "0.05",
            "-o", tmp_path / "out")
    assert r.returncode == 2
    assert "failed at t = " in r.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_engine_and_options(rrr):
    q0, v0 = rest_state(rrr)
    with pytest.raises(SimulationError, match="unknown engine"):
        simulate(rrr, lambda t: np.zeros(3), q0=q0, v0=v0, t_end=0.1, dt=1e-3, engine="adams")
    with pytest.raises(SimulationError, match="unknown method"):
        simulate(rrr, lambda t: np.zeros(3), q0=q0, v0=v0, t_end=0.1, dt=1e-3, method="euler")
    with pytest.raises(SimulationError, match="dt is required"):
        simulate(rrr, lambda t: np.zeros(3), q0=q0, v0=v0, t_end=0.1)


def test_torque_table_jumps_at_a_repeated_time(tmp_path):
    """A time given twice is a jump: each piece is interpolated on its own (a cubic on
    each side reproduced exactly), the table is right-continuous there and ``left``
    gives the value before it; a torques CSV may repeat a time once."""
    a = np.linspace(0.0, 1.0, 6)
    b = np.linspace(1.0, 2.0, 6)
    t = np.r_[a, b]
    y = np.r_[a**3, 5.0 - b**3][:, None]
    table = TorqueTable(t, y, ("A1",))
    assert table.jumps.tolist() == [1.0] and table.times.size == 11
    for x in (0.3, 0.77):
        assert table(x)[0] == pytest.approx(x**3, abs=1e-12)
    for x in (1.2, 1.9):
        assert table(x)[0] == pytest.approx(5.0 - x**3, abs=1e-12)
    assert table(1.0)[0] == pytest.approx(4.0) and table.left(1.0)[0] == pytest.approx(1.0)
    assert table.left(0.5)[0] == pytest.approx(0.125)
    f = tmp_path / "torques.csv"
    f.write_text("t,A1\n" + "".join(f"{float(ti)!r},{float(yi)!r}\n"
                                     for ti, yi in zip(t, y[:, 0])))
    from parallel_dyn.fileio import read_time_table
    cols, read = read_time_table(f, "torques", TorqueInputError, lambda h: h, jumps=True)
    assert np.array_equal(read[:, 0], t)
    with pytest.raises(TorqueInputError, match="not strictly increasing"):
        read_time_table(f, "torques", TorqueInputError, lambda h: h)
