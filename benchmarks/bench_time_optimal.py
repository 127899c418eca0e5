"""Benchmark: time-optimal path parameterisation (issue 20), against yardsticks timed in
the same process.

Usage: python3 benchmarks/bench_time_optimal.py [--repeat 7] [--json FILE]

1. The paper's 3-RRR on its spiral, 1000 grid points, redundant set, min-force, 0.3
   N*m per motor: ``pd.time_optimal`` end to end in-process (path, path dynamics,
   constraints, TOPP-RA, the distribution of the timed motion). Target: <= 0.5 s.
   Yardstick in the same run: ``pd.inverse_dynamics`` of the 1000-sample spiral with
   min-force (one pass of the pipeline), so the ratio says what the planning adds.
2. The 5-bar (square set) on a 1000-point circle arc at constant speed, torque limits
   0.5 N*m and a rate limit on A1: our TOPP-RA (constraints from a, b, c and both
   passes, interpolation scheme) against toppra's TOPPRA (seidel, its interpolation
   scheme, canlinear_colloc_to_interpolate) on the same canonical
   constraints (a custom ``LinearConstraint`` with N^-1 a, N^-1 b, N^-1 c and the torque
   box, plus its ``JointVelocityConstraint``), same grid. Target: ours within 2x of
   toppra's time, same duration to 1e-3.
3. Grid convergence of the 3-RRR spiral duration (both sets) at 250, 500, 1000, 2000
   (and 4000) points: the differences, the observed order and the Richardson
   extrapolation from the last three; target: the 1000-point duration within 1e-3 of
   the extrapolated one.

Every timing is the best and the median of ``--repeat`` runs, alternating ours and the
yardstick, with the machine's load average printed (the machine is shared).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

LIMIT = 0.3


def timed(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        value = fn()
        out.append(time.perf_counter() - t0)
    return np.array(out), value


def stats(ts):
    return {"best_s": float(ts.min()), "median_s": float(np.median(ts)),
            "spread_s": float(ts.max() - ts.min())}


def spiral_end_to_end(repeat):
    import parallel_dyn as pd
    robot = pd.load_robot("3rrr")
    lim = {j: (-LIMIT, LIMIT) for j in robot.actuation("redundant")}
    spiral = pd.reference_spiral(1000)

    def ours():
        return pd.time_optimal(robot, "spiral", grid=1000, torque_limits=lim)

    def yard():
        return pd.inverse_dynamics(robot, spiral, "min-force")
    ours(), yard()  # imports and caches outside the timing
    t_o, t_y = [], []
    for _ in range(repeat):
        a, r = timed(ours, 1)
        b, _ = timed(yard, 1)
        t_o.append(a[0])
        t_y.append(b[0])
    t_o, t_y = np.array(t_o), np.array(t_y)
    return {"duration_s": r.duration, "time_optimal": stats(t_o),
            "inverse_dynamics_yardstick": stats(t_y),
            "ratio_median": float(np.median(t_o) / np.median(t_y)),
            "target_s": 0.5, "met": bool(np.median(t_o) <= 0.5)}


def five_bar_vs_toppra(repeat):
    import toppra as ta
    import parallel_dyn as pd
    from parallel_dyn.dynamics import path_constraints, reachability
    from parallel_dyn.dynamics.path_dynamics import path_dynamics, path_motion
    ta.setup_logging("ERROR")
    robot = pd.load_robot("5bar")
    joints = robot.actuation("non_redundant")
    n, R, w = 1000, 0.05, 1.5 * np.pi
    th = np.linspace(0.0, w, n)
    home = robot.working_mode().task
    arc = pd.TaskTrajectory(th / w, np.column_stack([home[0] + R * np.sin(th),
                                                     home[1] - R + R * np.cos(th)]),
                            np.column_stack([R * w * np.cos(th), -R * w * np.sin(th)]),
                            np.column_stack([-R * w * w * np.sin(th), -R * w * w * np.cos(th)]))
    motion = path_motion(robot, arc)
    pdyn = path_dynamics(robot, motion, joints)
    lo, hi = np.full(2, -0.5), np.full(2, 0.5)
    vmax = np.array([3.0, np.inf])

    def ours():
        C = path_constraints.build(pdyn, lo, hi, vmax=vmax)
        polys = reachability.polygons(path_constraints.interpolated(C, pdyn.s))
        K, _ = reachability.backward(C, pdyn.s, 0.0, polys)
        p = reachability.forward(C, pdyn.s, K, 0.0, polys)
        return np.sqrt(p.x * C.scale)

    Ninv = np.linalg.inv(pdyn.N)
    A = np.einsum("kad,kd->ka", Ninv, pdyn.a)
    B = np.einsum("kad,kd->ka", Ninv, pdyn.b)
    Cc = np.einsum("kad,kd->ka", Ninv, pdyn.c)

    class Torque(ta.constraint.LinearConstraint):
        def __init__(self):
            super().__init__()
            self.identical = True

        def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
            from toppra.constraint.linear_constraint import canlinear_colloc_to_interpolate
            F = np.vstack([np.eye(2), -np.eye(2)])
            # toppra's interpolation scheme (its own transform, as its second-order
            # constraints apply it); F, g identical at every point
            return canlinear_colloc_to_interpolate(A, B, Cc, F, np.r_[hi, -lo], None, None,
                                                   gridpoints, identical=True)

    iq = [robot.model.joints[robot.joint_id(j)].idx_q for j in joints]
    iv = [robot.v_index(j) for j in joints]
    arrays = [motion.q[:, iq], motion.v[:, iv], motion.a[:, iv]]

    class GridPath(ta.interpolator.AbstractGeometricPath):
        def __call__(self, ss, order=0):
            return arrays[order][np.searchsorted(pdyn.s, ss)]

        @property
        def dof(self):
            return 2

        @property
        def path_interval(self):
            return np.array([0.0, 1.0])

    def theirs():
        rate = ta.constraint.JointVelocityConstraint(np.array([[-3.0, 3.0], [-1e9, 1e9]]))
        inst = ta.algorithm.TOPPRA([Torque(), rate], GridPath(), gridpoints=pdyn.s,
                                   solver_wrapper="seidel")
        return inst.compute_parameterization(0.0, 0.0)[1]
    ours(), theirs()
    t_o, t_t = [], []
    for _ in range(repeat):
        a, sd_o = timed(ours, 1)
        b, sd_t = timed(theirs, 1)
        t_o.append(a[0])
        t_t.append(b[0])
    t_o, t_t = np.array(t_o), np.array(t_t)

    def duration(sd):
        return float(np.sum(2 * np.diff(pdyn.s) / (sd[1:] + sd[:-1])))
    T_o, T_t = duration(sd_o), duration(sd_t)
    return {"duration_ours_s": T_o, "duration_toppra_s": T_t,
            "relative_difference": abs(T_o - T_t) / T_t, "ours": stats(t_o),
            "toppra": stats(t_t), "ratio_median": float(np.median(t_o) / np.median(t_t)),
            "met": bool(np.median(t_o) <= 2 * np.median(t_t) and abs(T_o - T_t) <= 1e-3 * T_t)}


def convergence():
    import parallel_dyn as pd
    robot = pd.load_robot("3rrr")
    lim = {j: (-LIMIT, LIMIT) for j in ("A1", "A2", "A3")}
    grids = [250, 500, 1000, 2000, 4000]
    out = {}
    for set_name in ("redundant", "non_redundant"):
        T = np.array([pd.time_optimal(robot, "spiral", grid=g, actuation=set_name,
                                      torque_limits=lim).duration for g in grids])
        d = np.diff(T)
        order = float(np.log2(abs(d[-2] / d[-1])))
        extrap = float(T[-1] + (T[-1] - T[-2]) / (2 ** order - 1))
        out[set_name] = {"grids": grids, "durations_s": T.tolist(), "differences_s": d.tolist(),
                         "observed_order": order, "richardson_s": extrap,
                         "rel_error_1000": float(abs(T[2] - extrap) / extrap),
                         "met": bool(abs(T[2] - extrap) <= 1e-3 * extrap)}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--json", help="write the figures to this JSON file")
    args = p.parse_args(argv)
    report = {"load_average": os.getloadavg(), "cpus": os.cpu_count()}
    report["spiral_3rrr_redundant_1000"] = spiral_end_to_end(args.repeat)
    report["five_bar_vs_toppra_1000"] = five_bar_vs_toppra(args.repeat)
    report["grid_convergence"] = convergence()
    report["load_average_after"] = os.getloadavg()
    text = json.dumps(report, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
