"""Two self-contained HTML views of the 3-RRR on the spiral: min-power and min-force.

    python examples/viewer_html.py [OUTPUT_DIR]

Each file replays the motion offline with arrows for the reaction forces at the
passive joints B1..B3 and curved arrows for the motor torques. The min-force view
reuses the scales of the min-power one (whose forces and torques are larger), so
arrow sizes compare across the two distribution modes.
Open a file in a browser; append #t=0.3 to its URL to freeze it at t = 0.3 s.
The two files are this example's own output: a rerun replaces them (force=True).
"""
import sys
from pathlib import Path

from parallel_dyn.importers import load_robot
from parallel_dyn.dynamics.pipeline import inverse_dynamics
from parallel_dyn.trajectories.base import reference_spiral
from parallel_dyn.viewer import ViewerMotion, export_html

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/views")
out.mkdir(parents=True, exist_ok=True)
robot = load_robot("3rrr")
spiral = reference_spiral(200)

scales = {}
for objective in ("min-power", "min-force"):
    motion = ViewerMotion.from_result(inverse_dynamics(robot, spiral, objective))
    path = out / f"3rrr_{objective}.html"
    legend = export_html(robot, path, motion=motion, max_frames=100, force=True, **scales)
    scales = {"force_scale": legend.force_scale, "torque_scale": legend.torque_scale}
    print(path)
    for line in legend.lines():
        print("   ", line)
