"""The user's doors side by side: the face, the CLI and the core, against pin.rnea, same run.

Usage: python benchmarks/bench_face.py [--samples 1000] [--large 100000] [--rounds 15]
                                       [--cli-rounds 3] [--threads 1] [--json FILE]

Figures (microseconds per sample, 3-RRR, the reference spiral, min-force), each timed
in every round of --rounds interleaved rounds (so that a change of the machine's load
reaches all of them alike) and reported as the median with the spread (lowest and
highest round):

- yardstick: one ``pin.rnea`` call from Python on the spiral's (q, v, a);
- the core, as benchmarks/bench_kernels.py calls it: ``track``, ``closed_loop_dynamics``,
  ``build_problem`` + ``solve`` (min-force) and the joint forces, nothing else;
- the face: ``pd.inverse_dynamics(robot, pd.reference_spiral(n), "min-force")``, with
  its validation and its singular-path checks;
- the CLI: ``python3 -m parallel_dyn inverse-dynamics 3rrr --trajectory
  spiral:samples=LARGE --distribution min-force --no-plots -o DIR`` in a subprocess
  (chunked, its CSV files written), per sample net of the start-up, which is the time of
  the same command on a 10-sample spiral (--cli-rounds pairs, interleaved); and the
  computation it runs, ``dynamics.chunked.inverse_dynamics_chunked`` on LARGE samples,
  in this process (the CLI's cost without the start-up and the CSV files);
- the CLI's CSV files: ``report.tables.write_inverse_dynamics`` of that result (its
  torques.csv, joint_forces.csv, joints.csv, summary.json; no plots), once with the
  kernels in use (the compiled formatter, src/csv_format.cpp, when built) and once with
  the Python one (``%.17g``, the no-compiler path), in this process;
- the face on the LARGE samples too, once per CLI round, so that the CLI is compared
  with the face at the same size (the ratio "at LARGE").

Ratios are the medians of the per-round ratios; every figure is also given in CPU time
(this process's, the CLI child's from getrusage), steadier than wall time when other
work shares the cores. Targets (issue 17): the face at most
6x one pin.rnea call; the core 4 us per sample; the CLI within 1.3x of the face per
sample. All of it on --threads kernel threads (default 1: the machine is shared; the
CLI gets ``--threads`` and ``$PARALLEL_DYN_THREADS`` alike). The face's and the
core's torques must agree (the script fails otherwise). The load average is printed:
on a 2-core machine shared with other work the figures are only meaningful below
about 1.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout


def timed(fn) -> tuple[float, float, object]:
    """(wall [s], CPU [s], result) of one call."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - t0, time.process_time() - c0, out


def cli_seconds(samples: int, out: Path, threads: int) -> tuple[float, float]:
    """(wall, CPU) time of one CLI inverse-dynamics run on a spiral of ``samples``
    samples [s] (CPU: the child's user + system time, getrusage)."""
    env = dict(os.environ, PARALLEL_DYN_THREADS=str(threads))
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1])] +
                                        [p for p in [env.get("PYTHONPATH")] if p])
    cmd = [sys.executable, "-m", "parallel_dyn", "inverse-dynamics", "3rrr", "--trajectory",
           f"spiral:samples={samples}", "--distribution", "min-force", "--no-plots",
           "--threads", str(threads), "-o", str(out)]
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1800)
    dt = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"the CLI failed ({r.returncode}): {r.stderr.strip()}")
    return dt, (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)


