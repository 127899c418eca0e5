"""Inverse dynamics of the planar 5-bar along a circle, written in the CLI's format.

    python examples/five_bar_inverse_dynamics.py [OUTPUT_DIR]

Builds a task trajectory by hand (a 3 cm circle around the working-mode point, with
quintic timing so it starts and ends at rest), computes the two motor torques and
the reaction forces at the passive joints B1, B2, and writes torques.csv,
joint_forces.csv and summary.json (the output of ``parallel-dyn inverse-dynamics``).
"""
import sys
from pathlib import Path

import numpy as np

from parallel_dyn.importers import load_robot
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.report.tables import write_inverse_dynamics
from parallel_dyn.trajectories.base import TaskTrajectory

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/five_bar")
robot = load_robot("5bar")

T, radius, n = 0.5, 0.03, 201                      # duration [s], radius [m], samples
t = np.linspace(0.0, T, n)
u = t / T
s = 10 * u**3 - 15 * u**4 + 6 * u**5                # quintic timing, s(0) = 0, s(1) = 1
ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
dds = (60 * u - 180 * u**2 + 120 * u**3) / T**2
th, dth, ddth = 2 * np.pi * s, 2 * np.pi * ds, 2 * np.pi * dds
c = robot.working_mode().task + np.array([-radius, 0.0])   # circle centre [m]
x = c + radius * np.column_stack([np.cos(th), np.sin(th)])
x_dot = radius * np.column_stack([-np.sin(th), np.cos(th)]) * dth[:, None]
x_ddot = (radius * np.column_stack([-np.cos(th), -np.sin(th)]) * (dth**2)[:, None]
          + radius * np.column_stack([-np.sin(th), np.cos(th)]) * ddth[:, None])
circle = TaskTrajectory(t, x, x_dot, x_ddot, ("x", "y"))

result = inverse_dynamics(robot, circle, "non-redundant")
write_inverse_dynamics(result, out, plots=False)
for k, joint in enumerate(result.actuated):
    print(f"{joint}: peak torque {np.abs(result.tau[:, k]).max():.5f} {result.units[joint]}")
for joint in result.passive_joints:
    print(f"{joint}: peak reaction force {np.linalg.norm(result.joint_force(joint), axis=1).max():.5f} N")
print(f"wrote torques.csv, joint_forces.csv, summary.json to {out}")
