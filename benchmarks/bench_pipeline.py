"""Time each stage of the 3-RRR pipeline per trajectory sample, against the naive baseline.

Usage: python benchmarks/bench_pipeline.py [--samples 1000] [--repeat 5] [-o DIR] [--json FILE]

Runs the built-in suite ``pipeline`` (``parallel-dyn bench pipeline``: the reference
spiral, every distribution, best of --repeat per stage, the naive per-sample QP of
:mod:`parallel_dyn.studies.bench.baseline` timed beside), then, with the same timer
(``stages.best_of``), two figures the suite does not have: the kinematics by the
generic Newton alone (no closed-form predictor), and the baseline given our
kinematics (so that its ratio measures the dynamics and distribution alone). The
baselines' torques must agree with the pipeline's (the script fails otherwise).
"""
from __future__ import annotations

import argparse
import json

import _suite


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("-o", "--output", help="keep the suite's folder here")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    rows = _suite.run("pipeline", args.output, samples=[args.samples], repeats=args.repeat)
    from parallel_dyn.importers import load_robot
    from parallel_dyn.kinematics.solvers import track
    from parallel_dyn.studies.bench.baseline import naive_inverse_dynamics
    from parallel_dyn.studies.bench.stages import best_of
    from parallel_dyn.trajectories.base import reference_spiral
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"runs failed: {[(r['distribution'], r['error']) for r in bad]}")
    by = {r["distribution"]: r for r in rows}
    mf = by["min-force"]
    robot, traj, n = load_robot("3rrr"), reference_spiral(args.samples), args.samples
    t_newton, _ = best_of(lambda: track(robot, traj, analytic=False), max(1, args.repeat // 2))
    motion = track(robot, traj)
    t_same, (tau, _) = best_of(lambda: naive_inverse_dynamics(robot, motion, "min-force",
                                                              mf["actuation"]), 1)
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    ref = inverse_dynamics(robot, traj, "min-force")
    agree = float(abs(tau - ref.tau).max() / abs(ref.tau).max())
    agree = max(agree, max(r["baseline_agreement"] for r in rows))
    if agree > 1e-8:
        raise SystemExit(f"the baselines disagree with the pipeline: {agree:.1e} relative")
    us = {"kinematics (closed-form predictor + generic check)": mf["kinematics_us_per_sample"],
          "kinematics (generic Newton only)": 1e6 * t_newton / n,
          "inverse dynamics (RNEA + loop projection)": mf["inverse_dynamics_us_per_sample"]}
    for obj in ("non-redundant", "min-force", "min-power", "min-norm"):
        us[f"distribution {obj}"] = by[obj]["distribution_us_per_sample"]
    us["joint forces"] = mf["joint_forces_us_per_sample"]
    us["pipeline: kinematics + ID + min-force + joint forces"] = mf["total_us_per_sample"]
    us["baseline: naive per-sample pipeline"] = mf["baseline_us_per_sample"]
    us["baseline with our kinematics: naive ID + QP per sample"] = 1e6 * t_same / n
    kin = mf["kinematics_us_per_sample"]
    ratio_dyn = (us["baseline with our kinematics: naive ID + QP per sample"]) / \
        (mf["total_us_per_sample"] - kin)
    print(f"3-RRR, reference spiral, {n} samples, best of {args.repeat}")
    print(_suite.markdown_table(["stage", "us/sample"], [[k, v] for k, v in us.items()]))
    print(f"speed-up over the full baseline: {mf['speedup']:.1f}x; on ID + distribution + forces "
          f"alone (same kinematics): {ratio_dyn:.1f}x; torques agree to {agree:.1e} (relative)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"samples": n, "us_per_sample": us, "speedup": mf["speedup"],
                       "speedup_same_kinematics": ratio_dyn, "baseline_agreement": agree}, fh,
                      indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
