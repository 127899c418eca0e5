"""MuJoCo replay cost: the torque at every RK4 stage (mjcb_control, the default) against
the torque held over each step at its midpoint (the former default), same process.

    python3 benchmarks/bench_torque_sampling.py [--robot 6ups] [--repeat 5]

Prints us per MuJoCo step (median and spread over the repeats, the two settings
interleaved in every repeat) and each setting's end-effector error against the plan
(docs/simulation.md, "Verify over the catalog").
"""
from __future__ import annotations

import argparse
import statistics
import warnings

import numpy as np


def main() -> None:
    from parallel_dyn.importers import load_robot
    from parallel_dyn.kinematics.motions import resolve_trajectory
    from parallel_dyn.studies.verify import verify, replay
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="6ups")
    ap.add_argument("--trajectory", default="auto:duration=0.3,samples=100,size=0.02")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(args.robot)
    res = verify(robot, resolve_trajectory(robot, args.trajectory), ("non-redundant",),
                 engines=("pinocchio",), id_samples=0).modes["non-redundant"].inverse
    times = {"stages": [], "midpoint": []}
    errors = {}
    for _ in range(args.repeat):
        for how in times:
            mode = replay(robot, res, engines=("mujoco",), id_samples=0, refine_steps=False,
                          mujoco_options={"torque_sampling": how})
            run = mode.runs["mujoco"]
            times[how].append(run.us_per_step)
            errors[how] = float(np.abs(mode.error("mujoco")).max())
    for how, ts in times.items():
        print(f"{args.robot} MuJoCo RK4 1e-4 s, torque {how:8s}: {statistics.median(ts):7.1f} us/step "
              f"(min {min(ts):.1f}, max {max(ts):.1f}, {len(ts)} repeats); max error {errors[how]:.2e}")
    print(f"ratio stages/midpoint (medians): "
          f"{statistics.median(times['stages']) / statistics.median(times['midpoint']):.2f}")


if __name__ == "__main__":
    main()
