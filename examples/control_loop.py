"""A 1 kHz control loop on the 3-RRR: one inverse-dynamics call per tick.

    python examples/control_loop.py [OUTPUT_DIR]

The reference spiral (0.5 s) sampled at 1 kHz is fed tick by tick, as a controller's
reference generator would, to an ``InverseDynamicsController`` prepared once
(min-force on the redundant set, the robot's limits). Each tick returns the three
motor torques and the reaction wrenches at the passive joints B1, B2, B3. Writes
torques.csv (t, the torques [N*m], |F_Bi| [N]) and summary.json (the cost per tick,
and the largest difference from ``inverse_dynamics`` on the whole spiral).
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

import parallel_dyn as pd

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples/control_loop")
out.mkdir(parents=True, exist_ok=True)
robot = pd.load_robot("3rrr")
spiral = pd.reference_spiral(501)                   # 0.5 s at 1 kHz
ctl = pd.InverseDynamicsController(robot, "min-force")

rows, costs = [], []
for k, t in enumerate(spiral.t):                    # the control loop
    t0 = time.perf_counter()
    tau, wrenches = ctl(spiral.x[k], spiral.x_dot[k], spiral.x_ddot[k])
    costs.append(time.perf_counter() - t0)
    rows.append([t, *tau, *np.linalg.norm(wrenches[:, :3], axis=1)])  # copies the buffers
rows = np.array(rows)

batch = pd.inverse_dynamics(robot, spiral, "min-force")
diff = np.abs(rows[:, 1:4] - batch.tau).max() / np.abs(batch.tau).max()
head = ["t [s]"] + [f"tau_{j} [{u}]" for j, u in robot.effort_units(ctl.actuated).items()] + \
       [f"|F_{j}| [N]" for j in ctl.wrench_joints]
np.savetxt(out / "torques.csv", rows, delimiter=",", header=",".join(head), comments="")
summary = {"robot": robot.name, "objective": ctl.objective, "backend": ctl.backend,
           "ticks": len(rows), "tick_median_us": float(np.median(costs) * 1e6),
           "tick_max_us": float(np.max(costs) * 1e6),
           "max_relative_difference_from_batch": float(diff)}
(out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
print(f"{len(rows)} ticks on the {ctl.backend} path: median {summary['tick_median_us']:.1f} us "
      f"per tick; torques equal inverse_dynamics' to {diff:.1e} (relative)")
print(f"wrote torques.csv, summary.json to {out}")
