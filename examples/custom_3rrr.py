"""A custom 3-RRR variant from parallel_dyn.model.generators.planar, compared with the paper's robot.

    python examples/custom_3rrr.py [OUTPUT_DIR]

Writes a robot folder (robot.urdf + robot.yaml) with 20 % longer links and a heavier
end effector, loads it like any robot, and compares the peak actuator torque along
the reference spiral with the built-in 3-RRR, without and with redundant actuation.
"""
import sys
from pathlib import Path

import numpy as np

from parallel_dyn.importers import load_robot
from parallel_dyn.model.generators.planar import PlanarRRRParameters, write_planar_rrr
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import reference_spiral

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/custom_3rrr")
params = PlanarRRRParameters(l1=0.293, l2=0.293, m3=0.05)  # lengths [m], mass [kg]
folder = write_planar_rrr(out / "robot", params)

spiral = reference_spiral(200)
for label, robot in (("paper", load_robot("3rrr")), ("custom", load_robot(folder))):
    for objective in ("non-redundant", "min-force"):
        result = inverse_dynamics(robot, spiral, objective)
        peak = np.abs(result.tau).max()
        force = max(np.linalg.norm(result.joint_force(j), axis=1).max() for j in result.passive_joints)
        print(f"{label:>6} {objective:>14}: peak torque {peak:.4f} N*m on "
              f"{', '.join(result.actuated)}; peak passive force {force:.4f} N")
print(f"robot folder: {folder}")
