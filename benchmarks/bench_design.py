"""Time a design study of the 3-RRR against the same evaluations called in a loop.

Usage: python benchmarks/bench_design.py [--designs 2000] [--samples 1000] [--inprocess]
                                          [--json FILE]
       python benchmarks/bench_design.py --door [--repeat 3] [--checkout DIR ...]
                                          [--reference DIR] [--json FILE]

With ``--door``, the command a user types is timed instead, end to end:
``parallel-dyn design 3rrr_paper -o DIR`` (1001 designs, NSGA-II 40 x 25, 2 workers, the
report), as a subprocess, ``--repeat`` times, each run between two timings of the
yardstick in this process (one Python ``pin.rnea`` call on the paper's 3-RRR, median of
rounds of 2,000 calls). Given several ``--checkout`` folders (for instance the main
checkout and a branch's worktree), the runs alternate between them (the command runs
with PYTHONPATH set to the checkout), so that they share the machine's load. Printed
per run: wall time, the time to the first output stage (the evaluations: cluster
start, imports, 25 rounds), the outputs' time (table, robot folders, report), processor
time of the command and every process it waited for (workers included), the yardstick
and the load average; then per checkout the median and spread, the wall time in
yardsticks, and the wall time scaled to the yardstick of ``--quiet-yardstick-us`` (a
quiet machine's). With ``--reference DIR`` each run's folder of the last checkout (the
one under test) is compared with ``parallel-dyn compare-outputs DIR run`` (rtol 1e-12;
a difference stops the bench; study.json names the checkout's example file, so a
reference is made by the same checkout, at another commit).

The study is the worked example of docs/design-studies.md (the paper's 3-RRR, min-force,
the reference spiral of --samples samples, pivot radius, l1 and l2 within +-30%, the
reachability and type II constraints) as a seeded random sweep of --designs evaluations
(the starting design and designs - 1 random ones). Measured, all in this run:

- yardstick: :func:`evaluate_design` on the same designs, one after the other, in this
  process (no executor, no files);
- the study on the embedded Dask cluster with 1 worker process, then with 2
  (``run_study(output=tmp, workers=n, report=False)``, wall time end to end: cluster
  start, batches, the JSON-lines store, the table, the Pareto plot, the robot folders);
- with --inprocess, the study in this process (``workers=1``: no Dask).

Targets (issue 13): 2,000 evaluations in <= 60 s with the embedded cluster on this
2-core machine; 2 workers >= 1.7x faster than 1; the study's time per design (wall time x
workers / designs) <= 1.5x the yardstick's. The machine's load average is printed with
the numbers: other processes on the same cores make every wall-clock figure noisy.
Processor time is less so, and is printed too: the yardstick's (this process) and the
study's (this process plus every worker, from getrusage on each worker before and after
the study), per design, and the time spent inside evaluate_design (the records'
``eval_s``). The designs' results must be identical in every run (checked).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time

import numpy as np

from parallel_dyn.studies.design import load_study, run_study
from parallel_dyn.studies.design.evaluate import evaluate_design
from parallel_dyn.studies.design.manifest import EXAMPLES_DIR
from parallel_dyn.studies.design.search import Design, make_search


def bench_study(designs: int, samples: int):
    import yaml
    d = yaml.safe_load((EXAMPLES_DIR / "3rrr_paper.yaml").read_text())
    d["motion"]["trajectory"]["samples"] = samples
    d["search"] = {"method": "random", "samples": designs - 1, "seed": 11}
    return load_study(d)


def _cpu_s() -> float:
    """Processor time (user + system) of the calling process [s]."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _workers_cpu_s(address: str) -> float:
    from dask.distributed import Client
    with Client(address) as client:
        return float(sum(client.run(_cpu_s).values()))


def _warm_up() -> None:
    """Import the evaluation code and evaluate one short design (on a worker)."""
    study = bench_study(2, 20)
    evaluate_design(study, study.start_values())


def _warm_workers(address: str) -> None:
    from dask.distributed import Client
    with Client(address) as client:
        client.run(_warm_up)


