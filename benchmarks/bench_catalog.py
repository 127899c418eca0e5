"""Benchmark: every catalog robot's inverse dynamics per sample, Python kernels against
compiled ones in the same run, and against docs/robot-library.md's table.

Usage: python3 benchmarks/bench_catalog.py [--samples 200] [--repeat 5] [--threads 1]
                                           [--robots NAME ...] [--json FILE]

For every catalog robot (built-in and third-party; those that do not load are listed
with their reason): its default trajectory (``auto``: a circle of 20 % of its reach, or
a joint-space motion where the task cannot move), tracked once per implementation;
then "ID", what robot-library.md's table measured: ``closed_loop_dynamics`` (RNEA +
projection on the loops + the joint-wrench maps), ``distribute`` (the distribution QP)
and the passive joints' wrenches, the same calls as ``parallel-dyn bench``'s stages
(:func:`parallel_dyn.studies.bench.stages.staged_inverse_dynamics`), for the
non-redundant set and, where the robot has one, the redundant set with min-norm. Each
is timed on the Python kernels and on the compiled ones alternately (repeat after
repeat, so both see the same machine), best of ``--repeat``, wall and CPU time
(``time.process_time``), in microseconds per sample; the torques of the two must agree
(1e-8 relative: the tests hold them to 1e-12).

Target (issue 10): every robot's ID on the compiled kernels at least 4x faster than
robot-library.md's figure (its table, read at run time). Its figures are wall times
of another day; the ratios to them are given on CPU time (one thread: wall time on a
quiet machine), next to the same-run ratio to the Python kernels, the fair one.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout
TARGET = 4.0


def library_figures(path: Path = ROOT / "docs" / "robot-library.md") -> dict:
    """{robot: (ID non-redundant, ID redundant min-norm or None)} [us/sample] from the
    benchmark table of robot-library.md."""
    out, head = {}, None
    for line in path.read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells and cells[0] == "robot" and "ID [us/sample]" in cells:
            head = cells
            continue
        if head is None or not line.startswith("|") or set(cells[0]) <= {"-"}:
            if head is not None and not line.startswith("|"):
                head = None if out else head
            continue
        row = dict(zip(head, cells))

        def num(key):
            v = row.get(key, "")
            return float(v) if re.fullmatch(r"[0-9.]+", v) else None
        nr = num("ID [us/sample]")
        if nr is not None:
            out[cells[0]] = (nr, num("ID redundant, min-norm [us/sample]"))
    return out


def best_times(fn, repeat: int):
    """(best wall, best CPU) seconds over ``repeat`` calls of fn, the last result."""
    wall = cpu = float("inf")
    out = None
    for _ in range(max(1, repeat)):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        cpu = min(cpu, time.process_time() - c0)
        wall = min(wall, time.perf_counter() - w0)
    return wall, cpu, out


def measure_robot(name: str, *, samples: int, repeat: int) -> list[dict]:
    """The rows of one robot (one per distribution)."""
    from parallel_dyn import kernels
    from parallel_dyn.dynamics.distribution import distribute
    from parallel_dyn.dynamics.inverse import closed_loop_dynamics
    from parallel_dyn.importers.loader import load_entry
    from parallel_dyn.kinematics.motions import resolve_trajectory
    from parallel_dyn.kinematics.solvers import KinematicTrajectory, track
    robot = load_entry(name)
    traj = resolve_trajectory(robot, f"auto:samples={samples}")
    joint_space = isinstance(traj, KinematicTrajectory)
    n = len(traj.t)
    impls = ("python", "compiled")
    motions, kin = {}, {i: [np.inf, np.inf] for i in impls}
    for _ in range(max(1, repeat)):
        for impl in impls:
            kernels.use(impl)
            if joint_space:
                motions[impl] = traj
                continue
            w, c, motions[impl] = best_times(lambda: track(robot, traj), 1)
            kin[impl] = [min(kin[impl][0], w), min(kin[impl][1], c)]
    sets = [("non-redundant", robot.actuation_name("non_redundant"))]
    red = robot.actuation_name("redundant")
    if len(robot.actuation(red)) > robot.dof:
        sets.append(("min-norm", red))
    passive = tuple(robot.passive_joints)
    rows = []
    for objective, set_name in sets:
        joints = robot.actuation(set_name)
        times = {i: [np.inf, np.inf] for i in impls}
        tau = {}
        for _ in range(max(1, repeat)):
            for impl in impls:
                kernels.use(impl)
                motion = motions[impl]

                def run():
                    dyn = closed_loop_dynamics(robot, motion, joints, wrench_joints=passive)
                    _, sol = distribute(dyn, objective, passive_joints=passive,
                                        limits=robot.limits)
                    dyn.joint_wrenches(sol.tau)
                    return sol.tau
                w, c, tau[impl] = best_times(run, 1)
                times[impl] = [min(times[impl][0], w), min(times[impl][1], c)]
        agree = float(np.abs(tau["python"] - tau["compiled"]).max()
                      / max(np.abs(tau["python"]).max(), 1e-300))
        us = {i: [1e6 * x / n for x in times[i]] for i in impls}
        rows.append({
            "robot": name, "distribution": objective, "nv": robot.model.nv,
            "closures": sorted({c.type_name for c in robot.loops.closures}),
            "task": type(robot.task).__name__, "samples": n,
            "id_python_wall": us["python"][0], "id_python_cpu": us["python"][1],
            "id_compiled_wall": us["compiled"][0], "id_compiled_cpu": us["compiled"][1],
            "kinematics_python_cpu": None if joint_space else 1e6 * kin["python"][1] / n,
            "kinematics_compiled_cpu": None if joint_space else 1e6 * kin["compiled"][1] / n,
            "tau_agreement": agree})
    return rows


def comparison_table(rows, library) -> tuple[str, list[str]]:
    """(Markdown table, target lines) of :func:`measure_robot`'s rows."""
    head = ["robot", "distribution", "nv", "ID Python, wall / CPU", "ID compiled, wall / CPU",
            "same run (CPU)", "robot-library.md", "vs robot-library (CPU)",
            "kinematics CPU, Python / compiled"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    verdicts = []
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['robot']} | {r['error']} |" + " |" * (len(head) - 2))
            continue
        lib = library.get(r["robot"], (None, None))
        ref = lib[0] if r["distribution"] == "non-redundant" else lib[1]
        ratio = ref / r["id_compiled_cpu"] if ref else None
        kin = ("-" if r["kinematics_python_cpu"] is None else
               f"{r['kinematics_python_cpu']:.0f} / {r['kinematics_compiled_cpu']:.1f}")
        lines.append(
            f"| {r['robot']} | {r['distribution']} | {r['nv']} | "
            f"{r['id_python_wall']:.1f} / {r['id_python_cpu']:.1f} | "
            f"{r['id_compiled_wall']:.1f} / {r['id_compiled_cpu']:.1f} | "
            f"{r['id_python_cpu'] / r['id_compiled_cpu']:.1f}x | "
            f"{'-' if ref is None else f'{ref:g}'} | "
            f"{'-' if ratio is None else f'{ratio:.1f}x'} | {kin} |")
        if ratio is not None:
            verdicts.append(f"{r['robot']} ({r['distribution']}): {ratio:.1f}x robot-library.md's "
                            f"figure: {'met' if ratio >= TARGET else 'NOT met'}")
    return "\n".join(lines) + "\n", verdicts


