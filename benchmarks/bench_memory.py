"""Peak memory of the CLI's inverse dynamics against the trajectory's length (issue 10).

Usage: python benchmarks/bench_memory.py [--samples 10000,100000] [--chunk-size N]
                                         [--threads N] [--plots] [--checkout DIR]
                                         [--json FILE]

Writes the 3-RRR reference spiral with each number of samples to a CSV, runs
``parallel-dyn inverse-dynamics 3rrr --trajectory FILE --distribution min-force``
on it in a subprocess (each alone, one after the other) and reads the child's peak
resident memory from ``resource.getrusage(RUSAGE_CHILDREN)`` (the largest
``ru_maxrss`` of the waited-for processes: the CLI and its supervised child).
Figures: the absolute peak per run [MB]; the growth per sample between consecutive
runs, (peak(n2) - peak(n1)) / (n2 - n1) [kB/sample] (issue 10's target: at most
2 kB per sample between 1e4 and 1e5 samples), and whether the peak grows
linearly (with three sizes or more: the growth per sample of each interval within
a factor 2 of the others). Each size runs under its own small Python probe,
whose RUSAGE_CHILDREN sees that run only (the peaks do not mask each other).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def child_peak(cmd: list[str], env: dict) -> tuple[float, float, str]:
    """Run cmd in a fresh Python that waits for it: (peak RSS [kB], wall [s], stderr)."""
    probe = ("import resource, subprocess, sys, time, json\n"
             "t0 = time.perf_counter()\n"
             "r = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
             "dt = time.perf_counter() - t0\n"
             "peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss\n"
             "print(json.dumps({'rc': r.returncode, 'peak_kb': peak, 'wall': dt, "
             "'stderr': r.stderr[-2000:]}))\n")
    out = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True,
                         env=env, check=True)
    rec = json.loads(out.stdout.strip().splitlines()[-1])
    if rec["rc"] != 0:
        raise SystemExit(f"{' '.join(cmd)} failed (exit {rec['rc']}): {rec['stderr']}")
    return float(rec["peak_kb"]), float(rec["wall"]), rec["stderr"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", default="10000,100000",
                    help="comma-separated sample counts, smallest first (default 10000,100000)")
    ap.add_argument("--chunk-size", type=int, help="passed to the CLI (default: its own)")
    ap.add_argument("--threads", type=int, default=1, help="passed to the CLI (default 1)")
    ap.add_argument("--plots", action="store_true", help="let the CLI draw its PNG plots")
    ap.add_argument("--checkout", default=str(ROOT),
                    help="the parallel_dyn checkout whose CLI is measured (default: this one; "
                         "another one, e.g. an older commit, to compare)")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    sizes = sorted(int(float(s)) for s in args.samples.split(","))
    sys.path.insert(0, str(ROOT))
    from parallel_dyn.report.tables import write_csv
    from parallel_dyn.trajectories.base import reference_spiral
    env = dict(os.environ)
    env["PYTHONPATH"] = args.checkout + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            f = Path(tmp) / f"spiral{n}.csv"
            write_csv(f, *reference_spiral(n).to_csv_rows())
            cmd = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr",
                   "--trajectory", str(f), "--distribution", "min-force", "-o",
                   str(Path(tmp) / f"out{n}"), "--threads", str(args.threads)]
            if args.chunk_size:
                cmd += ["--chunk-size", str(args.chunk_size)]
            if args.checkout != str(ROOT):  # an older CLI may not know the options
                cmd = [c for c in cmd if c not in ("--threads", str(args.threads))]
            if not args.plots:
                cmd.append("--no-plots")
            peak, wall, _ = child_peak(cmd, env)
            rows.append({"samples": n, "peak_MB": peak / 1024.0, "wall_s": wall})
            f.unlink()
    growth = []
    for a, b in zip(rows, rows[1:]):
        growth.append({"from": a["samples"], "to": b["samples"],
                       "kB_per_sample": (b["peak_MB"] - a["peak_MB"]) * 1024.0 /
                       (b["samples"] - a["samples"])})
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"parallel-dyn inverse-dynamics 3rrr, reference spiral, min-force, threads "
          f"{args.threads}, chunk {args.chunk_size or 'default'}, plots {args.plots}; "
          f"load average {load:.1f} on {os.cpu_count()} cores; {time.strftime('%Y-%m-%d %H:%M')}")
    print("\n| samples | peak RSS [MB] | wall [s] |\n|---|---|---|")
    for r in rows:
        print(f"| {r['samples']} | {r['peak_MB']:.1f} | {r['wall_s']:.2f} |")
    print("\n| interval | growth [kB/sample] |\n|---|---|")
    for g in growth:
        print(f"| {g['from']} -> {g['to']} | {g['kB_per_sample']:.3f} |")
    verdicts = []
    by = {r["samples"]: r for r in rows}
    if 10000 in by and 100000 in by:
        per = (by[100000]["peak_MB"] - by[10000]["peak_MB"]) * 1024.0 / 9e4
        verdicts.append(f"at most 2 kB/sample between 1e4 and 1e5 samples: "
                        f"{'met' if per <= 2.0 else 'NOT met'} ({per:.2f} kB/sample; peak "
                        f"{by[100000]['peak_MB']:.0f} MB at 1e5)")
    if len(growth) >= 2:
        vals = [max(g["kB_per_sample"], 1e-6) for g in growth]
        linear = max(vals) <= 2 * min(vals)
        verdicts.append(f"peak grows linearly (each interval's growth within 2x of the others): "
                        f"{'yes' if linear else 'no'}")
    for v in verdicts:
        print("- " + v)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"runs": rows, "growth": growth, "threads": args.threads,
                       "chunk_size": args.chunk_size, "plots": args.plots,
                       "load_average": load, "verdicts": verdicts}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