def rnea_yardstick_us(rounds: int = 7, calls: int = 2000) -> float:
    """One Python ``pin.rnea`` call on the paper's 3-RRR [us], median of ``rounds``."""
    import pinocchio as pin

    from parallel_dyn.importers.native import load_robot
    model = load_robot("3rrr").model
    data = model.createData()
    rng = np.random.default_rng(0)
    q, v, a = (rng.uniform(-1, 1, model.nq), rng.uniform(-1, 1, model.nv),
               rng.uniform(-1, 1, model.nv))
    per = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            pin.rnea(model, data, q, v, a)
        per.append((time.perf_counter() - t0) / calls * 1e6)
    return float(np.median(per))


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def door_run(checkout: str, out: str) -> dict:
    """One ``parallel-dyn design 3rrr_paper -o out`` in a subprocess (PYTHONPATH =
    checkout); its wall time, the time of its first output-stage line, its CPU."""
    import subprocess
    import sys
    env = dict(os.environ, PYTHONPATH=checkout)
    c0, t0 = _children_cpu_s(), time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "parallel_dyn", "design", "3rrr_paper",
                             "-o", out], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            text=True, env=env)
    staged = None
    for line in proc.stderr:  # progress lines, as they come
        if staged is None and "writing the table" in line:
            staged = time.perf_counter() - t0
    code = proc.wait()
    wall = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"the door command exited {code} ({checkout})")
    return {"wall_s": wall, "evaluations_s": staged, "outputs_s": wall - (staged or wall),
            "cpu_s": _children_cpu_s() - c0}


