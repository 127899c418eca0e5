"""The workspace map of the 3-RRR: batched against the point-by-point path, same run.

Usage: python3 benchmarks/bench_workspace.py [--resolution 101] [--repeat 5] [--json FILE]

Figures (seconds for one map, best of --repeat, wall and CPU time of the process):
- yardsticks: as many ``pin.forwardKinematics`` calls from Python as the grid has
  points (10201 for 101 x 101), and one ``pin.rnea`` call [us];
- the map (``kinematics.workspace.workspace_map``, the paper's Fig 1 grid) on the
  compiled kernels (its point solves in C++, ``kernels.newton_points``), on the
  compiled placements with the Newton steps in NumPy (``workspace.newton_batch``, the
  path of robots the C++ Newton does not know), and on the Python kernels; each with
  the part of it spent in the breadth-first Newton fill;
- the point-by-point path the map had before issue 10 (one Newton solve and one
  ``singularity.measures`` call per grid point, kept here as ``point_by_point``),
  run once (it is slow) on the kernels in use.
Issue 10's target: the 101 x 101 map under 0.5 s. The script fails if the maps
differ (reachable cells, or a measure beyond 1e-12 of its map's scale).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from parallel_dyn import kernels  # noqa: E402
from parallel_dyn.importers import load_robot  # noqa: E402
from parallel_dyn.kinematics import workspace as ws  # noqa: E402
from parallel_dyn.kinematics.singularity import measures  # noqa: E402
from parallel_dyn.kinematics.solvers import POSITION_TOL, _newton, task_velocity_matrix  # noqa: E402

TARGET_S = 0.5


def best_of(fn, repeat: int):
    """(best wall time [s], best CPU time [s], the last result)."""
    wall, cpu, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu, out


def point_by_point(robot, wmap):
    """The map's continuation as it was before issue 10: one grid point at a time
    (kinematics.solvers._newton from the neighbour's solution, then measures())."""
    coords = list(robot.task.coordinates)
    ia, ib = coords.index(wmap.axes[0]), coords.index(wmap.axes[1])
    mode = robot.working_mode()
    base = np.array(mode.task, float)
    sets = list(robot.actuation_sets)
    u, v = wmap.u, wmap.v
    shape = (len(v), len(u))
    reach = np.zeros(shape, bool)
    out = {k: {s: np.full(shape, np.nan) for s in sets} for k in ("type_II", "det_II",
                                                                  "conditioning")}
    tI = np.full(shape, np.nan)
    start = (int(np.argmin(np.abs(v - base[ib]))), int(np.argmin(np.abs(u - base[ia]))))
    queue, seen, sign0 = deque([(start, mode.q_guess)]), {start}, None
    while queue:
        (i, j), guess = queue.popleft()
        x = base.copy()
        x[ia], x[ib] = u[j], v[i]
        q, res, _ = _newton(robot, guess, True, x, POSITION_TOL * 100, 30)
        if res >= POSITION_TOL * 100:
            continue
        A = task_velocity_matrix(robot)
        det = np.linalg.det(A) if A.shape[0] == A.shape[1] else 1.0
        sign0 = np.sign(det) if sign0 is None else sign0
        if np.sign(det) != sign0:
            continue
        reach[i, j] = True
        mm = measures(robot, q, sets)
        tI[i, j] = mm.type_I
        for s in sets:
            out["type_II"][s][i, j] = mm.type_II[s]
            out["det_II"][s][i, j] = mm.det_II[s]
            out["conditioning"][s][i, j] = mm.conditioning[s]
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            nb = (i + di, j + dj)
            if 0 <= nb[0] < shape[0] and 0 <= nb[1] < shape[1] and nb not in seen:
                seen.add(nb)
                queue.append((nb, q))
    return reach, tI, out


def worst_difference(wmap, ref) -> float:
    """Largest difference between the maps' measures, relative to each array's scale;
    inf when the reachable cells differ."""
    reach, tI, out = ref
    if not np.array_equal(wmap.reachable, reach):
        return float("inf")
    pairs = [(wmap.type_I, tI)] + [(getattr(wmap, k)[s], out[k][s])
                                   for k in out for s in out[k]]
    worst = 0.0
    for a, b in pairs:
        if not np.array_equal(np.isnan(a), np.isnan(b)):
            return float("inf")
        ok = np.isfinite(b)
        if ok.any():
            worst = max(worst, float(np.abs(a[ok] - b[ok]).max() / np.abs(b[ok]).max()))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", type=int, default=101)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    res, rep = args.resolution, args.repeat
    robot = load_robot("3rrr")
    model, data = robot.model, robot.data
    q0 = robot.working_mode().q_guess
    n_grid = res * res

    def fk_calls():
        for _ in range(n_grid):
            pin.forwardKinematics(model, data, q0)
    fk_wall, fk_cpu, _ = best_of(fk_calls, rep)
    v0, a0 = np.full(model.nv, 0.1), np.full(model.nv, 0.2)
    rnea_wall, _, _ = best_of(lambda: [pin.rnea(model, data, q0, v0, a0) for _ in range(1000)],
                              rep)
    rnea_us = rnea_wall / 1000 * 1e6

    fig = {}
    # configurations: (label, kernels to use, whether the compiled point Newton is used)
    configs = [("python", "python", False)]
    if kernels.compiled_or_none() is not None:
        configs = [("compiled", "compiled", True),
                   ("compiled-no-newton", "compiled", False)] + configs
    previous = kernels.BACKEND
    coords = list(robot.task.coordinates)
    base = np.array(robot.working_mode().task, float)
    try:
        for label, impl, point_newton in configs:
            kernels.use(impl)
            if not point_newton:  # the batched Python Newton on the kernels' placements
                kernels.newton_points = kernels.python.newton_points
            ws.workspace_map(robot, resolution=res)  # warm-up (the C++ model copy)
            fig[f"map_{label}"] = best_of(lambda: ws.workspace_map(robot, resolution=res), rep)
            wmap = fig[f"map_{label}"][2]
            start = (int(np.argmin(np.abs(wmap.v - base[1]))),
                     int(np.argmin(np.abs(wmap.u - base[0]))))
            # the Newton fill alone (the rest is the batched measures)
            fig[f"fill_{label}"] = best_of(lambda: list(ws._flood_fill(
                robot, base, (coords.index("x"), coords.index("y")), wmap.u, wmap.v, start,
                np.asarray(q0, float), None)), rep)
        kernels.use(previous)
        wmap = fig[f"map_{configs[0][0]}"][2]
        t0, c0 = time.perf_counter(), time.process_time()
        ref = point_by_point(robot, wmap)
        fig["point_by_point"] = (time.perf_counter() - t0, time.process_time() - c0, ref)
    finally:
        kernels.use(previous)
    backends = [c[0] for c in configs]
    worst = max(worst_difference(fig[f"map_{b}"][2], ref) for b in backends)

    main_b = backends[0]
    new_wall, new_cpu = fig[f"map_{main_b}"][:2]
    old_wall, old_cpu = fig["point_by_point"][:2]
    print(f"## Workspace map, 3-RRR, {res} x {res} ({int(wmap.reachable.sum())} reachable of "
          f"{n_grid} points)\n")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.2f} (1 min) at the end; Python {platform.python_version()}, "
          f"pin {pin.__version__}; best of {rep}\n")
    print("| figure | wall [s] | CPU [s] | wall / yardstick |")
    print("|---|---|---|---|")
    print(f"| yardstick: {n_grid} `pin.forwardKinematics` calls | {fk_wall:.4f} | {fk_cpu:.4f} "
          f"| 1 |")
    names = {"compiled": "compiled kernels (point Newton in C++)",
             "compiled-no-newton": "compiled placements, Newton steps in NumPy",
             "python": "Python kernels"}
    for b in backends:
        w, c = fig[f"map_{b}"][:2]
        print(f"| map, {names[b]} | {w:.4f} | {c:.4f} | {w / fk_wall:.2f} |")
        w, c = fig[f"fill_{b}"][:2]
        print(f"| of which the Newton fill | {w:.4f} | {c:.4f} | {w / fk_wall:.2f} |")
    print(f"| point by point (before issue 10), {previous} kernels, one run | {old_wall:.4f} | "
          f"{old_cpu:.4f} | {old_wall / fk_wall:.2f} |")
    print(f"\none `pin.rnea` call: {rnea_us:.2f} us; the map costs "
          f"{new_wall / (rnea_us * 1e-6):.0f} rnea calls")
    print(f"speed-up over the point-by-point path: {old_wall / new_wall:.1f}x wall, "
          f"{old_cpu / new_cpu:.1f}x CPU")
    print(f"largest difference from the point-by-point map: {worst:.1e} of the scale")
    met = new_wall < TARGET_S
    print(f"target: the {res} x {res} map under {TARGET_S} s ({main_b} kernels): "
          f"{'met' if met else 'NOT met'} ({new_wall:.3f} s wall, {new_cpu:.3f} s CPU)")
    if args.json:
        out = {"resolution": res, "repeat": rep, "load_average": os.getloadavg()[0],
               "reachable": int(wmap.reachable.sum()), "yardstick_fk_s": [fk_wall, fk_cpu],
               "rnea_us": rnea_us, "worst_difference": worst, "target_met": bool(met),
               **{k: [v[0], v[1]] for k, v in fig.items()}}
        Path(args.json).write_text(json.dumps(out, indent=1))
    if not worst <= 1e-12:
        print("FAIL: the batched map differs from the point-by-point one", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
