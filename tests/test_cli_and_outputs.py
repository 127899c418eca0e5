"""The CLI end to end, the output contract, and the parametric generators."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from parallel_dyn.model import analytic
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.native import robots_dir
from parallel_dyn.model.generators.planar import (FiveBarParameters, PlanarRRRParameters, dump_yaml,
                                     five_bar_urdf, five_bar_yaml, planar_rrr_urdf,
                                     planar_rrr_yaml, write_planar_rrr)
from parallel_dyn.kinematics.solvers import track
from parallel_dyn.report.tables import write_csv
from parallel_dyn.trajectories.base import reference_spiral


def cli(*args):
    return subprocess.run([sys.executable, "-m", "parallel_dyn", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def test_committed_robots_are_what_the_generators_write():
    assert (robots_dir() / "3rrr" / "robot.urdf").read_text() == planar_rrr_urdf(PlanarRRRParameters())
    assert (robots_dir() / "3rrr" / "robot.yaml").read_text() == dump_yaml(planar_rrr_yaml(PlanarRRRParameters()))
    assert (robots_dir() / "5bar" / "robot.urdf").read_text() == five_bar_urdf(FiveBarParameters())
    assert (robots_dir() / "5bar" / "robot.yaml").read_text() == dump_yaml(five_bar_yaml(FiveBarParameters()))


def test_paper_robot_parameters(rrr):
    # paper-notes.md: link mass 40 mm^2 * 244 mm * 2.7e-3 g/mm^3 = 26.352 g, m3 = one link
    for i in (1, 2, 3):
        inertia = rrr.model.inertias[rrr.joint_id(f"A{i}")]
        assert inertia.mass == pytest.approx(26.352e-3, rel=1e-12)
        assert inertia.lever[0] == pytest.approx(0.122)
        assert inertia.inertia[2, 2] == pytest.approx(26.352e-3 * 0.244**2 / 12, rel=1e-12)
    assert rrr.model.inertias[rrr.joint_id("Py")].mass == pytest.approx(26.352e-3)


def test_a_generated_variant_runs_through_the_same_code(tmp_path):
    folder = write_planar_rrr(tmp_path / "long", PlanarRRRParameters(l1=0.3, l2=0.26, m3=0.05))
    robot = load_robot(folder)
    traj = reference_spiral(21)
    generic = track(robot, traj, analytic=False)
    closed = analytic.inverse_kinematics(robot, traj.x)
    assert np.abs(generic.q - closed).max() < 1e-10
    assert robot.model.inertias[robot.joint_id("Py")].mass == pytest.approx(0.05)
    r = cli("generate", "3rrr", "-o", tmp_path / "cli", "--l1", "0.25", "--mass", "0.03")
    assert r.returncode == 0, r.stderr
    assert load_robot(tmp_path / "cli").model.inertias[1].mass == pytest.approx(2700 * 40e-6 * 0.25)
    r = cli("generate", "3rrr", "-o", tmp_path / "bad", "--l1", "-1")
    assert r.returncode == 2 and "positive" in r.stderr


@pytest.mark.parametrize("distribution", ["non-redundant", "min-force", "min-power", "min-norm"])
def test_inverse_dynamics_cli_output_contract(tmp_path, distribution):
    traj = reference_spiral(51)
    f = tmp_path / "spiral.csv"
    write_csv(f, *traj.to_csv_rows())
    out = tmp_path / "out"
    r = cli("inverse-dynamics", "3rrr", "--trajectory", f, "--distribution", distribution,
            "-o", out, "--no-plots")
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""  # stdout stays clean; status goes to stderr
    header, tau = read_csv(out / "torques.csv")
    expected = ["t", "A1", "A2"] if distribution == "non-redundant" else ["t", "A1", "A2", "A3"]
    assert header == expected and tau.shape == (51, len(expected))
    assert np.allclose(tau[:, 0], traj.t)
    header, forces = read_csv(out / "joint_forces.csv")
    assert header == ["t"] + [f"B{i}_{c}" for i in (1, 2, 3) for c in ("fx", "fy", "fz")]
    summary = json.loads((out / "summary.json").read_text())
    peak = summary["effort_peak"]
    assert set(peak) == set(expected[1:])
    for j in expected[1:]:
        assert peak[j] == pytest.approx(np.abs(tau[:, expected.index(j)]).max())
        assert summary["effort_peak_paper"][j] == pytest.approx(peak[j] * 1e9)
    fB1 = np.linalg.norm(forces[:, 1:4], axis=1).max()
    assert summary["passive_force_peak_uN"]["B1"] == pytest.approx(fB1 * 1e6)
    header, joints = read_csv(out / "joints.csv")
    assert header[:4] == ["t", "A1_q", "A1_v", "A1_a"] and "Py_a" in header
    # the end-effector joints replay the trajectory itself
    assert np.allclose(joints[:, header.index("Px_q")], traj.x[:, 0], atol=1e-12)
    assert np.allclose(joints[:, header.index("Py_v")], traj.x_dot[:, 1], atol=1e-9)
    assert oct((out / "torques.csv").stat().st_mode & 0o777) != oct(0o600)


def test_five_bar_through_the_cli(tmp_path):
    from conftest import circle
    robot = load_robot("5bar")
    f = tmp_path / "circle.csv"
    write_csv(f, *circle(robot.working_mode().task, 0.02, n=31).to_csv_rows())
    r = cli("inverse-dynamics", "5bar", "--trajectory", f, "--distribution", "min-force",
            "-o", tmp_path / "out")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "torques.png").stat().st_size > 1000
    header, _ = read_csv(tmp_path / "out" / "torques.csv")
    assert header == ["t", "A1", "A2"]


def test_paper_command(tmp_path):
    out = tmp_path / "paper"
    r = cli("paper", "-o", out, "--samples", "101", "--no-svg")
    assert r.returncode == 0, r.stderr
    # stderr is not a terminal here: the stages show as plain lines, one each
    stages = [x.split(", ")[0] for x in r.stderr.splitlines() if x.startswith("paper study: ")]
    assert stages[:2] == ["paper study: stage 1/8: tracking", "paper study: stage 2/8: non-redundant"]
    assert stages[-1] == "paper study: all 8 stages done" and len(stages) == 9
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["modes"]) == {"non-redundant", "min-force", "min-power", "min-norm"}
    ratio = summary["ratios"]["effort_peak_min_force_over_non_redundant"]
    assert 0.4 < ratio < 0.65
    for name in ("fig3_4_trajectory", "fig5_6_joint_rates", "fig7_torques",
                 "fig8_9_passive_forces", "fig1_workspace_singularity"):
        assert (out / f"{name}.png").stat().st_size > 5000
    for mode in summary["modes"]:
        assert (out / "modes" / mode / "torques.csv").is_file()
    # the non-redundant A1/A2 pair has a type II curve inside the workspace; all three do not
    assert summary["workspace"]["type_II_sign_change_inside"]["non_redundant"] is True
    assert summary["workspace"]["min_type_II"]["redundant"] > 10 * summary["workspace"]["min_type_II"]["non_redundant"]
    # the output is exactly the documented set of files (no staging leftovers)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