def door(args) -> None:
    import shutil
    import subprocess
    import sys
    from pathlib import Path
    checkouts = args.checkout or [str(Path(__file__).resolve().parents[1])]
    runs: dict = {c: [] for c in checkouts}
    tmp = Path(tempfile.mkdtemp(prefix="bench_design_door-"))
    try:
        for k in range(args.repeat):
            for c in checkouts:
                y0, load0 = rnea_yardstick_us(), os.getloadavg()
                out = tmp / f"run{k}"
                r = door_run(c, str(out))
                y1 = rnea_yardstick_us()
                r.update(yardstick_us=(y0 + y1) / 2, load=[load0[0], os.getloadavg()[0]])
                if args.reference and c == checkouts[-1]:
                    cmp = subprocess.run([sys.executable, "-m", "parallel_dyn",
                                          "compare-outputs", args.reference, str(out)],
                                         capture_output=True, text=True,
                                         env=dict(os.environ, PYTHONPATH=c))
                    r["compare_outputs"] = cmp.stdout.strip().splitlines()[-1]
                    if cmp.returncode != 0:
                        raise SystemExit(f"outputs differ from {args.reference}:\n{cmp.stdout}")
                shutil.rmtree(out)
                runs[c].append(r)
                print(f"{c}: run {k + 1}: {r['wall_s']:.1f} s wall (evaluations "
                      f"{r['evaluations_s']:.1f} s, outputs {r['outputs_s']:.1f} s), processor "
                      f"{r['cpu_s']:.1f} s; yardstick {r['yardstick_us']:.2f} us; load "
                      f"{r['load'][0]:.1f} -> {r['load'][1]:.1f}", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary = {}
    for c, rs in runs.items():
        wall = np.array([r["wall_s"] for r in rs])
        y = np.array([r["yardstick_us"] for r in rs])
        in_y = wall / (y * 1e-6)
        s = {"runs": rs, "wall_median_s": float(np.median(wall)),
             "wall_range_s": [float(wall.min()), float(wall.max())],
             "evaluations_median_s": float(np.median([r["evaluations_s"] for r in rs])),
             "outputs_median_s": float(np.median([r["outputs_s"] for r in rs])),
             "cpu_median_s": float(np.median([r["cpu_s"] for r in rs])),
             "wall_in_yardsticks_median": float(np.median(in_y))}
        line = (f"{c}: wall median {s['wall_median_s']:.1f} s ({wall.min():.1f}-{wall.max():.1f}"
                f"), evaluations {s['evaluations_median_s']:.1f} s, outputs "
                f"{s['outputs_median_s']:.1f} s, processor {s['cpu_median_s']:.1f} s; "
                f"{np.median(in_y) / 1e6:.2f} M yardsticks")
        if args.quiet_yardstick_us:
            scaled = wall * args.quiet_yardstick_us / y
            s["wall_scaled_to_quiet_s"] = [float(np.median(scaled)), float(scaled.min()),
                                           float(scaled.max())]
            line += (f"; scaled to a {args.quiet_yardstick_us} us yardstick: "
                     f"{np.median(scaled):.1f} s ({scaled.min():.1f}-{scaled.max():.1f}; "
                     "target <= 30 s)")
        print(line)
        summary[c] = s
    if len(checkouts) == 2:
        a, b = (np.array([r["wall_s"] for r in runs[c]]) for c in checkouts)
        print(f"{checkouts[1]} / {checkouts[0]}, wall, run by run: "
              + ", ".join(f"{x:.2f}" for x in b / a) + f" (median {np.median(b / a):.2f})")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--designs", type=int, default=2000)
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--inprocess", action="store_true", help="also time the study without Dask")
    ap.add_argument("--door", action="store_true",
                    help="time `parallel-dyn design 3rrr_paper -o DIR` end to end instead")
    ap.add_argument("--repeat", type=int, default=3, help="--door: runs per checkout")
    ap.add_argument("--checkout", action="append",
                    help="--door: a checkout to run the command from (repeatable; default: "
                         "this one)")
    ap.add_argument("--reference", help="--door: a finished study folder the outputs must "
                                        "equal (compare-outputs)")
    ap.add_argument("--quiet-yardstick-us", type=float,
                    help="--door: the yardstick of a quiet machine [us], to scale the walls")
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args()
    if args.door:
        door(args)
        return
    study = bench_study(args.designs, args.samples)
    todo = [Design(0, "start", study.start_values())] + make_search(study).ask()
    out = {"designs": len(todo), "samples": args.samples, "cores": os.cpu_count(),
           "load_before": os.getloadavg()}

    t0, c0 = time.perf_counter(), _cpu_s()
    direct = [evaluate_design(study, d.values, design_id=d.id, origin=d.origin) for d in todo]
    out["direct_s"] = time.perf_counter() - t0
    out["direct_cpu_s"] = _cpu_s() - c0
    per = out["direct_s"] / len(todo)
    cpu_per = out["direct_cpu_s"] / len(todo)
    print(f"yardstick, evaluate_design in a loop: {out['direct_s']:.1f} s "
          f"({per * 1e3:.1f} ms per design; processor {cpu_per * 1e3:.1f} ms per design)")
    ref = np.array([[r["objectives"][o.label] or np.nan for o in study.objectives]
                    for r in direct])

    runs = [("inprocess", 1)] if args.inprocess else []
    runs += [("cluster1", 1), ("cluster2", 2)]
    for name, workers in runs:
        with tempfile.TemporaryDirectory() as tmp:
            t0, c0 = time.perf_counter(), _cpu_s()
            if name == "inprocess":
                table = run_study(study, output=tmp, workers=1, report=False)
                cpu = _cpu_s() - c0
            else:  # an embedded cluster even for one worker: the scaling is Dask vs Dask
                from parallel_dyn.studies.executor import embedded_cluster
                with embedded_cluster(workers) as address:
                    t1 = time.perf_counter()
                    _warm_workers(address)  # imports: a one-off cost, timed apart
                    t2, c0 = time.perf_counter(), _cpu_s()
                    w0 = _workers_cpu_s(address)
                    table = run_study(study, output=tmp, scheduler=address, report=False)
                    cpu = _cpu_s() - c0 + _workers_cpu_s(address) - w0
                out[f"{name}_cluster_start_s"] = t1 - t0
                out[f"{name}_warm_up_s"] = t2 - t1
                t0 = t2
            wall = time.perf_counter() - t0
        if not np.array_equal(table.F, ref, equal_nan=True):
            raise SystemExit(f"{name}: the study's objectives differ from the yardstick's")
        out[f"{name}_s"] = wall
        ratio = wall * workers / len(todo) / per
        out[f"{name}_per_design_ratio"] = ratio
        out[f"{name}_cpu_s"] = cpu
        out[f"{name}_cpu_ratio"] = cpu / out["direct_cpu_s"]
        out[f"{name}_eval_s"] = float(np.nansum(table.eval_s))
        start = out.get(f"{name}_cluster_start_s", 0.0) + out.get(f"{name}_warm_up_s", 0.0)
        out[f"{name}_end_to_end_s"] = wall + start
        if start:
            print(f"study, {name}: cluster start {out[f'{name}_cluster_start_s']:.1f} s, "
                  f"workers' imports {out[f'{name}_warm_up_s']:.1f} s (not in what follows)")
        print(f"study, {name}: {wall:.1f} s for {len(todo)} designs "
              f"({wall / len(todo) * 1e3:.1f} ms per design; x{ratio:.2f} the yardstick per "
              f"design and worker); processor x{out[f'{name}_cpu_ratio']:.2f} the yardstick's; "
              f"inside evaluate_design {out[f'{name}_eval_s']:.1f} s")
    out["speedup_2_vs_1"] = out["cluster1_s"] / out["cluster2_s"]
    out["load_after"] = os.getloadavg()
    feas = int(table.feasible.sum())
    print(f"2 workers vs 1: x{out['speedup_2_vs_1']:.2f} (target >= 1.7); {len(todo)} designs "
          f"on 2 workers end to end (cluster start and imports included): "
          f"{out['cluster2_end_to_end_s']:.1f} s (target for 2,000: <= 60 s); {feas} of "
          f"{len(table)} designs feasible")
    print(f"load average before {out['load_before']}, after {out['load_after']} "
          f"({out['cores']} cores)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
