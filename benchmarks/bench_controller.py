"""The control-rate API: one call of InverseDynamicsController per sample, 3-RRR.

Usage: python benchmarks/bench_controller.py [--calls 2000] [--repeat 5] [--json FILE]
       python benchmarks/bench_controller.py --robots [--calls 200] [--repeat 5]

With ``--robots``: the per-robot table instead (every catalog robot that assembles a
motion, the third-party ones where present): the compiled min-force call on the task
path along ``studies.checks.actuated_motion`` (--calls samples, called in order, the
controller reset to its first start before each of --repeat blocks), each call timed
alone; per robot the median wall time of each block (best, median and worst of the
blocks: the spread), the CPU time per call of the median block, and the yardstick: one
``pin.rnea`` call on that robot's model from Python, same process, timed the same way
just before. Target (issue 19): at most 30 us for every robot with at most 12 joints in
its tree.

For each objective on the paper's 3-RRR (its redundant set for min-force, min-power and
min-norm, the non-redundant one for non-redundant; the robot's own limits, +-1000 N*m,
honoured and inactive), the controller is called sample by sample along the reference
spiral (--calls samples, so every call starts Newton from the previous solution, as a
controller's ticks do):

- per call, wall time (best and median of the calls, each timed alone), and CPU time
  (time.process_time over each block of --calls calls, per call: best and median of
  --repeat blocks);
- the same for the joint path (q, v, a given) and for the Python implementation;
- the QP path: min-force with a limit on A1 (0.6 x its largest unbounded torque) that
  binds on part of the spiral: the binding calls alone (where ProxSuite runs);
- yardstick: one ``pin.rnea`` call from Python, same run, same statistics;
- today's road: ``parallel_dyn.inverse_dynamics`` on a one-sample trajectory.

Target (issue 10): the one-sample min-force call at most 30 us (judged on the median
wall time of the compiled task path). Prints a Markdown table, the load average and
the targets met or not; --json writes the figures.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from parallel_dyn import kernels  # noqa: E402
from parallel_dyn.dynamics.controller import InverseDynamicsController  # noqa: E402
from parallel_dyn.dynamics.distribution import OBJECTIVES  # noqa: E402
from parallel_dyn.dynamics.pipeline import inverse_dynamics  # noqa: E402
from parallel_dyn.importers import load_robot  # noqa: E402
from parallel_dyn.trajectories.base import TaskTrajectory, reference_spiral  # noqa: E402

TARGET_US = 30.0
#: Robots up to this many joints in their tree have the per-call target (issue 19).
TARGET_JOINTS = 12


def _run_blocks(fn, args_list, repeat: int, before=None) -> list[tuple[list[float], float]]:
    """``repeat`` blocks of ``fn(*args)`` over ``args_list`` (``before()`` ahead of each):
    per block the wall time of each call, timed alone, and the CPU time per call [s]."""
    clock = time.perf_counter
    runs = []
    for _ in range(repeat):
        if before is not None:
            before()
        walls = []
        c0 = time.process_time()
        for args in args_list:
            t0 = clock()
            fn(*args)
            walls.append(clock() - t0)
        runs.append((walls, (time.process_time() - c0) / len(args_list)))
    return runs


def blocks(fn, args_list, repeat: int, before=None) -> dict:
    """``repeat`` blocks of calls (``before()`` ahead of each): per block the median wall
    time of its calls, each timed alone, and its CPU time per call [us]; returns the
    best, median and worst block medians and the median block's CPU time."""
    runs = _run_blocks(fn, args_list, repeat, before)
    medians = [float(np.median(walls)) for walls, _ in runs]
    cpus = [cpu for _, cpu in runs]
    order = np.argsort(medians)
    mid = int(order[len(order) // 2])
    return {"wall_median_us": medians[mid] * 1e6, "wall_best_us": min(medians) * 1e6,
            "wall_worst_us": max(medians) * 1e6, "cpu_us": cpus[mid] * 1e6}


def robots_table(calls: int, repeat: int) -> dict:
    """The per-robot figures (see the module docstring); prints the Markdown table."""
    import warnings
    from parallel_dyn.importers.catalog import entries
    from parallel_dyn.studies.checks import actuated_motion
    out = {}
    print("| robot | joints | closures | n_act x dof | backend | min-force call: median "
          "[us] (blocks: best-worst) | CPU [us] | pin.rnea [us] | call / pin.rnea | "
          "target |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for entry in entries():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                robot = load_robot(entry.name)
                mo = actuated_motion(robot, samples=calls)
        except Exception as exc:  # a robot that does not load or assemble: said, skipped
            print(f"<!-- {entry.name}: skipped ({type(exc).__name__}: {str(exc)[:80]}) -->")
            continue
        model, data = robot.model, robot.model.createData()
        joint_args = [(mo.q[k], mo.v[k], mo.a[k]) for k in range(calls)]
        task_args = [(mo.x[k], mo.x_dot[k], mo.x_ddot[k]) for k in range(calls)]
        rnea = blocks(lambda q, v, a: pin.rnea(model, data, q, v, a), joint_args, repeat)
        ctl = InverseDynamicsController(robot, "min-force")
        f = blocks(ctl, task_args, repeat, before=ctl.reset)
        joints = model.njoints - 1
        kinds = sorted({c.kind + (f"-{c.parent_kind}" if c.kind == "subspace" else "")
                        for c in robot.loops.closures})
        met = f["wall_median_us"] <= TARGET_US if joints <= TARGET_JOINTS else None
        out[entry.name] = {"joints": joints, "closures": kinds, "backend": ctl.backend,
                           "n_act": len(ctl.actuated), "dof": robot.task.size,
                           "min_force": f, "rnea": rnea, "target_met": met}
        print(f"| {entry.name} | {joints} | {', '.join(kinds)} | {len(ctl.actuated)} x "
              f"{robot.task.size} | {ctl.backend} | {f['wall_median_us']:.1f} "
              f"({f['wall_best_us']:.1f}-{f['wall_worst_us']:.1f}) | {f['cpu_us']:.1f} | "
              f"{rnea['wall_median_us']:.2f} | {f['wall_median_us'] / rnea['wall_median_us']:.1f}"
              f" | {'-' if met is None else ('met' if met else 'NOT met')} |")
    return out


def per_call(fn, args_list, repeat: int) -> dict:
    """Wall time of each call (best, median over all calls of all repeats) and CPU time
    per call of each block (best, median over the repeats) [us]."""
    runs = _run_blocks(fn, args_list, repeat)
    walls = [w for block, _ in runs for w in block]
    cpus = [cpu for _, cpu in runs]
    w, c = np.array(walls) * 1e6, np.array(cpus) * 1e6
    return {"wall_best_us": float(w.min()), "wall_median_us": float(np.median(w)),
            "cpu_best_us": float(c.min()), "cpu_median_us": float(np.median(c))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--robots", action="store_true",
                    help="the per-robot table (min-force, compiled path) instead")
    args = ap.parse_args(argv)
    if args.robots:
        calls = args.calls if args.calls != 2000 else 200
        print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average "
              f"{os.getloadavg()[0]:.2f}; kernels: {kernels.BACKEND}; {calls} calls x "
              f"{args.repeat} blocks\n")
        table = robots_table(calls, args.repeat)
        print(f"\nload average after: {os.getloadavg()[0]:.2f}")
        if args.json:
            Path(args.json).write_text(json.dumps(
                {"load_average": os.getloadavg()[0], "kernels": kernels.BACKEND,
                 "robots": table, "target_us": TARGET_US}, indent=2))
        return 0
    robot = load_robot("3rrr")
    sp = reference_spiral(args.calls)
    ref = inverse_dynamics(robot, sp, "min-force")
    mo = ref.motion
    task_args = [(sp.x[k], sp.x_dot[k], sp.x_ddot[k]) for k in range(args.calls)]
    joint_args = [(mo.q[k], mo.v[k], mo.a[k]) for k in range(args.calls)]
    rows, figures = [], {}

    model, data = robot.model, robot.model.createData()
    rnea = per_call(lambda q, v, a: pin.rnea(model, data, q, v, a), joint_args, args.repeat)
    figures["yardstick pin.rnea"] = rnea
    rows.append(("yardstick: one pin.rnea call (Python)", "-", rnea))

    compiled = kernels.compiled_or_none() is not None and kernels.BACKEND == "compiled"
    backends = (["compiled"] if compiled else []) + ["python"]
    for backend in backends:
        for objective in OBJECTIVES:
            ctl = InverseDynamicsController(robot, objective, backend=backend)
            calls = task_args if backend == "compiled" else task_args[:max(50, args.calls // 20)]
            rep = args.repeat if backend == "compiled" else 1
            f = per_call(ctl, calls, rep)
            figures[f"{backend} {objective} task"] = f
            rows.append((f"controller {backend}, task path (x, xd, xdd)", objective, f))
        ctl = InverseDynamicsController(robot, "min-force", backend=backend)
        calls = joint_args if backend == "compiled" else joint_args[:max(50, args.calls // 20)]
        f = per_call(ctl.from_joints, calls, args.repeat if backend == "compiled" else 1)
        figures[f"{backend} min-force joints"] = f
        rows.append((f"controller {backend}, joint path (q, v, a)", "min-force", f))
    # the QP path: a limit on A1 that binds on part of the spiral; only the binding calls
    # are timed (each after its predecessor, untimed, so Newton starts as in a run)
    cap = 0.6 * np.abs(ref.tau[:, 0]).max()
    binding = np.nonzero(np.abs(ref.tau[:, 0]) > cap)[0]
    binding = binding[binding > 0][:300]
    for backend in backends[:1]:
        ctl = InverseDynamicsController(robot, "min-force", limits={"A1": (-cap, cap)},
                                        backend=backend)
        walls, cpu = [], 0.0
        for k in binding:
            ctl(*task_args[k - 1])
            c0, t0 = time.process_time(), time.perf_counter()
            ctl(*task_args[k])
            walls.append(time.perf_counter() - t0)
            cpu += time.process_time() - c0
        w = np.array(walls) * 1e6
        f = {"wall_best_us": float(w.min()), "wall_median_us": float(np.median(w)),
             "cpu_best_us": cpu / len(w) * 1e6, "cpu_median_us": cpu / len(w) * 1e6,
             "calls": int(len(w)), "qp_solves": int(ctl.qp_solves)}
        figures[f"{backend} min-force bound binds"] = f
        rows.append((f"controller {backend}, task path, a bound binds ({len(w)} calls; "
                     "CPU: mean)", "min-force", f))
    # today's road: the batch function on a one-sample trajectory
    one = [TaskTrajectory(sp.t[k:k + 1], sp.x[k:k + 1], sp.x_dot[k:k + 1], sp.x_ddot[k:k + 1])
           for k in range(0, args.calls, max(1, args.calls // 50))]
    f = per_call(lambda tr: inverse_dynamics(robot, tr, "min-force"), [(tr,) for tr in one], 1)
    figures["inverse_dynamics 1-sample"] = f
    rows.append(("today: parallel_dyn.inverse_dynamics on a 1-sample trajectory", "min-force", f))

    y = rnea["wall_median_us"]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f}; kernels: {kernels.BACKEND}; {args.calls} calls x "
          f"{args.repeat} repeats\n")
    print("| call | objective | wall best [us] | wall median [us] | CPU best [us] | "
          "CPU median [us] | median / pin.rnea |")
    print("|---|---|---|---|---|---|---|")
    for name, obj, f in rows:
        print(f"| {name} | {obj} | {f['wall_best_us']:.1f} | {f['wall_median_us']:.1f} | "
              f"{f['cpu_best_us']:.1f} | {f['cpu_median_us']:.1f} | "
              f"{f['wall_median_us'] / y:.1f} |")
    key = "compiled min-force task" if compiled else "python min-force task"
    got = figures[key]["wall_median_us"]
    met = compiled and got <= TARGET_US
    print(f"\ntarget: one-sample min-force call <= {TARGET_US:.0f} us: "
          f"{'met' if met else 'NOT met'} ({got:.1f} us median wall, {key}; "
          f"{figures['inverse_dynamics 1-sample']['wall_median_us'] / got:.0f}x faster "
          "than inverse_dynamics on a 1-sample trajectory)")
    if args.json:
        Path(args.json).write_text(json.dumps(
            {"load_average": os.getloadavg()[0], "kernels": kernels.BACKEND,
             "figures": figures, "target_us": TARGET_US, "target_met": bool(met)}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
