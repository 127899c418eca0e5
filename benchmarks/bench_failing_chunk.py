"""A failing chunked run against its own work up to the failing chunk (issue 19, part 4).

Usage: python benchmarks/bench_failing_chunk.py [--samples 100000] [--fail-at 99000]
                                                [--rounds 3] [--checkout DIR] [--json FILE]

The 3-RRR reference spiral of --samples samples, min-force, a torque limit of 1 N*m
(the spiral needs 0.34 N*m at most), and one sample, --fail-at (in the last chunk of
4096 samples by default), whose acceleration asks 1000 m/s^2 more: the limits are
infeasible there, and only there. Each run is a fresh process (peak resident memory
from ``getrusage``: the child's ``ru_maxrss``; wall and CPU time, user + system), one
after the other, the --rounds rounds interleaved so that a change of the machine's load
reaches all alike; medians with the lowest and highest round.

- the command: ``parallel-dyn inverse-dynamics 3rrr --trajectory FILE.csv
  --trust-derivatives --distribution min-force --torque-limit 1 --no-plots -o DIR
  --threads 1`` on the failing trajectory (exit 2, one message) against the same command
  on the trajectory cut before the failing chunk (the yardstick: the command's work up
  to the failing chunk; it succeeds and writes its tables);
- the computation, ``inverse_dynamics_chunked`` in the process on the failing trajectory
  against the same trajectory without the spike cut after the failing chunk (the
  yardstick: every chunk up to and with the failing one, computed whole; no file read
  or written in either).

Target: the failing run takes no more time and no more memory than its yardstick (ratio
at most 1 beyond the rounds' spread). --checkout runs another checkout (an older
commit, for the figures before the change: it repeated the whole run unchunked to word
the error).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CHUNK = 4096
LIMIT = 1.0  # [N*m]
SPIKE = 1000.0  # [m/s^2] added to x_ddot at the failing sample

PROBE = r"""
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
r = subprocess.run(sys.argv[1:], capture_output=True, text=True)
wall = time.perf_counter() - t0
u = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": r.returncode, "wall": wall, "cpu": u.ru_utime + u.ru_stime,
                  "peak_mb": u.ru_maxrss / 1024, "stderr": r.stderr[-600:]}))
"""

COMPUTE = r"""
import sys, time, warnings
import numpy as np
from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
from parallel_dyn.importers import load_robot
from parallel_dyn.trajectories.base import TaskTrajectory
d = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
traj = TaskTrajectory(d[:, 0], d[:, 1:3], d[:, 3:5], d[:, 5:7])
robot = load_robot("3rrr")
lim = {j: (-%(limit)r, %(limit)r) for j in robot.actuation("redundant")}
try:
    inverse_dynamics_chunked(robot, traj, "min-force", limits=lim, chunk_size=%(chunk)d)
except Exception as exc:
    print(type(exc).__name__, exc, file=sys.stderr)
    sys.exit(2)
"""


def measure(cmd: list[str], env: dict, cwd: Path) -> dict:
    """One run of cmd under a fresh probe: rc, wall [s], CPU [s], peak RSS [MB], stderr.
    (cwd: not a checkout, whose package would shadow the one of PYTHONPATH.)"""
    out = subprocess.run([sys.executable, "-c", PROBE, *cmd], capture_output=True, text=True,
                         env=env, cwd=cwd, check=True, timeout=3600)
    return json.loads(out.stdout.strip().splitlines()[-1])


def write_trajectory(path: Path, samples: int, fail_at: int | None, keep: int) -> None:
    """The spiral's first ``keep`` samples to a CSV, the spike at fail_at (if any)."""
    from parallel_dyn.report.tables import write_csv
    from parallel_dyn.trajectories.base import reference_spiral
    header, table = reference_spiral(samples).to_csv_rows()
    if fail_at is not None:
        table[fail_at, header.index("ax")] += SPIKE
    write_csv(path, header, table[:keep])


def spread(values: list[float]) -> dict:
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "low": float(v.min()), "high": float(v.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--fail-at", type=int, default=99_000)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--checkout", default=str(ROOT), help="the checkout measured")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    n, k = args.samples, args.fail_at
    first = (k // CHUNK) * CHUNK  # the failing chunk's first sample
    env = {**os.environ, "PYTHONPATH": str(Path(args.checkout).resolve()),
           "PARALLEL_DYN_THREADS": "1"}
    env.pop("PARALLEL_DYN_CHUNK", None)
    sys.path.insert(0, str(Path(args.checkout).resolve()))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        files = {"failing": tmp / "failing.csv", "cut before": tmp / "before.csv",
                 "whole through": tmp / "through.csv"}
        package = subprocess.run([sys.executable, "-c", "import parallel_dyn; print("
                                  "parallel_dyn.__file__)"], capture_output=True, text=True,
                                 env=env, cwd=tmp, check=True).stdout.strip()
        if not package.startswith(str(Path(args.checkout).resolve())):
            raise SystemExit(f"the children import {package}, not the checkout's package")
        write_trajectory(files["failing"], n, k, n)
        write_trajectory(files["cut before"], n, None, first)
        write_trajectory(files["whole through"], n, None, min(n, first + CHUNK))
        cli = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr",
               "--trust-derivatives", "--distribution", "min-force", "--torque-limit",
               str(LIMIT), "--no-plots", "--quiet", "--threads", "1", "--trajectory"]
        compute = [sys.executable, "-c", COMPUTE % {"limit": LIMIT, "chunk": CHUNK}]
        runs = {"command, failing": lambda r: cli + [str(files["failing"]), "-o",
                                                     str(tmp / f"fail{r}")],
                "command, cut before the failing chunk": lambda r: cli + [
                    str(files["cut before"]), "-o", str(tmp / f"cut{r}")],
                "computation, failing": lambda r: compute + [str(files["failing"])],
                "computation, through the failing chunk without the spike":
                    lambda r: compute + [str(files["whole through"])]}
        rec: dict[str, list] = {name: [] for name in runs}
        for r in range(args.rounds):
            for name, cmd in runs.items():
                res = measure(cmd(r), env, tmp)
                want = 2 if name.endswith("failing") else 0
                if res["rc"] != want:
                    raise SystemExit(f"{name}: exit {res['rc']} (expected {want}): "
                                     f"{res['stderr']}")
                rec[name].append(res)
    message = rec["command, failing"][0]["stderr"].strip().splitlines()[-1]
    figures = {name: {what: spread([x[what] for x in rs]) for what in ("wall", "cpu", "peak_mb")}
               for name, rs in rec.items()}
    ratios = {}
    for kind, yard in (("command", "command, cut before the failing chunk"),
                       ("computation", "computation, through the failing chunk without the "
                                       "spike")):
        for what in ("wall", "cpu", "peak_mb"):
            ratios[f"{kind} failing / yardstick, {what}"] = spread(
                [a[what] / b[what] for a, b in zip(rec[f"{kind}, failing"], rec[yard])])
    out = {"samples": n, "package": package, "fail_at": k,
           "failing chunk": [first, min(n, first + CHUNK)],
           "checkout": str(Path(args.checkout).resolve()), "rounds": args.rounds,
           "load average": os.getloadavg(), "message": message, "figures": figures,
           "ratios": ratios}
    print(json.dumps(out, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