def table(rows) -> str:
    """The suite ``catalog``'s rows as a Markdown table (benchmarks/update_docs.py):
    model sizes, ID per sample of the non-redundant set and of a redundant one with
    min-norm, kinematics per sample, round trip."""
    import _suite
    head = ["robot", "DOF", "nq", "nv", "joints", "loops", "rows", "actuators", "trajectory",
            "ID [us/sample]", "ID redundant, min-norm [us/sample]", "kinematics [us/sample]",
            "round trip"]
    body = []
    for robot in dict.fromkeys(r["robot"] for r in rows):
        rs = [r for r in rows if r["robot"] == robot]
        nr = next((r for r in rs if r.get("distribution") == "non-redundant"), None)
        if nr is None or nr["status"] != "ok":
            why = (rs[0].get("error") or "").splitlines()[0][:80]
            body.append([robot, f"{rs[0]['status']}: {why}"] + [""] * (len(head) - 2))
            continue
        red = next((r for r in rs if r.get("distribution") == "min-norm" and r["status"] == "ok"), None)

        def id_us(r):
            return r["inverse_dynamics_us_per_sample"] + r["distribution_us_per_sample"] + \
                r["joint_forces_us_per_sample"]
        body.append([robot, nr["dof"], nr["nq"], nr["nv"], nr["joints"], nr["loops"],
                     nr["constraint_rows"], nr["n_act"], nr["trajectory_kind"], id_us(nr),
                     id_us(red) if red else None, nr["kinematics_us_per_sample"],
                     max(nr["round_trip_acceleration"], nr["round_trip_loop_forces"])])
    return _suite.markdown_table(head, body)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--threads", type=int, default=1,
                   help="threads of the compiled kernels (default 1)")
    p.add_argument("--robots", nargs="*", help="catalog names (default: the whole catalog)")
    p.add_argument("--json", help="also write the rows as JSON to this file")
    args = p.parse_args(argv)
    os.environ["PARALLEL_DYN_THREADS"] = str(args.threads)
    warnings.simplefilter("ignore")  # the importers' model warnings
    from parallel_dyn import kernels
    from parallel_dyn.errors import ParallelDynError
    from parallel_dyn.importers.catalog import entries
    if kernels.compiled_or_none() is None:
        print(f"the compiled kernels are unavailable: {kernels.reason}", file=sys.stderr)
        return 2
    names = args.robots or [e.name for e in entries()]
    rows = []
    for name in names:
        try:
            rows += measure_robot(name, samples=args.samples, repeat=args.repeat)
        except ParallelDynError as exc:
            rows.append({"robot": name, "error": f"{type(exc).__name__}: {str(exc).splitlines()[0][:80]}"})
        print(".", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    bad = [r for r in rows if "tau_agreement" in r and r["tau_agreement"] > 1e-8]
    text, verdicts = comparison_table(rows, library_figures())
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{args.samples} samples, best of {args.repeat}, {args.threads} thread(s), "
          f"us per sample; load average {load:.1f}\n")
    print(text)
    met = sum("NOT" not in v for v in verdicts)
    print(f"Target: compiled ID >= {TARGET:g}x faster than robot-library.md: "
          f"{met} of {len(verdicts)} met")
    for v in verdicts:
        print(f"- {v}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"samples": args.samples, "repeat": args.repeat, "threads": args.threads,
                       "load_average": load, "rows": rows}, fh, indent=2)
    if bad:
        print("torques differ between the implementations: "
              + ", ".join(f"{r['robot']} {r['distribution']} {r['tau_agreement']:.1e}" for r in bad),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
