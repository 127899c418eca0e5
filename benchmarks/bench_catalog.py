"""Benchmark: closed-loop inverse dynamics per sample for every robot of the catalog.

For each robot that loads: a smooth motion of its actuated joints (samples given by
--samples), then ``pipeline.inverse_dynamics`` on that joint motion (RNEA on the
tree, projection on the loops, reaction wrenches at the passive joints, one
ProxSuite QP per sample), timed best of --repeat runs, divided by the samples.
The redundant sets (if any) are timed with the min-norm objective. Each row also
gives the model sizes and the round-trip error through pin.forwardDynamics.

    python3 benchmarks/bench_catalog.py [--samples 200] [--repeat 3] [--json out.json]

Prints a Markdown table (the one in docs/robot-library.md); timings are wall-clock
on the machine that runs it.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import warnings

import numpy as np


def bench_robot(name: str, samples: int, repeat: int) -> dict:
    from parallel_dyn.importers import load_entry
    from parallel_dyn.studies.checks import actuated_motion, round_trip
    from parallel_dyn.dynamics.pipeline import inverse_dynamics
    robot = load_entry(name)
    t0 = time.perf_counter()
    motion = actuated_motion(robot, amplitude=0.03, samples=samples)
    t_motion = (time.perf_counter() - t0) / samples
    square = robot.actuation_name("non_redundant")
    row = {"robot": name, "dof": robot.dof, "nq": robot.model.nq, "nv": robot.model.nv,
           "joints": robot.model.njoints - 1, "loops": len(robot.loops.closures),
           "rows": robot.loops.rows, "n_act": len(robot.actuation(square)),
           "motion_us": 1e6 * t_motion}
    for key, objective, set_name in (("id_us", "non-redundant", square),
                                     ("id_redundant_us", "min-norm",
                                      robot.actuation_name("redundant"))):
        if key == "id_redundant_us" and len(robot.actuation(set_name)) == robot.dof:
            row[key] = None
            continue
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            res = inverse_dynamics(robot, motion, objective, actuation=set_name)
            best = min(best, time.perf_counter() - t0)
        row[key] = 1e6 * best / samples
        if key == "id_us":
            rt = round_trip(robot, motion, res.actuated, res.tau, res.loop_forces)
            row["round_trip"] = max(rt.acceleration, rt.loop_forces)
    return row


def markdown(rows: list[dict]) -> str:
    head = ("| robot | DOF | nq | nv | joints | loops | rows | actuators | ID [us/sample] | "
            "ID redundant, min-norm [us/sample] | motion FK [us/sample] | round trip |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['robot']} | fails to load: {r['error']} |" + " |" * 10)
            continue
        red = f"{r['id_redundant_us']:.0f}" if r["id_redundant_us"] is not None else "-"
        lines.append(f"| {r['robot']} | {r['dof']} | {r['nq']} | {r['nv']} | {r['joints']} | "
                     f"{r['loops']} | {r['rows']} | {r['n_act']} | {r['id_us']:.0f} | {red} | "
                     f"{r['motion_us']:.0f} | {r['round_trip']:.0e} |")
    return head + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    from parallel_dyn.importers.catalog import entries
    from parallel_dyn.errors import ParallelDynError
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=200)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", help="also write the rows as JSON to this file")
    args = p.parse_args(argv)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for e in entries():
            try:
                rows.append(bench_robot(e.name, args.samples, args.repeat))
            except ParallelDynError as exc:
                rows.append({"robot": e.name, "error": type(exc).__name__})
            print(f"done {e.name}", file=sys.stderr)
    print(markdown(rows))
    if args.json:
        meta = {"python": platform.python_version(), "machine": platform.machine(),
                "samples": args.samples, "repeat": args.repeat}
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"meta": meta, "rows": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