def spread(values) -> dict:
    v = np.asarray(values, float)
    return {"median": float(np.median(v)), "min": float(v.min()), "max": float(v.max())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--large", type=int, default=100_000)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--cli-rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    os.environ["PARALLEL_DYN_THREADS"] = str(args.threads)
    import pinocchio as pin

    import parallel_dyn as pd
    from parallel_dyn import kernels
    from parallel_dyn.dynamics.chunked import inverse_dynamics_chunked
    from parallel_dyn.dynamics.distribution import build_problem, solve
    from parallel_dyn.dynamics.inverse import closed_loop_dynamics
    from parallel_dyn.importers import load_robot
    from parallel_dyn.kinematics import solvers as kin
    from parallel_dyn.report.tables import write_inverse_dynamics

    robot = load_robot("3rrr")
    n = args.samples
    traj = pd.reference_spiral(n)
    motion = kin.track(robot, traj)
    model, data = robot.model, robot.model.createData()
    act = robot.actuation("redundant")

    def yardstick():
        for q, v, a in zip(motion.q, motion.v, motion.a):
            pin.rnea(model, data, q, v, a)

    def core():  # as benchmarks/bench_kernels.py's pipeline
        mo = kin.track(robot, traj)
        dy = closed_loop_dynamics(robot, mo, act)
        so = solve(build_problem(dy, "min-force", passive_joints=robot.passive_joints))
        return so.tau, dy.joint_wrenches(so.tau)[..., :3]

    def face():
        return pd.inverse_dynamics(robot, pd.reference_spiral(n), "min-force")

    figures = {"yardstick: one pin.rnea call from Python": yardstick,
               "core (track, dynamics, min-force, joint forces)": core,
               "face: pd.inverse_dynamics": face}
    wall = {k: [] for k in figures}
    cpu = {k: [] for k in figures}
    last = {}
    for fn in figures.values():  # warm-up: caches, first allocations
        fn()
    for _ in range(args.rounds):
        for k, fn in figures.items():
            w, c, last[k] = timed(fn)
            wall[k].append(w / n * 1e6)
            cpu[k].append(c / n * 1e6)
    tau_core = last["core (track, dynamics, min-force, joint forces)"][0]
    tau_face = last["face: pd.inverse_dynamics"].tau
    agree = float(np.abs(tau_core - tau_face).max() / np.abs(tau_face).max())
    if agree > 1e-12:
        raise SystemExit(f"the face's torques differ from the core's: {agree:.1e} relative")

    cli_key = f"CLI inverse-dynamics, {args.large} samples, net of start-up"
    chunk_key = f"its chunked computation in this process, {args.large} samples"
    cli, cli_cpu, startup, chunk, chunk_cpu = [], [], [], [], []
    face_big, face_big_cpu, write, write_cpu, write_py, write_py_cpu = [], [], [], [], [], []
    big = pd.reference_spiral(args.large)
    per = lambda seconds: seconds / args.large * 1e6  # noqa: E731  [us/sample]
    with tempfile.TemporaryDirectory(prefix="bench-face-") as tmp:
        for i in range(args.cli_rounds):
            w, c, res = timed(lambda: inverse_dynamics_chunked(robot, big, "min-force",
                                                               threads=args.threads))
            chunk.append(per(w))
            chunk_cpu.append(per(c))
            w, c, _ = timed(lambda: write_inverse_dynamics(res, Path(tmp) / f"w{i}", plots=False,
                                                           robot=robot))
            write.append(per(w))
            write_cpu.append(per(c))
            old = kernels.use("python")
            try:
                w, c, _ = timed(lambda: write_inverse_dynamics(res, Path(tmp) / f"p{i}",
                                                               plots=False, robot=robot))
            finally:
                kernels.use(old)
            write_py.append(per(w))
            write_py_cpu.append(per(c))
            res = None  # its memory, before the face's run
            w, c, _ = timed(lambda: pd.inverse_dynamics(robot, big, "min-force"))
            face_big.append(per(w))
            face_big_cpu.append(per(c))
            w_small, c_small = cli_seconds(10, Path(tmp) / f"s{i}", args.threads)
            w_big, c_big = cli_seconds(args.large, Path(tmp) / f"b{i}", args.threads)
            startup.append(w_small)
            cli.append((w_big - w_small) / (args.large - 10) * 1e6)
            cli_cpu.append((c_big - c_small) / (args.large - 10) * 1e6)

    y = "yardstick: one pin.rnea call from Python"
    co = "core (track, dynamics, min-force, joint forces)"
    fa = "face: pd.inverse_dynamics"
    per_round = lambda a, b: [x / z for x, z in zip(wall[a], wall[b])]  # noqa: E731
    ratios = {
        "face / pin.rnea (target <= 6)": spread(per_round(fa, y)),
        "core / pin.rnea": spread(per_round(co, y)),
        "face / core": spread(per_round(fa, co)),
        "face / pin.rnea, in CPU time": spread([a / b for a, b in zip(cpu[fa], cpu[y])]),
        "CLI / face per sample (target <= 1.3)": spread(np.array(cli) / np.median(wall[fa])),
        "CLI / face per sample, in CPU time": spread(np.array(cli_cpu) / np.median(cpu[fa])),
        f"CLI / face per sample, both at {args.large} samples (per CLI round)":
            spread(np.array(cli) / np.array(face_big)),
        f"  the same in CPU time, both at {args.large}":
            spread(np.array(cli_cpu) / np.array(face_big_cpu)),
        "chunked computation / face per sample": spread(np.array(chunk) / np.median(wall[fa])),
        "chunked computation / face per sample, in CPU time":
            spread(np.array(chunk_cpu) / np.median(cpu[fa])),
    }
    print(f"3-RRR, reference spiral, min-force, {n} samples ({args.large} for the CLI), "
          f"{args.rounds} rounds ({args.cli_rounds} for the CLI), {args.threads} thread(s); "
          f"kernels {kernels.BACKEND}, pin {pin.__version__}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at the end: {load:.1f} on {os.cpu_count()} cores")
    print("\n| figure | us/sample, median | lowest - highest round | CPU us/sample, median |")
    print("|---|---|---|---|")
    rows = [(k, wall[k], cpu[k]) for k in figures] + [
        (cli_key, cli, cli_cpu), (chunk_key, chunk, chunk_cpu),
        (f"face: pd.inverse_dynamics, {args.large} samples", face_big, face_big_cpu),
        (f"its CSV files and summary, {args.large} samples, kernels {kernels.BACKEND}",
         write, write_cpu),
        ("the same files by the Python writer (%.17g)", write_py, write_py_cpu)]
    for key, w, c in rows:
        s = spread(w)
        print(f"| {key} | {s['median']:.2f} | {s['min']:.2f} - {s['max']:.2f} | "
              f"{np.median(c):.2f} |")
    st = spread(startup)
    print(f"| CLI start-up (10 samples) [s] | {st['median']:.2f} | {st['min']:.2f} - "
          f"{st['max']:.2f} | |")
    print("\n| ratio | median | lowest - highest |\n|---|---|---|")
    for k, s in ratios.items():
        print(f"| {k} | {s['median']:.2f} | {s['min']:.2f} - {s['max']:.2f} |")
    core_med = float(np.median(wall[co]))
    targets = [  # on wall time; on a loaded machine the CPU-time ratios are the figures
        ("face at most 6x one pin.rnea call", ratios["face / pin.rnea (target <= 6)"]["median"] <= 6),
        ("  the same in CPU time", ratios["face / pin.rnea, in CPU time"]["median"] <= 6),
        ("core at most 4 us per sample", core_med <= 4.0),
        ("CLI within 1.3x of the face per sample",
         ratios["CLI / face per sample (target <= 1.3)"]["median"] <= 1.3),
        ("  the same in CPU time", ratios["CLI / face per sample, in CPU time"]["median"] <= 1.3),
        (f"CLI within 1.3x of the face per sample, both at {args.large} samples",
         ratios[f"CLI / face per sample, both at {args.large} samples (per CLI round)"]["median"]
         <= 1.3),
    ]
    print(f"\nface and core torques agree to {agree:.1e} (relative)\ntargets (issue 17):")
    for what, ok in targets:
        print(f"- {what}: {'met' if ok else 'NOT met'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"samples": n, "large": args.large, "rounds": args.rounds,
                       "threads": args.threads, "kernels": kernels.BACKEND,
                       "us_per_sample": {k: spread(v) for k, v in wall.items()},
                       "cpu_us_per_sample": {k: spread(v) for k, v in cpu.items()},
                       "cli_us_per_sample": spread(cli), "cli_cpu_us_per_sample": spread(cli_cpu),
                       "cli_startup_s": spread(startup), "chunked_us_per_sample": spread(chunk),
                       "chunked_cpu_us_per_sample": spread(chunk_cpu),
                       "face_large_us_per_sample": spread(face_big),
                       "face_large_cpu_us_per_sample": spread(face_big_cpu),
                       "write_us_per_sample": spread(write),
                       "write_cpu_us_per_sample": spread(write_cpu),
                       "write_python_us_per_sample": spread(write_py),
                       "write_python_cpu_us_per_sample": spread(write_py_cpu),
                       "ratios": ratios, "agreement": agree, "load_average": load,
                       "targets": {w: bool(ok) for w, ok in targets}}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
