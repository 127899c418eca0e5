"""MuJoCo as the independent engine: the MJCF export, the replay, the inverse-dynamics check.

The exported model is first checked term by term against Pinocchio (mass matrix,
bias forces with gravity, site placements) at random states, then used: the replayed
spiral must agree with the plan and with our simulator within 1e-3 mm, and MuJoCo's
projected closed-loop dynamics must be balanced by our torques within 1e-6 relative.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

mujoco = pytest.importorskip("mujoco")

from conftest import ROBOT_MODES  # noqa: E402
from parallel_dyn.model.closures import LoopConstraints, make_closure  # noqa: E402
from parallel_dyn.importers import load_robot  # noqa: E402
from parallel_dyn.errors import ExportError, SimulationError  # noqa: E402
from parallel_dyn.simulation.simulate import rest_state, simulate  # noqa: E402
from parallel_dyn.simulation.torques import TorqueFunction  # noqa: E402
from parallel_dyn.simulation.mjcf_export import compile_model, export_mjcf  # noqa: E402
from parallel_dyn.simulation.mujoco_engine import MujocoSimulator  # noqa: E402
from parallel_dyn.report.tables import torques_table, write_csv  # noqa: E402
from parallel_dyn.studies.verify import mujoco_id_agreement, replay  # noqa: E402

EE_TARGET = 1e-6  # 1e-3 mm
LOOP_TARGET = 1e-9


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


# -- the export, term by term ------------------------------------------------------------------
@pytest.mark.parametrize("name", list(ROBOT_MODES))
def test_exported_dynamics_equal_pinocchio(name):
    """Mass matrix, bias forces (with gravity) and site positions of the MJCF model equal
    Pinocchio's at random states. The 3-RRR's massless Px slider and the delta's
    universal-joint crosses are merged into their child bodies, and the delta's platform
    is a free joint, whose MuJoCo velocity has its linear part in world axes: the
    comparison goes through qvel = T v, qacc = T a + Tdot v (M_pin = T^T M T,
    h_pin = T^T (h + M Tdot v))."""
    robot = load_robot(name)
    robot.model.gravity = pin.Motion(np.array([0.3, -9.81, -2.0]), np.zeros(3))
    sim = MujocoSimulator(robot)
    m, d = sim.model, sim.data
    assert m.nv == robot.model.nv and m.neq == len(robot.loops.closures)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = pin.randomConfiguration(robot.model, -np.pi * np.ones(robot.model.nq),
                                    np.pi * np.ones(robot.model.nq))
        v = rng.standard_normal(robot.model.nv)
        sim.set_state(q, v)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        T, Tdv = sim.velocity_map(q, v)
        M_pin = pin.crba(robot.model, robot.data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert np.allclose(T.T @ M @ T, M_pin, rtol=1e-12, atol=1e-14)
        h_pin = pin.nonLinearEffects(robot.model, robot.data, q, v)
        assert np.allclose(T.T @ (np.asarray(d.qfrc_bias) + M @ Tdv), h_pin, rtol=1e-11,
                           atol=1e-12)
        pin.framesForwardKinematics(robot.model, robot.data, q)
        for frame, site in sim.exported.sites.items():
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
            p_pin = robot.data.oMf[robot.model.getFrameId(frame)].translation
            assert np.allclose(d.site_xpos[sid], p_pin, atol=1e-13)
        q_back, v_back = sim.get_state()
        assert np.allclose(pin.difference(robot.model, q, q_back), 0, atol=1e-12)
        assert np.allclose(v_back, v, atol=1e-12)


def test_export_refuses_what_it_cannot_represent(tmp_path):
    robot = load_robot("5bar")
    c = robot.loops.closures[0]
    # a plane the tree does not keep the tips in: a connect would over-constrain it
    robot = dataclasses.replace(robot, loops=LoopConstraints(
        [dataclasses.replace(c, normal=np.array([1.0, 0.0, 0.0]))]))
    with pytest.raises(ExportError, match="planar_point closure 'C'"):
        export_mjcf(robot)
    # a subspace closure goes out as its full point only where the rows it drops hold:
    # dropping z (the plane's normal) is fine, dropping y (the tree moves it) is not
    for rows, ok in (([0, 1], True), ([0, 2], False)):
        robot = dataclasses.replace(robot, loops=LoopConstraints([make_closure(
            "subspace", robot.model, name="S", frame_a=c.frame_a, frame_b=c.frame_b,
            basis=np.eye(3)[:, rows], parent_kind="point")]))
        if ok:
            export_mjcf(robot)
            continue
        with pytest.raises(ExportError, match="subspace closure 'S': the rows it drops"):
            export_mjcf(robot)


def test_exported_file_loads_in_mujoco(tmp_path):
    exported = export_mjcf(load_robot("3rrr"))
    path = exported.write(tmp_path / "3rrr.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.nu == 3 and m.neq == 3
    assert [m.actuator(i).name for i in range(m.nu)] == ["motor_A1", "motor_A2", "motor_A3"]
    compile_model(exported)


# -- replay -------------------------------------------------------------------------------
@pytest.mark.parametrize("name,objective", [("3rrr", "min-force"), ("3rrr", "non-redundant"),
                                            ("5bar", "non-redundant"),
                                            ("4rrr_platform", "min-force"),
                                            ("delta", "non-redundant")])
def test_mujoco_replay_agrees_with_plan_and_ours(spiral_results, name, objective):
    robot, res = spiral_results[name, objective]
    mode = replay(robot, res, id_samples=0)
    ours, mj = mode.runs["pinocchio"], mode.runs["mujoco"]
    assert np.abs(mj.x - ours.x).max() <= EE_TARGET
    assert np.abs(mj.x - res.motion.x).max() <= EE_TARGET
    assert np.abs(ours.x - res.motion.x).max() <= EE_TARGET
    assert mj.max_loop_residual <= LOOP_TARGET
    # the loop is held far tighter by the projection than by MuJoCo's soft constraints
    assert ours.max_loop_residual * 1000 <= mj.max_loop_residual


@pytest.mark.parametrize("name", list(ROBOT_MODES))
def test_mujoco_dynamics_balance_our_torques(spiral_results, name):
    for objective in ROBOT_MODES[name]:
        robot, res = spiral_results[name, objective]
        check = mujoco_id_agreement(robot, res, samples=9)
        assert check["relative_residual_max"] <= 1e-6, (objective, check)
        assert check["tree_terms_relative_max"] <= 1e-10
        if len(res.actuated) == robot.dof:
            assert check["relative_torque_difference_max"] <= 1e-6
        assert check["meets_target"]


def test_mujoco_divergence_and_bad_start(rrr):
    q0, v0 = rest_state(rrr)
    sim = MujocoSimulator(rrr)
    huge = TorqueFunction(lambda t: np.array([1e12, -1e12, 1e12]), rrr.actuation())
    with pytest.raises(SimulationError, match=r"mujoco simulation failed at t = ") as info:
        sim.run(huge, q0, v0, t0=0.0, t_end=0.01, dt=1e-4)
    assert 0.0 < info.value.t <= 0.01
    bad = q0.copy()
    bad[1] += 1e-3
    with pytest.raises(SimulationError, match="violates the loop closures"):
        simulate(rrr, lambda t: np.zeros(3), q0=bad, v0=v0, t_end=0.01, dt=1e-4, engine="mujoco")


def test_verify_progress_reports_the_index_of_each_objective(spiral_results):
    """progress(k) gets the index of the objective just done, like every library callback
    (the CLI's bar shows k + 1 done)."""
    from parallel_dyn.studies.verify import verify
    modes = ("min-force", "non-redundant")
    robot, res = spiral_results["3rrr", modes[0]]
    calls = []
    report = verify(robot, res.motion, modes, engines=("pinocchio",), id_samples=0,
                    results={m: spiral_results["3rrr", m][1] for m in modes},
                    progress=calls.append)
    assert calls == [0, 1] and list(report.modes) == list(modes)


# -- CLI -----------------------------------------------------------------------------------
def test_cli_simulate_in_mujoco(spiral_results, tmp_path):
    robot, res = spiral_results["3rrr", "min-force"]
    write_csv(tmp_path / "torques.csv", *torques_table(res))
    r = cli("simulate", "3rrr", "--torques", tmp_path / "torques.csv", "--engine", "mujoco",
            "--trajectory", "spiral", "-o", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["engine"] == "mujoco"
    assert max(summary["max_error"].values()) <= EE_TARGET


def test_cli_verify(tmp_path):
    out = tmp_path / "ver"
    r = cli("verify", "3rrr", "--trajectory", "spiral", "--distribution", "min-force", "-o", out)
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "verify.json").read_text())
    mode = summary["modes"]["min-force"]
    for engine in ("pinocchio", "mujoco"):
        e = mode["engines"][engine]
        assert max(e["max_error"].values()) <= EE_TARGET
        assert e["max_loop_residual"] <= LOOP_TARGET
    assert max(mode["mujoco_vs_pinocchio_max"].values()) <= EE_TARGET
    assert mode["mujoco_inverse_dynamics"]["meets_target"]
    assert summary["all_targets_met"]
    with open(out / "tracking.csv") as fh:
        header = fh.readline().strip().split(",")
    assert header[:3] == ["t", "x_plan", "y_plan"]
    assert {"ex_pinocchio", "ey_mujoco", "loop_mujoco"} <= set(header)
    assert (out / "tracking.png").stat().st_size > 10_000
    assert (out / "torques.csv").exists()
    assert "paper_adams_error_m" not in summary  # the paper's comparison lives in its study
    assert summary["missed_targets"] == []


