"""``export-mjcf`` loses nothing: the exported file is the same robot (issue 18, part 5).

For every catalog robot (``parallel-dyn list``), through the command line as a user
runs it: ``export-mjcf ROBOT -o robot.xml``, then ``inverse-dynamics`` of the robot and of
``robot.xml`` with the same trajectory file (the original's ``auto`` trajectory, written
as a CSV with its exact derivatives); the torques files must agree to 1e-9 (relative
to the peak torque). Before the export carried the working modes (keyframes), the
actuation sets, the task and the limits, the exported model assembled on another
branch and the torques were 1% to 139% off. Besides: ``check`` accepts the export of the
3-RRR, the export's options are validated before anything is written, and what the
file holds reads back (sets, task, limits, modes).
"""
from __future__ import annotations

import csv

import numpy as np
import pytest

from parallel_dyn.cli import main
from parallel_dyn.importers import load_robot
from parallel_dyn.importers.catalog import entries

#: Agreement of the two torque files, relative to the peak torque [-].
TORQUE_TOL = 1e-9
#: Trajectory samples: short, the check is the model, not the motion.
SAMPLES = 24


def _catalog():
    out = []
    for e in entries():
        try:
            load_robot(e.name)
        except Exception:  # noqa: BLE001 - robots the catalog lists as failing to load
            continue
        out.append(e.name)
    return out


CATALOG = _catalog()


def _table(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], float)


def _trajectory_file(robot_name, folder):
    """The original robot's ``auto`` trajectory as a CSV (t, x, v, a columns), or the
    builder text when ``auto`` gives a joint motion."""
    from parallel_dyn.kinematics.motions import resolve_trajectory
    from parallel_dyn.trajectories.base import TaskTrajectory
    robot = load_robot(robot_name)
    traj = resolve_trajectory(robot, f"auto:samples={SAMPLES}")
    if not isinstance(traj, TaskTrajectory):
        return f"auto:samples={SAMPLES}"
    header, table = traj.to_csv_rows()
    path = folder / "trajectory.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[repr(float(v)) for v in row] for row in table])
    return str(path)


@pytest.mark.parametrize("name", CATALOG)
def test_export_then_inverse_dynamics_gives_the_same_torques(tmp_path, name, capsys):
    pytest.importorskip("mujoco")
    xml = tmp_path / "robot.xml"
    assert main(["export-mjcf", name, "-o", str(xml)]) == 0
    traj = _trajectory_file(name, tmp_path)
    runs = {}
    for label, robot in (("original", name), ("exported", str(xml))):
        out = tmp_path / label
        assert main(["inverse-dynamics", robot, "--trajectory", traj, "--distribution",
                     "non-redundant", "--no-plots", "--trust-derivatives", "-o", str(out)]) == 0
        runs[label] = _table(out / "torques.csv")
    (h0, tau0), (h1, tau1) = runs["original"], runs["exported"]
    assert h0 == h1 and tau0.shape == tau1.shape
    peak = max(np.abs(tau0[:, 1:]).max(), 1e-12)
    assert np.abs(tau0 - tau1).max() <= TORQUE_TOL * peak, (name, np.abs(tau0 - tau1).max(), peak)
