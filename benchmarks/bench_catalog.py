"""Benchmark: closed-loop inverse dynamics per sample for every robot of the catalog.

Usage: python3 benchmarks/bench_catalog.py [--samples 200] [--repeat 3] [-o DIR] [--json FILE]

Runs the built-in suite ``catalog`` (``parallel-dyn bench catalog``): every robot on its
default trajectory (a circle of 20 % of its reach, or a joint-space motion where the
task cannot move), every distribution its actuation sets allow, the torques fed back
through pin.forwardDynamics (round trip). Prints a Markdown table: model sizes, the
inverse dynamics per sample (RNEA + projection + distribution + joint forces) of the
non-redundant set and, with min-norm, of a redundant one, the kinematics per sample,
and the round-trip error. Timings are wall-clock on the machine that runs it.
"""
from __future__ import annotations

import argparse
import json

import _suite


def table(rows) -> str:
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
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("-o", "--output", help="keep the suite's folder here")
    p.add_argument("--json", help="also write the rows as JSON to this file")
    args = p.parse_args(argv)
    rows = _suite.run("catalog", args.output, samples=[args.samples], repeats=args.repeat)
    print(table(rows))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"samples": args.samples, "repeat": args.repeat, "rows": rows}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
