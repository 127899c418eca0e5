"""Time each stage of the 3-RRR pipeline per trajectory sample, against a naive baseline.

Usage: python benchmarks/bench_pipeline.py [--samples 1000] [--repeat 5] [--json FILE]

Stages (microseconds per sample, best of --repeat runs, on the reference spiral):
- kinematics: q, v, a of every joint from the task coordinates (closed-form
  predictor + generic check, and the generic Newton alone);
- inverse dynamics: RNEA + projection on the loops (N, r, loop-force and
  joint-wrench maps);
- each distribution objective: QP build + ProxSuite solve;
- joint forces: the passive-joint reaction forces for the solved torques;
- pipeline: kinematics + inverse dynamics + min-force + joint forces.

Baselines ("the naive way"), both with a ProxSuite QP built from scratch for every
sample over x = [tau; lam] with the equality [S^T, K^T] x = b and the min-force
objective, then the joint forces:
- full: the kinematics one configuration at a time with the generic solver too;
- same kinematics: our (batched) kinematics, then RNEA, the loop Jacobian and the
  naive QP per sample, so the ratio measures the dynamics and distribution alone.
The torques of every baseline must equal ours (checked: the script fails otherwise).
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pinocchio as pin
import proxsuite

from parallel_dyn.kinematics import solvers as kin
from parallel_dyn.importers import load_robot
from parallel_dyn.dynamics.distribution import OBJECTIVES, build_problem, solve
from parallel_dyn.dynamics.inverse import closed_loop_dynamics, subtree_membership
from parallel_dyn.trajectories.base import reference_spiral


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def naive_pipeline(robot, traj, motion=None):
    """The baseline: everything one sample at a time, a QP built from scratch each time.

    With ``motion`` (a KinematicTrajectory), its q, v, a are used instead of solving
    the kinematics sample by sample.
    """
    model, data = robot.model, robot.data
    act = robot.actuation("redundant")
    S = robot.selection(act)
    na, m, nv = len(act), robot.loops.rows, model.nv
    in_sub = subtree_membership(model)
    passive = [robot.joint_id(j) for j in robot.passive_joints]
    q = robot.working_mode().q_guess
    taus, forces = [], []
    for k in range(len(traj.t)):
        if motion is None:
            q = kin.solve_task(robot, traj.x[k], q)
            v = kin.velocity_from_task(robot, q, traj.x_dot[k])
            a = kin.acceleration_from_task(robot, q, v, traj.x_ddot[k])
        else:
            q, v, a = motion.q[k], motion.v[k], motion.a[k]
        kin.update_kinematics(robot, q)
        K = robot.loops.jacobian(model, data)
        b = pin.rnea(model, data, q, v, a).copy()
        pin.forwardKinematics(model, data, q)
        # passive-joint forces F = F0 - C lam (a loop force acts on the subtree below)
        F0, C = [], []
        for j in passive:
            F0.append(data.oMi[j].rotation @ data.f[j].linear)
            Cj = np.zeros((3, m))
            for c, sl in zip(robot.loops.closures, robot.loops.slices):
                sa, sb = in_sub[j, c.joint_a], in_sub[j, c.joint_b]
                if sa != sb:
                    Cj[:, sl] = (1.0 if sa else -1.0) * c.wrench_map(data)[:3]
            C.append(Cj)
        F0, C = np.concatenate(F0), np.vstack(C)
        H = np.zeros((na + m, na + m))
        H[na:, na:] = C.T @ C
        g = np.zeros(na + m)
        g[na:] = -C.T @ F0
        H[:na, :na] += 1e-12 * np.eye(na)  # tau is fixed by lam through the equality
        qp = proxsuite.proxqp.dense.QP(na + m, nv, 0)
        qp.settings.eps_abs = 1e-12
        qp.init(H, g, np.hstack([S.T, K.T]), b)
        qp.solve()
        x = qp.results.x
        taus.append(x[:na])
        forces.append(F0 - C @ x[na:])
    return np.array(taus), np.array(forces)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args()
    robot = load_robot("3rrr")
    traj = reference_spiral(args.samples)
    n = args.samples
    us = {}
    t, motion = best_of(lambda: kin.track(robot, traj), args.repeat)
    us["kinematics (closed-form predictor + generic check)"] = t / n * 1e6
    t, _ = best_of(lambda: kin.track(robot, traj, analytic=False), max(1, args.repeat // 2))
    us["kinematics (generic Newton only)"] = t / n * 1e6
    act = robot.actuation("redundant")
    t, dyn = best_of(lambda: closed_loop_dynamics(robot, motion, act), args.repeat)
    us["inverse dynamics (RNEA + loop projection)"] = t / n * 1e6
    dyn_nr = closed_loop_dynamics(robot, motion, robot.actuation("non_redundant"))
    sols = {}
    for obj in OBJECTIVES:
        d = dyn_nr if obj == "non-redundant" else dyn
        t, sol = best_of(lambda: solve(build_problem(d, obj, passive_joints=robot.passive_joints)),
                         args.repeat)
        us[f"distribution {obj}"] = t / n * 1e6
        sols[obj] = sol
    t, _ = best_of(lambda: dyn.joint_wrenches(sols["min-force"].tau), args.repeat)
    us["joint forces"] = t / n * 1e6

    def pipeline():
        mo = kin.track(robot, traj)
        dy = closed_loop_dynamics(robot, mo, act)
        so = solve(build_problem(dy, "min-force", passive_joints=robot.passive_joints))
        return so.tau, dy.joint_wrenches(so.tau)[..., :3]

    t, (tau, forces) = best_of(pipeline, args.repeat)
    us["pipeline: kinematics + ID + min-force + joint forces"] = t / n * 1e6
    t, (tau_b, _) = best_of(lambda: naive_pipeline(robot, traj), max(1, args.repeat // 2))
    us["baseline: naive per-sample pipeline"] = t / n * 1e6
    t, (tau_c, _) = best_of(lambda: naive_pipeline(robot, traj, motion), max(1, args.repeat // 2))
    us["baseline with our kinematics: naive ID + QP per sample"] = t / n * 1e6
    agree = float(max(np.abs(tau - tau_b).max(), np.abs(tau - tau_c).max()) / np.abs(tau).max())
    if agree > 1e-8:
        raise SystemExit(f"the baselines disagree with the pipeline: {agree:.1e} relative")
    ours = us["pipeline: kinematics + ID + min-force + joint forces"]
    ratio = us["baseline: naive per-sample pipeline"] / ours
    kin_us = us["kinematics (closed-form predictor + generic check)"]
    ratio_dyn = (us["baseline with our kinematics: naive ID + QP per sample"] - kin_us) / (ours - kin_us)
    rnea_t, _ = best_of(lambda: [pin.rnea(robot.model, robot.data, q, v, a)
                                 for q, v, a in zip(motion.q, motion.v, motion.a)], args.repeat)
    print(f"3-RRR, reference spiral, {n} samples, best of {args.repeat} "
          f"(pin {pin.__version__}, proxsuite {proxsuite.__version__})")
    print(f"{'stage':<56} {'us/sample':>10}")
    for k, v in us.items():
        print(f"{k:<56} {v:>10.2f}")
    print(f"{'(one pin.rnea call from Python)':<56} {rnea_t / n * 1e6:>10.2f}")
    print(f"speed-up over the full baseline: {ratio:.1f}x; on ID + distribution + forces alone "
          f"(same kinematics): {ratio_dyn:.1f}x; torques agree to {agree:.1e} (relative)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"samples": n, "us_per_sample": us, "speedup": ratio,
                       "speedup_same_kinematics": ratio_dyn,
                       "baseline_agreement": agree, "rnea_us": rnea_t / n * 1e6}, fh, indent=2)


if __name__ == "__main__":
    main()