def test_cli_verify_names_a_missed_target(tmp_path):
    """A target too tight to meet: exit 3, and stderr names mode, engine, value and target
    (the replay's true error, about 1e-11 m on this motion, is above 1e-15)."""
    out = tmp_path / "ver"
    r = cli("verify", "5bar", "--trajectory", str(_fivebar_csv(tmp_path)), "--distribution",
            "non-redundant", "--engines", "pinocchio", "--ee-tolerance", "1e-15",
            "--no-plots", "-o", out)
    assert r.returncode == 3, r.stderr
    summary = json.loads((out / "verify.json").read_text())
    assert summary["targets"]["ee_error_m_or_rad"] == 1e-15
    missed = summary["missed_targets"]
    assert missed and all("non-redundant, pinocchio: end-effector error" in m for m in missed)
    worst = max(summary["modes"]["non-redundant"]["engines"]["pinocchio"]["max_error"].values())
    assert worst > 1e-15 and f"{worst:.3e}" in r.stderr and "--ee-tolerance" in r.stderr
    bad = cli("verify", "5bar", "--trajectory", "spiral", "--distribution", "non-redundant",
              "--loop-tolerance", "-1", "-o", tmp_path / "bad")
    assert bad.returncode == 2 and "loop_residual must be a positive" in bad.stderr
    assert not (tmp_path / "bad").exists()


def _fivebar_csv(tmp_path):
    """A short circle of the 5-bar around its home point, as a trajectory CSV."""
    from conftest import circle

    from parallel_dyn.importers import load_robot
    robot = load_robot("5bar")
    traj = circle(robot.working_mode().task, 0.01, n=41, duration=0.2)
    header, table = traj.to_csv_rows()
    path = tmp_path / "circle.csv"
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="")
    return path


def cli_with_tty_stderr(*args):
    """Run the CLI with stderr on a pseudo-terminal (so the progress bar is drawn):
    (exit status, what the terminal received)."""
    import os
    import pty
    import threading
    master, slave = pty.openpty()
    chunks = []

    def drain():
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO once the child has closed the terminal
                return
            if not data:
                return
            chunks.append(data)
    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        r = subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                           stdout=subprocess.PIPE, stderr=slave, timeout=300)
    finally:
        os.close(slave)
        reader.join(10)
        os.close(master)
    return r.returncode, b"".join(chunks).decode(errors="replace")


def test_cli_verify_on_a_terminal(tmp_path):
    """With stderr a terminal the progress bar is drawn over the modes (the library
    reports each mode's index); the run ends normally."""
    code, err = cli_with_tty_stderr("verify", "3rrr", "--trajectory", "spiral", "--distribution",
                                    "min-force", "--distribution", "min-norm", "--engines",
                                    "pinocchio", "--no-plots", "-o", tmp_path / "ver")
    assert code == 0, err
    assert "Traceback" not in err and "2/2" in err
    assert "min-norm: pinocchio" in err and (tmp_path / "ver" / "verify.json").exists()


def test_cli_verify_missed_target_exits_3(tmp_path):
    """A MuJoCo step 20 times the default (its constraints are soft with a time constant
    of two steps) against our simulator's loop target: a target is missed, the files are
    still written, exit status 3."""
    out = tmp_path / "ver"
    r = cli("verify", "3rrr", "--trajectory", "spiral", "--distribution", "min-force",
            "--engines", "mujoco", "--mujoco-dt", "2e-3", "--mujoco-loop-tolerance", "1e-9",
            "--no-plots", "-o", out)
    assert r.returncode == 3, r.stderr
    assert "target missed: min-force, mujoco:" in r.stderr
    summary = json.loads((out / "verify.json").read_text())
    assert summary["all_targets_met"] is False
    run = summary["modes"]["min-force"]["engines"]["mujoco"]
    targets = summary["targets"]
    missed = [run["max_loop_residual"] > targets["mujoco_loop_residual"],
              max(run["max_error"].values()) > targets["ee_error_m_or_rad"]]
    assert any(missed)
    assert run["meets_loop_target"] is not missed[0] and run["meets_ee_target"] is not missed[1]
    assert (out / "tracking.csv").exists() and (out / "torques.csv").exists()


def test_cli_verify_foreign_output_folder_refused_before_verifying(tmp_path, capsys,
                                                                  monkeypatch):
    import parallel_dyn.studies.verify as verify
    from parallel_dyn.cli import main
    monkeypatch.setattr(verify, "verify", lambda *a, **k: pytest.fail("verified"))
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    assert main(["verify", "3rrr", "--trajectory", "spiral", "--distribution", "min-force",
                 "-o", str(foreign)]) == 2
    assert "not written by parallel_dyn" in capsys.readouterr().err
    assert [p.name for p in foreign.iterdir()] == ["notes.txt"]


def test_cli_verify_bad_input_leaves_nothing(tmp_path):
    out = tmp_path / "ver"
    r = cli("verify", "3rrr", "--trajectory", tmp_path / "missing.csv", "--distribution",
            "min-force", "-o", out)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    r = cli("verify", "3rrr", "--trajectory", "spiral", "--distribution", "min-force",
            "--engines", "adams", "-o", out)
    assert r.returncode == 2 and "unknown engine" in r.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if "partial" in p.name]
